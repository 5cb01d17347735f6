/* Native program: the firmware against the fake board and a simple actuator plant, streaming
 * a sine trajectory to every actuator; measures the cost of the control tick (bench). */
#ifndef PIO_UNIT_TESTING

#define _POSIX_C_SOURCE 199309L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "core/app.h"
#include "ports/native/hal_native.h"

/* Lead screw: 5.7 mm/s at full duty, 0.05 duty of static friction, 20 counts/mm. */
static double plant_mm[HAL_MAX_CHANNELS];

static void plant_step(double dt_s)
{
    for (uint8_t i = 0; i < HAL_MAX_CHANNELS; i++) {
        double duty = (double)fake_pwm(i) / HAL_PWM_MAX;
        if (fabs(duty) > 0.05) {
            plant_mm[i] += (fabs(duty) - 0.05) / 0.95 * (duty > 0 ? 5.7 : -5.7) * dt_s;
        }
        fake_encoder_set(i, (uint16_t)(int32_t)floor(plant_mm[i] * 20.0));
    }
}

static double now_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (double)ts.tv_sec * 1e9 + (double)ts.tv_nsec;
}

int main(int argc, char **argv)
{
    int actuators = 6;
    long ticks = 10000;
    for (int a = 1; a + 1 < argc; a += 2) {
        if (strcmp(argv[a], "--actuators") == 0) {
            actuators = atoi(argv[a + 1]);
        } else if (strcmp(argv[a], "--ticks") == 0) {
            ticks = atol(argv[a + 1]);
        }
    }
    if ((actuators != 3 && actuators != 6) || ticks <= 0) {
        fprintf(stderr, "usage: %s [--actuators 3|6] [--ticks N]\n", argv[0]);
        return 2;
    }

    fake_reset();
    fake_time_set_us(1000);
    for (int i = 0; i < HAL_MAX_CHANNELS; i++) {
        plant_mm[i] = 75.0;
    }
    plant_step(0.0);
    app_param_override_t overrides[] = {
        {"ACT_COUNT", (float)actuators}, {"SEG_INDEX", 0}, {"CTRL_INDEX", 0}};
    app_options_t options = {.overrides = overrides, .override_count = 3};
    app_init(&options);
    node_t *app = app_instance();
    control_t *control = &app->control;
    controller_t *c = &control->controller;
    fake_time_advance_us(1000);
    app_poll();
    if (controller_home(c, -1, HOME_CURRENT, control->now_us) != CTRL_OK ||
        controller_arm(c, control->now_us) != CTRL_OK) {
        fprintf(stderr, "native: could not arm (state %d, faults 0x%x)\n", c->state,
                (unsigned)controller_fault_flags(c));
        return 1;
    }

    double tick_ns_total = 0.0, tick_ns_max = 0.0;
    for (long t = 0; t < ticks; t++) {
        fake_time_advance_us(control->period_us);
        plant_step(control->period_us * 1e-6);
        uint64_t now = control->now_us + control->period_us;
        if (t % 20 == 0) {   /* 50 Hz stream, 100 ms lead, 2 mm sine at 0.3 Hz */
            double when_s = (double)(now + 100000) * 1e-6;
            for (int s = 0; s < c->segment_count; s++) {
                float len[3];
                for (int k = 0; k < 3; k++) {
                    len[k] = (float)(220.0 + 2.0 * sin(2 * 3.14159265 * 0.3 * when_s + k + s));
                }
                controller_setpoint(c, s, (uint32_t)t, now + 100000, len, NULL, false, now);
            }
        }
        /* The tick as the timer interrupt runs it, timed alone; then the main loop's telemetry. */
        double t0 = now_ns();
        app_timer_interrupt(0);
        double dt = now_ns() - t0;
        tick_ns_total += dt;
        tick_ns_max = dt > tick_ns_max ? dt : tick_ns_max;
        control_main_loop_alive(control);
        telemetry_service(app, now);
        uint8_t sink[512];
        while (fake_serial_take(sink, sizeof sink) > 0) {
        }
    }
    if (c->state != CTRL_ARMED) {
        fprintf(stderr, "native: left ARMED (state %d, faults 0x%x)\n", c->state,
                (unsigned)controller_fault_flags(c));
        return 1;
    }
    double err = 0.0;
    for (int i = 0; i < actuators; i++) {
        double e = fabs(plant_mm[i] - c->target_mm[i]);
        err = e > err ? e : err;
    }
    printf("actuators=%d ticks=%ld tick_ns_mean=%.1f tick_ns_max=%.1f max_tracking_error_mm=%.3f\n",
           actuators, ticks, tick_ns_total / (double)ticks, tick_ns_max, err);
    return 0;
}

#endif /* PIO_UNIT_TESTING */
