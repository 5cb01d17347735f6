/* Unity suite for core/link through the whole app on the fake board: parser robustness,
 * parameter protocol, commands and ACKs, telemetry rates, TIMESYNC, storage and reboot. */
#include <math.h>
#include <string.h>
#include <unity.h>

#include "core/app.h"
#include "core/params.h"
#include "ports/native/hal_native.h"
#include "tdcr_dialect.h"

#define HOST_SYS 255
#define HOST_COMP 190
#define MAX_RX 2048

static mavlink_message_t received[MAX_RX];
static int received_count;
static mavlink_status_t host_status;
static mavlink_message_t host_work;

/* A lead screw behind channel 0 (5.7 mm/s at full duty, 20 counts/mm) when a test moves it:
 * an encoder that never follows a drive is an ENCODER_DIRECTION fault. */
static bool encoder_follows;
static double follow_counts;

/* Advance the fake clock in 1 ms steps, polling, and collect what the controller sent. */
static void run_ms(int ms)
{
    for (int i = 0; i < ms; i++) {
        if (encoder_follows) {
            follow_counts += (double)fake_pwm(0) / HAL_PWM_MAX * 5.7 * 20.0 * 0.001;
            fake_encoder_set(0, (uint16_t)(int32_t)floor(follow_counts));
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

static void send_msg(const mavlink_message_t *msg)
{
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint16_t len = mavlink_msg_to_send_buffer(frame, msg);
    fake_serial_inject(frame, len);
}

static void clear_received(void) { received_count = 0; }

/* MAVLink packers copy exactly 16 bytes of a param_id: pad the name (NUL-padded, as sent). */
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

static const mavlink_message_t *last_of(uint32_t msgid)
{
    for (int i = received_count - 1; i >= 0; i--) {
        if (received[i].msgid == msgid) {
            return &received[i];
        }
    }
    return NULL;
}

static uint8_t command(uint16_t cmd, float p1, float p2)
{
    mavlink_message_t msg;
    mavlink_msg_command_long_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, 1, 0, cmd, 0,
                                       p1, p2, 0, 0, 0, 0, 0);
    clear_received();
    send_msg(&msg);
    run_ms(5);
    const mavlink_message_t *ack = last_of(MAVLINK_MSG_ID_COMMAND_ACK);
    TEST_ASSERT_NOT_NULL_MESSAGE(ack, "every command gets a COMMAND_ACK");
    TEST_ASSERT_EQUAL_UINT16(cmd, mavlink_msg_command_ack_get_command(ack));
    TEST_ASSERT_EQUAL_INT(1, count_of(MAVLINK_MSG_ID_COMMAND_ACK));
    return mavlink_msg_command_ack_get_result(ack);
}

static bool statustext_contains(const char *needle)
{
    for (int i = 0; i < received_count; i++) {
        if (received[i].msgid == MAVLINK_MSG_ID_STATUSTEXT) {
            char text[51] = {0};
            mavlink_msg_statustext_get_text(&received[i], text);
            if (strstr(text, needle) != NULL) {
                return true;
            }
        }
    }
    return false;
}

static void boot(void)
{
    memset(&host_status, 0, sizeof host_status);
    clear_received();
    app_init(NULL);
    run_ms(2);
}

void setUp(void)
{
    fake_reset();
    fake_time_set_us(1000);
    boot();
}
void tearDown(void) {}

static void set_param(const char *name, float value)
{
    mavlink_message_t msg;
    mavlink_msg_param_set_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, 1, 0, name16(name), value,
                                    MAV_PARAM_TYPE_REAL32);
    clear_received();
    send_msg(&msg);
    run_ms(5);
}

static void test_heartbeat_at_1_hz_with_state_in_custom_mode(void)
{
    clear_received();
    run_ms(3000);
    int n = count_of(MAVLINK_MSG_ID_HEARTBEAT);
    TEST_ASSERT_TRUE(n >= 3 && n <= 4);
    const mavlink_message_t *hb = last_of(MAVLINK_MSG_ID_HEARTBEAT);
    TEST_ASSERT_EQUAL_UINT32(CTRL_DISARMED, mavlink_msg_heartbeat_get_custom_mode(hb));
    TEST_ASSERT_EQUAL_INT(MAV_TYPE_GENERIC, mavlink_msg_heartbeat_get_type(hb));
    TEST_ASSERT_EQUAL_INT(99, hb->compid);   /* unassigned controller */
    TEST_ASSERT_EQUAL_INT(2, hb->magic == MAVLINK_STX ? 2 : 1);
}

static void test_segment_info_sent_after_boot_with_dialect_hash(void)
{
    fake_reset();
    fake_time_set_us(1000);
    boot();
    run_ms(10);
    const mavlink_message_t *info = last_of(MAVLINK_MSG_ID_TDCR_SEGMENT_INFO);
    TEST_ASSERT_NOT_NULL(info);
    TEST_ASSERT_EQUAL_HEX32(TDCR_DIALECT_HASH, mavlink_msg_tdcr_segment_info_get_dialect_hash(info));
    char board[17] = {0};
    mavlink_msg_tdcr_segment_info_get_board(info, board);
    TEST_ASSERT_EQUAL_STRING("native", board);
    TEST_ASSERT_EQUAL_INT(3, mavlink_msg_tdcr_segment_info_get_actuator_count(info));
    TEST_ASSERT_FLOAT_WITHIN(1e-6f, 0.0057f, mavlink_msg_tdcr_segment_info_get_speed_max(info));
}

static void test_garbled_bytes_before_a_valid_frame_are_skipped(void)
{
    uint8_t junk[300];
    for (int i = 0; i < 300; i++) {
        junk[i] = (uint8_t)(i * 113 + 7);
    }
    for (int i = 0; i < 300; i++) {
        bool start = junk[i] == MAVLINK_STX || junk[i] == MAVLINK_STX_MAVLINK1;
        junk[i] = start ? 0 : junk[i];   /* no other false starts: each could swallow 263 bytes */
    }
    junk[10] = MAVLINK_STX;   /* a false start in the noise: a short frame with a bad CRC */
    junk[11] = 5;
    fake_serial_inject(junk, sizeof junk);
    mavlink_message_t msg;
    mavlink_msg_param_request_read_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, 1, 0,
                                             name16("WDG_TIMEOUT_MS"), -1);
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint16_t len = mavlink_msg_to_send_buffer(frame, &msg);
    /* Send it twice: the first copy may be swallowed by a false frame in the noise. */
    fake_serial_inject(frame, len);
    fake_serial_inject(frame, len);
    clear_received();
    run_ms(5);
    const mavlink_message_t *pv = last_of(MAVLINK_MSG_ID_PARAM_VALUE);
    TEST_ASSERT_NOT_NULL(pv);
    TEST_ASSERT_EQUAL_FLOAT(200.0f, mavlink_msg_param_value_get_param_value(pv));
}

static void test_param_list_streams_every_parameter_once(void)
{
    mavlink_message_t msg;
    mavlink_msg_param_request_list_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, 1, 0);
    clear_received();
    send_msg(&msg);
    run_ms(PARAM_COUNT + 20);
    TEST_ASSERT_EQUAL_INT(PARAM_COUNT, count_of(MAVLINK_MSG_ID_PARAM_VALUE));
    bool seen[PARAM_COUNT] = {0};
    for (int i = 0; i < received_count; i++) {
        if (received[i].msgid == MAVLINK_MSG_ID_PARAM_VALUE) {
            uint16_t idx = mavlink_msg_param_value_get_param_index(&received[i]);
            TEST_ASSERT_EQUAL_UINT16(PARAM_COUNT, mavlink_msg_param_value_get_param_count(&received[i]));
            TEST_ASSERT_FALSE(seen[idx]);
            seen[idx] = true;
        }
    }
}

static void test_param_read_by_index(void)
{
    mavlink_message_t msg;
    mavlink_msg_param_request_read_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, 1, 0,
                                             name16(""), P_SPEED_MAX);
    clear_received();
    send_msg(&msg);
    run_ms(3);
    const mavlink_message_t *pv = last_of(MAVLINK_MSG_ID_PARAM_VALUE);
    TEST_ASSERT_NOT_NULL(pv);
    char id[17] = {0};
    mavlink_msg_param_value_get_param_id(pv, id);
    TEST_ASSERT_EQUAL_STRING("SPEED_MAX", id);
    TEST_ASSERT_EQUAL_INT(MAV_PARAM_TYPE_REAL32, mavlink_msg_param_value_get_param_type(pv));
}

static void test_param_set_is_always_answered_and_out_of_range_rejected(void)
{
    set_param("PID_KP", 0.8f);
    const mavlink_message_t *pv = last_of(MAVLINK_MSG_ID_PARAM_VALUE);
    TEST_ASSERT_NOT_NULL(pv);
    TEST_ASSERT_EQUAL_FLOAT(0.8f, mavlink_msg_param_value_get_param_value(pv));
    set_param("ACT_COUNT", 4.0f);
    pv = last_of(MAVLINK_MSG_ID_PARAM_VALUE);
    TEST_ASSERT_NOT_NULL(pv);
    TEST_ASSERT_EQUAL_FLOAT(3.0f, mavlink_msg_param_value_get_param_value(pv));
    TEST_ASSERT_EQUAL_INT(MAV_PARAM_TYPE_INT32, mavlink_msg_param_value_get_param_type(pv));
    TEST_ASSERT_TRUE(statustext_contains("ACT_COUNT"));
    set_param("PID_KP", NAN);
    pv = last_of(MAVLINK_MSG_ID_PARAM_VALUE);
    TEST_ASSERT_EQUAL_FLOAT(0.8f, mavlink_msg_param_value_get_param_value(pv));
    set_param("NO_SUCH", 1.0f);
    TEST_ASSERT_EQUAL_INT(0, count_of(MAVLINK_MSG_ID_PARAM_VALUE));
    TEST_ASSERT_TRUE(statustext_contains("no parameter"));
}

static void test_commands_are_acked_with_the_right_result(void)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_UNSUPPORTED, command(12345, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_TRUE(statustext_contains("not assigned"));
    set_param("SEG_INDEX", 0);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_TRUE(statustext_contains("not homed"));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    run_ms(1000);
    /* Armed, waiting for a first setpoint: still armed within ARM_IDLE_MS ... */
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, app_instance()->control.controller.state);
    set_param("ARM_IDLE_MS", 500);
    run_ms(1000);
    /* ... and without setpoints past it the watchdog holds, then disarms. */
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, app_instance()->control.controller.state);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_CLEAR_FAULTS, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_UNSUPPORTED, command(MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 2, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_TEMPORARILY_REJECTED, command(MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_TEMPORARILY_REJECTED, command(MAV_CMD_PREFLIGHT_STORAGE, 1, 0));
    TEST_ASSERT_EQUAL_UINT32(0, fake_reboots());
}

static void test_estop_zeroes_outputs_before_the_ack_and_blocks_commands(void)
{
    set_param("SEG_INDEX", 0);
    command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT);
    command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_ESTOP, 0, 0));
    for (int i = 0; i < 3; i++) {
        TEST_ASSERT_EQUAL_INT(0, fake_pwm((uint8_t)i));
    }
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, app_instance()->control.controller.state);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_TEMPORARILY_REJECTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_AUTOPILOT_VERSION, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_CLEAR_FAULTS, 0, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, app_instance()->control.controller.state);
}

static void test_timesync_request_is_answered_with_controller_time(void)
{
    mavlink_message_t msg;
    mavlink_msg_timesync_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, 0, 123456789);
    clear_received();
    send_msg(&msg);
    run_ms(2);
    const mavlink_message_t *ts = last_of(MAVLINK_MSG_ID_TIMESYNC);
    TEST_ASSERT_NOT_NULL(ts);
    TEST_ASSERT_EQUAL_INT64(123456789, mavlink_msg_timesync_get_ts1(ts));
    int64_t tc1 = mavlink_msg_timesync_get_tc1(ts);
    TEST_ASSERT_TRUE(tc1 > 0 && tc1 <= (int64_t)fake_time_us() * 1000);
    /* Someone else's answer (tc1 != 0) is not answered again. */
    mavlink_msg_timesync_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, 5, 6);
    clear_received();
    send_msg(&msg);
    run_ms(2);
    TEST_ASSERT_EQUAL_INT(0, count_of(MAVLINK_MSG_ID_TIMESYNC));
}

static void test_message_interval_sets_telemetry_rate_and_can_turn_it_off(void)
{
    clear_received();
    run_ms(1000);
    int at_default = count_of(MAVLINK_MSG_ID_TDCR_CABLE_STATE);
    TEST_ASSERT_INT_WITHIN(2, 20, at_default);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED,
                          command(MAV_CMD_SET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_TDCR_CABLE_STATE, 10000));
    clear_received();
    run_ms(1000);
    TEST_ASSERT_INT_WITHIN(3, 100, count_of(MAVLINK_MSG_ID_TDCR_CABLE_STATE));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED,
                          command(MAV_CMD_SET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_TDCR_CABLE_STATE, -1));
    clear_received();
    run_ms(500);
    TEST_ASSERT_EQUAL_INT(0, count_of(MAVLINK_MSG_ID_TDCR_CABLE_STATE));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED,
                          command(MAV_CMD_SET_MESSAGE_INTERVAL, MAVLINK_MSG_ID_TDCR_CABLE_STATE, 10));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_UNSUPPORTED, command(MAV_CMD_SET_MESSAGE_INTERVAL, 9999, 1000));
}

static void test_controller_status_reports_loop_timing(void)
{
    clear_received();
    run_ms(1100);
    const mavlink_message_t *st = last_of(MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS);
    TEST_ASSERT_NOT_NULL(st);
    TEST_ASSERT_EQUAL_UINT16(1000, mavlink_msg_tdcr_controller_status_get_loop_period(st));
    TEST_ASSERT_TRUE(mavlink_msg_tdcr_controller_status_get_tick(st) >= 1000);
    TEST_ASSERT_EQUAL_INT(TDCR_RESET_CAUSE_POWER_ON, mavlink_msg_tdcr_controller_status_get_reset_cause(st));
}

static void test_unassigned_six_actuator_board_claims_no_segment(void)
{
    set_param("ACT_COUNT", 6);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0));
    clear_received();
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1, 0));
    run_ms(400);   /* the reboot, then the boot-time SEGMENT_INFO of both segments */
    TEST_ASSERT_EQUAL_INT(2, app_instance()->control.controller.segment_count);
    int infos = 0, states = 0;
    for (int i = 0; i < received_count; i++) {
        if (received[i].msgid == MAVLINK_MSG_ID_TDCR_SEGMENT_INFO) {
            TEST_ASSERT_EQUAL_INT(255, mavlink_msg_tdcr_segment_info_get_segment(&received[i]));
            infos++;
        } else if (received[i].msgid == MAVLINK_MSG_ID_TDCR_CABLE_STATE) {
            TEST_ASSERT_EQUAL_INT(255, mavlink_msg_tdcr_cable_state_get_segment(&received[i]));
            states++;
        }
    }
    TEST_ASSERT_TRUE(infos >= 2);   /* one per segment after the reboot */
    TEST_ASSERT_TRUE(states > 0);
}

static void test_save_reboot_restores_parameters_and_actuator_count(void)
{
    set_param("ACT_COUNT", 6);
    set_param("SEG_INDEX", 2);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1, 0));
    run_ms(200);
    TEST_ASSERT_EQUAL_UINT32(1, fake_reboots());
    TEST_ASSERT_EQUAL_INT(6, app_instance()->control.controller.settings.actuator_count);
    TEST_ASSERT_EQUAL_INT(2, app_instance()->control.controller.segment_count);
    clear_received();
    run_ms(200);
    int segments_seen[256] = {0};
    for (int i = 0; i < received_count; i++) {
        if (received[i].msgid == MAVLINK_MSG_ID_TDCR_CABLE_STATE) {
            segments_seen[mavlink_msg_tdcr_cable_state_get_segment(&received[i])]++;
        }
    }
    TEST_ASSERT_TRUE(segments_seen[2] > 0 && segments_seen[3] > 0);
}

static void test_storage_reset_keeps_identity_but_restores_defaults(void)
{
    set_param("SEG_INDEX", 1);
    set_param("PID_KP", 2.0f);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_RESET_FACTORY_DEFAULT, 0));
    TEST_ASSERT_EQUAL_FLOAT(0.5f, params_get(P_PID_KP));
    TEST_ASSERT_EQUAL_INT(1, params_get_int(P_SEG_INDEX));
}

static void test_corrupt_store_boots_with_defaults_fault_and_message(void)
{
    set_param("PID_KP", 2.0f);
    command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0);
    fake_flash_page(0)[40] ^= 0xFF;
    fake_flash_page(1)[4] = 0x12;   /* never valid: page 1 was not written, now not blank */
    boot();
    run_ms(1100);
    TEST_ASSERT_EQUAL_FLOAT(0.5f, params_get(P_PID_KP));
    const mavlink_message_t *st = last_of(MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS);
    TEST_ASSERT_NOT_NULL(st);
    TEST_ASSERT_BITS_HIGH(TDCR_FAULT_PARAM_STORE_CORRUPT, mavlink_msg_tdcr_controller_status_get_fault_flags(st));
    TEST_ASSERT_TRUE(statustext_contains("param store corrupt"));
}

static void test_failed_save_is_reported(void)
{
    fake_flash_fail_program(true);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_FAILED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0));
    TEST_ASSERT_BITS_HIGH(FAULT_PARAM_STORE_WRITE, app_instance()->control.controller.faults);
}

static void send_setpoint(float length_m, uint64_t at, uint8_t flags)
{
    mavlink_message_t msg;
    float len[3] = {length_m, 0.220f, 0.220f};
    float vel[3] = {0, 0, 0};
    mavlink_msg_tdcr_cable_setpoint_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, at, 1,
                                              len, vel, 1, 25, 0, flags);
    send_msg(&msg);
}

static void test_setpoints_over_the_link_move_and_nan_stops(void)
{
    encoder_follows = true;
    follow_counts = 0.0;
    set_param("SEG_INDEX", 0);
    set_param("CTRL_INDEX", 0);
    command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0);
    command(MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1, 0);
    run_ms(200);
    TEST_ASSERT_EQUAL_INT(25, app_instance()->transport.compid);
    command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    for (int k = 1; k <= 20; k++) {
        send_setpoint(0.220f + 0.0001f * (float)k, app_instance()->control.now_us + 100000, 0);
        run_ms(20);
    }
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, app_instance()->control.controller.state);
    TEST_ASSERT_FLOAT_WITHIN(0.3f, 76.5f, app_instance()->control.controller.target_mm[0]);
    TEST_ASSERT_TRUE(fake_pwm(0) > 0);   /* still driving outward, toward the last point */
    send_setpoint(NAN, app_instance()->control.now_us + 100000, 0);
    run_ms(2);
    TEST_ASSERT_EQUAL_INT(CTRL_FAULT, app_instance()->control.controller.state);
    TEST_ASSERT_EQUAL_INT(0, fake_pwm(0));
    TEST_ASSERT_TRUE(statustext_contains("rejected"));
    encoder_follows = false;
}

static void test_slow_serial_port_still_delivers_whole_frames(void)
{
    fake_serial_set_write_limit(7);
    mavlink_message_t msg;
    mavlink_msg_param_request_list_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, 1, 0);
    clear_received();
    send_msg(&msg);
    run_ms(3000);
    TEST_ASSERT_EQUAL_INT(PARAM_COUNT, count_of(MAVLINK_MSG_ID_PARAM_VALUE));
    TEST_ASSERT_TRUE(count_of(MAVLINK_MSG_ID_HEARTBEAT) >= 2);
}

static void test_messages_for_another_component_are_ignored(void)
{
    mavlink_message_t msg;
    mavlink_msg_command_long_pack_chan(HOST_SYS, HOST_COMP, MAVLINK_COMM_0, &msg, 1, 42,
                                       MAV_CMD_TDCR_ESTOP, 0, 0, 0, 0, 0, 0, 0, 0);
    clear_received();
    send_msg(&msg);
    run_ms(3);
    TEST_ASSERT_EQUAL_INT(0, count_of(MAVLINK_MSG_ID_COMMAND_ACK));
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, app_instance()->control.controller.state);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_heartbeat_at_1_hz_with_state_in_custom_mode);
    RUN_TEST(test_segment_info_sent_after_boot_with_dialect_hash);
    RUN_TEST(test_garbled_bytes_before_a_valid_frame_are_skipped);
    RUN_TEST(test_param_list_streams_every_parameter_once);
    RUN_TEST(test_param_read_by_index);
    RUN_TEST(test_param_set_is_always_answered_and_out_of_range_rejected);
    RUN_TEST(test_commands_are_acked_with_the_right_result);
    RUN_TEST(test_estop_zeroes_outputs_before_the_ack_and_blocks_commands);
    RUN_TEST(test_timesync_request_is_answered_with_controller_time);
    RUN_TEST(test_message_interval_sets_telemetry_rate_and_can_turn_it_off);
    RUN_TEST(test_controller_status_reports_loop_timing);
    RUN_TEST(test_save_reboot_restores_parameters_and_actuator_count);
    RUN_TEST(test_unassigned_six_actuator_board_claims_no_segment);
    RUN_TEST(test_storage_reset_keeps_identity_but_restores_defaults);
    RUN_TEST(test_corrupt_store_boots_with_defaults_fault_and_message);
    RUN_TEST(test_failed_save_is_reported);
    RUN_TEST(test_setpoints_over_the_link_move_and_nan_stops);
    RUN_TEST(test_slow_serial_port_still_delivers_whole_frames);
    RUN_TEST(test_messages_for_another_component_are_ignored);
    return UNITY_END();
}
