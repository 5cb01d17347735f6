/* Quadrature encoder counters of the stm32f4 port: the timers count edges in hardware, no interrupts. */
#include "ports/stm32f4/quadrature.h"

#include "hal/hal.h"
#include "ports/stm32f4/gpio.h"

/* Channel -> timer and its CH1 (A) / CH2 (B) pins, as in docs/hardware.md. TIM2 and TIM5 are
 * 32-bit; their reload is set to 0xFFFF so every channel wraps the same way. */
typedef struct {
    tim_regs_t *timer;
    pin_t a;
    pin_t b;
} quadrature_channel_t;

static const quadrature_channel_t channels[HAL_MAX_CHANNELS] = {
    {TIM2, {GPIOA, 15, 1}, {GPIOB, 3, 1}},
    {TIM3, {GPIOB, 4, 2}, {GPIOB, 5, 2}},
    {TIM4, {GPIOB, 6, 2}, {GPIOB, 7, 2}},
    {TIM5, {GPIOA, 0, 2}, {GPIOA, 1, 2}},
    {TIM1, {GPIOA, 8, 1}, {GPIOA, 9, 1}},
    {TIM8, {GPIOC, 6, 3}, {GPIOC, 7, 3}},
};

/* Input capture on the own input (CCxS = 01) with a digital filter of 8 samples at f_DTS/16:
 * at 84-168 MHz that rejects glitches under ~1.5 us, far shorter than any hall edge spacing of
 * a 5.7 mm/s actuator. */
#define CCMR_INPUT_TI 1u
#define CCMR_FILTER_DTS16_N8 0xAu

void quadrature_init(void)
{
    RCC->APB1ENR |= RCC_APB1ENR_TIM2 | RCC_APB1ENR_TIM3 | RCC_APB1ENR_TIM4 | RCC_APB1ENR_TIM5;
    RCC->APB2ENR |= RCC_APB2ENR_TIM1 | RCC_APB2ENR_TIM8;
    (void)RCC->APB2ENR;
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        const quadrature_channel_t *e = &channels[ch];
        tim_regs_t *t = e->timer;
        t->CR1 = 0;
        t->SMCR = TIM_SMCR_SMS_ENCODER_TI1_TI2;
        t->CCMR1 = CCMR_INPUT_TI | (CCMR_FILTER_DTS16_N8 << 4) |
                   (CCMR_INPUT_TI << 8) | (CCMR_FILTER_DTS16_N8 << 12);
        t->CCER = 0;      /* both inputs non-inverted */
        t->PSC = 0;
        t->ARR = 0xFFFFu;
        t->CR1 = TIM_CR1_CEN;
        gpio_configure(&e->a, PIN_ALTERNATE_PULL_UP);
        gpio_configure(&e->b, PIN_ALTERNATE_PULL_UP);
    }
}

uint16_t quadrature_read(uint8_t channel)
{
    if (channel >= HAL_MAX_CHANNELS) {
        return 0;
    }
    return (uint16_t)channels[channel].timer->CNT;
}
