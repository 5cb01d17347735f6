/* Unity suite for core/app: fixed-rate scheduling on the hal clock, clock wrap, missed ticks,
 * loop timing, watchdog kicks, boot overrides. */
#include <unity.h>

#include "core/app.h"
#include "core/can_transport.h"
#include "core/params.h"
#include "ports/native/hal_native.h"

void setUp(void)
{
    fake_reset();
    fake_time_set_us(1000);
    app_init(NULL);
}
void tearDown(void) {}

static void poll_every_us(uint32_t step_us, uint32_t total_us)
{
    for (uint32_t t = 0; t < total_us; t += step_us) {
        fake_time_advance_us(step_us);
        app_poll();
    }
}

static void test_ticks_at_1_khz_however_often_it_is_polled(void)
{
    poll_every_us(100, 1000000);        /* polled at 10 kHz */
    TEST_ASSERT_INT_WITHIN(1, 1000, app_instance()->control.health.ticks);
    TEST_ASSERT_EQUAL_UINT32(app_instance()->control.health.ticks, fake_watchdog_kicks());
    TEST_ASSERT_EQUAL_UINT32(0, app_instance()->control.health.missed);
}

static void test_a_stalled_loop_skips_missed_ticks_instead_of_bursting(void)
{
    poll_every_us(1000, 10000);
    uint32_t before = app_instance()->control.health.ticks;
    fake_time_advance_us(50000);        /* 50 ms without a poll */
    app_poll();
    app_poll();
    TEST_ASSERT_EQUAL_UINT32(before + 1, app_instance()->control.health.ticks);
    TEST_ASSERT_INT_WITHIN(1, 49, app_instance()->control.health.missed);
    /* A tick that starts 49 ms after it was due breaks the timing promise: an overrun. */
    TEST_ASSERT_UINT32_WITHIN(1000, 49000, app_instance()->control.health.late_max_us);
    TEST_ASSERT_BITS_HIGH(FAULT_LOOP_OVERRUN, app_instance()->control.controller.faults);
}

static void test_clock_extends_across_the_32_bit_wrap(void)
{
    fake_reset();
    fake_time_set_us(0xFFFFFFFFull - 5000);
    app_init(NULL);
    poll_every_us(1000, 20000);
    TEST_ASSERT_TRUE(app_instance()->control.now_us > 0xFFFFFFFFull);
    TEST_ASSERT_INT_WITHIN(1, 20, app_instance()->control.health.ticks);
}

static void test_loop_rate_parameter_sets_the_period(void)
{
    params_set(P_LOOP_RATE_HZ, 500, false);
    /* A reboot-only parameter: takes effect through init (as after save + reboot). */
    app_options_t opts = {.overrides = (app_param_override_t[]){{"LOOP_RATE_HZ", 500}},
                          .override_count = 1};
    app_init(&opts);
    TEST_ASSERT_EQUAL_UINT32(2000, app_instance()->control.period_us);
    poll_every_us(250, 1000000);
    TEST_ASSERT_INT_WITHIN(1, 500, app_instance()->control.health.ticks);
}

static void test_boot_overrides_set_identity_and_actuator_count(void)
{
    app_param_override_t o[] = {{"CTRL_INDEX", 2}, {"ACT_COUNT", 6}, {"SEG_INDEX", 4}};
    app_options_t opts = {.overrides = o, .override_count = 3};
    app_init(&opts);
    TEST_ASSERT_EQUAL_INT(27, app_instance()->transport.compid);
    TEST_ASSERT_EQUAL_INT(6, app_instance()->control.controller.settings.actuator_count);
    TEST_ASSERT_EQUAL_INT(4, app_instance()->control.controller.settings.segment_base);
}

static void test_bad_override_is_reported_and_ignored(void)
{
    app_param_override_t o[] = {{"ACT_COUNT", 5}};
    app_options_t opts = {.overrides = o, .override_count = 1};
    app_init(&opts);
    TEST_ASSERT_EQUAL_INT(3, app_instance()->control.controller.settings.actuator_count);
}

static void test_worst_tick_time_is_measured(void)
{
    poll_every_us(1000, 5000);
    /* The fake clock does not move during a tick: measured 0 us, no overrun fault. */
    TEST_ASSERT_EQUAL_UINT32(0, app_instance()->control.health.duration_max_us);
    TEST_ASSERT_BITS_LOW(FAULT_LOOP_OVERRUN, app_instance()->control.controller.faults);
}

static void test_hardware_watchdog_reset_is_reported_as_fault(void)
{
    fake_set_reset_cause(HAL_RESET_HW_WATCHDOG);
    app_init(NULL);
    TEST_ASSERT_BITS_HIGH(FAULT_HW_WATCHDOG_RESET, app_instance()->control.controller.faults);
}

static void test_hung_loop_stops_feeding_the_watchdog(void)
{
    poll_every_us(1000, 10000);
    uint32_t kicks = fake_watchdog_kicks();
    app_instance()->hung = true;   /* what MAV_CMD_TDCR_TEST_HANG does */
    poll_every_us(1000, 10000);
    TEST_ASSERT_EQUAL_UINT32(kicks, fake_watchdog_kicks());
}

static void test_an_assigned_can_node_id_is_kept_in_flash(void)
{
    storage_keep_can_node(app_instance(), 7);
    TEST_ASSERT_EQUAL_INT(7, params_get_int(P_CAN_NODE_ID));
    params_reset_defaults(false);                        /* forget it in RAM ... */
    TEST_ASSERT_TRUE(storage_reload(app_instance())); /* ... and read it back from flash */
    TEST_ASSERT_EQUAL_INT(7, params_get_int(P_CAN_NODE_ID));
    storage_keep_can_node(app_instance(), CAN_NODE_UNASSIGNED);
    TEST_ASSERT_EQUAL_INT(PARAM_CAN_NODE_UNASSIGNED, params_get_int(P_CAN_NODE_ID));
}

static void test_outputs_are_zero_after_boot(void)
{
    poll_every_us(1000, 100000);
    for (uint8_t i = 0; i < HAL_MAX_CHANNELS; i++) {
        TEST_ASSERT_EQUAL_INT(0, fake_pwm(i));
    }
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, app_instance()->control.controller.state);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_ticks_at_1_khz_however_often_it_is_polled);
    RUN_TEST(test_a_stalled_loop_skips_missed_ticks_instead_of_bursting);
    RUN_TEST(test_clock_extends_across_the_32_bit_wrap);
    RUN_TEST(test_loop_rate_parameter_sets_the_period);
    RUN_TEST(test_boot_overrides_set_identity_and_actuator_count);
    RUN_TEST(test_bad_override_is_reported_and_ignored);
    RUN_TEST(test_worst_tick_time_is_measured);
    RUN_TEST(test_hardware_watchdog_reset_is_reported_as_fault);
    RUN_TEST(test_hung_loop_stops_feeding_the_watchdog);
    RUN_TEST(test_an_assigned_can_node_id_is_kept_in_flash);
    RUN_TEST(test_outputs_are_zero_after_boot);
    return UNITY_END();
}
