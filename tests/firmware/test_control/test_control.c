/* Unity suite for core/control: the tick as the timer interrupt runs it, on the fake board:
 * start lateness (max, p99), missed periods, LOOP_OVERRUN on lateness and duration, measured dt,
 * duplicate interrupts, flash stalls, the watchdog fed only while the main loop lives. */
#include <unity.h>

#include "core/app.h"
#include "ports/native/hal_native.h"

static control_t *ctl;

void setUp(void)
{
    fake_reset();
    fake_time_set_us(1000);
    app_init(NULL);   /* the fake board has no timer interrupt: the tests play it */
    ctl = &app_instance()->control;
}
void tearDown(void) {}

/* One timer interrupt that came late_us after its event, the event at the next period. */
static void interrupt_after(uint32_t late_us)
{
    fake_time_advance_us(late_us);
    control_tick(ctl, late_us);
}

/* Ticks exactly on the grid for ms periods (1 kHz default). */
static void on_time(int periods)
{
    for (int i = 0; i < periods; i++) {
        fake_time_advance_us(ctl->period_us);
        control_main_loop_alive(ctl);
        control_tick(ctl, 0);
    }
}

static void test_ticks_on_time_are_neither_late_nor_missed(void)
{
    on_time(2000);
    control_health_t h = control_health(ctl);
    TEST_ASSERT_EQUAL_UINT32(2000, h.ticks);
    TEST_ASSERT_EQUAL_UINT32(0, h.late_max_us);
    TEST_ASSERT_EQUAL_UINT32(0, h.late_p99_us);
    TEST_ASSERT_EQUAL_UINT32(0, h.missed);
    TEST_ASSERT_BITS_LOW(FAULT_LOOP_OVERRUN, controller_fault_flags(&ctl->controller));
    TEST_ASSERT_EQUAL_UINT32(1000, ctl->dt_us);
}

static void test_a_late_start_is_measured_and_the_p99_is_the_eleventh_of_a_thousand(void)
{
    on_time(1);
    /* One second: 10 ticks 400 us late, the rest on time. 1 % of 1000 ticks is 10: the 99th
     * percentile is the 11th largest, 0 here. */
    for (int i = 0; i < 1000; i++) {
        uint32_t late = i % 100 == 50 ? 400u : 0u;
        fake_time_advance_us(ctl->period_us - (i > 0 && (i - 1) % 100 == 50 ? 400u : 0u));
        interrupt_after(late);
    }
    on_time(2);   /* closes the window */
    control_health_t h = control_health(ctl);
    TEST_ASSERT_EQUAL_UINT32(400, h.late_max_us);
    TEST_ASSERT_EQUAL_UINT32(0, h.late_p99_us);
    TEST_ASSERT_EQUAL_UINT32(0, h.missed);
    TEST_ASSERT_BITS_LOW(FAULT_LOOP_OVERRUN, controller_fault_flags(&ctl->controller));
    /* The next second: 11 of them 300 us late: now the 11th largest is 300. */
    for (int i = 0; i < 1000; i++) {
        uint32_t late = i % 90 == 45 ? 300u : 0u;
        fake_time_advance_us(ctl->period_us - (i > 0 && (i - 1) % 90 == 45 ? 300u : 0u));
        interrupt_after(late);
    }
    on_time(2);
    h = control_health(ctl);
    TEST_ASSERT_EQUAL_UINT32(300, h.late_p99_us);
    TEST_ASSERT_EQUAL_UINT32(400, h.late_max_us);   /* since boot */
}

static void test_a_tick_held_off_for_periods_counts_them_missed_and_is_an_overrun(void)
{
    on_time(10);
    fake_time_advance_us(3 * ctl->period_us);   /* no interrupt for 3 periods, then one 100 us late */
    interrupt_after(100);
    control_health_t h = control_health(ctl);
    TEST_ASSERT_EQUAL_UINT32(2, h.missed);
    TEST_ASSERT_EQUAL_UINT32(2100, h.late_max_us);   /* after the first period that had no tick */
    TEST_ASSERT_BITS_HIGH(FAULT_LOOP_OVERRUN, controller_fault_flags(&ctl->controller));
    /* dt is what passed (3.1 ms), not the nominal period. */
    TEST_ASSERT_EQUAL_UINT32(3100, ctl->dt_us);
}

/* Armed and driving channel 0..5 toward a setpoint 2 mm away. */
static void armed_and_driving(void)
{
    app_param_override_t overrides[] = {{"ACT_COUNT", 6}, {"SEG_INDEX", 0}, {"CTRL_INDEX", 0}};
    app_options_t options = {.overrides = overrides, .override_count = 3};
    fake_reset();
    fake_time_set_us(1000);
    app_init(&options);
    ctl = &app_instance()->control;
    on_time(1);
    controller_t *c = &ctl->controller;
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(c, -1, HOME_CURRENT, ctl->now_us));
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_arm(c, ctl->now_us));
    float len[3] = {222.0f, 222.0f, 222.0f};
    for (int s = 0; s < c->segment_count; s++) {
        controller_setpoint(c, s, 1, ctl->now_us + 100000, len, NULL, false, ctl->now_us);
    }
    on_time(20);
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, c->state);
    TEST_ASSERT_TRUE(fake_pwm(0) != 0);
    TEST_ASSERT_TRUE(fake_driver_enabled());
}

static void test_a_start_later_than_the_limit_is_an_overrun_and_the_outputs_are_off_that_tick(void)
{
    armed_and_driving();
    fake_time_advance_us(ctl->period_us);
    interrupt_after(ctl->overrun_limit_us + 1);
    TEST_ASSERT_BITS_HIGH(FAULT_LOOP_OVERRUN, controller_fault_flags(&ctl->controller));
    for (uint8_t i = 0; i < HAL_MAX_CHANNELS; i++) {
        TEST_ASSERT_EQUAL_INT(0, fake_pwm(i));
    }
    TEST_ASSERT_FALSE(fake_driver_enabled());
}

static void test_a_start_just_within_the_limit_is_no_overrun(void)
{
    armed_and_driving();
    fake_time_advance_us(ctl->period_us);
    interrupt_after(ctl->overrun_limit_us - 1);
    TEST_ASSERT_BITS_LOW(FAULT_LOOP_OVERRUN, controller_fault_flags(&ctl->controller));
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl->controller.state);
    TEST_ASSERT_EQUAL_UINT32(ctl->overrun_limit_us - 1, control_health(ctl).late_max_us);
}

static void test_a_second_interrupt_in_the_same_period_runs_no_second_tick(void)
{
    on_time(10);
    uint32_t ticks = control_health(ctl).ticks;
    fake_time_advance_us(300);
    control_tick(ctl, 300);   /* the period's event was 300 us ago, and it has had its tick */
    TEST_ASSERT_EQUAL_UINT32(ticks, control_health(ctl).ticks);
    fake_time_advance_us(700);
    control_tick(ctl, 0);
    TEST_ASSERT_EQUAL_UINT32(ticks + 1, control_health(ctl).ticks);
}

static void test_dt_of_a_long_gap_is_capped_at_four_periods(void)
{
    on_time(10);
    control_expect_stall(ctl, true);   /* flash work: the gap is expected, no fault */
    fake_time_advance_us(50 * ctl->period_us);
    control_tick(ctl, 0);
    control_expect_stall(ctl, false);
    TEST_ASSERT_EQUAL_UINT32(4 * ctl->period_us, ctl->dt_us);
    control_health_t h = control_health(ctl);
    TEST_ASSERT_EQUAL_UINT32(0, h.missed);          /* a stall announced by flash work */
    TEST_ASSERT_EQUAL_UINT32(0, h.late_max_us);
    TEST_ASSERT_BITS_LOW(FAULT_LOOP_OVERRUN, controller_fault_flags(&ctl->controller));
}

static void test_the_tick_feeds_the_watchdog_only_while_the_main_loop_lives(void)
{
    on_time(10);
    uint32_t kicks = fake_watchdog_kicks();
    /* The main loop stops (hung in a handler, a livelock): the tick still runs, but stops
     * feeding the watchdog once CONTROL_MAIN_LOOP_GRACE_US have passed without a pass. */
    uint32_t periods = CONTROL_MAIN_LOOP_GRACE_US / ctl->period_us;
    for (uint32_t i = 0; i < periods + 10; i++) {
        fake_time_advance_us(ctl->period_us);
        control_tick(ctl, 0);
    }
    TEST_ASSERT_EQUAL_UINT32(kicks + periods, fake_watchdog_kicks());
    control_main_loop_alive(ctl);
    on_time(1);
    TEST_ASSERT_EQUAL_UINT32(kicks + periods + 1, fake_watchdog_kicks());
}

static void test_a_tick_that_ran_into_the_next_period_gives_the_main_loop_a_turn(void)
{
    on_time(10);
    fake_time_advance_us(2 * ctl->period_us + 500);
    control_tick(ctl, 500);   /* one period missed, this one 1.5 ms after the first missed due */
    uint32_t ticks = control_health(ctl).ticks;
    uint32_t missed = control_health(ctl).missed;
    TEST_ASSERT_EQUAL_UINT32(1, missed);
    /* The next interrupt, before the main loop ran: skipped, so the main loop gets the CPU. */
    fake_time_advance_us(500);
    control_tick(ctl, 0);
    TEST_ASSERT_EQUAL_UINT32(ticks, control_health(ctl).ticks);
    TEST_ASSERT_EQUAL_UINT32(missed + 1, control_health(ctl).missed);
    /* After a main-loop pass the ticks run again, with dt measured across the skipped one. */
    control_main_loop_alive(ctl);
    fake_time_advance_us(ctl->period_us);
    control_tick(ctl, 0);
    TEST_ASSERT_EQUAL_UINT32(ticks + 1, control_health(ctl).ticks);
    TEST_ASSERT_EQUAL_UINT32(1500, ctl->dt_us);   /* since the tick before the skipped one */
    /* Ticks that end in time never skip, main loop or not. */
    for (int i = 0; i < 30; i++) {
        fake_time_advance_us(ctl->period_us);
        control_tick(ctl, 0);
    }
    TEST_ASSERT_EQUAL_UINT32(ticks + 31, control_health(ctl).ticks);
}

static void test_the_main_loop_leaves_no_lock_held(void)
{
    for (int i = 0; i < 2000; i++) {
        fake_time_advance_us(500);
        app_poll();
        TEST_ASSERT_EQUAL_UINT32(0, fake_lock_depth());
    }
    TEST_ASSERT_INT_WITHIN(1, 1000, control_health(ctl).ticks);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_ticks_on_time_are_neither_late_nor_missed);
    RUN_TEST(test_a_late_start_is_measured_and_the_p99_is_the_eleventh_of_a_thousand);
    RUN_TEST(test_a_tick_held_off_for_periods_counts_them_missed_and_is_an_overrun);
    RUN_TEST(test_a_start_later_than_the_limit_is_an_overrun_and_the_outputs_are_off_that_tick);
    RUN_TEST(test_a_start_just_within_the_limit_is_no_overrun);
    RUN_TEST(test_a_second_interrupt_in_the_same_period_runs_no_second_tick);
    RUN_TEST(test_dt_of_a_long_gap_is_capped_at_four_periods);
    RUN_TEST(test_the_tick_feeds_the_watchdog_only_while_the_main_loop_lives);
    RUN_TEST(test_a_tick_that_ran_into_the_next_period_gives_the_main_loop_a_turn);
    RUN_TEST(test_the_main_loop_leaves_no_lock_held);
    return UNITY_END();
}
