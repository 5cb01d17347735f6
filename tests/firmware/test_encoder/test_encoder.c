/* Unity suite for core/encoder: wrap-around, scaling, direction, velocity at speed and at rest. */
#include <math.h>
#include <unity.h>

#include "core/encoder.h"

static const encoder_config_t config = {
    .counts_per_mm = 20.0f, .reversed = false, .window_us = 100000, .standstill_us = 250000};
static encoder_t enc;

void setUp(void) {}
void tearDown(void) {}

/* Drive the encoder with an actuator moving at speed_mm_s for duration_us, sampled at 1 kHz,
 * the counter being the quantized position (as a hall quadrature counter is). */
static uint64_t run_at_speed(encoder_t *e, double *position_mm, double speed_mm_s,
                             uint64_t start_us, uint64_t duration_us, uint16_t raw_offset)
{
    uint64_t t = start_us;
    for (; t < start_us + duration_us; t += 1000) {
        *position_mm += speed_mm_s * 1e-3;
        uint16_t raw = (uint16_t)(raw_offset + (int32_t)floor(*position_mm * 20.0));
        encoder_update(e, raw, t + 1000);
    }
    return t;
}

static void test_counts_forward_across_16_bit_wrap(void)
{
    encoder_init(&enc, &config, 65530, 0);
    encoder_update(&enc, 65535, 1000);
    encoder_update(&enc, 4, 2000);       /* wrapped: +5 then +5 */
    TEST_ASSERT_EQUAL_INT32(5, encoder_last_delta(&enc));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 10.0f / 20.0f, encoder_position_mm(&enc));
}

static void test_counts_backward_across_16_bit_wrap(void)
{
    encoder_init(&enc, &config, 3, 0);
    encoder_update(&enc, 65533, 1000);   /* -6 through zero */
    TEST_ASSERT_EQUAL_INT32(-6, encoder_last_delta(&enc));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, -6.0f / 20.0f, encoder_position_mm(&enc));
}

static void test_many_wraps_accumulate_beyond_16_bits(void)
{
    encoder_init(&enc, &config, 0, 0);
    uint16_t raw = 0;
    for (int i = 1; i <= 200; i++) {     /* 200 * 1000 = 200000 counts, three wraps */
        raw = (uint16_t)(raw + 1000);
        encoder_update(&enc, raw, (uint64_t)i * 1000);
    }
    TEST_ASSERT_FLOAT_WITHIN(1e-3f, 200000.0f / 20.0f, encoder_position_mm(&enc));
}

static void test_reversed_direction_negates_motion(void)
{
    encoder_config_t rev = config;
    rev.reversed = true;
    encoder_init(&enc, &rev, 100, 0);
    encoder_update(&enc, 140, 1000);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, -2.0f, encoder_position_mm(&enc));
}

static void test_reconfiguring_direction_keeps_position(void)
{
    encoder_init(&enc, &config, 0, 0);
    encoder_update(&enc, 200, 1000);
    encoder_set_position_mm(&enc, 50.0f);
    encoder_config_t rev = config;
    rev.reversed = true;
    encoder_configure(&enc, &rev);
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 50.0f, encoder_position_mm(&enc));
    encoder_update(&enc, 180, 2000);     /* raw decreases: extends when reversed */
    TEST_ASSERT_FLOAT_WITHIN(1e-4f, 51.0f, encoder_position_mm(&enc));
}

static void test_set_position_rezeroes(void)
{
    encoder_init(&enc, &config, 1234, 0);
    encoder_update(&enc, 1334, 1000);
    encoder_set_position_mm(&enc, 0.0f);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.0f, encoder_position_mm(&enc));
    encoder_update(&enc, 1354, 2000);
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 1.0f, encoder_position_mm(&enc));
}

static void test_velocity_at_rated_speed_is_accurate_and_steady(void)
{
    /* 5.7 mm/s at 20 counts/mm: 0.114 counts per tick; a plain difference would read 0 or
     * 20 mm/s. Require every sample after warm-up within 5% of the true speed. */
    double pos = 0.0;
    encoder_init(&enc, &config, 0, 0);
    uint64_t t = run_at_speed(&enc, &pos, 5.7, 0, 300000, 0);
    float worst = 0.0f;
    for (int i = 0; i < 1000; i++) {
        t = run_at_speed(&enc, &pos, 5.7, t, 1000, 0);
        float err = fabsf(encoder_velocity_mm_s(&enc) - 5.7f);
        worst = err > worst ? err : worst;
    }
    TEST_ASSERT_FLOAT_WITHIN(0.05f * 5.7f, 0.0f, worst);
}

static void test_velocity_retracting_across_wrap_is_negative(void)
{
    double pos = 0.0;
    encoder_init(&enc, &config, 10, 0);
    run_at_speed(&enc, &pos, -5.7, 0, 500000, 10);   /* raw wraps below 0 at once */
    TEST_ASSERT_FLOAT_WITHIN(0.3f, -5.7f, encoder_velocity_mm_s(&enc));
}

static void test_velocity_decays_to_exact_zero_at_standstill(void)
{
    double pos = 0.0;
    encoder_init(&enc, &config, 0, 0);
    uint64_t t = run_at_speed(&enc, &pos, 5.7, 0, 500000, 0);
    uint16_t raw = (uint16_t)(int32_t)floor(pos * 20.0);
    /* 100 ms after the last edge the speed must be bounded by one count per 100 ms. */
    for (int i = 0; i < 100; i++) {
        t += 1000;
        encoder_update(&enc, raw, t);
    }
    TEST_ASSERT_TRUE(encoder_velocity_mm_s(&enc) <= (1.0f / 0.1f) / 20.0f + 1e-6f);
    TEST_ASSERT_TRUE(encoder_velocity_mm_s(&enc) > 0.0f);
    for (int i = 0; i < 200; i++) {
        t += 1000;
        encoder_update(&enc, raw, t);
    }
    TEST_ASSERT_EQUAL_FLOAT(0.0f, encoder_velocity_mm_s(&enc));
}

static void test_velocity_zero_without_any_motion(void)
{
    encoder_init(&enc, &config, 777, 0);
    for (int i = 1; i <= 50; i++) {
        encoder_update(&enc, 777, (uint64_t)i * 1000);
        TEST_ASSERT_EQUAL_FLOAT(0.0f, encoder_velocity_mm_s(&enc));
    }
}

static void test_single_jitter_edge_reads_slow_not_fast(void)
{
    /* A count flickering at rest (hall on an edge) must not look like fast motion. */
    encoder_init(&enc, &config, 500, 0);
    uint64_t t = 0;
    for (int i = 0; i < 1000; i++) {
        t += 1000;
        encoder_update(&enc, 500, t);
    }
    encoder_update(&enc, 501, t + 1000);
    TEST_ASSERT_TRUE(fabsf(encoder_velocity_mm_s(&enc)) < 0.1f);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_counts_forward_across_16_bit_wrap);
    RUN_TEST(test_counts_backward_across_16_bit_wrap);
    RUN_TEST(test_many_wraps_accumulate_beyond_16_bits);
    RUN_TEST(test_reversed_direction_negates_motion);
    RUN_TEST(test_reconfiguring_direction_keeps_position);
    RUN_TEST(test_set_position_rezeroes);
    RUN_TEST(test_velocity_at_rated_speed_is_accurate_and_steady);
    RUN_TEST(test_velocity_retracting_across_wrap_is_negative);
    RUN_TEST(test_velocity_decays_to_exact_zero_at_standstill);
    RUN_TEST(test_velocity_zero_without_any_motion);
    RUN_TEST(test_single_jitter_edge_reads_slow_not_fast);
    return UNITY_END();
}
