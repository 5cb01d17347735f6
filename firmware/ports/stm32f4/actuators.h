/* Actuator channels of the stm32f4 port: H-bridge outputs and encoder counts behind hal.h. */
#ifndef TDCR_STM32F4_ACTUATORS_H
#define TDCR_STM32F4_ACTUATORS_H

#include "ports/stm32f4/clock.h"

/* Motors off, encoders counting; under QEMU also the simulated actuators. */
void actuators_init(const clock_tree_t *clocks);

#endif /* TDCR_STM32F4_ACTUATORS_H */
