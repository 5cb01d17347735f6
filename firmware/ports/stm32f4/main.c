/* Entry point of the stm32f4 port: the core's main loop, sleeping when nothing can be due. */
#include "core/app.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/reset.h"
#include "ports/stm32f4/clock.h"
#include "ports/stm32f4/link_port.h"
#include "ports/stm32f4/wake_timer.h"

/* The loop sleeps (WFI) whenever the next control tick is further away than this; the wake
 * timer ends the sleep at the tick, received bytes and the 1 kHz SysTick end it earlier. Below
 * it, waking costs more than it saves. Sleeping saves power on silicon and, under QEMU, leaves
 * the host's CPU to the host: a busy-polling guest needs a whole core, and one starved of it
 * stalls (measured: 100 % of a core polling, 16 % sleeping). */
#define SLEEP_MIN_US 20u

#if BOARD_SIMULATED_PLANT
/* QEMU runs the image by binary translation: code that runs for the first time is translated
 * first, which makes the first control ticks take over 1 ms of wall time, and the host may
 * deschedule QEMU whenever it likes (its clock is the host's). Those wall-clock tick times say
 * nothing about the firmware (make bench measures that), so the QEMU board raises the overrun
 * limit to 250 ms, above the 200 ms setpoint watchdog: a stall that long shows as a watchdog
 * hold first. A boot override: applied after the stored parameters, never saved by itself. */
static const app_param_override_t emulator_overrides[] = {{"LOOP_OVR_US", 250000.0f}};
static const app_options_t emulator_options = {emulator_overrides, 1};
#define APP_OPTIONS (&emulator_options)
#else
#define APP_OPTIONS NULL
#endif

/* Sleep until the next control tick (or any interrupt before it). Interrupts are masked from
 * the time check to the WFI, so one that comes in between still ends the WFI at once (a pending
 * interrupt wakes the core even while masked); it is taken when they are unmasked. */
static void sleep_until_next_tick(const app_t *app)
{
    __asm volatile("cpsid i" ::: "memory");
    uint64_t now = app->now_us + (uint32_t)(hal_micros() - app->last_micros);
    if (app->next_tick_us > now + SLEEP_MIN_US) {
        uint64_t wait = app->next_tick_us - now;
        wake_timer_arm(wait > WAKE_TIMER_MAX_US ? WAKE_TIMER_MAX_US : (uint32_t)wait);
        wait_for_interrupt();
    }
    __asm volatile("cpsie i" ::: "memory");
}

int main(void)
{
    reset_capture_cause();
    app_init(APP_OPTIONS);   /* calls hal_init; parameters come from flash (set by the host) */
    link_port_start();       /* USART or CAN, as LINK_PORT says */
    wake_timer_init(clock_tree());
    const app_t *app = app_instance();
    for (;;) {
        app_poll();
        link_port_poll();
        sleep_until_next_tick(app);
    }
}
