/* One-shot wake-up of the stm32f4 main loop: TIM7 at 1 MHz in one-pulse mode (none under QEMU). */
#include "ports/stm32f4/wake_timer.h"

#include "ports/stm32f4/board.h"

#if BOARD_HAS_WAKE_TIMER

#define WAKE_COUNT_HZ 1000000u

void wake_timer_init(const clock_tree_t *clocks)
{
    /* APB1 timers run at twice the bus clock whenever the bus is divided (it is: 42 MHz). */
    const uint32_t timer_hz = 2u * clocks->apb1_hz;
    RCC->APB1ENR |= BOARD_WAKE_TIMER_RCC;
    tim_regs_t *t = BOARD_WAKE_TIMER;
    t->CR1 = TIM_CR1_OPM | TIM_CR1_URS;   /* stop after one expiry; UG alone raises no interrupt */
    t->PSC = timer_hz / WAKE_COUNT_HZ - 1u;
    t->ARR = WAKE_TIMER_MAX_US;
    t->EGR = TIM_EGR_UG;                  /* load the prescaler now, not at the first expiry */
    t->SR = 0;
    t->DIER = TIM_DIER_UIE;
    NVIC_IPR[BOARD_WAKE_TIMER_IRQN] = (uint8_t)(IRQ_PRIORITY_WAKE << 4);
    NVIC_ISER(BOARD_WAKE_TIMER_IRQN / 32u) = 1u << (BOARD_WAKE_TIMER_IRQN % 32u);
}

void wake_timer_arm(uint32_t delay_us)
{
    tim_regs_t *t = BOARD_WAKE_TIMER;
    if (delay_us < 2u) {
        delay_us = 2u;   /* ARR 0 would block the counter */
    } else if (delay_us > WAKE_TIMER_MAX_US) {
        delay_us = WAKE_TIMER_MAX_US;
    }
    t->CR1 &= ~TIM_CR1_CEN;
    t->ARR = delay_us - 1u;   /* the update comes when the count passes ARR: ARR + 1 ticks */
    t->EGR = TIM_EGR_UG;   /* counter back to 0 */
    t->SR = 0;
    t->CR1 |= TIM_CR1_CEN;
}

void BOARD_WAKE_TIMER_HANDLER(void)
{
    tim_regs_t *t = BOARD_WAKE_TIMER;
    t->SR = 0;   /* the wake-up itself was the point; one-pulse mode has stopped the counter */
}

#else

void wake_timer_init(const clock_tree_t *clocks)
{
    (void)clocks;
}

void wake_timer_arm(uint32_t delay_us)
{
    (void)delay_us;
}

#endif
