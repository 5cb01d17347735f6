/* Linker script of the Nucleo-F446RE release image: STM32F446RE, 512 KiB flash, 128 KiB SRAM. */
MEMORY
{
    SECTOR0 (rx) : ORIGIN = 0x08000000, LENGTH = 16K
    PARAMS (r)   : ORIGIN = 0x08004000, LENGTH = 32K     /* sectors 1-2: parameter pages */
    FLASH (rx)   : ORIGIN = 0x0800C000, LENGTH = 464K    /* sectors 3-7 */
    RAM (rwx)    : ORIGIN = 0x20000000, LENGTH = 128K
}

INCLUDE stm32f4_sections.ld
