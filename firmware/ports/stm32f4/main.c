/* Entry point of the stm32f4 port: the core's main loop, sleeping when nothing can be due. */
#include "core/app.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/reset.h"
#include "ports/stm32f4/serial.h"

/* Sleep (WFI) until the next interrupt only if the next control tick is at least one SysTick
 * period away: the 1 kHz tick then wakes us in time, whatever LOOP_RATE_HZ is (100-2000 Hz).
 * Received bytes wake us too. Saves power on silicon and host CPU under QEMU. */
#define SYSTICK_PERIOD_US 1000u

static bool control_tick_far_off(const app_t *app)
{
    uint64_t now = app->now_us + (uint32_t)(hal_micros() - app->last_micros);
    return app->next_tick_us > now + SYSTICK_PERIOD_US;
}

int main(void)
{
    reset_capture_cause();
    app_init(NULL);   /* calls hal_init; parameters come from flash (provisioned by the host) */
    const app_t *app = app_instance();
    for (;;) {
        app_poll();
        serial_poll();
        if (control_tick_far_off(app)) {
            wait_for_interrupt();
        }
    }
}
