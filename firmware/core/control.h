/* The control tick, run from the board's timer interrupt, and what it shares with the main loop:
 * the controller, the lock that hands it over, the loop's health and the hardware watchdog. */
#ifndef TDCR_CORE_CONTROL_H
#define TDCR_CORE_CONTROL_H

#include <stdbool.h>
#include <stdint.h>

#include "core/controller.h"
#include "hal/hal.h"

/*
 * Two contexts (docs/firmware.md, "Main loop and timing"):
 * - the tick: control_tick(), called by the port from its timer interrupt every period, above
 *   the communication interrupts in priority: encoders -> controller -> PWM -> watchdog;
 * - the main loop: link, parameters, flash, telemetry, which touch the controller only while
 *   holding control_lock() (the port masks the tick), so the tick never sees half an update and
 *   the main loop never reads half a tick. The tick never waits for the main loop: the lock is
 *   held for bounded, short sections (a command, a setpoint, a telemetry snapshot), never
 *   across flash work or frame building.
 * Floats: the tick uses the FPU (the controller is float); the communication interrupts never
 * do (docs/firmware.md says why this is safe on the Cortex-M4F).
 */

/* Keeps the latest 1 % of a second's ticks at up to 2 kHz: the 99th percentile of lateness. */
#define CONTROL_LATE_TOP 21
/* The tick feeds the hardware watchdog only while the main loop has run within this: a hung main
 * loop (no link, no e-stop by command) is reset even though the tick still runs. Above the ~7 ms
 * a parameter save programs flash with the loop busy; an erase feeds the watchdog itself. */
#define CONTROL_MAIN_LOOP_GRACE_US 20000u
/* A gap between ticks longer than this many periods is integrated as this many: such a gap is a
 * LOOP_OVERRUN already, and a huge dt would step the reference and the integrator at once. */
#define CONTROL_DT_MAX_PERIODS 4u

/* The loop's timing as TDCR_CONTROLLER_STATUS reports it. */
typedef struct {
    uint32_t ticks;              /* control ticks run since boot                              */
    uint32_t missed;             /* periods in which no tick ran, since boot                  */
    uint32_t duration_max_us;    /* longest tick since boot                                   */
    uint16_t duration_avg_us;    /* mean tick over the last full second                       */
    uint32_t late_max_us;        /* latest tick start since boot (after its due time)         */
    uint16_t late_p99_us;        /* 99th percentile of the start lateness, last full second   */
} control_health_t;

typedef struct {
    controller_t controller;     /* the tick's; the main loop touches it only under the lock   */
    uint32_t period_us;          /* control period, 1e6 / LOOP_RATE_HZ                          */
    uint32_t overrun_limit_us;   /* a tick ending later than this after its due time: overrun */
    bool kick_watchdog;          /* false: the test-only hang, the watchdog must reset         */
    /* The clock of the latest tick: the 64-bit extension of hal_micros(), which only the tick
     * advances (at least once a period, so it never misses a 32-bit wrap). */
    uint64_t now_us;
    uint32_t micros;
    uint64_t due_us;             /* when the latest tick was due                                */
    uint32_t dt_us;              /* the latest tick's dt: measured since the previous tick      */
    bool started;
    control_health_t health;
    /* The current one-second window of the averages. */
    uint64_t window_end_us;
    uint32_t window_duration_sum_us;
    uint16_t window_ticks;
    uint16_t window_late_samples;        /* ticks whose lateness counts (not in flash work) */
    uint8_t late_top_count;
    uint16_t late_top[CONTROL_LATE_TOP]; /* the window's largest lateness, descending        */
    volatile bool stall_expected;        /* flash work in progress: its stall is no overrun */
    volatile uint32_t main_loop_micros;  /* hal_micros() at the main loop's latest pass      */
    volatile uint32_t main_loop_passes;  /* main loop passes since boot                      */
    uint32_t passes_at_tick;             /* main_loop_passes when the latest tick ran         */
    bool ran_into_next;                  /* the latest tick ended after the next one was due  */
} control_t;

/* Set up at boot (before the tick runs): the controller on the given configuration, the clock
 * at now_us (hal_micros() = micros). */
void control_init(control_t *c, const controller_settings_t *settings,
                  const actuator_config_t configs[], uint32_t period_us, uint64_t now_us,
                  uint32_t micros);

/* The tick, from the board's timer interrupt. since_due_us: how long ago the timer event that
 * raised this interrupt happened (a board reads it from its timer; 0 if it cannot tell). */
void control_tick(control_t *c, uint32_t since_due_us);

/* Hand-over: mask the tick (nestable; the token restores what was before). */
static inline uint32_t control_lock(void) { return hal_lock(); }
static inline void control_unlock(uint32_t token) { hal_unlock(token); }

/* Main loop: the controller's clock now (64 bit, consistent with the tick's). */
uint64_t control_now_us(control_t *c);

/* Main loop: it is alive (call once per pass); the tick stops feeding the watchdog without it. */
void control_main_loop_alive(control_t *c);

/* Lock held: the controller's duties and driver enable to the hal now (a disarm or e-stop from
 * the main loop: outputs off before its ACK leaves, not at the next tick). */
void control_write_outputs(control_t *c);

/* Main loop, around flash work (disarmed only): the CPU stalls while a sector is erased; ticks
 * it delays are neither late nor missed for the health figures, nor an overrun. */
void control_expect_stall(control_t *c, bool expected);

/* Main loop: the loop's health now. */
control_health_t control_health(control_t *c);

#endif /* TDCR_CORE_CONTROL_H */
