/* Linker script of the QEMU image: STM32F405RG (netduinoplus2), 1 MiB flash, 128 KiB SRAM used. */
/* (The part's other 64 KiB are CCM at 0x10000000, unused; same sector layout as the F446.) */
MEMORY
{
    SECTOR0 (rx) : ORIGIN = 0x08000000, LENGTH = 16K
    PARAMS (r)   : ORIGIN = 0x08004000, LENGTH = 32K     /* sectors 1-2: parameter pages */
    FLASH (rx)   : ORIGIN = 0x0800C000, LENGTH = 976K    /* sectors 3-11 */
    RAM (rwx)    : ORIGIN = 0x20000000, LENGTH = 128K
}

INCLUDE stm32f4_sections.ld
