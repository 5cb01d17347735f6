/* Unity suite for core/setpoint: interpolation, validation, ordering, overflow. */
#include <math.h>
#include <unity.h>

#include "core/setpoint.h"

static setpoint_queue_t q;
static setpoint_limits_t limits;
static const float start[3] = {10.0f, 20.0f, 30.0f};

void setUp(void)
{
    setpoint_queue_reset(&q, 3, 1000, start);
    limits = (setpoint_limits_t){.min_mm = {0, 0, 0}, .max_mm = {150, 150, 150}, .tolerance_mm = 0.5f};
}
void tearDown(void) {}

static setpoint_t at(uint64_t t, float a, float b, float c)
{
    return (setpoint_t){.time_us = t, .position_mm = {a, b, c}};
}

static void test_empty_queue_holds_the_anchor(void)
{
    float out[3];
    setpoint_queue_sample(&q, 99999, out, NULL);
    TEST_ASSERT_EQUAL_FLOAT(10.0f, out[0]);
    TEST_ASSERT_EQUAL_FLOAT(30.0f, out[2]);
}

static void test_interpolates_linearly_from_now_to_the_first_point(void)
{
    setpoint_t sp = at(101000, 20.0f, 20.0f, 30.0f);
    TEST_ASSERT_EQUAL_INT(SETPOINT_ACCEPTED, setpoint_queue_push(&q, &sp, &limits, 1000));
    float out[3], vel[3];
    setpoint_queue_sample(&q, 51000, out, vel);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 15.0f, out[0]);
    TEST_ASSERT_FLOAT_WITHIN(1e-3f, 100.0f, vel[0]);   /* 10 mm in 0.1 s */
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 20.0f, out[1]);
    setpoint_queue_sample(&q, 101000, out, vel);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 20.0f, out[0]);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, vel[0]);              /* reached, nothing ahead */
    TEST_ASSERT_EQUAL_INT(0, setpoint_queue_depth(&q));
}

static void test_starts_from_the_current_target_after_idling(void)
{
    /* Anchor set at t=1000, first point pushed at t=500000: no jump at push time. */
    setpoint_t sp = at(600000, 20.0f, 20.0f, 30.0f);
    setpoint_queue_push(&q, &sp, &limits, 500000);
    float out[3];
    setpoint_queue_sample(&q, 500000, out, NULL);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 10.0f, out[0]);
}

static void test_nan_inf_and_out_of_range_leave_the_queue_untouched(void)
{
    setpoint_t good = at(50000, 12.0f, 20.0f, 30.0f);
    setpoint_queue_push(&q, &good, &limits, 1000);
    setpoint_t bad[] = {at(60000, NAN, 20, 30), at(60000, 10, INFINITY, 30),
                        at(60000, 10, 20, -INFINITY), at(60000, 151.0f, 20, 30),
                        at(60000, 10, -0.6f, 30)};
    for (unsigned i = 0; i < sizeof bad / sizeof bad[0]; i++) {
        TEST_ASSERT_EQUAL_INT(SETPOINT_REJECTED_INVALID, setpoint_queue_push(&q, &bad[i], &limits, 1000));
    }
    setpoint_t bad_velocity = at(60000, 10, 20, 30);
    bad_velocity.velocity_valid = true;
    bad_velocity.velocity_mm_s[1] = NAN;
    TEST_ASSERT_EQUAL_INT(SETPOINT_REJECTED_INVALID, setpoint_queue_push(&q, &bad_velocity, &limits, 1000));
    TEST_ASSERT_EQUAL_INT(1, setpoint_queue_depth(&q));
    TEST_ASSERT_EQUAL_UINT32(6, q.rejected);
    float out[3];
    setpoint_queue_sample(&q, 50000, out, NULL);
    TEST_ASSERT_EQUAL_FLOAT(12.0f, out[0]);
}

static void test_slightly_beyond_a_limit_is_clamped(void)
{
    setpoint_t sp = at(50000, 150.4f, -0.3f, 30.0f);
    TEST_ASSERT_EQUAL_INT(SETPOINT_ACCEPTED, setpoint_queue_push(&q, &sp, &limits, 1000));
    float out[3];
    setpoint_queue_sample(&q, 50000, out, NULL);
    TEST_ASSERT_EQUAL_FLOAT(150.0f, out[0]);
    TEST_ASSERT_EQUAL_FLOAT(0.0f, out[1]);
}

static void test_an_earlier_time_replaces_the_later_plan(void)
{
    setpoint_t a = at(100000, 20, 20, 30), b = at(200000, 40, 20, 30), c = at(150000, 10, 20, 30);
    setpoint_queue_push(&q, &a, &limits, 1000);
    setpoint_queue_push(&q, &b, &limits, 1000);
    TEST_ASSERT_EQUAL_INT(2, setpoint_queue_depth(&q));
    setpoint_queue_push(&q, &c, &limits, 1000);   /* drops b */
    TEST_ASSERT_EQUAL_INT(2, setpoint_queue_depth(&q));
    float out[3];
    setpoint_queue_sample(&q, 200000, out, NULL);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 10.0f, out[0]);
}

static void test_late_point_is_due_now_and_counted(void)
{
    setpoint_t sp = at(500, 11.0f, 20, 30);
    TEST_ASSERT_EQUAL_INT(SETPOINT_ACCEPTED, setpoint_queue_push(&q, &sp, &limits, 2000));
    TEST_ASSERT_EQUAL_UINT32(1, q.late);
    float out[3];
    setpoint_queue_sample(&q, 2000, out, NULL);
    TEST_ASSERT_EQUAL_FLOAT(11.0f, out[0]);
}

static void test_full_queue_rejects_the_newest(void)
{
    for (int i = 0; i < SETPOINT_QUEUE_LEN; i++) {
        setpoint_t sp = at(2000 + (uint64_t)i * 1000, 10, 20, 30);
        TEST_ASSERT_EQUAL_INT(SETPOINT_ACCEPTED, setpoint_queue_push(&q, &sp, &limits, 1000));
    }
    setpoint_t more = at(900000, 10, 20, 30);
    TEST_ASSERT_EQUAL_INT(SETPOINT_REJECTED_FULL, setpoint_queue_push(&q, &more, &limits, 1000));
    TEST_ASSERT_EQUAL_INT(SETPOINT_QUEUE_LEN, setpoint_queue_depth(&q));
}

static void test_feed_forward_velocities_are_interpolated(void)
{
    setpoint_t sp = at(101000, 20.0f, 20.0f, 30.0f);
    sp.velocity_valid = true;
    sp.velocity_mm_s[0] = 4.0f;
    setpoint_queue_push(&q, &sp, &limits, 1000);
    float out[3], vel[3];
    setpoint_queue_sample(&q, 51000, out, vel);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 2.0f, vel[0]);     /* from 0 at the anchor to 4 */
}

static void test_flush_holds_the_current_target(void)
{
    setpoint_t sp = at(101000, 20.0f, 20.0f, 30.0f);
    setpoint_queue_push(&q, &sp, &limits, 1000);
    setpoint_queue_flush(&q, 51000);
    float out[3];
    setpoint_queue_sample(&q, 900000, out, NULL);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 15.0f, out[0]);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_empty_queue_holds_the_anchor);
    RUN_TEST(test_interpolates_linearly_from_now_to_the_first_point);
    RUN_TEST(test_starts_from_the_current_target_after_idling);
    RUN_TEST(test_nan_inf_and_out_of_range_leave_the_queue_untouched);
    RUN_TEST(test_slightly_beyond_a_limit_is_clamped);
    RUN_TEST(test_an_earlier_time_replaces_the_later_plan);
    RUN_TEST(test_late_point_is_due_now_and_counted);
    RUN_TEST(test_full_queue_rejects_the_newest);
    RUN_TEST(test_feed_forward_velocities_are_interpolated);
    RUN_TEST(test_flush_holds_the_current_target);
    return UNITY_END();
}
