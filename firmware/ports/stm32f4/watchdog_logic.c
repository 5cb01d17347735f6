/* Hardware-free watchdog arithmetic of the stm32f4 port; unit-tested on the host (tests/firmware/test_stm32f4_logic). */
#include "ports/stm32f4/watchdog_logic.h"

static uint32_t timeout_us(uint32_t divider, uint32_t reload, uint32_t lsi_hz)
{
    return (uint32_t)(((uint64_t)(reload + 1u) * divider * 1000000u + lsi_hz - 1u) / lsi_hz);
}

bool iwdg_plan(uint32_t min_timeout_us, iwdg_plan_t *out)
{
    for (uint8_t code = 0; code <= IWDG_PRESCALER_CODE_MAX; code++) {
        uint32_t divider = 4u << code;
        /* LSI ticks after which the fastest oscillator has spent min_timeout_us, rounded up. */
        uint64_t ticks = ((uint64_t)min_timeout_us * IWDG_LSI_MAX_HZ + (uint64_t)divider * 1000000u - 1u) /
                         ((uint64_t)divider * 1000000u);
        if (ticks == 0) {
            ticks = 1;
        }
        if (ticks - 1u > IWDG_RELOAD_MAX) {
            continue;  /* too long for this prescaler: try a coarser one */
        }
        out->prescaler_code = code;
        out->reload = (uint16_t)(ticks - 1u);
        out->shortest_us = timeout_us(divider, out->reload, IWDG_LSI_MAX_HZ);
        out->typical_us = timeout_us(divider, out->reload, IWDG_LSI_TYPICAL_HZ);
        out->longest_us = timeout_us(divider, out->reload, IWDG_LSI_MIN_HZ);
        return true;
    }
    return false;
}

hal_reset_cause_t reset_cause_from_rcc_csr(uint32_t csr)
{
    /* Flags accumulate until cleared, and the firmware clears them at every boot, so at most
     * one event's flags are normally present. If a reset struck before they were cleared, the
     * watchdog and software flags are the more recent events (power-on clears them). */
    if (csr & (RCC_CSR_IWDGRSTF | RCC_CSR_WWDGRSTF)) {
        return HAL_RESET_HW_WATCHDOG;
    }
    if (csr & RCC_CSR_SFTRSTF) {
        return HAL_RESET_SOFTWARE;
    }
    if (csr & (RCC_CSR_PORRSTF | RCC_CSR_BORRSTF)) {
        return HAL_RESET_POWER_ON;
    }
    if (csr & RCC_CSR_LPWRRSTF) {
        return HAL_RESET_UNKNOWN;  /* low-power management reset: not something we do */
    }
    if (csr & RCC_CSR_PINRSTF) {
        return HAL_RESET_PIN;
    }
    return HAL_RESET_UNKNOWN;
}
