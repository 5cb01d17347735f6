/* Actuator channels of the stm32f4 port: H-bridge outputs and encoder counts behind hal.h. */
#ifndef TDCR_STM32F4_ACTUATORS_H
#define TDCR_STM32F4_ACTUATORS_H

#include <stdint.h>

#include "ports/stm32f4/clock.h"

/* Motors off, encoders counting; under QEMU also the simulated actuators. */
void actuators_init(const clock_tree_t *clocks);

/* All PWM outputs to 0 now (safe from any context, the fault handler included: integers and
 * register writes only on silicon). */
void actuators_cut(void);

/* How many channels are driven now: the timers' compare values on silicon, the simulated
 * actuators' duty under QEMU. */
uint8_t actuators_driven(void);

#endif /* TDCR_STM32F4_ACTUATORS_H */
