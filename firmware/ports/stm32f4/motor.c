/* H-bridge outputs of the stm32f4 port: PWM on TIM12/13/14/10/11 (the timers encoders leave free). */
#include "ports/stm32f4/motor.h"

#include <stdbool.h>

#include "hal/hal.h"
#include "ports/stm32f4/gpio.h"

/* The six hardware encoder counters take TIM1-5 and TIM8, so PWM comes from the small timers.
 * Pins as in docs/hardware.md; channels 0-2 are the 3-actuator (one segment) board. */
typedef struct {
    tim_regs_t *timer;
    uint8_t compare;         /* 0 = CH1, 1 = CH2 */
    bool on_apb2;            /* TIM10/11 run from APB2, the others from APB1 */
    pin_t pwm;
    pin_t direction;
} motor_channel_t;

static const motor_channel_t channels[HAL_MAX_CHANNELS] = {
    {TIM12, 0, false, {GPIOB, 14, 9}, {GPIOC, 0, 0}},
    {TIM12, 1, false, {GPIOB, 15, 9}, {GPIOC, 1, 0}},
    {TIM13, 0, false, {GPIOA, 6, 9}, {GPIOC, 2, 0}},
    {TIM14, 0, false, {GPIOA, 7, 9}, {GPIOC, 3, 0}},
    {TIM10, 0, true, {GPIOB, 8, 3}, {GPIOC, 4, 0}},
    {TIM11, 0, true, {GPIOB, 9, 3}, {GPIOC, 5, 0}},
};

static uint32_t period_counts[HAL_MAX_CHANNELS];   /* timer counts per PWM period */
static int8_t direction_now[HAL_MAX_CHANNELS];      /* +1 extend, -1 retract, 0 never set */

#define CCMR_OC_PWM1 6u      /* output high while CNT < CCR */

static void timer_init_pwm(tim_regs_t *timer, uint32_t timer_hz)
{
    uint32_t period = timer_hz / MOTOR_PWM_HZ;
    timer->CR1 = 0;
    timer->PSC = 0;
    timer->ARR = period - 1u;
    timer->CCR[0] = 0;
    timer->CCR[1] = 0;
    /* CCR is not preloaded: a new duty takes effect at once, which lets motor_set zero the
     * output before flipping the direction pin. */
    timer->CCMR1 = (CCMR_OC_PWM1 << 4) | (CCMR_OC_PWM1 << 12);
    timer->EGR = TIM_EGR_UG;
    timer->CR1 = TIM_CR1_ARPE | TIM_CR1_CEN;
}

void motor_init(const clock_tree_t *clocks)
{
    RCC->APB1ENR |= RCC_APB1ENR_TIM12 | RCC_APB1ENR_TIM13 | RCC_APB1ENR_TIM14;
    RCC->APB2ENR |= RCC_APB2ENR_TIM10 | RCC_APB2ENR_TIM11;
    (void)RCC->APB2ENR;
    /* With the APB prescalers above 1 (they are 4 and 2), timers run at twice the bus clock. */
    uint32_t apb1_timer_hz = 2u * clocks->apb1_hz;
    uint32_t apb2_timer_hz = 2u * clocks->apb2_hz;
    timer_init_pwm(TIM12, apb1_timer_hz);
    timer_init_pwm(TIM13, apb1_timer_hz);
    timer_init_pwm(TIM14, apb1_timer_hz);
    timer_init_pwm(TIM10, apb2_timer_hz);
    timer_init_pwm(TIM11, apb2_timer_hz);
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        const motor_channel_t *m = &channels[ch];
        period_counts[ch] = (m->on_apb2 ? apb2_timer_hz : apb1_timer_hz) / MOTOR_PWM_HZ;
        m->timer->CCER |= 1u << (4u * m->compare);   /* CCxE: drive the pin */
        gpio_configure(&m->direction, PIN_OUTPUT);
        gpio_configure(&m->pwm, PIN_ALTERNATE);
    }
}

void motor_set(uint8_t channel, int16_t duty)
{
    if (channel >= HAL_MAX_CHANNELS) {
        return;
    }
    const motor_channel_t *m = &channels[channel];
    int32_t magnitude = duty < 0 ? -(int32_t)duty : duty;
    if (magnitude > HAL_PWM_MAX) {
        magnitude = HAL_PWM_MAX;  /* -32768 */
    }
    int8_t direction = duty < 0 ? -1 : 1;
    if (magnitude != 0 && direction != direction_now[channel]) {
        m->timer->CCR[m->compare] = 0;  /* never drive the old duty in the new direction */
        gpio_write(&m->direction, direction > 0);
        direction_now[channel] = direction;
    }
    m->timer->CCR[m->compare] = (uint32_t)magnitude * period_counts[channel] / HAL_PWM_MAX;
}

void motor_all_off(void)
{
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        channels[ch].timer->CCR[channels[ch].compare] = 0;
    }
}

uint8_t motor_driven_count(void)
{
    uint8_t driven = 0;
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        driven = (uint8_t)(driven + (channels[ch].timer->CCR[channels[ch].compare] != 0));
    }
    return driven;
}
