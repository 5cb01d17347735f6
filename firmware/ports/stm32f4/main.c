/* Entry point of the stm32f4 port: the core's main loop, sleeping until the next interrupt. */
#include "core/app.h"
#include "core/events.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/reset.h"
#include "ports/stm32f4/clock.h"
#include "ports/stm32f4/link_port.h"
#ifdef TDCR_BENCH_SIGNING
#include "ports/stm32f4/bench_signing.h"
#endif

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

/* Sleep until an interrupt: the tick's (every period), a received byte's or frame's. Under QEMU
 * this leaves the host's CPU to the host: a busy-polling guest needs a whole core, and one
 * starved of it stalls (measured: 100 % of a core polling, 16 % sleeping). Bytes that arrived
 * during the pass wait at most until the next tick's wake-up. A port whose tick runs from the
 * main loop (a period SysTick cannot make) never sleeps: its tick would start up to a
 * millisecond late. */
static void sleep_until_interrupt(const node_t *n)
{
#ifdef TDCR_TICK_FROM_MAIN_LOOP
    (void)n;
    wait_for_interrupt();   /* the previous design under QEMU: SysTick ended every sleep */
#else
    if (n->tick_from_interrupt) {
        wait_for_interrupt();
    }
#endif
}

int main(void)
{
    reset_capture_cause();
    app_init(APP_OPTIONS);   /* calls hal_init; parameters come from flash (set by the host) */
    link_port_start();       /* USART or CAN, as LINK_PORT says */
    uint8_t driven_before, driven_after;
    if (reset_fault_outputs(&driven_before, &driven_after)) {
        events_post(EVENT_ERROR, "reset by a CPU fault: %u driven outputs cut, %u left",
                    (unsigned)driven_before, (unsigned)driven_after);
    }
    const node_t *n = app_instance();
#ifdef TDCR_BENCH_SIGNING
    bool benched = false;
#endif
    for (;;) {
        app_poll();
        link_port_poll();
#ifdef TDCR_BENCH_SIGNING
        if (!benched && n->transport.rx.frames_ok > 0) {   /* once a host listens */
            benched = true;
            bench_signing_run();
        }
#endif
        sleep_until_interrupt(n);
    }
}
