/* Unity suite for core/pid: limits, anti-windup, D on the measured velocity, friction, reset. */
#include <math.h>
#include <unity.h>

#include "core/pid.h"

static pid_config_t cfg;
static pid_state_t pid;
static const float dt = 0.001f;

void setUp(void)
{
    cfg = (pid_config_t){.kp = 0.5f, .ki = 0.0f, .kd = 0.0f, .d_cutoff_hz = 20.0f,
                         .out_max = 1.0f, .slew_per_s = 1000.0f, .friction_duty = 0.0f,
                         .tolerance_mm = 0.0f};
    pid_reset(&pid);
}
void tearDown(void) {}

static void test_proportional_output_has_the_sign_of_the_error(void)
{
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.5f, pid_update(&pid, &cfg, 11.0f, 0.0f, 10.0f, 0.0f, dt));
    pid_reset(&pid);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, -0.25f, pid_update(&pid, &cfg, 9.5f, 0.0f, 10.0f, 0.0f, dt));
}

static void test_output_is_clamped_to_out_max(void)
{
    cfg.out_max = 0.6f;
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.6f, pid_update(&pid, &cfg, 100.0f, 0.0f, 0.0f, 0.0f, dt));
    pid_reset(&pid);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, -0.6f, pid_update(&pid, &cfg, -100.0f, 0.0f, 0.0f, 0.0f, dt));
}

static void test_slew_limit_ramps_the_output(void)
{
    cfg.slew_per_s = 2.0f;   /* 0.002 per 1 ms tick */
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.002f, pid_update(&pid, &cfg, 100.0f, 0.0f, 0.0f, 0.0f, dt));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.004f, pid_update(&pid, &cfg, 100.0f, 0.0f, 0.0f, 0.0f, dt));
    float out = 0.0f;
    for (int i = 0; i < 1000; i++) {
        out = pid_update(&pid, &cfg, 100.0f, 0.0f, 0.0f, 0.0f, dt);
    }
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 1.0f, out);
    /* Reversal is ramped too: one tick later the output has dropped by exactly one step. */
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, 0.998f, pid_update(&pid, &cfg, -100.0f, 0.0f, 0.0f, 0.0f, dt));
}

static void test_integrator_removes_steady_error(void)
{
    cfg.kp = 0.0f;
    cfg.ki = 1.0f;
    float out = 0.0f;
    for (int i = 0; i < 500; i++) {
        out = pid_update(&pid, &cfg, 0.2f, 0.0f, 0.0f, 0.0f, dt);   /* 0.2 mm error for 0.5 s */
    }
    TEST_ASSERT_FLOAT_WITHIN(1e-3f, 0.1f, out);
}

static void test_anti_windup_recovers_immediately_after_saturation(void)
{
    /* Blocked for 10 s far from target: a naive integrator would accumulate 10 * 50 = 500
     * and keep pushing long after the error reverses. */
    cfg.ki = 5.0f;
    for (int i = 0; i < 10000; i++) {
        pid_update(&pid, &cfg, 10.0f, 0.0f, 0.0f, 0.0f, dt);
    }
    TEST_ASSERT_TRUE(pid.integral <= cfg.out_max + 1e-6f);
    /* Overshoot by 2 mm: output must reverse within 0.3 s. */
    int ticks = 0;
    while (pid_update(&pid, &cfg, 10.0f, 0.0f, 12.0f, 0.0f, dt) >= 0.0f && ticks < 10000) {
        ticks++;
    }
    TEST_ASSERT_LESS_THAN_INT(300, ticks);
}

static void test_derivative_acts_on_measurement_not_setpoint(void)
{
    cfg.kp = 0.0f;
    cfg.kd = 0.1f;
    pid_update(&pid, &cfg, 0.0f, 0.0f, 5.0f, 0.0f, dt);
    /* A setpoint step gives no derivative kick. */
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.0f, pid_update(&pid, &cfg, 50.0f, 0.0f, 5.0f, 0.0f, dt));
    /* Motion of the measurement is damped (opposes the motion), smoothed by the filter. */
    float out = 0.0f;
    for (int i = 0; i < 200; i++) {
        out = pid_update(&pid, &cfg, 50.0f, 0.0f, 5.0f + 0.005f * (float)(i + 1), 5.0f, dt);
    }
    TEST_ASSERT_FLOAT_WITHIN(0.01f, -0.5f, out);
}

static void test_derivative_is_the_measured_velocity_not_a_position_difference(void)
{
    cfg.kp = 0.0f;
    cfg.kd = 0.1f;
    pid_update(&pid, &cfg, 0.0f, 0.0f, 0.0f, 0.0f, dt);
    /* One 0.05 mm count in one tick would be 50 mm/s differenced at 1 kHz; the encoder's
     * edge-timed velocity says the actuator creeps at 0.5 mm/s: that is what is damped. */
    float out = 0.0f;
    for (int i = 0; i < 200; i++) {
        out = pid_update(&pid, &cfg, 0.0f, 0.0f, i < 100 ? 0.0f : 0.05f, 0.5f, dt);
    }
    TEST_ASSERT_FLOAT_WITHIN(0.002f, -0.05f, out);
}

static void test_derivative_filter_smooths_a_velocity_step(void)
{
    cfg.kp = 0.0f;
    cfg.kd = 0.1f;
    pid_update(&pid, &cfg, 0.0f, 0.0f, 0.05f, 0.0f, dt);
    /* A 50 mm/s step of the measured velocity: unfiltered that would be -5 duty at once. */
    float out = pid_update(&pid, &cfg, 0.0f, 0.0f, 0.05f, 50.0f, dt);
    TEST_ASSERT_TRUE(fabsf(out) < 5.0f / 5.0f);   /* a fifth of the raw value at most */
    TEST_ASSERT_TRUE(out < 0.0f);
}

static void test_friction_offset_added_in_the_direction_of_motion(void)
{
    cfg.friction_duty = 0.2f;
    cfg.tolerance_mm = 0.05f;
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.25f, pid_update(&pid, &cfg, 0.1f, 0.0f, 0.0f, 0.0f, dt));
    pid_reset(&pid);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, -0.25f, pid_update(&pid, &cfg, -0.1f, 0.0f, 0.0f, 0.0f, dt));
}

static void test_within_tolerance_output_is_zero_and_integrator_frozen(void)
{
    cfg.friction_duty = 0.2f;
    cfg.tolerance_mm = 0.05f;
    cfg.ki = 1.0f;
    for (int i = 0; i < 100; i++) {
        TEST_ASSERT_EQUAL_FLOAT(0.0f, pid_update(&pid, &cfg, 0.04f, 0.0f, 0.0f, 0.0f, dt));
    }
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid.integral);
}

static void test_feed_forward_drives_at_the_reference_velocity_without_error(void)
{
    cfg.kff = 1.0f / 5.7f;
    cfg.tolerance_mm = 0.05f;
    /* On target but the reference moves at the rated speed: full duty from feed-forward. */
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, 1.0f, pid_update(&pid, &cfg, 10.0f, 5.7f, 10.0f, 0.0f, dt));
    pid_reset(&pid);
    TEST_ASSERT_FLOAT_WITHIN(1e-5f, -0.5f, pid_update(&pid, &cfg, 10.0f, -2.85f, 10.0f, 0.0f, dt));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid_update(&pid, &cfg, 10.0f, NAN, 10.0f, 0.0f, dt));
}

static void test_reset_clears_integrator_and_slew_history(void)
{
    cfg.ki = 1.0f;
    for (int i = 0; i < 100; i++) {
        pid_update(&pid, &cfg, 1.0f, 0.0f, 0.0f, 0.0f, dt);
    }
    TEST_ASSERT_TRUE(pid.integral > 0.0f);
    pid_reset(&pid);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid.integral);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid.last_output);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid.derivative);
}

static void test_non_finite_inputs_give_zero_output(void)
{
    pid_update(&pid, &cfg, 1.0f, 0.0f, 0.0f, 0.0f, dt);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid_update(&pid, &cfg, NAN, 0.0f, 0.0f, 0.0f, dt));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid_update(&pid, &cfg, 1.0f, 0.0f, INFINITY, 0.0f, dt));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid_update(&pid, &cfg, 1.0f, 0.0f, 0.0f, NAN, dt));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid_update(&pid, &cfg, 1.0f, 0.0f, 0.0f, 0.0f, 0.0f));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, pid_update(&pid, &cfg, 1.0f, 0.0f, 0.0f, 0.0f, -dt));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_proportional_output_has_the_sign_of_the_error);
    RUN_TEST(test_output_is_clamped_to_out_max);
    RUN_TEST(test_slew_limit_ramps_the_output);
    RUN_TEST(test_integrator_removes_steady_error);
    RUN_TEST(test_anti_windup_recovers_immediately_after_saturation);
    RUN_TEST(test_derivative_acts_on_measurement_not_setpoint);
    RUN_TEST(test_derivative_is_the_measured_velocity_not_a_position_difference);
    RUN_TEST(test_derivative_filter_smooths_a_velocity_step);
    RUN_TEST(test_friction_offset_added_in_the_direction_of_motion);
    RUN_TEST(test_within_tolerance_output_is_zero_and_integrator_frozen);
    RUN_TEST(test_feed_forward_drives_at_the_reference_velocity_without_error);
    RUN_TEST(test_reset_clears_integrator_and_slew_history);
    RUN_TEST(test_non_finite_inputs_give_zero_output);
    return UNITY_END();
}
