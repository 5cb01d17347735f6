/* Time base of the stm32f4 port: SysTick at 1 kHz plus its down-counter for microseconds. */
#ifndef TDCR_STM32F4_SYSTICK_H
#define TDCR_STM32F4_SYSTICK_H

#include <stdint.h>

/* Start the 1 kHz tick from the CPU clock. */
void systick_init(uint32_t sysclk_hz);

/* Milliseconds since systick_init, wraps at 2^32. */
uint32_t systick_millis(void);

/* For code that masks interrupts across a long operation (flash erase): call begin right after
 * masking, count COUNTFLAG sightings meanwhile, and hand their number to end before unmasking,
 * so the milliseconds the tick handler could not count are not lost. */
void systick_masked_begin(void);
void systick_masked_end(uint32_t wraps_counted);

/* Busy-wait (used only before the main loop runs, e.g. to let a pin settle). */
void systick_delay_us(uint32_t us);

#endif /* TDCR_STM32F4_SYSTICK_H */
