/* Clock tree of the stm32f4 port: HSE 8 MHz -> PLL -> 160 MHz (APB1 40, APB2 80 MHz), or without
 * an HSE the HSI 16 MHz -> PLL -> 168 MHz (APB1 42, APB2 84 MHz). */
#ifndef TDCR_STM32F4_CLOCK_H
#define TDCR_STM32F4_CLOCK_H

#include <stdbool.h>
#include <stdint.h>

typedef struct {
    uint32_t sysclk_hz;      /* CPU and SysTick clock                                   */
    uint32_t apb1_hz;        /* USART2; timers on APB1 run at twice this (prescaler > 1) */
    uint32_t apb2_hz;        /* USART1; timers on APB2 run at twice this                 */
    bool pll_locked;         /* false: the PLL or flash wait states did not come up      */
    bool from_hse;           /* the PLL runs from the external clock (CAN needs it)      */
} clock_tree_t;

/* Switch to the PLL from the HSE, else from the HSI, with bounded waits; on failure stay on the
 * 16 MHz HSI (and say so). */
const clock_tree_t *clock_init(void);

/* The clock tree chosen by clock_init. */
const clock_tree_t *clock_tree(void);

#endif /* TDCR_STM32F4_CLOCK_H */
