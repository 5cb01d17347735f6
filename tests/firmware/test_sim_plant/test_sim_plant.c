/* Unity tests of the sim port's plant model: speed limit, deadband, end stops, counts, backlash. */
#include <unity.h>

#include "ports/sim/plant.h"

static plant_t plant;

void setUp(void)
{
    plant_config_t c = plant_default_config();
    c.start_mm = 0.0;  /* the cases below count from the retracted end stop */
    plant_init(&plant, &c, 1);
}

void tearDown(void) {}

static void run(double seconds)
{
    for (int i = 0; i < (int)(seconds * 10000.0 + 0.5); i++) {
        plant_step(&plant, 1e-4);
    }
}

static void test_full_duty_reaches_rated_speed_and_no_more(void)
{
    plant_set_duty(&plant, 0, HAL_PWM_MAX);
    run(2.0);
    TEST_ASSERT_FLOAT_WITHIN(0.01, 5.7, plant.act[0].speed_mm_s);
    /* 2 s at 5.7 mm/s minus the first-order lag (tau 50 ms): 11.4 - 0.285 mm */
    TEST_ASSERT_FLOAT_WITHIN(0.02, 11.115, plant.act[0].motor_mm);
}

static void test_duty_inside_deadband_does_not_move(void)
{
    plant_set_duty(&plant, 1, (int16_t)(0.07 * HAL_PWM_MAX));
    run(1.0);
    TEST_ASSERT_EQUAL_FLOAT(0.0, plant.act[1].motor_mm);
}

static void test_end_stops_hold_the_motor(void)
{
    plant_set_duty(&plant, 2, -HAL_PWM_MAX);
    run(1.0);
    TEST_ASSERT_EQUAL_FLOAT(0.0, plant.act[2].motor_mm);
    TEST_ASSERT_EQUAL_FLOAT(0.0, plant.act[2].speed_mm_s);
    plant.act[2].motor_mm = 149.0;
    plant_set_duty(&plant, 2, HAL_PWM_MAX);
    run(1.0);
    TEST_ASSERT_EQUAL_FLOAT(150.0, plant.act[2].motor_mm);
}

static void test_encoder_counts_quantize_and_wrap_modulo_16_bits(void)
{
    uint16_t start = plant_encoder_count(&plant, 0);
    plant.act[0].motor_mm = 50.0;  /* 1000 counts at 20 counts/mm: past 65535 from 65000 */
    uint16_t later = plant_encoder_count(&plant, 0);
    TEST_ASSERT_EQUAL_UINT16((uint16_t)(start + 1000u), later);
    plant.act[0].motor_mm = 50.02;  /* 0.4 count rounds to the same count */
    TEST_ASSERT_EQUAL_UINT16(later, plant_encoder_count(&plant, 0));
}

static void test_backlash_delays_the_output_on_reversal(void)
{
    plant.config.backlash_mm = 0.5;
    plant_set_duty(&plant, 3, HAL_PWM_MAX);
    run(1.0);
    double forward = plant.act[3].output_mm;
    TEST_ASSERT_FLOAT_WITHIN(1e-6, plant.act[3].motor_mm - 0.25, forward);
    plant_set_duty(&plant, 3, 0);
    run(0.5);  /* coast to a stop */
    forward = plant.act[3].output_mm;
    double motor = plant.act[3].motor_mm;
    plant_set_duty(&plant, 3, -HAL_PWM_MAX);
    run(0.1);  /* the motor backs off less than the 0.5 mm gap: the output stays put */
    TEST_ASSERT_TRUE(plant.act[3].motor_mm < motor - 0.2);
    TEST_ASSERT_EQUAL_FLOAT(forward, plant.act[3].output_mm);
    run(0.2);  /* now past the gap: the output follows */
    TEST_ASSERT_FLOAT_WITHIN(1e-6, plant.act[3].motor_mm + 0.25, plant.act[3].output_mm);
}

static void test_default_start_is_mid_stroke(void)
{
    plant_config_t c = plant_default_config();
    plant_init(&plant, &c, 1);
    TEST_ASSERT_EQUAL_FLOAT(75.0, plant.act[5].motor_mm);
    TEST_ASSERT_EQUAL_FLOAT(75.0, plant.act[5].output_mm);
}

static void test_out_of_range_channel_is_ignored(void)
{
    plant_set_duty(&plant, HAL_MAX_CHANNELS, HAL_PWM_MAX);
    TEST_ASSERT_EQUAL_UINT16(0, plant_encoder_count(&plant, HAL_MAX_CHANNELS));
    run(0.1);
    for (int i = 0; i < HAL_MAX_CHANNELS; i++) {
        TEST_ASSERT_EQUAL_FLOAT(0.0, plant.act[i].motor_mm);
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_full_duty_reaches_rated_speed_and_no_more);
    RUN_TEST(test_duty_inside_deadband_does_not_move);
    RUN_TEST(test_end_stops_hold_the_motor);
    RUN_TEST(test_encoder_counts_quantize_and_wrap_modulo_16_bits);
    RUN_TEST(test_backlash_delays_the_output_on_reversal);
    RUN_TEST(test_default_start_is_mid_stroke);
    RUN_TEST(test_out_of_range_channel_is_ignored);
    return UNITY_END();
}
