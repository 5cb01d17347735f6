/* Independent watchdog of the stm32f4 port: the IWDG on silicon, a SysTick stand-in under QEMU. */
#ifndef TDCR_STM32F4_WATCHDOG_H
#define TDCR_STM32F4_WATCHDOG_H

#include <stdint.h>

/* A healthy loop kicks every control tick (1 ms); anything this long without a kick is a hang.
 * With the LSI's spread the real reset comes 50-140 ms after the last kick. */
#define WATCHDOG_MIN_TIMEOUT_US 50000u

/* Start the watchdog; it cannot be stopped again until reset. */
void watchdog_start(void);

/* Reload the counter (what hal_watchdog_kick does); inline-able from RAM code via the key. */
void watchdog_kick(void);

/* Called by the SysTick handler every millisecond: counts down the QEMU stand-in. */
void watchdog_on_tick(void);

#endif /* TDCR_STM32F4_WATCHDOG_H */
