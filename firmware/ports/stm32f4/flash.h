/* Storage of the stm32f4 port: flash sectors 1-3 (16 KiB each) as the hal's three pages (1-2 the
 * parameters, 3 the signing key). */
#ifndef TDCR_STM32F4_FLASH_H
#define TDCR_STM32F4_FLASH_H

/* Must match the PARAMS region of the linker scripts (stm32f4_sections.ld). */
#define PARAM_FLASH_BASE 0x08004000u
#define PARAM_PAGE_COUNT 3u
#define PARAM_PAGE_BYTES 0x4000u
#define PARAM_FIRST_SECTOR 1u

/* Prepare the storage: nothing on silicon; under QEMU, the RAM pages (erased on power-on). */
void param_flash_init(void);

#endif /* TDCR_STM32F4_FLASH_H */
