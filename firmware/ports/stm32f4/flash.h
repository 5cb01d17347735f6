/* Parameter storage of the stm32f4 port: flash sectors 1 and 2 (16 KiB each) as the hal's two pages. */
#ifndef TDCR_STM32F4_FLASH_H
#define TDCR_STM32F4_FLASH_H

/* Must match the PARAMS region of the linker scripts (stm32f4_sections.ld). */
#define PARAM_FLASH_BASE 0x08004000u
#define PARAM_PAGE_COUNT 2u
#define PARAM_PAGE_BYTES 0x4000u
#define PARAM_FIRST_SECTOR 1u

/* Prepare the storage: nothing on silicon; under QEMU, the RAM pages (erased on power-on). */
void param_flash_init(void);

#endif /* TDCR_STM32F4_FLASH_H */
