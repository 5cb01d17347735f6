/* Parameter storage of the stm32f4 port: sector erase/program on silicon, RAM pages under QEMU. */
#include "ports/stm32f4/flash.h"

#include <string.h>

#include "hal/hal.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/systick.h"

static bool in_page(uint32_t page, uint32_t offset, uint32_t len)
{
    return page < PARAM_PAGE_COUNT && offset <= PARAM_PAGE_BYTES && len <= PARAM_PAGE_BYTES - offset;
}

uint32_t hal_flash_page_count(void)
{
    return PARAM_PAGE_COUNT;
}

uint32_t hal_flash_page_size(void)
{
    return PARAM_PAGE_BYTES;
}

#if BOARD_FLASH_IN_RAM

/* QEMU's flash is read-only (and its controller a stub), so the QEMU board keeps the pages in
 * RAM that a system reset leaves alone: saved parameters survive MAV_CMD 246 (reboot) and the
 * watchdog stand-in's reset, as they would on silicon, but not a restart of QEMU. */
#define RAM_PAGES_MAGIC 0x7DC2F1A5u
static struct {
    uint32_t magic;
    uint8_t page[PARAM_PAGE_COUNT][PARAM_PAGE_BYTES];
} ram_pages __attribute__((section(".noinit"), aligned(4)));

void param_flash_init(void)
{
    if (ram_pages.magic != RAM_PAGES_MAGIC) {
        memset(ram_pages.page, 0xFF, sizeof ram_pages.page);  /* erased NOR reads 0xFF */
        ram_pages.magic = RAM_PAGES_MAGIC;
    }
}

bool hal_flash_read(uint32_t page, uint32_t offset, void *dst, uint32_t len)
{
    if (!in_page(page, offset, len)) {
        return false;
    }
    memcpy(dst, &ram_pages.page[page][offset], len);
    return true;
}

bool hal_flash_erase(uint32_t page)
{
    if (page >= PARAM_PAGE_COUNT) {
        return false;
    }
    memset(ram_pages.page[page], 0xFF, PARAM_PAGE_BYTES);
    return true;
}

bool hal_flash_program(uint32_t page, uint32_t offset, const void *src, uint32_t len)
{
    if (!in_page(page, offset, len) || (offset % 4u) != 0 || (len % 4u) != 0) {
        return false;
    }
    const uint8_t *bytes = (const uint8_t *)src;
    for (uint32_t i = 0; i < len; i++) {
        ram_pages.page[page][offset + i] &= bytes[i];  /* programming only clears bits */
    }
    return memcmp(&ram_pages.page[page][offset], src, len) == 0;
}

#else /* silicon */

/* Erasing a 16 KiB sector takes up to 500 ms (datasheet, x32); programming a word ~16 us.
 * While the flash is busy every fetch from it stalls the CPU, interrupt vectors included, so
 * the write that starts an operation and the wait for its end run from RAM with interrupts
 * masked; the wait kicks the IWDG itself (its timeout is far shorter than an erase) and counts
 * the SysTick wraps it masked, which are handed back to the time base. Bytes received meanwhile
 * overrun the USART and are lost: the core only writes flash when disarmed, and the host
 * retries parameter traffic. */
#define FLASH_POLL_LIMIT 200000000u   /* several seconds of polling from RAM: a broken part */
#define SYSTICK_CTRL_COUNTFLAG (1u << 16)

__attribute__((section(".ramfunc"), noinline, long_call))
static uint32_t flash_start_and_wait(volatile uint32_t *trigger, uint32_t value, uint32_t *wraps)
{
    uint32_t counted = 0;
    *trigger = value;  /* STRT for an erase, the data word itself for a program */
    for (uint32_t i = 0; i < FLASH_POLL_LIMIT && (FLASH->SR & FLASH_SR_BSY); i++) {
        IWDG->KR = IWDG_KEY_RELOAD;
        if (SYSTICK->CTRL & SYSTICK_CTRL_COUNTFLAG) {  /* reading clears it */
            counted++;
        }
    }
    if (SYSTICK->CTRL & SYSTICK_CTRL_COUNTFLAG) {
        counted++;
    }
    *wraps = counted;
    return FLASH->SR;
}

/* Start one flash operation by writing value to trigger and run it to its end with interrupts
 * masked; true if the controller reports no error. */
static bool flash_run(volatile uint32_t *trigger, uint32_t value)
{
    uint32_t wraps;
    __asm volatile("cpsid i" ::: "memory");
    systick_masked_begin();
    uint32_t status = flash_start_and_wait(trigger, value, &wraps);
    systick_masked_end(wraps);
    __asm volatile("cpsie i" ::: "memory");
    FLASH->SR = FLASH_SR_ERRORS | FLASH_SR_EOP;  /* write 1 to clear */
    return !(status & (FLASH_SR_BSY | FLASH_SR_ERRORS));
}

static bool flash_unlock(void)
{
    if (FLASH->CR & FLASH_CR_LOCK) {
        FLASH->KEYR = FLASH_KEY1;
        FLASH->KEYR = FLASH_KEY2;
    }
    FLASH->SR = FLASH_SR_ERRORS | FLASH_SR_EOP;  /* stale errors would block the next start */
    return !(FLASH->CR & FLASH_CR_LOCK);
}

static void flash_lock_and_flush_cache(void)
{
    FLASH->CR = FLASH_CR_LOCK;
    /* The data cache may hold words of the sector from before; reset it while disabled. */
    uint32_t acr = FLASH->ACR;
    FLASH->ACR = acr & ~FLASH_ACR_DCEN;
    FLASH->ACR = (acr & ~FLASH_ACR_DCEN) | (1u << 12);  /* DCRST */
    FLASH->ACR = acr;
}

static const uint8_t *page_address(uint32_t page)
{
    return (const uint8_t *)(PARAM_FLASH_BASE + page * PARAM_PAGE_BYTES);
}

void param_flash_init(void)
{
}

bool hal_flash_read(uint32_t page, uint32_t offset, void *dst, uint32_t len)
{
    if (!in_page(page, offset, len)) {
        return false;
    }
    memcpy(dst, page_address(page) + offset, len);
    return true;
}

bool hal_flash_erase(uint32_t page)
{
    if (page >= PARAM_PAGE_COUNT || !flash_unlock()) {
        return false;
    }
    uint32_t sector = PARAM_FIRST_SECTOR + page;
    uint32_t erase = FLASH_CR_PSIZE_X32 | FLASH_CR_SER | (sector << FLASH_CR_SNB_SHIFT);
    FLASH->CR = erase;
    bool ok = flash_run(&FLASH->CR, erase | FLASH_CR_STRT);
    flash_lock_and_flush_cache();
    const uint32_t *word = (const uint32_t *)page_address(page);
    for (uint32_t i = 0; ok && i < PARAM_PAGE_BYTES / 4u; i++) {
        ok = word[i] == 0xFFFFFFFFu;
    }
    return ok;
}

bool hal_flash_program(uint32_t page, uint32_t offset, const void *src, uint32_t len)
{
    if (!in_page(page, offset, len) || (offset % 4u) != 0 || (len % 4u) != 0 || !flash_unlock()) {
        return false;
    }
    volatile uint32_t *dst = (volatile uint32_t *)(PARAM_FLASH_BASE + page * PARAM_PAGE_BYTES + offset);
    const uint8_t *bytes = (const uint8_t *)src;
    bool ok = true;
    for (uint32_t i = 0; ok && i < len / 4u; i++) {
        uint32_t value;
        memcpy(&value, bytes + 4u * i, 4);  /* src need not be aligned */
        FLASH->CR = FLASH_CR_PSIZE_X32 | FLASH_CR_PG;
        ok = flash_run(&dst[i], value);
    }
    flash_lock_and_flush_cache();
    return ok && memcmp((const void *)dst, src, len) == 0;
}

#endif
