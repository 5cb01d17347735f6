/* Entry point of the stm32f4 port: the core's main loop, sleeping when nothing can be due. */
#include "core/app.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/reset.h"
#include "ports/stm32f4/link_port.h"

/* Sleep (WFI) until the next interrupt only if the next control tick is at least one SysTick
 * period away: the 1 kHz tick then wakes us in time, whatever LOOP_RATE_HZ is (100-2000 Hz).
 * Received bytes wake us too. Saves power on silicon and host CPU under QEMU. */
#define SYSTICK_PERIOD_US 1000u

#if BOARD_SIMULATED_PLANT
/* QEMU runs the image by binary translation: code that runs for the first time is translated
 * first, which makes the first control ticks take over 1 ms of wall time, and the host may
 * deschedule QEMU whenever it likes. Those wall-clock tick times say nothing about the firmware
 * (make bench measures that), so the QEMU board raises the overrun limit to 50 periods. A boot
 * override: applied after the stored parameters, never saved by itself. */
static const app_param_override_t emulator_overrides[] = {{"LOOP_OVR_US", 50000.0f}};
static const app_options_t emulator_options = {emulator_overrides, 1};
#define APP_OPTIONS (&emulator_options)
#else
#define APP_OPTIONS NULL
#endif

static bool control_tick_far_off(const app_t *app)
{
    uint64_t now = app->now_us + (uint32_t)(hal_micros() - app->last_micros);
    return app->next_tick_us > now + SYSTICK_PERIOD_US;
}

int main(void)
{
    reset_capture_cause();
    app_init(APP_OPTIONS);   /* calls hal_init; parameters come from flash (set by the host) */
    link_port_start();       /* USART or CAN, as LINK_PORT says */
    const app_t *app = app_instance();
    for (;;) {
        app_poll();
        link_port_poll();
        if (control_tick_far_off(app)) {
            wait_for_interrupt();
        }
    }
}
