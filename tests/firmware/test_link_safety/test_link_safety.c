/* Unity suite for the safety rules of the link, through the whole app on the fake board with the
 * sim's plant model: one commander, parameter cross-checks and read-only mapping, answers to
 * unknown names, parser resync before an e-stop, loss counters, retried commands, the e-stop
 * input and driver-enable line, arming refusals, and a factory reset cut by a power loss. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <unity.h>

#include "core/app.h"
#include "core/dispatch.h"
#include "core/events.h"
#include "core/param_store.h"
#include "core/params.h"
#include "ports/native/hal_native.h"
#include "ports/sim/plant.h"
#include "tdcr_dialect.h"

/* Two ground stations on one laptop: same system id, their own component ids. */
#define HOST_SYS 255
#define HOST_A 190
#define HOST_B 191
#define CONTROLLER_COMP 25
#define MAX_RX 4096

static mavlink_message_t received[MAX_RX];
static int received_count;
static mavlink_status_t host_status;
static mavlink_message_t host_work;
static plant_t plant;
static bool plant_on;

static void plant_to_encoders(void)
{
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        fake_encoder_set(ch, plant_encoder_count(&plant, ch));
    }
}

/* Advance 1 ms per step: the plant follows the duties, the app polls, replies are collected. */
static void run_ms(int ms)
{
    for (int i = 0; i < ms; i++) {
        if (plant_on) {
            for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
                plant_set_duty(&plant, ch, fake_pwm(ch));
            }
            plant_step(&plant, 0.001);
            plant_to_encoders();
        }
        fake_time_advance_us(1000);
        app_poll();
        uint8_t buf[512];
        size_t n;
        while ((n = fake_serial_take(buf, sizeof buf)) > 0) {
            for (size_t k = 0; k < n; k++) {
                mavlink_status_t st;
                mavlink_message_t out;
                if (mavlink_frame_char_buffer(&host_work, &host_status, buf[k], &out, &st) ==
                        MAVLINK_FRAMING_OK &&
                    received_count < MAX_RX) {
                    received[received_count++] = out;
                }
            }
        }
    }
}

static void clear_received(void) { received_count = 0; }

static void send_msg(const mavlink_message_t *msg)
{
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint16_t len = mavlink_msg_to_send_buffer(frame, msg);
    fake_serial_inject(frame, len);
}

static const char *name16(const char *name)
{
    static char padded[16];
    memset(padded, 0, sizeof padded);
    memcpy(padded, name, strlen(name) < 16 ? strlen(name) : 16);
    return padded;
}

static int count_of(uint32_t msgid)
{
    int n = 0;
    for (int i = 0; i < received_count; i++) {
        n += received[i].msgid == msgid;
    }
    return n;
}

static int index_of_last(uint32_t msgid)
{
    for (int i = received_count - 1; i >= 0; i--) {
        if (received[i].msgid == msgid) {
            return i;
        }
    }
    return -1;
}

static const mavlink_message_t *last_of(uint32_t msgid)
{
    int i = index_of_last(msgid);
    return i < 0 ? NULL : &received[i];
}

/* Index of the first STATUSTEXT holding needle, -1 if none. */
static int statustext_index(const char *needle)
{
    for (int i = 0; i < received_count; i++) {
        if (received[i].msgid == MAVLINK_MSG_ID_STATUSTEXT) {
            char text[51] = {0};
            mavlink_msg_statustext_get_text(&received[i], text);
            if (strstr(text, needle) != NULL) {
                return i;
            }
        }
    }
    return -1;
}

static bool statustext_contains(const char *needle)
{
    return statustext_index(needle) >= 0;
}

static uint8_t command_from(uint8_t comp, uint16_t cmd, float p1, float p2, uint8_t confirmation)
{
    mavlink_message_t msg;
    mavlink_msg_command_long_pack_chan(HOST_SYS, comp, MAVLINK_COMM_0, &msg, 1, 0, cmd,
                                       confirmation, p1, p2, 0, 0, 0, 0, 0);
    clear_received();
    send_msg(&msg);
    run_ms(3);
    const mavlink_message_t *ack = last_of(MAVLINK_MSG_ID_COMMAND_ACK);
    TEST_ASSERT_NOT_NULL_MESSAGE(ack, "every command gets a COMMAND_ACK");
    TEST_ASSERT_EQUAL_UINT16(cmd, mavlink_msg_command_ack_get_command(ack));
    TEST_ASSERT_EQUAL_UINT8(HOST_SYS, mavlink_msg_command_ack_get_target_system(ack));
    TEST_ASSERT_EQUAL_UINT8(comp, mavlink_msg_command_ack_get_target_component(ack));
    return mavlink_msg_command_ack_get_result(ack);
}

static uint8_t command(uint16_t cmd, float p1, float p2)
{
    return command_from(HOST_A, cmd, p1, p2, 0);
}

/* PARAM_SET from a host; returns the value the PARAM_VALUE answer says is in force. */
static float set_param_from(uint8_t comp, const char *name, float value)
{
    mavlink_message_t msg;
    mavlink_msg_param_set_pack_chan(HOST_SYS, comp, MAVLINK_COMM_0, &msg, 1, 0, name16(name),
                                    value, MAV_PARAM_TYPE_REAL32);
    clear_received();
    send_msg(&msg);
    run_ms(3);
    const mavlink_message_t *pv = last_of(MAVLINK_MSG_ID_PARAM_VALUE);
    TEST_ASSERT_NOT_NULL_MESSAGE(pv, name);
    char id[17] = {0};
    mavlink_msg_param_value_get_param_id(pv, id);
    TEST_ASSERT_EQUAL_STRING(name, id);
    return mavlink_msg_param_value_get_param_value(pv);
}

static float set_param(const char *name, float value)
{
    return set_param_from(HOST_A, name, value);
}

static void send_setpoint_from(uint8_t comp, float length0_m)
{
    mavlink_message_t msg;
    float len[3] = {length0_m, 0.220f, 0.220f};
    float vel[3] = {0, 0, 0};
    mavlink_msg_tdcr_cable_setpoint_pack_chan(HOST_SYS, comp, MAVLINK_COMM_0, &msg,
                                              app_instance()->control.now_us + 100000, 1, len, vel, 1,
                                              CONTROLLER_COMP, 0, 0);
    send_msg(&msg);
}

static mavlink_tdcr_controller_status_t request_status(uint8_t comp)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED,
                          command_from(comp, MAV_CMD_REQUEST_MESSAGE,
                                       MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS, 0, 0));
    const mavlink_message_t *st = last_of(MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS);
    TEST_ASSERT_NOT_NULL(st);
    mavlink_tdcr_controller_status_t out;
    mavlink_msg_tdcr_controller_status_decode(st, &out);
    return out;
}

static controller_t *ctl(void) { return &app_instance()->control.controller; }

static double true_mm(int ch) { return plant.act[ch].output_mm; }

/* A provisioned controller (index 0, segment 0) booted over a plant at mid-stroke. */
static void boot_provisioned(void)
{
    plant_config_t config = plant_default_config();
    plant_init(&plant, &config, 1);
    plant_to_encoders();
    plant_on = true;
    memset(&host_status, 0, sizeof host_status);
    clear_received();
    app_init(NULL);
    run_ms(2);
    set_param("SEG_INDEX", 0);
    set_param("CTRL_INDEX", 0);
    command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0);
    command(MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1, 0);
    run_ms(200);
    TEST_ASSERT_EQUAL_INT(CONTROLLER_COMP, app_instance()->transport.compid);
}

static void homed_and_armed_by(uint8_t comp)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED,
                          command_from(comp, MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED,
                          command_from(comp, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl()->state);
}

void setUp(void)
{
    fake_reset();
    fake_time_set_us(1000);
    boot_provisioned();
}
void tearDown(void) {}

/* ---- one commander ---- */

static void test_a_second_host_is_refused_with_the_commander_named_while_the_first_drives(void)
{
    homed_and_armed_by(HOST_A);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command_from(HOST_B, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));
    int why = statustext_index("driven by host 255/190");
    TEST_ASSERT_TRUE_MESSAGE(why >= 0, "the refusal names the commander");
    TEST_ASSERT_TRUE_MESSAGE(why < index_of_last(MAVLINK_MSG_ID_COMMAND_ACK),
                             "the reason arrives before the refusal");
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command_from(HOST_B, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command_from(HOST_B, MAV_CMD_TDCR_HOME, -1, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command_from(HOST_B, MAV_CMD_TDCR_CLEAR_FAULTS, 0, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command_from(HOST_B, MAV_CMD_TDCR_RELEASE, 0, 0, 0));
    TEST_ASSERT_EQUAL_FLOAT(0.5f, set_param_from(HOST_B, "PID_KP", 0.9f));   /* kept */
    TEST_ASSERT_TRUE(statustext_contains("PID_KP denied: driven by host 255/190"));
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl()->state);

    /* Reads stay open to everyone, and the status names the commander. */
    mavlink_tdcr_controller_status_t st = request_status(HOST_B);
    TEST_ASSERT_EQUAL_UINT8(HOST_SYS, st.commander_system);
    TEST_ASSERT_EQUAL_UINT8(HOST_A, st.commander_component);

    /* Host B's stream moves nothing and does not fault host A's motion; A's does move. */
    uint32_t rejected = ctl()->setpoints_rejected;
    double before = true_mm(0);
    clear_received();
    for (int k = 0; k < 50; k++) {
        send_setpoint_from(HOST_B, 0.230f);
        run_ms(20);
    }
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl()->state);
    TEST_ASSERT_EQUAL_INT(0, ctl()->faults);
    TEST_ASSERT_EQUAL_UINT32(rejected + 50, ctl()->setpoints_rejected);
    TEST_ASSERT_FLOAT_WITHIN(0.05, before, true_mm(0));
    TEST_ASSERT_TRUE(statustext_contains("setpoints of 255/191 denied: driven by 255/190"));
    for (int k = 1; k <= 50; k++) {
        send_setpoint_from(HOST_A, 0.220f + 0.0001f * (float)k);
        run_ms(20);
    }
    run_ms(300);   /* the last point was 100 ms ahead; then settle (the watchdog holds there) */
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl()->state);
    TEST_ASSERT_FLOAT_WITHIN(0.3, before + 5.0, true_mm(0));

    /* Anyone may e-stop; once stopped nobody commands, so host B may take over. */
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_B, MAV_CMD_TDCR_ESTOP, 0, 0, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl()->state);
    TEST_ASSERT_EQUAL_INT(0, fake_pwm(0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_B, MAV_CMD_TDCR_CLEAR_FAULTS, 0, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_B, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command_from(HOST_A, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));
    TEST_ASSERT_TRUE(statustext_contains("driven by host 255/191"));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_B, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0));
    /* Disarmed: nobody commands, host A may arm again. */
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_A, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));
}

static void test_the_watchdog_ends_the_command(void)
{
    set_param("ARM_IDLE_MS", 300);
    homed_and_armed_by(HOST_A);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command_from(HOST_B, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));
    run_ms(900);   /* 300 ms idle + 500 ms hold: disarmed with WATCHDOG_EXPIRED */
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl()->state);
    TEST_ASSERT_EQUAL_UINT8(0, request_status(HOST_B).commander_component);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_B, MAV_CMD_TDCR_CLEAR_FAULTS, 0, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_B, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));
}

static void test_a_released_controller_is_claimed_by_the_next_host_to_arm_or_stream(void)
{
    homed_and_armed_by(HOST_A);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_A, MAV_CMD_TDCR_RELEASE, 0, 0, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl()->state);            /* still armed, holding */
    TEST_ASSERT_EQUAL_UINT8(0, request_status(HOST_A).commander_component);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_B, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));
    TEST_ASSERT_EQUAL_UINT8(HOST_B, request_status(HOST_A).commander_component);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command_from(HOST_A, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));

    /* Claimed by streaming: the first accepted setpoint makes its sender the commander. */
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_B, MAV_CMD_TDCR_RELEASE, 0, 0, 0));
    send_setpoint_from(HOST_A, 0.2201f);
    run_ms(20);
    TEST_ASSERT_EQUAL_UINT8(HOST_A, request_status(HOST_B).commander_component);
    uint32_t accepted = ctl()->setpoints_accepted;
    send_setpoint_from(HOST_B, 0.2202f);
    run_ms(20);
    TEST_ASSERT_EQUAL_UINT32(accepted, ctl()->setpoints_accepted);
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl()->state);
    /* Releasing needs ARMED. */
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_A, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_TEMPORARILY_REJECTED, command_from(HOST_A, MAV_CMD_TDCR_RELEASE, 0, 0, 0));
}

/* ---- homing: retries, heartbeat, commander ---- */

static void test_homing_is_safety_armed_in_the_heartbeat_and_a_retry_is_in_progress(void)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_END_STOP));
    TEST_ASSERT_EQUAL_INT(CTRL_HOMING, ctl()->state);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_IN_PROGRESS,
                          command_from(HOST_A, MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_END_STOP, 1));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_TEMPORARILY_REJECTED,
                          command_from(HOST_A, MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_END_STOP, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED,
                          command_from(HOST_B, MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_END_STOP, 1));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command_from(HOST_B, MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0));
    TEST_ASSERT_TRUE(fake_driver_enabled());
    clear_received();
    run_ms(1100);
    const mavlink_message_t *hb = last_of(MAVLINK_MSG_ID_HEARTBEAT);
    TEST_ASSERT_NOT_NULL(hb);
    TEST_ASSERT_EQUAL_UINT32(CTRL_HOMING, mavlink_msg_heartbeat_get_custom_mode(hb));
    TEST_ASSERT_BITS_HIGH(MAV_MODE_FLAG_SAFETY_ARMED, mavlink_msg_heartbeat_get_base_mode(hb));
    TEST_ASSERT_EQUAL_INT(MAV_STATE_ACTIVE, mavlink_msg_heartbeat_get_system_status(hb));
    /* Homing done: nobody commands, the heartbeat is no longer armed. */
    for (int s = 0; s < 90 && ctl()->state == CTRL_HOMING; s++) {
        run_ms(1000);
    }
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl()->state);
    TEST_ASSERT_EQUAL_INT(0, ctl()->faults);
    TEST_ASSERT_FALSE(fake_driver_enabled());
    clear_received();
    run_ms(1100);
    hb = last_of(MAVLINK_MSG_ID_HEARTBEAT);
    TEST_ASSERT_BITS_LOW(MAV_MODE_FLAG_SAFETY_ARMED, mavlink_msg_heartbeat_get_base_mode(hb));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(HOST_B, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0, 0));
}

/* ---- parameters ---- */

static void test_param_set_cross_checks_refuse_with_the_rule_named_and_the_kept_value(void)
{
    TEST_ASSERT_EQUAL_FLOAT(0.0f, set_param("STROKE_MIN", 200.0f));
    TEST_ASSERT_TRUE(statustext_contains("STROKE_MIN: needs STROKE_MIN < STROKE_MAX"));
    TEST_ASSERT_EQUAL_FLOAT(150.0f, set_param("STROKE_MAX", -5.0f));
    TEST_ASSERT_TRUE(statustext_contains("needs STROKE_MIN < STROKE_MAX"));
    TEST_ASSERT_EQUAL_FLOAT(0.5f, set_param("HOME_DUTY", 0.2f));
    TEST_ASSERT_TRUE(statustext_contains("HOME_DUTY: needs STALL_DUTY <= HOME_DUTY"));
    TEST_ASSERT_EQUAL_FLOAT(1.0f, set_param("PID_OUT_MAX", 0.25f));
    TEST_ASSERT_TRUE(statustext_contains("needs STALL_DUTY <= PID_OUT_MAX"));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.3f, set_param("STALL_DUTY", 0.7f));
    TEST_ASSERT_TRUE(statustext_contains("STALL_DUTY: needs STALL_DUTY <= HOME_DUTY"));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.15f, set_param("ENC_DIR_DUTY", 0.6f));
    TEST_ASSERT_TRUE(statustext_contains("ENC_DIR_DUTY: needs ENC_DIR_DUTY <= HOME_DUTY"));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 5.7f, set_param("SPEED_MAX", 8.0f));
    TEST_ASSERT_TRUE(statustext_contains("SPEED_MAX: needs SPEED_MAX <= SPEED_RATED"));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 5.7f, set_param("SPEED_RATED", 4.0f));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 8.0f, set_param("SPEED_RATED", 8.0f));   /* a faster actuator */
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 8.0f, set_param("SPEED_MAX", 8.0f));
    /* A 6-actuator board at SEG_INDEX 254 would claim segment 255, the "unassigned" marker. */
    TEST_ASSERT_EQUAL_FLOAT(6.0f, set_param("ACT_COUNT", 6.0f));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, set_param("SEG_INDEX", 254.0f));
    TEST_ASSERT_TRUE(statustext_contains("SEG_INDEX: needs SEG_INDEX + segments - 1 < 255"));
    TEST_ASSERT_EQUAL_FLOAT(253.0f, set_param("SEG_INDEX", 253.0f));
    TEST_ASSERT_EQUAL_FLOAT(3.0f, set_param("ACT_COUNT", 3.0f));
    TEST_ASSERT_EQUAL_FLOAT(254.0f, set_param("SEG_INDEX", 254.0f));
    TEST_ASSERT_EQUAL_FLOAT(3.0f, set_param("ACT_COUNT", 6.0f));
    TEST_ASSERT_TRUE(statustext_contains("ACT_COUNT: needs SEG_INDEX + segments - 1 < 255"));
    /* Range and type rules still apply and are named too. */
    TEST_ASSERT_EQUAL_FLOAT(3.0f, set_param("ACT_COUNT", 4.0f));
    TEST_ASSERT_TRUE(statustext_contains("ACT_COUNT: 4 rejected"));
}

static void test_a_home_outside_the_stroke_makes_the_config_invalid_and_arming_refused(void)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT));
    /* Taken (a robot file moves cable offsets and homes together, one write at a time) ... */
    TEST_ASSERT_EQUAL_FLOAT(400.0f, set_param("ACT2_HOME", 400.0f));
    run_ms(5);
    TEST_ASSERT_BITS_HIGH(TDCR_FAULT_CONFIG_INVALID, request_status(HOST_A).fault_flags);
    /* ... but nothing arms or homes on it, and the refusal says which rule. */
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_TRUE(statustext_contains("arm refused: needs ACT2_HOME inside"));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_END_STOP));
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl()->state);
    double before = true_mm(1);
    run_ms(500);
    TEST_ASSERT_EQUAL_INT(0, fake_pwm(1));
    TEST_ASSERT_FLOAT_WITHIN(1e-9, before, true_mm(1));
    TEST_ASSERT_EQUAL_FLOAT(220.0f, set_param("ACT2_HOME", 220.0f));
    TEST_ASSERT_BITS_LOW(TDCR_FAULT_CONFIG_INVALID, request_status(HOST_A).fault_flags);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
}

static void test_arming_outside_the_soft_limits_is_refused_naming_actuator_position_and_limits(void)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT));
    /* Limits raised while disarmed, homes moved with them: consistent, but the actuators now
     * sit 5 mm below the lower limit. */
    TEST_ASSERT_EQUAL_FLOAT(80.0f, set_param("STROKE_MIN", 80.0f));
    for (int i = 1; i <= 3; i++) {
        char name[16];
        snprintf(name, sizeof name, "ACT%d_HOME", i);
        TEST_ASSERT_EQUAL_FLOAT(245.0f, set_param(name, 245.0f));
    }
    double before = true_mm(0);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_TRUE(statustext_contains("arm refused: ACT1 at 75.0 mm, limits 80.0..150.0"));
    TEST_ASSERT_TRUE(statustext_contains("remedy: home again"));
    run_ms(1000);
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl()->state);
    TEST_ASSERT_FLOAT_WITHIN(1e-9, before, true_mm(0));
}

static void test_mapping_limit_and_identity_parameters_are_read_only_while_armed_or_homing(void)
{
    static const struct {
        const char *name;
        float value;
    } locked[] = {
        {"ACT1_CABLE0", 150.0f}, {"ACT1_REV", 1.0f},       {"ACT1_ENC_REV", 1.0f},
        {"ACT1_HOME", 221.0f},   {"STROKE_MAX", 140.0f},  {"STROKE_MIN", 1.0f},
        {"ENC_CPM", 21.0f},      {"SPEED_MAX", 5.0f},     {"SEG_INDEX", 1.0f},
        {"SYSID", 2.0f},         {"CTRL_INDEX", 1.0f},    {"SEG1_LENGTH", 200.0f},
        {"SEG1_ANG1", 80.0f},    {"FOLLOW_ERR_MM", 50.0f}, {"ENC_DIR_DUTY", 0.9f},
        {"STALL_MS", 5000.0f},   {"JUMP_MM", 100.0f},
    };
    homed_and_armed_by(HOST_A);
    for (int phase = 0; phase < 2; phase++) {
        for (size_t k = 0; k < sizeof locked / sizeof locked[0]; k++) {
            float before = params_get((param_id_t)params_find(locked[k].name));
            TEST_ASSERT_EQUAL_FLOAT_MESSAGE(before, set_param(locked[k].name, locked[k].value),
                                            locked[k].name);
            TEST_ASSERT_TRUE_MESSAGE(statustext_contains("read-only while armed/homing"),
                                     locked[k].name);
        }
        TEST_ASSERT_EQUAL_FLOAT(0.6f, set_param("PID_KP", 0.6f));   /* tuning stays possible */
        if (phase == 0) {
            TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 0, 0));
            TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED,
                                  command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_END_STOP));
            TEST_ASSERT_EQUAL_INT(CTRL_HOMING, ctl()->state);
        }
    }
    TEST_ASSERT_EQUAL_INT(CTRL_HOMING, ctl()->state);
}

static void test_unknown_parameter_names_are_answered(void)
{
    mavlink_message_t msg;
    mavlink_msg_param_set_pack_chan(HOST_SYS, HOST_A, MAVLINK_COMM_0, &msg, 1, 0,
                                    name16("NO_SUCH_PARAM"), 1.0f, MAV_PARAM_TYPE_REAL32);
    clear_received();
    send_msg(&msg);
    run_ms(3);
    const mavlink_message_t *err = last_of(MAVLINK_MSG_ID_PARAM_ERROR);
    TEST_ASSERT_NOT_NULL_MESSAGE(err, "an unknown name gets a PARAM_ERROR");
    char id[17] = {0};
    mavlink_msg_param_error_get_param_id(err, id);
    TEST_ASSERT_EQUAL_STRING("NO_SUCH_PARAM", id);
    TEST_ASSERT_EQUAL_INT(MAV_PARAM_ERROR_DOES_NOT_EXIST, mavlink_msg_param_error_get_error(err));
    TEST_ASSERT_EQUAL_UINT8(HOST_A, mavlink_msg_param_error_get_target_component(err));
    TEST_ASSERT_TRUE(statustext_contains("no parameter NO_SUCH_PARAM"));
    TEST_ASSERT_EQUAL_INT(0, count_of(MAVLINK_MSG_ID_PARAM_VALUE));
    mavlink_msg_param_request_read_pack_chan(HOST_SYS, HOST_B, MAVLINK_COMM_0, &msg, 1, 0,
                                             name16(""), 999);
    clear_received();
    send_msg(&msg);
    run_ms(3);
    err = last_of(MAVLINK_MSG_ID_PARAM_ERROR);
    TEST_ASSERT_NOT_NULL(err);
    TEST_ASSERT_EQUAL_INT16(999, mavlink_msg_param_error_get_param_index(err));
    TEST_ASSERT_EQUAL_UINT8(HOST_B, mavlink_msg_param_error_get_target_component(err));
}

/* ---- the parser ---- */

static uint32_t noise_state = 0x2468ACE1u;
static uint8_t noise(void)
{
    noise_state ^= noise_state << 13;
    noise_state ^= noise_state >> 17;
    noise_state ^= noise_state << 5;
    return (uint8_t)noise_state;
}

static uint16_t estop_frame(uint8_t *frame)
{
    mavlink_message_t msg;
    mavlink_get_channel_status(MAVLINK_COMM_0)->current_tx_seq = 0;   /* reproducible bytes */
    mavlink_msg_command_long_pack_chan(HOST_SYS, HOST_B, MAVLINK_COMM_0, &msg, 1, 0,
                                       MAV_CMD_TDCR_ESTOP, 0, 0, 0, 0, 0, 0, 0, 0);
    return mavlink_msg_to_send_buffer(frame, &msg);
}

/* The one way a frame after a cut one can be lost: the cut frame, or a frame start inside it,
 * completed by the following bytes passes its 16-bit CRC by chance (about 1 in 65536 per
 * candidate; a frame cut by its last byte alone would be 1 in 256, which the receiver avoids).
 * Checked here by brute force, independently of the receiver: does any start in bytes[0, cut)
 * parse as a valid frame ending beyond cut? */
static bool cut_frame_completes_by_crc_coincidence(const uint8_t *bytes, uint16_t cut, uint16_t len)
{
    for (uint16_t s = 0; s < cut; s++) {
        if (bytes[s] != MAVLINK_STX) {
            continue;
        }
        mavlink_message_t msg;
        mavlink_status_t st;
        memset(&st, 0, sizeof st);
        for (uint16_t k = s; k < len; k++) {
            if (mavlink_frame_char_buffer(&msg, &st, bytes[k], NULL, NULL) == MAVLINK_FRAMING_OK) {
                if (k >= cut) {
                    return true;
                }
                break;
            }
            if (st.parse_state <= MAVLINK_PARSE_STATE_IDLE) {
                break;
            }
        }
    }
    return false;
}

static void test_every_truncation_of_every_message_type_followed_by_an_estop_is_acted_on(void)
{
    static const mavlink_msg_entry_t entries[] = MAVLINK_MESSAGE_CRCS;
    uint8_t estop[MAVLINK_MAX_PACKET_LEN];
    uint16_t estop_len = estop_frame(estop);
    unsigned cases = 0, coincidences = 0;
    homed_and_armed_by(HOST_A);
    plant_on = false;   /* speed: the robot's motion is not what this test is about */
    for (size_t m = 0; m < sizeof entries / sizeof entries[0]; m++) {
        mavlink_message_t msg;
        memset(&msg, 0, sizeof msg);
        msg.msgid = entries[m].msgid;
        for (uint8_t k = 0; k < entries[m].max_msg_len; k++) {
            uint8_t b = noise();
            _MAV_PAYLOAD_NON_CONST(&msg)[k] = b != 0 ? b : MAVLINK_STX;   /* no zero tail */
        }
        mavlink_finalize_message_chan(&msg, HOST_SYS, HOST_A, MAVLINK_COMM_0,
                                      entries[m].min_msg_len, entries[m].max_msg_len,
                                      entries[m].crc_extra);
        uint8_t frame[2 * MAVLINK_MAX_PACKET_LEN];
        uint16_t len = mavlink_msg_to_send_buffer(frame, &msg);
        for (uint16_t cut = 1; cut < len; cut++) {
            uint8_t stream[2 * MAVLINK_MAX_PACKET_LEN];
            memcpy(stream, frame, cut);
            memcpy(stream + cut, estop, estop_len);
            fake_serial_inject(stream, (size_t)cut + estop_len);
            clear_received();
            run_ms(1);
            char why[64];
            snprintf(why, sizeof why, "message %u cut to %u of %u bytes", (unsigned)msg.msgid,
                     (unsigned)cut, (unsigned)len);
            if (ctl()->state != CTRL_ESTOP &&
                cut_frame_completes_by_crc_coincidence(stream, cut, (uint16_t)(cut + estop_len))) {
                coincidences++;   /* the host's retry of the e-stop is what stops it then */
                fake_serial_inject(estop, estop_len);
                run_ms(1);
            }
            TEST_ASSERT_EQUAL_INT_MESSAGE(CTRL_ESTOP, ctl()->state, why);
            const mavlink_message_t *ack = last_of(MAVLINK_MSG_ID_COMMAND_ACK);
            TEST_ASSERT_NOT_NULL_MESSAGE(ack, why);
            TEST_ASSERT_EQUAL_UINT16_MESSAGE(MAV_CMD_TDCR_ESTOP, mavlink_msg_command_ack_get_command(ack), why);
            TEST_ASSERT_EQUAL_INT_MESSAGE(MAV_RESULT_ACCEPTED, mavlink_msg_command_ack_get_result(ack), why);
            for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
                TEST_ASSERT_EQUAL_INT_MESSAGE(0, fake_pwm(ch), why);
            }
            /* Back to ARMED for the next case (host A is the commander again). */
            controller_clear_faults(ctl(), 0);
            controller_arm(ctl(), app_instance()->control.now_us);
            commander_take(&app_instance()->commander, HOST_SYS, HOST_A);
            cases++;
        }
    }
    TEST_ASSERT_TRUE(cases > 10000);
    /* The 16-bit CRC's chance, not a parser weakness: at most a few in ten thousand cases. */
    TEST_ASSERT_TRUE_MESSAGE(coincidences <= cases / 5000u, "more CRC coincidences than chance");
    TEST_ASSERT_TRUE(app_instance()->transport.rx.frames_bad >= cases);
}

/* A frame cut by only its last byte, whose CRC's high byte is 0xFD, is completed by the next
 * frame's start byte: the next frame must still be taken (it starts at that shared byte). */
static void test_a_frame_cut_by_its_last_byte_does_not_take_the_next_frames_start(void)
{
    homed_and_armed_by(HOST_A);
    uint8_t estop[MAVLINK_MAX_PACKET_LEN];
    uint16_t estop_len = estop_frame(estop);
    unsigned found = 0;
    for (uint32_t salt = 0; salt < 5000 && found < 3; salt++) {
        mavlink_message_t msg;
        mavlink_get_channel_status(MAVLINK_COMM_0)->current_tx_seq = (uint8_t)(salt / PARAM_COUNT);
        mavlink_msg_param_request_read_pack_chan(HOST_SYS, HOST_A, MAVLINK_COMM_0, &msg, 1, 0,
                                                 name16(""), (int16_t)(salt % PARAM_COUNT));
        uint8_t frame[MAVLINK_MAX_PACKET_LEN];
        uint16_t len = mavlink_msg_to_send_buffer(frame, &msg);
        if (frame[len - 1] != MAVLINK_STX) {
            continue;   /* only frames whose CRC ends in the start byte */
        }
        found++;
        fake_serial_inject(frame, len - 1u);
        fake_serial_inject(estop, estop_len);
        clear_received();
        run_ms(2);
        TEST_ASSERT_EQUAL_INT(1, count_of(MAVLINK_MSG_ID_PARAM_VALUE));   /* the cut frame "passed" */
        TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl()->state);                  /* and so did the e-stop */
        controller_clear_faults(ctl(), 0);
        controller_arm(ctl(), app_instance()->control.now_us);
        commander_take(&app_instance()->commander, HOST_SYS, HOST_A);
    }
    TEST_ASSERT_EQUAL_UINT(3, found);
}

static void test_signed_frames_are_refused_so_a_cut_signature_takes_nothing(void)
{
    homed_and_armed_by(HOST_A);
    mavlink_message_t msg;
    mavlink_msg_param_request_read_pack_chan(HOST_SYS, HOST_A, MAVLINK_COMM_0, &msg, 1, 0,
                                             name16("PID_KP"), -1);
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint16_t len = mavlink_msg_to_send_buffer(frame, &msg);
    /* The same frame marked signed, with its CRC recomputed and a signature cut to 5 bytes:
     * unchecked (no signing here), the signature would swallow 8 bytes of the e-stop. */
    frame[2] |= MAVLINK_IFLAG_SIGNED;
    uint16_t crc = crc_calculate(&frame[1], (uint16_t)(len - 3u));
    crc_accumulate(mavlink_get_msg_entry(MAVLINK_MSG_ID_PARAM_REQUEST_READ)->crc_extra, &crc);
    frame[len - 2] = (uint8_t)(crc & 0xFF);
    frame[len - 1] = (uint8_t)(crc >> 8);
    memset(frame + len, 0x11, 5);
    uint8_t estop[MAVLINK_MAX_PACKET_LEN];
    uint16_t estop_len = estop_frame(estop);
    fake_serial_inject(frame, len + 5u);
    fake_serial_inject(estop, estop_len);
    clear_received();
    run_ms(2);
    TEST_ASSERT_EQUAL_INT(0, count_of(MAVLINK_MSG_ID_PARAM_VALUE));
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl()->state);
}

/* ---- loss accounting ---- */

static void test_loss_counters_reach_the_host(void)
{
    mavlink_message_t msg;
    mavlink_msg_param_request_read_pack_chan(HOST_SYS, HOST_A, MAVLINK_COMM_0, &msg, 1, 0,
                                             name16("PID_KP"), -1);
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint16_t len = mavlink_msg_to_send_buffer(frame, &msg);
    frame[len - 1] ^= 0x5A;                       /* a bad CRC */
    fake_serial_inject(frame, len);
    frame[len - 1] ^= 0x5A;
    frame[2] = 0x80;                              /* an incompatibility flag nobody knows */
    fake_serial_inject(frame, len);
    fake_set_link_counters(7, 3);
    for (int i = 0; i < 20; i++) {                /* more messages at once than the queue holds */
        events_post(EVENT_INFO, "burst %d", i);
    }
    run_ms(5);
    mavlink_tdcr_controller_status_t st = request_status(HOST_A);
    TEST_ASSERT_EQUAL_UINT32(1, st.rx_crc_errors);
    TEST_ASSERT_TRUE(st.rx_parser_drops >= 1);
    TEST_ASSERT_EQUAL_UINT32(7, st.rx_overruns);
    TEST_ASSERT_EQUAL_UINT32(3, st.can_errors);
    TEST_ASSERT_EQUAL_UINT32(events_dropped(), st.events_dropped);
    TEST_ASSERT_TRUE(st.events_dropped >= 12);
}

/* ---- safety lines ---- */

static void test_driver_enable_is_on_only_while_armed_or_homing(void)
{
    TEST_ASSERT_FALSE(fake_driver_enabled());
    homed_and_armed_by(HOST_A);
    TEST_ASSERT_TRUE(fake_driver_enabled());
    for (int k = 1; k <= 10; k++) {   /* driving */
        send_setpoint_from(HOST_A, 0.220f + 0.0001f * (float)k);
        run_ms(20);
    }
    TEST_ASSERT_TRUE(fake_pwm(0) != 0);
    /* A disarm cuts the outputs before its ACK leaves, in the poll that took it. */
    mavlink_message_t msg;
    mavlink_msg_command_long_pack_chan(HOST_SYS, HOST_A, MAVLINK_COMM_0, &msg, 1, 0,
                                       MAV_CMD_COMPONENT_ARM_DISARM, 0, 0, 0, 0, 0, 0, 0, 0);
    send_msg(&msg);
    transport_receive(&app_instance()->transport, NULL, 0, dispatch_frame, app_instance());   /* nothing: no tick either */
    size_t n = fake_serial_pending_rx();
    uint8_t bytes[MAVLINK_MAX_PACKET_LEN];
    TEST_ASSERT_TRUE(n <= sizeof bytes);
    n = hal_serial_read(bytes, n);
    transport_receive(&app_instance()->transport, bytes, (uint32_t)n, dispatch_frame,
                      app_instance());   /* no tick ran */
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl()->state);
    TEST_ASSERT_EQUAL_INT(0, fake_pwm(0));
    TEST_ASSERT_FALSE(fake_driver_enabled());
    run_ms(2);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_TRUE(fake_driver_enabled());
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_ESTOP, 0, 0));
    TEST_ASSERT_FALSE(fake_driver_enabled());
    run_ms(100);
    TEST_ASSERT_FALSE(fake_driver_enabled());
}

static void test_the_estop_input_latches_in_the_same_tick_and_holds_until_released(void)
{
    homed_and_armed_by(HOST_A);
    for (int k = 1; k <= 20; k++) {
        send_setpoint_from(HOST_A, 0.220f + 0.0001f * (float)k);
        run_ms(20);
    }
    TEST_ASSERT_TRUE(fake_pwm(0) != 0);
    uint32_t ticks = app_instance()->control.health.ticks;
    fake_set_estop_input(true);
    clear_received();
    while (app_instance()->control.health.ticks == ticks) {
        run_ms(1);
    }
    TEST_ASSERT_EQUAL_UINT32(ticks + 1, app_instance()->control.health.ticks);   /* the very tick that sampled it */
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl()->state);
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        TEST_ASSERT_EQUAL_INT(0, fake_pwm(ch));
    }
    TEST_ASSERT_FALSE(fake_driver_enabled());
    run_ms(5);
    TEST_ASSERT_TRUE(statustext_contains("E-STOP: hardware input"));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_FAILED, command(MAV_CMD_TDCR_CLEAR_FAULTS, 0, 0));
    TEST_ASSERT_TRUE(statustext_contains("still asserted"));
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl()->state);
    fake_set_estop_input(false);
    run_ms(2);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_CLEAR_FAULTS, 0, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl()->state);
}

/* ---- factory reset ---- */

static void test_factory_reset_keeping_identity_survives_a_power_cut_at_any_point(void)
{
    unsigned completed_at = 0;
    for (size_t budget = 0; budget <= 2 * param_store_bytes_needed() + 64 && !completed_at;
         budget += 4) {
        fake_reset();
        fake_time_set_us(1000);
        boot_provisioned();                         /* CTRL_INDEX 0, SEG_INDEX 0 saved */
        set_param("SEG_INDEX", 2);
        set_param("SYSID", 7);
        set_param("PID_KP", 0.9f);
        TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0));
        fake_flash_set_program_budget(budget);     /* the power fails after `budget` bytes */
        command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_RESET_FACTORY_DEFAULT, 0);
        fake_flash_set_program_budget(SIZE_MAX);
        app_init(NULL);                             /* power back */
        run_ms(2);
        char why[48];
        snprintf(why, sizeof why, "power cut after %u bytes", (unsigned)budget);
        TEST_ASSERT_EQUAL_INT_MESSAGE(2, params_get_int(P_SEG_INDEX), why);
        TEST_ASSERT_EQUAL_INT_MESSAGE(7, params_get_int(P_SYSID), why);
        TEST_ASSERT_EQUAL_INT_MESSAGE(0, params_get_int(P_CTRL_INDEX), why);
        TEST_ASSERT_EQUAL_INT_MESSAGE(0, ctl()->faults & FAULT_PARAM_STORE_CORRUPT, why);
        float kp = params_get(P_PID_KP);
        TEST_ASSERT_TRUE_MESSAGE(kp == 0.9f || kp == 0.5f, why);   /* the old copy or the new */
        if (kp == 0.5f) {
            completed_at = (unsigned)budget;
        }
    }
    TEST_ASSERT_TRUE_MESSAGE(completed_at > 0, "with enough power the reset completes");
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_a_second_host_is_refused_with_the_commander_named_while_the_first_drives);
    RUN_TEST(test_the_watchdog_ends_the_command);
    RUN_TEST(test_a_released_controller_is_claimed_by_the_next_host_to_arm_or_stream);
    RUN_TEST(test_homing_is_safety_armed_in_the_heartbeat_and_a_retry_is_in_progress);
    RUN_TEST(test_param_set_cross_checks_refuse_with_the_rule_named_and_the_kept_value);
    RUN_TEST(test_a_home_outside_the_stroke_makes_the_config_invalid_and_arming_refused);
    RUN_TEST(test_arming_outside_the_soft_limits_is_refused_naming_actuator_position_and_limits);
    RUN_TEST(test_mapping_limit_and_identity_parameters_are_read_only_while_armed_or_homing);
    RUN_TEST(test_unknown_parameter_names_are_answered);
    RUN_TEST(test_every_truncation_of_every_message_type_followed_by_an_estop_is_acted_on);
    RUN_TEST(test_a_frame_cut_by_its_last_byte_does_not_take_the_next_frames_start);
    RUN_TEST(test_signed_frames_are_refused_so_a_cut_signature_takes_nothing);
    RUN_TEST(test_loss_counters_reach_the_host);
    RUN_TEST(test_driver_enable_is_on_only_while_armed_or_homing);
    RUN_TEST(test_the_estop_input_latches_in_the_same_tick_and_holds_until_released);
    RUN_TEST(test_factory_reset_keeping_identity_survives_a_power_cut_at_any_point);
    return UNITY_END();
}
