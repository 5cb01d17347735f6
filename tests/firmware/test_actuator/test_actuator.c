/* Unity suite for core/actuator: limits, speed limit, stall, jump, cable mapping. */
#include <math.h>
#include <unity.h>

#include "core/actuator.h"

static actuator_config_t cfg;
static actuator_t act;
static uint64_t now;
static uint16_t raw;

void setUp(void)
{
    cfg = (actuator_config_t){
        .encoder = {.counts_per_mm = 20.0f, .window_us = 100000, .standstill_us = 250000},
        .pid = {.kp = 0.5f, .out_max = 1.0f, .slew_per_s = 1000.0f, .tolerance_mm = 0.05f},
        .min_mm = 0.0f, .max_mm = 150.0f, .limit_margin_mm = 0.5f, .speed_max_mm_s = 5.7f,
        .stall_duty = 0.3f, .stall_us = 500000, .jump_mm = 2.0f, .cable_zero_mm = 145.0f,
        .home_duty = 0.5f};
    now = 0;
    raw = 1000;
    actuator_init(&act, &cfg, raw, now);
}
void tearDown(void) {}

static float tick(float target)
{
    now += 1000;
    actuator_sense(&act, raw, now);
    return actuator_control(&act, target, 0.0f, 0.001f, now);
}

static void test_cable_mapping_round_trips_with_sign_and_offset(void)
{
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 75.0f, actuator_position_from_cable(&cfg, 220.0f));
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 220.0f, actuator_cable_from_position(&cfg, 75.0f));
    cfg.cable_reversed = true;
    cfg.cable_zero_mm = 300.0f;
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 80.0f, actuator_position_from_cable(&cfg, 220.0f));
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 220.0f, actuator_cable_from_position(&cfg, 80.0f));
}

static void test_reference_moves_at_most_at_the_speed_limit(void)
{
    for (int i = 0; i < 1000; i++) {
        tick(100.0f);
    }
    TEST_ASSERT_FLOAT_WITHIN(1e-3f, 5.7f, act.reference_mm);
}

static void test_target_beyond_the_soft_limits_is_clamped(void)
{
    encoder_set_position_mm(&act.encoder, 149.9f);
    act.reference_mm = 149.9f;
    for (int i = 0; i < 100; i++) {
        tick(400.0f);
    }
    TEST_ASSERT_EQUAL_FLOAT(150.0f, act.reference_mm);
    encoder_set_position_mm(&act.encoder, 0.05f);
    act.reference_mm = 0.05f;
    for (int i = 0; i < 100; i++) {
        tick(-50.0f);
    }
    TEST_ASSERT_EQUAL_FLOAT(0.0f, act.reference_mm);
    TEST_ASSERT_EQUAL_INT(0, act.faults);
}

static void test_driving_outward_beyond_a_limit_is_a_stroke_fault(void)
{
    cfg.cable_reversed = false;
    cfg.pid.kp = -0.5f;                 /* a sign error: drives away from the target */
    actuator_configure(&act, &cfg);
    encoder_set_position_mm(&act.encoder, 150.6f);
    tick(150.0f);
    TEST_ASSERT_BITS_HIGH(FAULT_STROKE_LIMIT, act.faults);
}

static void test_driving_without_encoder_edges_is_a_stall(void)
{
    encoder_set_position_mm(&act.encoder, 50.0f);
    act.reference_mm = 50.0f;
    for (int i = 0; i < 499; i++) {
        tick(60.0f);                    /* duty rises, counter never moves */
    }
    TEST_ASSERT_EQUAL_INT(0, act.faults);   /* not yet: under 0.5 s of driving */
    for (int i = 0; i < 200; i++) {
        tick(60.0f);
    }
    TEST_ASSERT_BITS_HIGH(FAULT_ENCODER_STALL, act.faults);
}

static void test_moving_actuator_never_stalls(void)
{
    encoder_set_position_mm(&act.encoder, 50.0f);
    act.reference_mm = 50.0f;
    double pos = 50.0;
    for (int i = 0; i < 3000; i++) {
        float duty = tick(65.0f);
        pos += duty * 5.7 * 0.001;
        raw = (uint16_t)(1000 + (int32_t)floor((pos - 50.0) * 20.0));
    }
    TEST_ASSERT_EQUAL_INT(0, act.faults);
}

static void test_idle_actuator_with_small_duty_is_not_a_stall(void)
{
    encoder_set_position_mm(&act.encoder, 50.0f);
    act.reference_mm = 50.0f;
    for (int i = 0; i < 2000; i++) {
        tick(50.2f);                    /* 0.2 mm error: duty 0.1, below stall duty */
    }
    TEST_ASSERT_EQUAL_INT(0, act.faults);
}

static void test_encoder_jump_is_detected_also_across_wrap(void)
{
    raw = 65530;
    actuator_init(&act, &cfg, raw, now);
    raw = 20;                           /* +26 counts across the wrap = 1.3 mm: fine */
    tick(0.0f);
    TEST_ASSERT_EQUAL_INT(0, act.faults);
    raw = (uint16_t)(raw + 41);         /* 2.05 mm in one tick */
    tick(0.0f);
    TEST_ASSERT_BITS_HIGH(FAULT_ENCODER_JUMP, act.faults);
}

static void test_homing_step_drives_back_until_the_end_stop(void)
{
    int steps = 0;
    while (!actuator_home_step(&act, now += 1000) && steps < 10000) {
        TEST_ASSERT_TRUE(act.duty < 0.0f);
        steps++;
    }
    TEST_ASSERT_LESS_THAN_INT(10000, steps);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, act.duty);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.0f, actuator_position_mm(&act));
}

static void test_stop_zeroes_output_and_holds_measured(void)
{
    encoder_set_position_mm(&act.encoder, 42.0f);
    tick(60.0f);
    actuator_stop(&act);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, act.duty);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 42.0f, act.reference_mm);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_cable_mapping_round_trips_with_sign_and_offset);
    RUN_TEST(test_reference_moves_at_most_at_the_speed_limit);
    RUN_TEST(test_target_beyond_the_soft_limits_is_clamped);
    RUN_TEST(test_driving_outward_beyond_a_limit_is_a_stroke_fault);
    RUN_TEST(test_driving_without_encoder_edges_is_a_stall);
    RUN_TEST(test_moving_actuator_never_stalls);
    RUN_TEST(test_idle_actuator_with_small_duty_is_not_a_stall);
    RUN_TEST(test_encoder_jump_is_detected_also_across_wrap);
    RUN_TEST(test_homing_step_drives_back_until_the_end_stop);
    RUN_TEST(test_stop_zeroes_output_and_holds_measured);
    return UNITY_END();
}
