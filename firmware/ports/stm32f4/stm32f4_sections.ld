/* Section placement shared by the stm32f4 port's linker scripts (the part scripts give MEMORY). */

/*
 * Flash: sector 0 (16 KiB at 0x08000000) holds the vector table, which must be at the start of
 * flash, and the port's own code; sectors 1 and 2 (PARAMS) hold the parameter pages and no code,
 * so erasing them never erases the program (ports/stm32f4/flash.h); everything else goes from
 * sector 3 on. RAM: the stack comes first, so an overflow runs off the bottom of RAM into
 * unmapped space and faults instead of silently corrupting data; nothing is allocated at run
 * time (no heap section, no _sbrk: tools/check_size.py checks that).
 */

ENTRY(Reset_Handler)

STACK_BYTES = 4096;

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
        . = ALIGN(8);
        _sstack = .;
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
