/* Linker script of the QEMU image: STM32F405RG (netduinoplus2), 1 MiB flash, 128 KiB SRAM used. */
/* (The part's other 64 KiB are CCM at 0x10000000, unused; same sector layout as the F446.) */
MEMORY
{
    SECTOR0 (rx) : ORIGIN = 0x08000000, LENGTH = 16K
    PARAMS (r)   : ORIGIN = 0x08004000, LENGTH = 48K     /* sectors 1-3: parameter and key pages */
    FLASH (rx)   : ORIGIN = 0x08010000, LENGTH = 960K    /* sectors 4-11 */
    RAM (rwx)    : ORIGIN = 0x20000000, LENGTH = 128K
}

INCLUDE stm32f4_sections.ld
