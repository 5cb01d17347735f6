/* Linker script of the Nucleo-F446RE release image: STM32F446RE, 512 KiB flash, 128 KiB SRAM. */
MEMORY
{
    SECTOR0 (rx) : ORIGIN = 0x08000000, LENGTH = 16K
    PARAMS (r)   : ORIGIN = 0x08004000, LENGTH = 48K     /* sectors 1-3: parameter and key pages */
    FLASH (rx)   : ORIGIN = 0x08010000, LENGTH = 448K    /* sectors 4-7 */
    RAM (rwx)    : ORIGIN = 0x20000000, LENGTH = 128K
}

INCLUDE stm32f4_sections.ld
