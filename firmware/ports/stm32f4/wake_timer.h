/* One-shot wake-up of the stm32f4 main loop: an interrupt at the next control tick, so it can sleep. */
#ifndef TDCR_STM32F4_WAKE_TIMER_H
#define TDCR_STM32F4_WAKE_TIMER_H

#include <stdint.h>

#include "ports/stm32f4/clock.h"

/* Longest delay one arm can cover (the counter is 16 bits at 1 MHz); longer sleeps end early,
 * which is harmless: the loop just checks the time and sleeps again. */
#define WAKE_TIMER_MAX_US 60000u

/* Configure the timer (1 MHz count, one pulse, update interrupt only on expiry). On a board
 * without one (BOARD_HAS_WAKE_TIMER 0: QEMU) both calls do nothing and the 1 kHz SysTick ends
 * each sleep instead. */
void wake_timer_init(const clock_tree_t *clocks);

/* Raise an interrupt delay_us from now (2..WAKE_TIMER_MAX_US, clamped), replacing any earlier one. */
void wake_timer_arm(uint32_t delay_us);

#endif /* TDCR_STM32F4_WAKE_TIMER_H */
