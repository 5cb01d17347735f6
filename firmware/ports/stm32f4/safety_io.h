/* The stm32f4 port's safety lines: the hardware e-stop input and the drivers' enable output. */
#ifndef TDCR_STM32F4_SAFETY_IO_H
#define TDCR_STM32F4_SAFETY_IO_H

#include <stdbool.h>

/* Configure both pins (board.h says which, and whether an e-stop is wired); the enable output
 * starts low (drivers off). Call before the PWM outputs are set up. */
void safety_io_init(void);

/* Drivers off, from any context (fault handlers, reset): one register write. */
void safety_io_drivers_off(void);

#endif /* TDCR_STM32F4_SAFETY_IO_H */
