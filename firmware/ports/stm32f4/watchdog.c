/* Independent watchdog of the stm32f4 port: IWDG registers, or their stand-in where QEMU has none. */
#include "ports/stm32f4/watchdog.h"

#include <stdbool.h>

#include "hal/hal.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/reset.h"
#include "ports/stm32f4/watchdog_logic.h"

/* The IWDG's prescaler and reload registers take effect only after their update flags clear,
 * a few LSI periods (~200 us) later; bound the wait, QEMU never clears them. */
#define IWDG_POLL_LIMIT 100000u

#if BOARD_WATCHDOG_EMULATED
/* QEMU 7.2 does not emulate the IWDG (its registers are a stub), so the QEMU board counts the
 * same timeout (at the typical LSI) in the SysTick interrupt and resets the machine when the
 * main loop stops kicking. It checks the firmware's kick discipline, not the IWDG itself. */
static volatile bool emulation_running;
static volatile uint32_t emulation_remaining_ms;
static uint32_t emulation_timeout_ms;
#endif

void watchdog_start(void)
{
    iwdg_plan_t plan;
    if (!iwdg_plan(WATCHDOG_MIN_TIMEOUT_US, &plan)) {
        return;  /* unreachable for the constant above; keeps the registers sane regardless */
    }
#if BOARD_WATCHDOG_EMULATED
    emulation_timeout_ms = (plan.typical_us + 999u) / 1000u;
    emulation_remaining_ms = emulation_timeout_ms;
    emulation_running = true;
#endif
    IWDG->KR = IWDG_KEY_START;   /* starts the LSI and the counter */
    IWDG->KR = IWDG_KEY_UNLOCK;
    IWDG->PR = plan.prescaler_code;
    IWDG->RLR = plan.reload;
    for (uint32_t i = 0; i < IWDG_POLL_LIMIT && (IWDG->SR & (IWDG_SR_PVU | IWDG_SR_RVU)); i++) {
    }
    IWDG->KR = IWDG_KEY_RELOAD;
}

void watchdog_kick(void)
{
    IWDG->KR = IWDG_KEY_RELOAD;
#if BOARD_WATCHDOG_EMULATED
    emulation_remaining_ms = emulation_timeout_ms;
#endif
}

void watchdog_on_tick(void)
{
#if BOARD_WATCHDOG_EMULATED
    if (!emulation_running) {
        return;
    }
    if (emulation_remaining_ms == 0) {
        reset_now(HAL_RESET_HW_WATCHDOG);
    }
    emulation_remaining_ms = emulation_remaining_ms - 1u;
#endif
}

void hal_watchdog_kick(void)
{
    watchdog_kick();
}
