/* Pin configuration of the stm32f4 port: modes, alternate functions, outputs. */
#ifndef TDCR_STM32F4_GPIO_H
#define TDCR_STM32F4_GPIO_H

#include <stdbool.h>
#include <stdint.h>

#include "ports/stm32f4/regs.h"

typedef struct {
    gpio_regs_t *port;
    uint8_t pin;             /* 0..15                                  */
    uint8_t af;              /* alternate function number, 0 if unused */
} pin_t;

typedef enum {
    PIN_INPUT_PULL_UP,       /* encoder inputs: hall sensors are open-collector */
    PIN_OUTPUT,              /* push-pull, starts low                          */
    PIN_ALTERNATE,           /* push-pull alternate function (PWM, USART TX)    */
    PIN_ALTERNATE_PULL_UP,   /* alternate function input (encoder, USART RX)    */
} pin_mode_t;

/* Enable the clocks of GPIO ports A, B and C (the only ones the LQFP64 pin map uses). */
void gpio_clocks_enable(void);

void gpio_configure(const pin_t *pin, pin_mode_t mode);

void gpio_write(const pin_t *pin, bool high);

#endif /* TDCR_STM32F4_GPIO_H */
