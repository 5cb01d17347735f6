/* Unity suite for core/controller: state machine, watchdog, setpoint rejection, stall, jump,
 * following error, encoder direction, arming refusals, e-stop (command and input) and homing,
 * against a small lead-screw plant. */
#include <math.h>
#include <string.h>
#include <unity.h>

#include "core/controller.h"
#include "core/events.h"
#include "core/params.h"
#include "core/settings.h"

#define DT_US 1000u

static controller_t ctl;
static controller_settings_t settings;
static actuator_config_t configs[MAX_ACTUATORS];
static uint64_t now;

/* Plant: 5.7 mm/s at full duty, nothing below a 0.05 duty static friction and speed linear in
 * the duty above it, hard stops at -1 and
 * 151 mm of stroke, counts quantized at 20/mm. blocked[] freezes an actuator (a jam). */
static double plant_mm[MAX_ACTUATORS];
static bool blocked[MAX_ACTUATORS];
static int32_t encoder_offset[MAX_ACTUATORS];

static void raw_counts(uint16_t raw[])
{
    for (int i = 0; i < MAX_ACTUATORS; i++) {
        raw[i] = (uint16_t)((int32_t)floor(plant_mm[i] * 20.0) + encoder_offset[i]);
    }
}

static void step(int ticks)
{
    for (int t = 0; t < ticks; t++) {
        for (int i = 0; i < MAX_ACTUATORS; i++) {
            double duty = ctl.duty[i];
            if (!blocked[i] && fabs(duty) > 0.05) {
                double effective = (fabs(duty) - 0.05) / 0.95 * (duty > 0 ? 1.0 : -1.0);
                plant_mm[i] += effective * 5.7 * DT_US * 1e-6;
            }
            plant_mm[i] = plant_mm[i] < -1.0 ? -1.0 : (plant_mm[i] > 151.0 ? 151.0 : plant_mm[i]);
        }
        now += DT_US;
        uint16_t raw[MAX_ACTUATORS];
        raw_counts(raw);
        controller_tick(&ctl, raw, now, DT_US * 1e-6f);
    }
}

/* Parameters changed after boot: what the app does when the parameter generation moves. */
static void reconfigure(void)
{
    settings_from_params(&settings, configs, false);
    controller_configure(&ctl, &settings, configs);
}

static void boot_with(int actuators, int reversed_encoder)
{
    params_reset_defaults(false);
    params_set(P_ACT_COUNT, (float)actuators, false);
    params_set(P_SEG_INDEX, 0, false);
    if (reversed_encoder >= 0) {
        params_set(param_act(reversed_encoder, P_ACT1_ENC_REV), 1, false);
    }
    settings_from_params(&settings, configs, false);
    uint16_t raw[MAX_ACTUATORS];
    raw_counts(raw);
    controller_init(&ctl, &settings, configs, raw, now);
    step(1);
}

static void boot(int actuators)
{
    boot_with(actuators, -1);
}

static bool any_output(void)
{
    for (int i = 0; i < MAX_ACTUATORS; i++) {
        if (ctl.duty[i] != 0.0f) {
            return true;
        }
    }
    return false;
}

/* Cable length that puts actuator i at stroke position p (default mounting: 145 + p). */
static float cable(float p) { return 145.0f + p; }

static void send(int segment, uint64_t at, float p0, float p1, float p2)
{
    float len[3] = {cable(p0), cable(p1), cable(p2)};
    controller_setpoint(&ctl, segment, 1, at, len, NULL, false, now);
}

static void armed_at_75(int actuators)
{
    boot(actuators);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(&ctl, -1, HOME_CURRENT, now));
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_arm(&ctl, now));
}

void setUp(void)
{
    events_reset();
    now = 5000000;
    for (int i = 0; i < MAX_ACTUATORS; i++) {
        plant_mm[i] = 75.0;
        blocked[i] = false;
        encoder_offset[i] = 0;
    }
}
void tearDown(void) {}

static void test_boots_into_disarmed_with_outputs_off_and_not_homed(void)
{
    boot(3);
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_BITS_HIGH(FAULT_NOT_HOMED, controller_fault_flags(&ctl));
}

static void test_arming_is_refused_until_homed_and_assigned(void)
{
    boot(3);
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_NOT_HOMED, controller_arm(&ctl, now));
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
    params_set(P_SEG_INDEX, PARAM_UNASSIGNED, false);
    settings_from_params(&settings, configs, false);
    controller_configure(&ctl, &settings, configs);
    controller_home(&ctl, -1, HOME_CURRENT, now);
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_UNASSIGNED, controller_arm(&ctl, now));
}

static void test_home_current_declares_home_lengths_without_moving(void)
{
    boot(3);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(&ctl, -1, HOME_CURRENT, now));
    step(10);
    TEST_ASSERT_EQUAL_INT(0, controller_fault_flags(&ctl));
    TEST_ASSERT_FLOAT_WITHIN(0.01f, 75.0f, actuator_position_mm(&ctl.actuators[0]));
    TEST_ASSERT_FALSE(any_output());
}

static void test_outputs_stay_off_and_setpoints_are_refused_while_disarmed(void)
{
    boot(3);
    controller_home(&ctl, -1, HOME_CURRENT, now);
    float len[3] = {cable(100), cable(100), cable(100)};
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_STATE,
                          controller_setpoint(&ctl, 0, 1, now + 100000, len, NULL, false, now));
    step(500);
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_FLOAT_WITHIN(1e-9, 75.0, plant_mm[0]);
    TEST_ASSERT_EQUAL_INT(0, ctl.faults);   /* refusing while disarmed is not a fault */
}

static void test_armed_follows_a_timed_ramp_within_the_speed_limit(void)
{
    armed_at_75(3);
    /* 75 -> 80 mm in 1 s (5 mm/s), streamed at 50 Hz with 100 ms lead. */
    for (int k = 1; k <= 80; k++) {
        float p = k <= 50 ? 75.0f + 0.1f * (float)k : 80.0f;
        send(0, now + 100000, p, 75.0f, 75.0f);
        step(20);
    }
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl.state);
    TEST_ASSERT_FLOAT_WITHIN(0.1, 80.0, plant_mm[0]);
    TEST_ASSERT_FLOAT_WITHIN(0.2, 75.0, plant_mm[1]);
    TEST_ASSERT_EQUAL_UINT32(80, ctl.setpoints_accepted);
}

static void test_watchdog_holds_then_disarms_with_fault(void)
{
    armed_at_75(3);
    send(0, now + 50000, 76.0f, 75.0f, 75.0f);
    step(250);                                     /* 200 ms after the point was due */
    TEST_ASSERT_FALSE(ctl.watchdog_holding);
    step(1);
    TEST_ASSERT_TRUE(ctl.watchdog_holding);
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl.state);  /* holding, still in control */
    step(400);
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl.state);
    step(200);                                     /* 200 + 500 ms passed */
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
    TEST_ASSERT_BITS_HIGH(FAULT_WATCHDOG_EXPIRED, controller_fault_flags(&ctl));
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_FAULTS, controller_arm(&ctl, now));
    TEST_ASSERT_TRUE(controller_clear_faults(&ctl, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_arm(&ctl, now));
}

/* A planned motion as the host streams it: 75 -> 76 mm over 50 points at 50 Hz, each sent
 * 560 ms before it is due (as much as the queue holds, less a margin). */
static float ramp_mm(int j) { return 75.0f + 0.02f * (float)(j > 50 ? 50 : j); }
static uint64_t due_us(uint64_t start, int j) { return start + 560000u + 20000u * (uint64_t)j; }

static void test_a_host_stall_within_the_queued_plan_is_no_watchdog_event(void)
{
    armed_at_75(3);
    uint64_t start = now;
    for (int j = 0; j <= 50; j++) {
        if (j == 20) {
            step(300);          /* the host stalls: longer than WDG_TIMEOUT_MS, within the plan */
            TEST_ASSERT_FALSE(ctl.watchdog_holding);
            for (; j < 35; j++) {  /* then sends the points it missed at once */
                send(0, due_us(start, j), ramp_mm(j), 75.0f, 75.0f);
            }
        }
        send(0, due_us(start, j), ramp_mm(j), 75.0f, 75.0f);
        step(20);
    }
    TEST_ASSERT_EQUAL_UINT32(0, ctl.setpoints_rejected);
    TEST_ASSERT_EQUAL_INT(0, ctl.faults);
    /* Then the host goes silent: the plan runs to its last point, the hold comes 200 ms later. */
    uint64_t plan_end = due_us(start, 50);
    while (now < plan_end + 200000u) {
        step(1);
        TEST_ASSERT_FALSE(ctl.watchdog_holding);
    }
    TEST_ASSERT_FLOAT_WITHIN(0.1, 76.0, plant_mm[0]);
    step(2);
    TEST_ASSERT_TRUE(ctl.watchdog_holding);
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl.state);
    step(500);
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
    TEST_ASSERT_BITS_HIGH(FAULT_WATCHDOG_EXPIRED, controller_fault_flags(&ctl));
}

static void test_armed_without_setpoints_holds_for_the_idle_time_then_disarms(void)
{
    armed_at_75(3);
    step(29000);                                   /* 29 s armed, no setpoint yet */
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl.state);
    TEST_ASSERT_FALSE(ctl.watchdog_holding);
    TEST_ASSERT_FLOAT_WITHIN(0.05, 75.0, plant_mm[0]);  /* holding where it was armed */
    step(1100);                                    /* past ARM_IDLE_MS (30 s) */
    TEST_ASSERT_TRUE(ctl.watchdog_holding);
    step(500);                                     /* + WDG_HOLD_MS */
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
    TEST_ASSERT_BITS_HIGH(FAULT_WATCHDOG_EXPIRED, controller_fault_flags(&ctl));
    TEST_ASSERT_FALSE(any_output());
}

static void test_watchdog_hold_ends_when_setpoints_resume(void)
{
    armed_at_75(3);
    send(0, now + 50000, 75.0f, 75.0f, 75.0f);
    step(300);
    TEST_ASSERT_TRUE(ctl.watchdog_holding);
    send(0, now + 50000, 75.5f, 75.0f, 75.0f);
    TEST_ASSERT_FALSE(ctl.watchdog_holding);
    step(100);
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl.state);
    TEST_ASSERT_EQUAL_INT(0, ctl.faults);
}

static void test_nan_setpoint_is_rejected_and_nothing_moves(void)
{
    armed_at_75(3);
    step(10);
    double before = plant_mm[0];
    float len[3] = {NAN, cable(75), cable(75)};
    TEST_ASSERT_EQUAL_INT(CTRL_REJECTED,
                          controller_setpoint(&ctl, 0, 7, now + 100000, len, NULL, false, now));
    TEST_ASSERT_BITS_HIGH(FAULT_SETPOINT_INVALID, controller_fault_flags(&ctl));
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, ctl.state);
    step(500);
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_FLOAT_WITHIN(1e-9, before, plant_mm[0]);
    TEST_ASSERT_EQUAL_UINT32(1, ctl.setpoints_rejected);
    TEST_ASSERT_EQUAL_UINT32(0, ctl.setpoint_seq[0]);
    event_t e;
    bool named = false;
    while (events_pop(&e)) {
        named = named || strstr(e.text, "not a number") != NULL;
    }
    TEST_ASSERT_TRUE(named);
}

static void test_infinite_velocity_and_out_of_range_lengths_are_rejected(void)
{
    armed_at_75(3);
    float len[3] = {cable(75), cable(75), cable(75)};
    float vel[3] = {0.0f, INFINITY, 0.0f};
    TEST_ASSERT_EQUAL_INT(CTRL_REJECTED,
                          controller_setpoint(&ctl, 0, 1, now + 100000, len, vel, false, now));
    controller_clear_faults(&ctl, 0);
    controller_arm(&ctl, now);
    float far[3] = {cable(151.0f), cable(75), cable(75)};   /* 1 mm beyond, tolerance 0.5 */
    TEST_ASSERT_EQUAL_INT(CTRL_REJECTED,
                          controller_setpoint(&ctl, 0, 1, now + 100000, far, NULL, false, now));
    controller_clear_faults(&ctl, 0);
    controller_arm(&ctl, now);
    float edge[3] = {cable(150.3f), cable(75), cable(75)};  /* within tolerance: clamped */
    TEST_ASSERT_EQUAL_INT(CTRL_OK,
                          controller_setpoint(&ctl, 0, 1, now + 100000, edge, NULL, false, now));
    TEST_ASSERT_EQUAL_FLOAT(150.0f, ctl.queues[0].items[ctl.queues[0].head].position_mm[0]);
}

static void test_setpoint_times_too_far_ahead_are_rejected_and_too_late_dropped(void)
{
    armed_at_75(3);
    float len[3] = {cable(75), cable(75), cable(75)};
    TEST_ASSERT_EQUAL_INT(CTRL_REJECTED,
                          controller_setpoint(&ctl, 0, 1, now + 3000000, len, NULL, false, now));
    controller_clear_faults(&ctl, 0);
    controller_arm(&ctl, now);
    /* Too late (a stalled host or link): ignored and counted, no fault, nothing moves. */
    float away[3] = {cable(80), cable(75), cable(75)};
    TEST_ASSERT_EQUAL_INT(CTRL_DROPPED,
                          controller_setpoint(&ctl, 0, 1, now - 600000, away, NULL, false, now));
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl.state);
    TEST_ASSERT_EQUAL_INT(0, ctl.faults);
    TEST_ASSERT_EQUAL_UINT32(1, ctl.setpoints_dropped);
    step(300);
    TEST_ASSERT_FLOAT_WITHIN(0.05, 75.0, plant_mm[0]);
    /* Slightly late is fine: it becomes due now. */
    TEST_ASSERT_EQUAL_INT(CTRL_OK,
                          controller_setpoint(&ctl, 0, 1, now - 100000, len, NULL, false, now));
}

static void test_a_setpoint_finding_the_queue_full_is_dropped_and_the_plan_goes_on(void)
{
    armed_at_75(3);
    for (int j = 0; j < SETPOINT_QUEUE_LEN; j++) {
        send(0, now + 20000u * (uint64_t)(j + 1), 75.0f + 0.02f * (float)j, 75.0f, 75.0f);
    }
    TEST_ASSERT_EQUAL_UINT32((uint32_t)SETPOINT_QUEUE_LEN, ctl.setpoints_accepted);
    float len[3] = {cable(75.0f + 0.02f * SETPOINT_QUEUE_LEN), cable(75), cable(75)};
    TEST_ASSERT_EQUAL_INT(CTRL_DROPPED,
                          controller_setpoint(&ctl, 0, 1, now + 20000u * (SETPOINT_QUEUE_LEN + 1),
                                              len, NULL, false, now));
    TEST_ASSERT_EQUAL_INT(0, ctl.faults);
    TEST_ASSERT_EQUAL_UINT32(1, ctl.setpoints_dropped);
    step(20 * SETPOINT_QUEUE_LEN + 100);  /* the queued plan runs to its last point, 75.62 mm */
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl.state);
    TEST_ASSERT_FLOAT_WITHIN(0.1, 75.0 + 0.02 * (SETPOINT_QUEUE_LEN - 1), plant_mm[0]);
}

static void test_implied_speed_above_the_limit_is_rejected(void)
{
    armed_at_75(3);
    send(0, now + 100000, 75.0f, 75.0f, 75.0f);
    /* 10 mm in 100 ms = 100 mm/s, far above 5.7 * 1.5. */
    float len[3] = {cable(85), cable(75), cable(75)};
    TEST_ASSERT_EQUAL_INT(CTRL_REJECTED,
                          controller_setpoint(&ctl, 0, 2, now + 200000, len, NULL, false, now));
}

static void test_unknown_segment_is_rejected(void)
{
    armed_at_75(3);
    float len[3] = {cable(75), cable(75), cable(75)};
    TEST_ASSERT_EQUAL_INT(CTRL_REJECTED,
                          controller_setpoint(&ctl, 1, 1, now + 100000, len, NULL, false, now));
}

static void test_jammed_actuator_is_a_direction_fault_that_stops_everything(void)
{
    armed_at_75(3);
    blocked[1] = true;
    for (int k = 1; k <= 100; k++) {
        send(0, now + 100000, 75.0f, 75.0f + 0.1f * (float)(k < 40 ? k : 40), 75.0f);
        step(20);
        if (ctl.state != CTRL_ARMED) {
            break;
        }
    }
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, ctl.state);
    /* Driven and not moving at all: twice ENC_DIR_MS (200 ms) sees it before STALL_MS (500 ms). */
    TEST_ASSERT_BITS_HIGH(FAULT_ENCODER_DIRECTION, controller_fault_flags(&ctl));
    TEST_ASSERT_FALSE(any_output());
}

static void test_jammed_actuator_is_a_stall_fault_that_stops_everything(void)
{
    boot(3);
    params_set(P_ENC_DIR_MS, 30000, false);       /* the stall check on its own */
    params_set(P_FOLLOW_ERR_MM, 1000.0f, false);
    reconfigure();
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(&ctl, -1, HOME_CURRENT, now));
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_arm(&ctl, now));
    blocked[1] = true;
    for (int k = 1; k <= 100; k++) {
        send(0, now + 100000, 75.0f, 75.0f + 0.1f * (float)(k < 40 ? k : 40), 75.0f);
        step(20);
        if (ctl.state != CTRL_ARMED) {
            break;
        }
    }
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, ctl.state);
    TEST_ASSERT_BITS_HIGH(FAULT_ENCODER_STALL, controller_fault_flags(&ctl));
    TEST_ASSERT_FALSE(any_output());
    event_t e;
    bool named = false;
    while (events_pop(&e)) {
        named = named || strstr(e.text, "ACT2") != NULL;
    }
    TEST_ASSERT_TRUE(named);
}

static void test_encoder_jump_faults_and_unhomes(void)
{
    armed_at_75(3);
    step(10);
    encoder_offset[2] = 500;        /* 25 mm in one tick */
    step(1);
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, ctl.state);
    TEST_ASSERT_BITS_HIGH(FAULT_ENCODER_JUMP | FAULT_NOT_HOMED, controller_fault_flags(&ctl));
    controller_clear_faults(&ctl, 0);
    TEST_ASSERT_BITS_HIGH(FAULT_NOT_HOMED, controller_fault_flags(&ctl));   /* a condition */
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_NOT_HOMED, controller_arm(&ctl, now));
}

/* Positions commanded to actuator i (stroke mm) over the run, and how far the true plant went
 * beyond them in the commanded direction (the "travel past where it was commanded"). */
static double commanded_max[MAX_ACTUATORS];

static void track_overshoot(double *overshoot, int i)
{
    if (ctl.target_mm[i] > commanded_max[i]) {
        commanded_max[i] = ctl.target_mm[i];
    }
    double past = plant_mm[i] - commanded_max[i];
    if (past > *overshoot) {
        *overshoot = past;
    }
}

static void test_wrong_encoder_direction_faults_before_the_plant_passes_the_command(void)
{
    boot_with(3, 1);                                /* ACT2_ENC_REV = 1, its encoder is not */
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(&ctl, -1, HOME_CURRENT, now));
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_arm(&ctl, now));
    commanded_max[1] = 75.0;
    double overshoot = 0.0;
    int moving_since = -1, ms = 0;
    for (int k = 1; k <= 100 && ctl.state == CTRL_ARMED; k++) {
        send(0, now + 100000, 75.0f, 75.0f + 0.1f * (float)k, 75.0f);   /* 5 mm/s out */
        for (int t = 0; t < 20 && ctl.state == CTRL_ARMED; t++, ms++) {
            step(1);
            track_overshoot(&overshoot, 1);
            if (moving_since < 0 && fabs(plant_mm[1] - 75.0) > 0.05) {
                moving_since = ms;
            }
        }
    }
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, ctl.state);
    TEST_ASSERT_TRUE((controller_fault_flags(&ctl) &
                      (FAULT_ENCODER_DIRECTION | FAULT_FOLLOWING_ERROR)) != 0);
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_TRUE(moving_since >= 0);
    TEST_ASSERT_LESS_OR_EQUAL_INT(300, ms - moving_since);   /* within 0.3 s of motion */
    TEST_ASSERT_TRUE(overshoot <= 2.0);
    double at_fault = plant_mm[1];
    step(500);
    TEST_ASSERT_FLOAT_WITHIN(1e-9, at_fault, plant_mm[1]);      /* and it stays there */
}

static void test_wrong_encoder_direction_faults_while_homing_seeks_the_end_stop(void)
{
    boot_with(3, 0);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(&ctl, -1, HOME_END_STOP, now));
    int ms = 0;
    while (ctl.state == CTRL_HOMING && ms < 5000) {
        step(1);
        ms++;
    }
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, ctl.state);
    TEST_ASSERT_BITS_HIGH(FAULT_ENCODER_DIRECTION | FAULT_NOT_HOMED, controller_fault_flags(&ctl));
    TEST_ASSERT_LESS_OR_EQUAL_INT(300, ms);
    TEST_ASSERT_TRUE(plant_mm[0] > 75.0 - 2.0);   /* the seek moved it toward the stop, a little */
    TEST_ASSERT_FALSE(any_output());
}

static void test_wrong_encoder_direction_faults_while_homing_returns_from_the_end_stop(void)
{
    for (int i = 0; i < 3; i++) {
        plant_mm[i] = -1.0;                       /* already at the end stop: the seek stalls */
    }
    boot_with(3, 0);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(&ctl, -1, HOME_END_STOP, now));
    double overshoot = 0.0;
    commanded_max[0] = -1.0;
    int returning_since = -1;
    for (int ms = 0; ms < 20000 && ctl.state == CTRL_HOMING; ms++) {
        step(1);
        if (ctl.homing_phase == HOMING_RETURN) {
            if (returning_since < 0) {
                returning_since = ms;
            }
            /* The return commands the speed-limited reference, in plant coordinates. */
            double commanded = -1.0 + ctl.actuators[0].reference_mm;
            if (commanded > commanded_max[0]) {
                commanded_max[0] = commanded;
            }
            if (plant_mm[0] - commanded_max[0] > overshoot) {
                overshoot = plant_mm[0] - commanded_max[0];
            }
        }
    }
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, ctl.state);
    TEST_ASSERT_TRUE((controller_fault_flags(&ctl) &
                      (FAULT_ENCODER_DIRECTION | FAULT_FOLLOWING_ERROR)) != 0);
    TEST_ASSERT_TRUE(returning_since >= 0);
    TEST_ASSERT_TRUE(overshoot <= 2.0);
    TEST_ASSERT_FALSE(any_output());
}

static bool event_contains(const char *needle)
{
    event_t e;
    bool found = false;
    while (events_pop(&e)) {
        found = found || strstr(e.text, needle) != NULL;
    }
    return found;
}

static void test_arming_outside_the_soft_limits_is_refused_and_nothing_moves(void)
{
    boot(3);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(&ctl, -1, HOME_CURRENT, now));   /* at 75 */
    /* Limits changed while disarmed (home moved with them, so the set stays consistent). */
    params_set(P_STROKE_MIN, 80.0f, false);
    for (int i = 0; i < 3; i++) {
        params_set(param_act(i, P_ACT1_HOME), 245.0f, false);   /* stroke 100 */
    }
    reconfigure();
    TEST_ASSERT_TRUE(settings.config_valid);
    events_reset();
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_LIMITS, controller_arm(&ctl, now));
    TEST_ASSERT_TRUE(event_contains("ACT1 at 75.0 mm, limits 80.0..150.0"));
    step(1000);
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_FLOAT_WITHIN(1e-9, 75.0, plant_mm[0]);
    /* Just inside the in-position band beyond a limit is still fine: holding there is still. */
    params_set(P_STROKE_MIN, 75.04f, false);
    reconfigure();
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_arm(&ctl, now));
}

static void test_arming_and_homing_with_parameters_made_invalid_after_boot_are_refused(void)
{
    boot(3);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(&ctl, -1, HOME_CURRENT, now));
    params_set(P_STROKE_MIN, 200.0f, false);     /* above STROKE_MAX: only the link refuses it */
    reconfigure();
    TEST_ASSERT_BITS_HIGH(FAULT_CONFIG_INVALID, controller_fault_flags(&ctl));
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_CONFIG, controller_arm(&ctl, now));
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_CONFIG, controller_home(&ctl, -1, HOME_END_STOP, now));
    step(500);
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_FLOAT_WITHIN(1e-9, 75.0, plant_mm[0]);
    params_set(P_STROKE_MIN, 0.0f, false);
    reconfigure();
    TEST_ASSERT_EQUAL_INT(0, controller_fault_flags(&ctl) & FAULT_CONFIG_INVALID);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_arm(&ctl, now));
}

static void test_estop_input_latches_in_the_same_tick_and_holds_until_released(void)
{
    armed_at_75(3);
    for (int k = 1; k <= 10; k++) {
        send(0, now + 100000, 75.0f + 0.1f * (float)k, 75.0f, 75.0f);
        step(20);
    }
    TEST_ASSERT_TRUE(any_output());
    controller_estop_input(&ctl, true, now);     /* what the app does before the tick */
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl.state);
    TEST_ASSERT_FALSE(any_output());
    step(1);
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_BITS_HIGH(FAULT_ESTOP, controller_fault_flags(&ctl));
    controller_estop_input(&ctl, true, now);
    TEST_ASSERT_FALSE(controller_clear_faults(&ctl, 0));   /* still pressed */
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl.state);
    controller_estop_input(&ctl, false, now);
    TEST_ASSERT_TRUE(controller_clear_faults(&ctl, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
}

static void test_estop_stops_at_once_and_needs_clearing(void)
{
    armed_at_75(3);
    send(0, now + 100000, 75.5f, 75.0f, 75.0f);
    step(50);
    controller_estop(&ctl, now);
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl.state);
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_STATE, controller_arm(&ctl, now));
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_STATE, controller_home(&ctl, -1, HOME_CURRENT, now));
    TEST_ASSERT_TRUE(controller_clear_faults(&ctl, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_arm(&ctl, now));
}

static void test_end_stop_homing_finds_zero_and_returns_home(void)
{
    plant_mm[0] = 40.0;
    plant_mm[1] = 120.0;
    plant_mm[2] = 3.0;
    boot(3);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_home(&ctl, -1, HOME_END_STOP, now));
    TEST_ASSERT_EQUAL_INT(CTRL_HOMING, ctl.state);
    for (int s = 0; s < 120 && ctl.state == CTRL_HOMING; s++) {
        step(1000);
    }
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
    TEST_ASSERT_EQUAL_INT(0, controller_fault_flags(&ctl));
    /* The plant's stop is at -1 mm physical: that is stroke 0; home is stroke 75. */
    for (int i = 0; i < 3; i++) {
        TEST_ASSERT_FLOAT_WITHIN(0.3, 74.0, plant_mm[i]);
        TEST_ASSERT_FLOAT_WITHIN(0.3f, 75.0f, actuator_position_mm(&ctl.actuators[i]));
    }
}

static void test_homing_without_an_end_stop_fails(void)
{
    boot(3);
    encoder_offset[0] = 0;
    controller_home(&ctl, -1, HOME_END_STOP, now);
    /* A broken plant: actuator 0's counter runs away backwards without ever stopping. */
    for (int k = 0; k < 60000 && ctl.state == CTRL_HOMING; k++) {
        encoder_offset[0] -= 1;
        step(1);
    }
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, ctl.state);
    TEST_ASSERT_BITS_HIGH(FAULT_HOMING_FAILED | FAULT_NOT_HOMED, controller_fault_flags(&ctl));
    TEST_ASSERT_FALSE(any_output());
}

static void test_invalid_config_faults_at_boot_and_cannot_be_cleared(void)
{
    params_reset_defaults(false);
    params_set(P_SEG_INDEX, 0, false);
    params_set(P_STROKE_MIN, 200.0f, false);          /* above STROKE_MAX */
    settings_from_params(&settings, configs, false);
    TEST_ASSERT_FALSE(settings.config_valid);
    uint16_t raw[MAX_ACTUATORS];
    raw_counts(raw);
    controller_init(&ctl, &settings, configs, raw, now);
    step(1);
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, ctl.state);
    TEST_ASSERT_FALSE(controller_clear_faults(&ctl, 0));
    TEST_ASSERT_BITS_HIGH(FAULT_CONFIG_INVALID, controller_fault_flags(&ctl));
    TEST_ASSERT_EQUAL_INT(CTRL_DENIED_FAULTS, controller_arm(&ctl, now));
}

static void test_six_actuators_drive_two_independent_segments(void)
{
    armed_at_75(6);
    TEST_ASSERT_EQUAL_INT(2, ctl.segment_count);
    for (int k = 1; k <= 60; k++) {
        float p = k <= 20 ? 75.0f + 0.1f * (float)k : 77.0f;
        send(1, now + 100000, 75.0f, p, 75.0f);
        send(0, now + 100000, 75.0f, 75.0f, 75.0f);
        step(20);
    }
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl.state);
    TEST_ASSERT_FLOAT_WITHIN(0.2, 77.0, plant_mm[4]);   /* segment 1, tendon 2 */
    TEST_ASSERT_FLOAT_WITHIN(0.2, 75.0, plant_mm[1]);   /* segment 0 untouched */
}

static void test_disarm_stops_outputs(void)
{
    armed_at_75(3);
    send(0, now + 100000, 77.0f, 75.0f, 75.0f);
    step(50);
    TEST_ASSERT_EQUAL_INT(CTRL_OK, controller_disarm(&ctl));
    step(1);
    TEST_ASSERT_FALSE(any_output());
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl.state);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_boots_into_disarmed_with_outputs_off_and_not_homed);
    RUN_TEST(test_arming_is_refused_until_homed_and_assigned);
    RUN_TEST(test_home_current_declares_home_lengths_without_moving);
    RUN_TEST(test_outputs_stay_off_and_setpoints_are_refused_while_disarmed);
    RUN_TEST(test_armed_follows_a_timed_ramp_within_the_speed_limit);
    RUN_TEST(test_watchdog_holds_then_disarms_with_fault);
    RUN_TEST(test_watchdog_hold_ends_when_setpoints_resume);
    RUN_TEST(test_a_host_stall_within_the_queued_plan_is_no_watchdog_event);
    RUN_TEST(test_armed_without_setpoints_holds_for_the_idle_time_then_disarms);
    RUN_TEST(test_nan_setpoint_is_rejected_and_nothing_moves);
    RUN_TEST(test_infinite_velocity_and_out_of_range_lengths_are_rejected);
    RUN_TEST(test_setpoint_times_too_far_ahead_are_rejected_and_too_late_dropped);
    RUN_TEST(test_a_setpoint_finding_the_queue_full_is_dropped_and_the_plan_goes_on);
    RUN_TEST(test_implied_speed_above_the_limit_is_rejected);
    RUN_TEST(test_unknown_segment_is_rejected);
    RUN_TEST(test_jammed_actuator_is_a_direction_fault_that_stops_everything);
    RUN_TEST(test_jammed_actuator_is_a_stall_fault_that_stops_everything);
    RUN_TEST(test_wrong_encoder_direction_faults_before_the_plant_passes_the_command);
    RUN_TEST(test_wrong_encoder_direction_faults_while_homing_seeks_the_end_stop);
    RUN_TEST(test_wrong_encoder_direction_faults_while_homing_returns_from_the_end_stop);
    RUN_TEST(test_arming_outside_the_soft_limits_is_refused_and_nothing_moves);
    RUN_TEST(test_arming_and_homing_with_parameters_made_invalid_after_boot_are_refused);
    RUN_TEST(test_estop_input_latches_in_the_same_tick_and_holds_until_released);
    RUN_TEST(test_encoder_jump_faults_and_unhomes);
    RUN_TEST(test_estop_stops_at_once_and_needs_clearing);
    RUN_TEST(test_end_stop_homing_finds_zero_and_returns_home);
    RUN_TEST(test_homing_without_an_end_stop_fails);
    RUN_TEST(test_invalid_config_faults_at_boot_and_cannot_be_cleared);
    RUN_TEST(test_six_actuators_drive_two_independent_segments);
    RUN_TEST(test_disarm_stops_outputs);
    return UNITY_END();
}
