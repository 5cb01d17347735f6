/* H-bridge outputs of the stm32f4 port: one 20 kHz PWM pin and one direction pin per actuator. */
#ifndef TDCR_STM32F4_MOTOR_H
#define TDCR_STM32F4_MOTOR_H

#include <stdint.h>

#include "ports/stm32f4/clock.h"

#define MOTOR_PWM_HZ 20000u   /* above hearing, within what small H-bridge drivers switch */

/* Configure the PWM timers and pins; every output starts at 0 (coast). */
void motor_init(const clock_tree_t *clocks);

/* Signed duty -HAL_PWM_MAX..HAL_PWM_MAX: the sign sets the direction pin (high = extend). */
void motor_set(uint8_t channel, int16_t duty);

/* All outputs to 0 with plain register writes: safe from fault handlers and interrupts. */
void motor_all_off(void);

/* How many channels have a nonzero compare value now (read back from the timers). */
uint8_t motor_driven_count(void);

#endif /* TDCR_STM32F4_MOTOR_H */
