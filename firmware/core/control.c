/* The control tick from the timer interrupt: measured dt, start lateness, missed ticks, overruns. */
#include "core/control.h"

void control_init(control_t *c, const controller_settings_t *settings,
                  const actuator_config_t configs[], uint32_t period_us, uint64_t now_us,
                  uint32_t micros)
{
    *c = (control_t){0};
    uint16_t raw[MAX_ACTUATORS];
    for (uint8_t i = 0; i < MAX_ACTUATORS; i++) {
        raw[i] = i < settings->actuator_count ? hal_encoder_count(i) : 0;
    }
    controller_init(&c->controller, settings, configs, raw, now_us);
    c->period_us = period_us;
    c->overrun_limit_us = period_us;
    c->kick_watchdog = true;
    c->now_us = now_us;
    c->micros = micros;
    c->window_end_us = now_us + 1000000u;
    c->main_loop_micros = micros;
}

/* PWM, and the drivers' enable line: on only while the state may drive (ARMED, HOMING), so a
 * stray duty (a port bug, a glitch on the PWM pin) cannot move anything in any other state. */
void control_write_outputs(control_t *c)
{
    const controller_t *ctrl = &c->controller;
    if (!controller_outputs_active(ctrl)) {
        hal_driver_enable(false);   /* off before the duties */
        for (uint8_t i = 0; i < MAX_ACTUATORS; i++) {
            hal_pwm_set(i, 0);
        }
        return;
    }
    for (uint8_t i = 0; i < MAX_ACTUATORS; i++) {
        float duty = ctrl->duty[i];
        if (duty > 1.0f) {
            duty = 1.0f;
        } else if (duty < -1.0f) {
            duty = -1.0f;
        }
        hal_pwm_set(i, (int16_t)(duty * (float)HAL_PWM_MAX));
    }
    hal_driver_enable(true);
}

/* The window's largest start lateness, kept in descending order (CONTROL_LATE_TOP of them). */
static void remember_lateness(control_t *c, uint32_t late_us)
{
    uint16_t v = late_us > UINT16_MAX ? UINT16_MAX : (uint16_t)late_us;
    uint8_t n = c->late_top_count;
    if (n == CONTROL_LATE_TOP) {
        if (v <= c->late_top[n - 1]) {
            return;   /* the usual case: one comparison */
        }
        n--;          /* the smallest kept value makes room */
    } else {
        c->late_top_count++;
    }
    while (n > 0 && c->late_top[n - 1] < v) {
        c->late_top[n] = c->late_top[n - 1];
        n--;
    }
    c->late_top[n] = v;
}

/* At the end of each second: the mean tick time and the 99th percentile of the lateness. With
 * n samples the 99th percentile is the (floor(n / 100) + 1)-th largest. */
static void close_window(control_t *c, uint16_t samples)
{
    control_health_t *h = &c->health;
    if (c->window_ticks > 0) {
        h->duration_avg_us = (uint16_t)(c->window_duration_sum_us / c->window_ticks);
    }
    if (c->late_top_count > 0) {
        uint16_t index = (uint16_t)(samples / 100u);
        h->late_p99_us = c->late_top[index < c->late_top_count ? index : c->late_top_count - 1u];
    }
    c->window_ticks = 0;
    c->window_late_samples = 0;
    c->window_duration_sum_us = 0;
    c->late_top_count = 0;
}

void control_tick(control_t *c, uint32_t since_due_us)
{
    const uint32_t micros = hal_micros();
    const uint64_t now = c->now_us + (uint32_t)(micros - c->micros);
    const uint64_t previous = c->now_us;
    const uint32_t period = c->period_us;
    uint64_t due = since_due_us < now ? now - since_due_us : 0;
    uint32_t late = since_due_us;
    uint32_t skipped = 0;
    uint32_t gap_us = period;
    if (c->started) {
        const uint64_t expected = c->due_us + period;
        if (due + period / 2u < expected) {
            return;   /* a second interrupt for one period: that period has had its tick */
        }
        /* In 32 bits (the M4 divides 64-bit integers in a library call): a gap beyond 71
         * minutes counts as 71 minutes of missed periods. */
        uint64_t beyond = due + period / 2u - expected;
        skipped = beyond < period ? 0u
                                  : (beyond > UINT32_MAX ? UINT32_MAX : (uint32_t)beyond) / period;
        /* Measured on the timer's own clock (since_due_us), plus the periods that had no tick:
         * hal_micros may run from another clock (QEMU's TIM5), so now - expected could even be
         * negative for an interrupt that came on time. */
        uint64_t behind = (uint64_t)since_due_us + (uint64_t)skipped * period;
        late = behind > UINT32_MAX ? UINT32_MAX : (uint32_t)behind;
        uint64_t gap = now - previous;
        gap_us = gap > (uint64_t)CONTROL_DT_MAX_PERIODS * period ? CONTROL_DT_MAX_PERIODS * period
                                                                 : (uint32_t)gap;
        if (gap_us == 0) {
            gap_us = 1;
        }
    }
    if (c->started && c->ran_into_next && c->main_loop_passes == c->passes_at_tick) {
        /* The previous tick ran past this one's due time and the main loop has not run since:
         * this period gives the main loop its turn (the link, a commanded e-stop), counted as
         * missed. Without it, ticks longer than the period would starve the main loop for good.
         * On silicon such a tick is a LOOP_OVERRUN already (outputs off); under an emulator whose
         * host descheduled it, it is the emulator's time, not the firmware's. */
        c->ran_into_next = false;
        c->due_us = due;
        c->health.missed += skipped + 1u;
        return;
    }
    c->passes_at_tick = c->main_loop_passes;
    c->started = true;
    c->dt_us = gap_us;
    c->now_us = now;
    c->micros = micros;
    c->due_us = due;

    controller_t *ctrl = &c->controller;
    control_health_t *h = &c->health;
    const bool stalled = c->stall_expected;
    if (!stalled) {
        h->missed += skipped;
        h->late_max_us = late > h->late_max_us ? late : h->late_max_us;
        remember_lateness(c, late);
        c->window_late_samples++;
        if (late > c->overrun_limit_us) {
            /* Raised before the controller runs, so this tick already computes 0. */
            controller_raise(ctrl, FAULT_LOOP_OVERRUN, "tick started late");
        }
    }

    /* Sampled before the controller runs, so the tick that sees the button computes 0. */
    const bool estop_input = hal_estop_input();
    if (estop_input || ctrl->estop_input) {   /* released and not pressed: nothing changes */
        controller_estop_input(ctrl, estop_input, now);
    }
    uint16_t raw[MAX_ACTUATORS] = {0};
    const uint8_t actuators = ctrl->settings.actuator_count;
    for (uint8_t i = 0; i < actuators; i++) {
        raw[i] = hal_encoder_count(i);
    }
    controller_tick(ctrl, raw, now, (float)gap_us * 1e-6f);
    control_write_outputs(c);
    if (c->kick_watchdog && (uint32_t)(micros - c->main_loop_micros) <= CONTROL_MAIN_LOOP_GRACE_US) {
        hal_watchdog_kick();
    }
    h->ticks++;

    const uint32_t duration = hal_micros() - micros;
    c->ran_into_next = (uint64_t)late + duration >= period;
    h->duration_max_us = duration > h->duration_max_us ? duration : h->duration_max_us;
    c->window_duration_sum_us += duration;
    c->window_ticks++;
    if (!stalled && late + duration > c->overrun_limit_us && late <= c->overrun_limit_us) {
        controller_raise(ctrl, FAULT_LOOP_OVERRUN, "tick took too long");
        control_write_outputs(c);   /* the fault stopped the outputs: now, not next tick */
    }
    if (now >= c->window_end_us) {
        close_window(c, c->window_late_samples);
        c->window_end_us = now + 1000000u;
    }
}

uint64_t control_now_us(control_t *c)
{
    uint32_t token = control_lock();
    uint64_t now = c->now_us + (uint32_t)(hal_micros() - c->micros);
    control_unlock(token);
    return now;
}

void control_main_loop_alive(control_t *c)
{
    c->main_loop_micros = hal_micros();
    c->main_loop_passes++;
}

void control_expect_stall(control_t *c, bool expected)
{
    c->stall_expected = expected;
}

control_health_t control_health(control_t *c)
{
    uint32_t token = control_lock();
    control_health_t h = c->health;
    control_unlock(token);
    return h;
}
