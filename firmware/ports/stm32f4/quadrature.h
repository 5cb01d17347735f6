/* Quadrature encoder counters of the stm32f4 port: TIM2/3/4/5/1/8 in encoder mode. */
#ifndef TDCR_STM32F4_QUADRATURE_H
#define TDCR_STM32F4_QUADRATURE_H

#include <stdint.h>

/* Put the six timers in encoder mode on their input pins. */
void quadrature_init(void);

/* The 16-bit hardware count of one channel (0 for a channel outside the table). */
uint16_t quadrature_read(uint8_t channel);

#endif /* TDCR_STM32F4_QUADRATURE_H */
