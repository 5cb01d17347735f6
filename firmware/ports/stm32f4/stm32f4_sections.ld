/* Section placement shared by the stm32f4 port's linker scripts (the part scripts give MEMORY). */

/*
 * Flash: sector 0 (16 KiB at 0x08000000) holds the vector table, which must be at the start of
 * flash, and the port's own code; sectors 1 to 3 (PARAMS) hold the parameter pages and the
 * signing key's page and no code, so erasing them never erases the program
 * (ports/stm32f4/flash.h); everything else goes from sector 4 on. RAM: the stack comes first, so an overflow runs off the bottom of RAM into
 * unmapped space and faults instead of silently corrupting data; nothing is allocated at run
 * time (no heap section, no _sbrk: tools/check_size.py checks that).
 */

ENTRY(Reset_Handler)

STACK_BYTES = 4096;
/* The lowest 512 bytes of the stack are the guard: no access (the MPU, ports/stm32f4/mpu.c), so
 * an overflow faults on its first push into it, and the fault handler, which the MPU lets use
 * the guard (HFNMIENA = 0), cuts the outputs. 512 B: larger than any single stack frame of the
 * firmware (the largest, a MAVLink frame buffer beside a message, is under 600 B only in
 * functions that start well above the guard: tests/qemu measures the deepest use). */
STACK_GUARD_BYTES = 512;

SECTIONS
{
    .isr_vector :
    {
        KEEP(*(.isr_vector))
        *ports/stm32f4/*.o(.text .text.* .rodata .rodata.*)
    } > SECTOR0

    .text :
    {
        *(.text .text.*)
        *(.rodata .rodata.*)
        . = ALIGN(4);
    } > FLASH

    .ARM.exidx :
    {
        *(.ARM.exidx* .gnu.linkonce.armexidx.*)
    } > FLASH

    .stack (NOLOAD) :
    {
        . = ALIGN(512);   /* the MPU region's base is a multiple of its size */
        _sstack = .;
        _stack_guard = .;
        . = . + STACK_BYTES;
        . = ALIGN(8);
        _estack = .;
    } > RAM

    .data :
    {
        . = ALIGN(4);
        _sdata = .;
        *(.ramfunc .ramfunc.*)   /* flash wait loops: must not fetch from flash while it is busy */
        *(.data .data.*)
        . = ALIGN(4);
        _edata = .;
    } > RAM AT> FLASH
    _sidata = LOADADDR(.data);

    .bss (NOLOAD) :
    {
        . = ALIGN(4);
        _sbss = .;
        *(.bss .bss.*)
        *(COMMON)
        . = ALIGN(4);
        _ebss = .;
    } > RAM

    /* Not cleared at boot: what must survive a reset (the QEMU board's reset record and RAM
     * parameter pages). */
    .noinit (NOLOAD) :
    {
        . = ALIGN(4);
        *(.noinit .noinit.*)
    } > RAM
}
