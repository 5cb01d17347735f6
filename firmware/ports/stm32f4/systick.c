/* Time base and control tick of the stm32f4 port: the SysTick interrupt counts milliseconds
 * (hal_micros interpolates) and runs the core's control tick every LOOP_RATE_HZ period. */
#include "ports/stm32f4/systick.h"

#include <stdbool.h>

#include "core/app.h"
#include "hal/hal.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/watchdog.h"

static volatile uint32_t tick_ms;

void systick_micros_source_init(void);
static uint32_t cycles_per_us;
static uint32_t reload;          /* SysTick LOAD: cycles per millisecond - 1 */

void systick_init(uint32_t sysclk_hz)
{
    cycles_per_us = sysclk_hz / 1000000u;
    reload = sysclk_hz / 1000u - 1u;
    SYSTICK->CTRL = 0;
    SYSTICK->LOAD = reload;
    SYSTICK->VAL = 0;
    SCB->SHP[SCB_SHP_SYSTICK] = (uint8_t)(IRQ_PRIORITY_SYSTICK << 4);
    SYSTICK->CTRL = SYSTICK_CTRL_CLKSOURCE_CPU | SYSTICK_CTRL_TICKINT | SYSTICK_CTRL_ENABLE;
    systick_micros_source_init();
}

/* The control tick: every tick_every_ms SysTick interrupts, once hal_tick_start ran. */
static volatile bool tick_running;
static uint32_t tick_every_ms;
static uint32_t ms_until_tick;

bool hal_tick_start(uint32_t period_us)
{
#ifdef TDCR_TICK_FROM_MAIN_LOOP
    /* Bench only (env qemu_main_loop_tick): the previous design, the tick run by the main loop
     * between link passes, so make bench can compare its start lateness with this one's. */
    (void)period_us;
    return false;
#endif
    if (period_us == 0 || period_us % 1000u != 0) {
        return false;   /* SysTick counts whole milliseconds: the main loop runs such a tick */
    }
    uint32_t token = hal_lock();
    tick_every_ms = period_us / 1000u;
    ms_until_tick = tick_every_ms;
    tick_running = true;
    hal_unlock(token);
    return true;
}

/* PRIMASK: masks the tick and the communication interrupts below it (not faults). */
uint32_t hal_lock(void)
{
    uint32_t primask;
    __asm volatile("mrs %0, primask\n\tcpsid i" : "=r"(primask)::"memory");
    return primask;
}

void hal_unlock(uint32_t token)
{
    if ((token & 1u) == 0) {
        __asm volatile("cpsie i" ::: "memory");
    }
}

/* Microseconds since SysTick last wrapped (the event that raised its interrupt). */
static uint32_t since_wrap_us(void)
{
    return (reload - SYSTICK->VAL) / cycles_per_us;
}

void SysTick_Handler(void)
{
    tick_ms = tick_ms + 1u;
    watchdog_on_tick();   /* integer-only; a no-op unless the board emulates the watchdog */
    if (tick_running && --ms_until_tick == 0) {
        ms_until_tick = tick_every_ms;
        /* The one handler that uses the FPU (the controller is float): the Cortex-M4F stacks
         * the interrupted code's FPU registers lazily (FPCCR.ASPEN/LSPEN, set at reset), and no
         * other interrupt uses the FPU, so nothing is corrupted (docs/firmware.md). */
        app_timer_interrupt(since_wrap_us());
    }
}

uint32_t systick_millis(void)
{
    return tick_ms;
}

#if BOARD_MICROS_FROM_TIM5

/* QEMU raises the SysTick interrupt from a host timer that can fire hundreds of microseconds
 * late, or merge ticks when the host is busy (measured: the millisecond count falls 1-3 % behind
 * and VAL wraps before the tick shows), so SysTick cannot give monotonic microseconds there.
 * Its TIM2-5 are computed from the emulator's clock instead (1 GHz timer clock): the QEMU board,
 * which needs no hardware encoder counters, runs TIM5 (32-bit) at 1 MHz as its clock. */
void systick_micros_source_init(void)
{
    RCC->APB1ENR |= RCC_APB1ENR_TIM5;
    TIM5->CR1 = 0;
    TIM5->PSC = BOARD_EMULATOR_TIMER_HZ / 1000000u - 1u;
    TIM5->ARR = 0xFFFFFFFFu;
    TIM5->EGR = TIM_EGR_UG;
    TIM5->CR1 = TIM_CR1_CEN;
}

uint32_t hal_micros(void)
{
    return TIM5->CNT;
}

#else

void systick_micros_source_init(void)
{
}

uint32_t hal_micros(void)
{
    uint32_t ms, down, pending;
    /* Read the millisecond count and the down-counter as one pair: retry if a tick was taken
     * in between. If the counter wrapped but its interrupt has not run yet (it is pending, e.g.
     * masked for a few cycles), the millisecond count is one behind the counter. */
    do {
        ms = tick_ms;
        down = SYSTICK->VAL;
        pending = SCB->ICSR & SCB_ICSR_PENDSTSET;
    } while (ms != tick_ms);
    if (pending != 0 && down > reload / 2u) {
        ms += 1u;
    }
    return ms * 1000u + (reload - down) / cycles_per_us;
}

#endif

static bool wrap_pending_before_mask;

void systick_masked_begin(void)
{
    (void)SYSTICK->CTRL;  /* clear COUNTFLAG: only wraps from here on are counted by the caller */
    wrap_pending_before_mask = (SCB->ICSR & SCB_ICSR_PENDSTSET) != 0;
}

void systick_masked_end(uint32_t wraps_counted)
{
    /* At most one tick stays pending however many were masked: drop it and add them all,
     * plus the one already pending before the mask (the caller could not have counted it). */
    SCB->ICSR = SCB_ICSR_PENDSTCLR;
    tick_ms = tick_ms + wraps_counted + (wrap_pending_before_mask ? 1u : 0u);
}

void systick_delay_us(uint32_t us)
{
    uint32_t start = hal_micros();
    while (hal_micros() - start < us) {
    }
}
