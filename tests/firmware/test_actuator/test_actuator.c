/* Unity suite for core/actuator: limits, speed limit, stall, jump, following error, encoder
 * direction, cable mapping. */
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
        .home_duty = 0.5f, .follow_error_mm = 2.0f, .follow_error_us = 100000,
        .direction_duty = 0.15f, .direction_us = 100000};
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

/* The direction and following-error checks see a frozen encoder first; switched off here to
 * show the stall check on its own (it still matters: a duty between STALL_DUTY and
 * ENC_DIR_DUTY, a longer ENC_DIR_MS). */
static void isolate_stall_check(void)
{
    cfg.direction_us = 60000000;
    cfg.follow_error_mm = 1000.0f;
    actuator_configure(&act, &cfg);
}

static void test_driving_without_encoder_edges_is_a_stall(void)
{
    isolate_stall_check();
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

/* A plant that moves the true position at 5.7 mm/s per unit duty (above a 0.05 deadband);
 * the counter counts it `sign` times (-1: the encoder is wired or configured reversed). */
static double plant_mm;
static void plant_step(float duty, int sign)
{
    if (fabsf(duty) > 0.05f) {
        plant_mm += (double)duty * 5.7 * 0.001;
    }
    raw = (uint16_t)(1000 + sign * (int32_t)floor(plant_mm * 20.0));
}

/* Armed at 50 mm, then a target 10 mm further; returns the ms until a fault, or -1, and when
 * the drive (|duty| >= direction_duty) began. */
static int driven_from_ms;
static int ms_until_fault(int sign, float *true_travel_mm)
{
    encoder_set_position_mm(&act.encoder, 50.0f);
    act.reference_mm = 50.0f;
    plant_mm = 0.0;
    driven_from_ms = -1;
    for (int ms = 1; ms <= 5000; ms++) {
        float duty = tick(60.0f);
        if (driven_from_ms < 0 && fabsf(duty) >= cfg.direction_duty) {
            driven_from_ms = ms;
        }
        if (act.faults != 0) {
            *true_travel_mm = (float)plant_mm;
            return ms;
        }
        plant_step(duty, sign);
    }
    *true_travel_mm = (float)plant_mm;
    return -1;
}

static void test_reversed_encoder_is_a_direction_fault_before_the_target_is_passed(void)
{
    float travel;
    int ms = ms_until_fault(-1, &travel);
    TEST_ASSERT_TRUE_MESSAGE(ms > 0, "a reversed encoder must fault");
    TEST_ASSERT_BITS_HIGH(FAULT_ENCODER_DIRECTION, act.faults);
    TEST_ASSERT_INT_WITHIN(1, 100, ms - driven_from_ms);   /* ENC_DIR_MS after the drive began */
    /* The actuator really moved toward the target (the encoder said away), and far less than
     * the 10 mm it was asked for: it is stopped long before it could pass it. */
    TEST_ASSERT_TRUE(travel > 0.0f && travel < 1.0f);
}

static void test_correct_encoder_reaches_the_target_without_a_fault(void)
{
    float travel;
    TEST_ASSERT_EQUAL_INT(-1, ms_until_fault(+1, &travel));
    TEST_ASSERT_FLOAT_WITHIN(0.2f, 10.0f, travel);
}

static void test_reversing_at_full_speed_is_no_direction_fault(void)
{
    /* A motor with the sim's 50 ms lag: after a reversal its inertia carries it on the old way. */
    cfg.pid.kff = 0.175f;
    cfg.pid.slew_per_s = 50.0f;
    actuator_configure(&act, &cfg);
    encoder_set_position_mm(&act.encoder, 50.0f);
    act.reference_mm = 50.0f;
    double x = 0.0, v = 0.0;
    for (int ms = 1; ms <= 6000; ms++) {
        float target = ms < 3000 ? 80.0f : 20.0f;   /* out at full speed, then back at once */
        now += 1000;
        actuator_sense(&act, raw, now);
        float duty = actuator_control(&act, target, 0.0f, 0.001f, now);
        double goal_v = fabsf(duty) > 0.08f ? 5.7 * (fabs(duty) - 0.08) / 0.92 * (duty > 0 ? 1 : -1) : 0.0;
        v += (goal_v - v) * (1.0 - exp(-0.001 / 0.05));
        x += v * 0.001;
        raw = (uint16_t)(1000 + (int32_t)floor(x * 20.0));
        TEST_ASSERT_EQUAL_INT_MESSAGE(0, act.faults, "a reversal is not a reversed encoder");
    }
    TEST_ASSERT_TRUE(x < 15.0);   /* it did turn back */
}

static void test_lagging_actuator_is_a_following_error_after_its_time(void)
{
    cfg.direction_us = 60000000;   /* isolate the following error */
    actuator_configure(&act, &cfg);
    encoder_set_position_mm(&act.encoder, 50.0f);
    act.reference_mm = 50.0f;
    double slow = 0.0;
    int first_far = -1, fault_at = -1;
    for (int ms = 1; ms <= 5000 && fault_at < 0; ms++) {
        tick(80.0f);
        if (first_far < 0 && fabsf(act.reference_mm - actuator_position_mm(&act)) > 2.0f) {
            first_far = ms;
        }
        if (act.faults & FAULT_FOLLOWING_ERROR) {
            fault_at = ms;
        }
        slow += 1.0 * 0.001;   /* moves, but at 1 mm/s while the reference runs at 5.7 */
        raw = (uint16_t)(1000 + (int32_t)floor(slow * 20.0));
    }
    TEST_ASSERT_TRUE(first_far > 0 && fault_at > 0);
    TEST_ASSERT_INT_WITHIN(2, 100, fault_at - first_far);   /* FOLLOW_ERR_MS after FOLLOW_ERR_MM */
    TEST_ASSERT_EQUAL_INT(0, act.faults & FAULT_ENCODER_DIRECTION);
}

static void test_a_brief_following_error_is_no_fault(void)
{
    encoder_set_position_mm(&act.encoder, 50.0f);
    act.reference_mm = 53.0f;   /* 3 mm behind for 50 ms, then caught up */
    for (int ms = 0; ms < 50; ms++) {
        now += 1000;
        actuator_sense(&act, raw, now);
        actuator_control(&act, 53.0f, 0.0f, 0.001f, now);
    }
    raw = (uint16_t)(raw + 60);   /* +3 mm */
    for (int ms = 0; ms < 300; ms++) {
        tick(53.0f);
    }
    TEST_ASSERT_EQUAL_INT(0, act.faults & FAULT_FOLLOWING_ERROR);
}

static void test_driving_with_a_frozen_encoder_is_a_direction_fault_after_its_time(void)
{
    encoder_set_position_mm(&act.encoder, 50.0f);
    act.reference_mm = 50.0f;
    int driven_since = -1, fault_at = -1;
    for (int ms = 1; ms <= 2000 && fault_at < 0; ms++) {
        float duty = tick(50.0f + 0.01f * (float)ms);   /* a slow ramp: duty grows from 0 */
        if (driven_since < 0 && duty >= cfg.stall_duty) {
            driven_since = ms;
        }
        if (act.faults & FAULT_ENCODER_DIRECTION) {
            fault_at = ms;
        }
    }
    TEST_ASSERT_TRUE(driven_since > 0 && fault_at > 0);
    TEST_ASSERT_INT_WITHIN(1, 200, fault_at - driven_since);   /* twice ENC_DIR_MS: not at all */
}

static void test_homing_seek_at_the_end_stop_is_no_direction_fault_but_a_wrong_way_count_is(void)
{
    /* Standing still at the end stop is what the seek waits for. */
    int steps = 0;
    while (!actuator_home_step(&act, now += 1000) && steps < 10000) {
        raw = (uint16_t)(1000 + (steps / 7) % 2);   /* a motor pushing on the stop rocks by a count */
        actuator_sense(&act, raw, now);
        steps++;
    }
    TEST_ASSERT_EQUAL_INT(0, act.faults);
    /* A reversed encoder: the counter rises while the seek drives toward the retracted end. */
    actuator_init(&act, &cfg, raw, now);
    for (int ms = 1; ms <= 300 && act.faults == 0; ms++) {
        raw = (uint16_t)(raw + (ms % 4 == 0));   /* 5 mm/s the wrong way */
        now += 1000;
        actuator_sense(&act, raw, now);
        actuator_home_step(&act, now);
    }
    TEST_ASSERT_BITS_HIGH(FAULT_ENCODER_DIRECTION, act.faults);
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
    RUN_TEST(test_reversed_encoder_is_a_direction_fault_before_the_target_is_passed);
    RUN_TEST(test_correct_encoder_reaches_the_target_without_a_fault);
    RUN_TEST(test_reversing_at_full_speed_is_no_direction_fault);
    RUN_TEST(test_lagging_actuator_is_a_following_error_after_its_time);
    RUN_TEST(test_a_brief_following_error_is_no_fault);
    RUN_TEST(test_driving_with_a_frozen_encoder_is_a_direction_fault_after_its_time);
    RUN_TEST(test_homing_seek_at_the_end_stop_is_no_direction_fault_but_a_wrong_way_count_is);
    RUN_TEST(test_stop_zeroes_output_and_holds_measured);
    return UNITY_END();
}
