/* Unity suite for MAVLink 2 signing: SHA-256 against FIPS 180-4, a frame signed by pymavlink, and
 * the whole app on the fake board: key install, unsigned and replayed frames refused, the e-stop
 * still obeyed, the key and its timestamp across reboots, parameter resets and factory wipes. */
#include <math.h>
#include <stdint.h>
#include <stdio.h>
#include <string.h>
#include <unity.h>

#include "core/app.h"
#include "core/key_store.h"
#include "core/sha256.h"
#include "core/signing.h"
#include "ports/native/hal_native.h"
#include "ports/sim/plant.h"
#include "tdcr_dialect.h"

#define HOST_SYS 255
#define HOST_A 190
#define CONTROLLER_COMP 25
#define MAX_RX 2048
/* A host clock: 2025-06-01 in 10 us units since 2015-01-01 (what pymavlink sends). */
#define HOST_T0 ((uint64_t)(3804u * 86400u) * 100000u)

static mavlink_message_t received[MAX_RX];
static int received_count;
static mavlink_status_t host_rx_status;
static mavlink_message_t host_rx_work;
static plant_t plant;

/* The host's side: its own status (so its frames are signed with its key and timestamps, not
 * the controller's channel) and signing state. */
static mavlink_status_t host_tx;
static mavlink_signing_t host_signing;

static const uint8_t KEY[32] = {0x10, 0x21, 0x32, 0x43, 0x54, 0x65, 0x76, 0x87, 0x98, 0xa9, 0xba,
                                0xcb, 0xdc, 0xed, 0xfe, 0x0f, 1,    2,    3,    4,    5,    6,
                                7,    8,    9,    10,   11,   12,   13,   14,   15,   16};
static const uint8_t OTHER_KEY[32] = {0xEE};

static void host_signs(bool on, const uint8_t key[32], uint64_t timestamp)
{
    memset(&host_tx, 0, sizeof host_tx);
    memset(&host_signing, 0, sizeof host_signing);
    if (on) {
        memcpy(host_signing.secret_key, key, 32);
        host_signing.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
        host_signing.timestamp = timestamp;
        host_tx.signing = &host_signing;
    }
}

static void plant_to_encoders(void)
{
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        fake_encoder_set(ch, plant_encoder_count(&plant, ch));
    }
}

static void run_ms(int ms)
{
    for (int i = 0; i < ms; i++) {
        for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
            plant_set_duty(&plant, ch, fake_pwm(ch));
        }
        plant_step(&plant, 0.001);
        plant_to_encoders();
        fake_time_advance_us(1000);
        app_poll();
        uint8_t buf[512];
        size_t n;
        while ((n = fake_serial_take(buf, sizeof buf)) > 0) {
            for (size_t k = 0; k < n; k++) {
                mavlink_message_t out;
                mavlink_status_t st;
                if (mavlink_frame_char_buffer(&host_rx_work, &host_rx_status, buf[k], &out, &st) ==
                        MAVLINK_FRAMING_OK &&
                    received_count < MAX_RX) {
                    received[received_count++] = out;
                }
            }
        }
    }
}

static void clear_received(void) { received_count = 0; }

static const mavlink_message_t *last_of(uint32_t msgid)
{
    for (int i = received_count - 1; i >= 0; i--) {
        if (received[i].msgid == msgid) {
            return &received[i];
        }
    }
    return NULL;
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

static const char *name16(const char *name)
{
    static char padded[16];
    memset(padded, 0, sizeof padded);
    memcpy(padded, name, strlen(name) < 16 ? strlen(name) : 16);
    return padded;
}

/* Serialize a packed frame and deliver it; the bytes are kept in *wire (for replays). */
typedef struct {
    uint8_t bytes[MAVLINK_MAX_PACKET_LEN];
    uint16_t len;
} wire_t;

static void deliver(const wire_t *w)
{
    fake_serial_inject(w->bytes, w->len);
    run_ms(3);
}

static wire_t wire_of(const mavlink_message_t *msg)
{
    wire_t w;
    w.len = mavlink_msg_to_send_buffer(w.bytes, msg);
    return w;
}

static wire_t command_wire(uint8_t comp, uint16_t cmd, float p1, float p2)
{
    mavlink_message_t msg;
    mavlink_msg_command_long_pack_status(HOST_SYS, comp, &host_tx, &msg, 1, 0, cmd, 0, p1, p2, 0,
                                         0, 0, 0, 0);
    return wire_of(&msg);
}

/* A command's ACK result (-1 without an ACK). */
static int command_from(uint8_t comp, uint16_t cmd, float p1, float p2)
{
    wire_t w = command_wire(comp, cmd, p1, p2);
    clear_received();
    deliver(&w);
    const mavlink_message_t *ack = last_of(MAVLINK_MSG_ID_COMMAND_ACK);
    if (ack == NULL || mavlink_msg_command_ack_get_command(ack) != cmd) {
        return -1;
    }
    return mavlink_msg_command_ack_get_result(ack);
}

static int command(uint16_t cmd, float p1, float p2)
{
    return command_from(HOST_A, cmd, p1, p2);
}

static wire_t param_set_wire(uint8_t comp, const char *name, float value)
{
    mavlink_message_t msg;
    mavlink_msg_param_set_pack_status(HOST_SYS, comp, &host_tx, &msg, 1, 0, name16(name), value,
                                      MAV_PARAM_TYPE_REAL32);
    return wire_of(&msg);
}

/* The value the PARAM_VALUE answer names (NAN without one). */
static float answer_to(const wire_t *w)
{
    clear_received();
    deliver(w);
    const mavlink_message_t *pv = last_of(MAVLINK_MSG_ID_PARAM_VALUE);
    return pv == NULL ? (float)NAN : mavlink_msg_param_value_get_param_value(pv);
}

static float set_param_from(uint8_t comp, const char *name, float value)
{
    wire_t w = param_set_wire(comp, name, value);
    return answer_to(&w);
}

static float set_param(const char *name, float value)
{
    return set_param_from(HOST_A, name, value);
}

static void send_setup_signing(const uint8_t key[32], uint64_t initial_timestamp)
{
    mavlink_message_t msg;
    mavlink_msg_setup_signing_pack_status(HOST_SYS, HOST_A, &host_tx, &msg, 1, CONTROLLER_COMP,
                                          key, initial_timestamp);
    wire_t w = wire_of(&msg);
    clear_received();
    deliver(&w);
}

static mavlink_tdcr_controller_status_t status_now(void)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED,
                          command(MAV_CMD_REQUEST_MESSAGE, MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS, 0));
    const mavlink_message_t *st = last_of(MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS);
    TEST_ASSERT_NOT_NULL(st);
    mavlink_tdcr_controller_status_t out;
    mavlink_msg_tdcr_controller_status_decode(st, &out);
    return out;
}

static controller_t *ctl(void) { return &app_instance()->control.controller; }

static void power_cycle(void)
{
    memset(&host_rx_status, 0, sizeof host_rx_status);
    app_init(NULL);   /* the fake flash keeps its pages */
    run_ms(5);
}

/* Provisioned (index 0), then keyed with KEY over the link: the host signs from here on. */
static void boot_keyed(void)
{
    plant_config_t config = plant_default_config();
    plant_init(&plant, &config, 1);
    plant_to_encoders();
    host_signs(false, NULL, 0);
    power_cycle();
    set_param("SEG_INDEX", 0);
    set_param("CTRL_INDEX", 0);
    command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0);
    command(MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN, 1, 0);
    run_ms(200);
    TEST_ASSERT_EQUAL_INT(CONTROLLER_COMP, app_instance()->transport.compid);
    send_setup_signing(KEY, HOST_T0);
    TEST_ASSERT_TRUE(statustext_contains("signing key installed"));
    host_signs(true, KEY, HOST_T0 + 1000);
}

void setUp(void)
{
    fake_reset();
    fake_time_set_us(1000);
    boot_keyed();
}
void tearDown(void) {}

/* ---- SHA-256 ---- */

static void check_digest(const void *data, size_t len, const char *hex)
{
    mavlink_sha256_ctx ctx;
    uint8_t digest[32];
    char got[65];
    mavlink_sha256_init(&ctx);
    mavlink_sha256_update(&ctx, data, (uint32_t)len);
    sha256_final(&ctx, digest);
    for (int i = 0; i < 32; i++) {
        snprintf(&got[2 * i], 3, "%02x", digest[i]);
    }
    TEST_ASSERT_EQUAL_STRING(hex, got);
}

static void test_sha256_matches_the_fips_180_4_examples_and_the_padding_boundaries(void)
{
    /* FIPS 180-4 / NIST CSRC examples: one block, two blocks, the 896-bit message, 10^6 'a'. */
    check_digest("abc", 3, "ba7816bf8f01cfea414140de5dae2223b00361a396177a9cb410ff61f20015ad");
    check_digest("", 0, "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855");
    check_digest("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq", 56,
                 "248d6a61d20638b8e5c026930c3e6039a33ce45964ff2167f6ecedd419db06c1");
    const char *m896 = "abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklmnoijklmnopjklmno"
                       "pqklmnopqrlmnopqrsmnopqrstnopqrstu";
    check_digest(m896, 112, "cf5b16a778af8380036ce59e7b0492370b249b11e8f07a51afac45037afee9d1");
    static uint8_t million[1000000];
    memset(million, 'a', sizeof million);
    check_digest(million, sizeof million,
                 "cdc76e5c9914fb9281a1c7e284d73e67f1809a48a497200e046d39ccc7112cd0");
    /* Where the length field fits the last block or needs another (values: Python's hashlib). */
    uint8_t x[64];
    memset(x, 'x', sizeof x);
    check_digest(x, 55, "d5e285683cd4efc02d021a5c62014694958901005d6f71e89e0989fac77e4072");
    check_digest(x, 56, "04c26261370ee7541549d16dee320c723e3fd14671e66a099afe0a377c16888e");
    check_digest(x, 64, "7ce100971f64e7001e8fe5a51973ecdfe1ced42befe7ee8d5fd6219506b5393c");
}

static void test_sha256_fed_in_pieces_equals_one_update_and_the_48_bit_form_is_its_prefix(void)
{
    const char *m896 = "abcdefghbcdefghicdefghijdefghijkefghijklfghijklmghijklmnhijklmnoijklmnopjklmno"
                       "pqklmnopqrlmnopqrsmnopqrstnopqrstu";
    mavlink_sha256_ctx ctx;
    uint8_t digest[32];
    mavlink_sha256_init(&ctx);
    for (size_t i = 0; i < 112; i += 7) {
        mavlink_sha256_update(&ctx, m896 + i, 7);
    }
    sha256_final(&ctx, digest);
    const uint8_t expect[6] = {0xcf, 0x5b, 0x16, 0xa7, 0x78, 0xaf};
    TEST_ASSERT_EQUAL_HEX8_ARRAY(expect, digest, 6);
    uint8_t first48[6];
    mavlink_sha256_init(&ctx);
    mavlink_sha256_update(&ctx, m896, 112);
    mavlink_sha256_final_48(&ctx, first48);
    TEST_ASSERT_EQUAL_HEX8_ARRAY(expect, first48, 6);
}

/* ---- the signature format ---- */

static void test_a_frame_signed_by_pymavlink_verifies_and_any_changed_byte_does_not(void)
{
    /* pymavlink 2.4: PARAM_SET 255/190 -> 1/25 PID_KP 0.75, key bytes 0..31, link id 7,
     * timestamp 0x0123456789AB. */
    static const uint8_t bytes[48] = {
        0xfd, 0x17, 0x01, 0x00, 0x00, 0xff, 0xbe, 0x17, 0x00, 0x00, 0x00, 0x00,
        0x40, 0x3f, 0x01, 0x19, 0x50, 0x49, 0x44, 0x5f, 0x4b, 0x50, 0x00, 0x00,
        0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x09, 0x3c, 0xa9, 0x07,
        0xab, 0x89, 0x67, 0x45, 0x23, 0x01, 0x0f, 0x43, 0x30, 0x59, 0xf0, 0x17,
    };
    signing_t s;
    memset(&s, 0, sizeof s);
    s.keyed = true;
    for (int i = 0; i < 32; i++) {
        s.mav.secret_key[i] = (uint8_t)i;
    }
    for (int flip = -1; flip < (int)sizeof bytes; flip++) {
        uint8_t copy[sizeof bytes];
        memcpy(copy, bytes, sizeof copy);
        if (flip >= 0) {
            copy[flip] ^= 0x01;
        }
        mavlink_message_t work, msg;
        mavlink_status_t st;
        memset(&st, 0, sizeof st);
        uint8_t r = MAVLINK_FRAMING_INCOMPLETE;
        for (size_t k = 0; k < sizeof bytes; k++) {
            r = mavlink_frame_char_buffer(&work, &st, copy[k], &msg, &(mavlink_status_t){0});
        }
        bool framed = r == MAVLINK_FRAMING_OK;
        bool valid = framed && signing_signature_matches(&s, &msg);
        if (flip < 0) {
            TEST_ASSERT_TRUE_MESSAGE(valid, "pymavlink's signature verifies");
            TEST_ASSERT_EQUAL_UINT8(7, msg.signature[0]);
        } else {
            char why[48];
            snprintf(why, sizeof why, "byte %d changed", flip);
            TEST_ASSERT_FALSE_MESSAGE(valid, why);
        }
    }
}

/* ---- the rules once keyed ---- */

static void test_our_frames_are_signed_with_the_key_once_keyed(void)
{
    clear_received();
    run_ms(1100);   /* a heartbeat at least */
    const mavlink_message_t *hb = last_of(MAVLINK_MSG_ID_HEARTBEAT);
    TEST_ASSERT_NOT_NULL(hb);
    TEST_ASSERT_TRUE(hb->incompat_flags & MAVLINK_IFLAG_SIGNED);
    signing_t host;
    memset(&host, 0, sizeof host);
    host.keyed = true;
    memcpy(host.mav.secret_key, KEY, 32);
    TEST_ASSERT_TRUE(signing_signature_matches(&host, hb));
    memcpy(host.mav.secret_key, OTHER_KEY, 32);
    TEST_ASSERT_FALSE(signing_signature_matches(&host, hb));
    uint64_t t = 0;
    for (int i = 6; i >= 1; i--) {
        t = t << 8 | hb->signature[i];
    }
    TEST_ASSERT_TRUE_MESSAGE(t >= HOST_T0, "our timestamp starts from the installed one");
}

static void test_unsigned_param_set_and_arm_change_nothing_and_are_counted(void)
{
    host_signs(false, NULL, 0);
    TEST_ASSERT_EQUAL_FLOAT(0.5f, set_param("PID_KP", 0.9f));   /* answered with the kept value */
    TEST_ASSERT_TRUE(statustext_contains("unsigned msg 23 from 255/190 refused"));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl()->state);
    send_setup_signing(OTHER_KEY, HOST_T0 + 5000);   /* a stranger's key: refused too */
    TEST_ASSERT_FALSE(statustext_contains("signing key installed"));
    /* Reads need no signature: the status is readable, and says what was refused. */
    host_signs(true, KEY, HOST_T0 + 2000);
    mavlink_tdcr_controller_status_t st = status_now();
    TEST_ASSERT_EQUAL_UINT8(1, st.signing);
    TEST_ASSERT_EQUAL_UINT32(4, st.rx_unsigned_refused);
    TEST_ASSERT_EQUAL_UINT32(0, st.rx_signature_refused);
    TEST_ASSERT_EQUAL_FLOAT(0.5f, set_param("PID_KP", 0.5f));
    /* The key is still ours: a signed write works. */
    TEST_ASSERT_EQUAL_FLOAT(0.7f, set_param("PID_KP", 0.7f));
}

static void test_signed_commands_are_obeyed_and_a_replayed_frame_is_refused(void)
{
    wire_t first = param_set_wire(HOST_A, "PID_KP", 0.8f);
    TEST_ASSERT_EQUAL_FLOAT(0.8f, answer_to(&first));
    TEST_ASSERT_EQUAL_FLOAT(0.6f, set_param("PID_KP", 0.6f));
    TEST_ASSERT_EQUAL_FLOAT(0.6f, answer_to(&first));   /* the recorded frame again: refused */
    TEST_ASSERT_TRUE(statustext_contains("replayed msg 23"));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT));
    run_ms(3000);
    wire_t arm = command_wire(HOST_A, MAV_CMD_COMPONENT_ARM_DISARM, 1, 0);
    clear_received();
    deliver(&arm);
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl()->state);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 0, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl()->state);
    clear_received();
    deliver(&arm);   /* replayed arm */
    TEST_ASSERT_EQUAL_INT(CTRL_DISARMED, ctl()->state);
    const mavlink_message_t *ack = last_of(MAVLINK_MSG_ID_COMMAND_ACK);
    TEST_ASSERT_NOT_NULL(ack);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, mavlink_msg_command_ack_get_result(ack));
    TEST_ASSERT_EQUAL_UINT32(2, status_now().rx_signature_refused);
}

static void test_a_new_stream_is_taken_only_within_a_minute_of_the_newest_timestamp(void)
{
    TEST_ASSERT_EQUAL_FLOAT(0.6f, set_param("PID_KP", 0.6f));   /* newest: about HOST_T0 */
    host_signs(true, KEY, HOST_T0 + 1000 - 6100000u);           /* 61 s behind: refused */
    TEST_ASSERT_EQUAL_FLOAT(0.6f, set_param_from(HOST_A + 1, "PID_KP", 0.9f));
    TEST_ASSERT_TRUE(statustext_contains("timestamp too old"));
    host_signs(true, KEY, HOST_T0 + 1000 - 5900000u);           /* 59 s behind: a new stream */
    TEST_ASSERT_EQUAL_FLOAT(0.9f, set_param_from(HOST_A + 2, "PID_KP", 0.9f));
}

static void test_the_stream_table_forgets_the_oldest_without_opening_its_frames_to_replay(void)
{
    wire_t recorded = param_set_wire(HOST_A, "PID_KP", 0.8f);
    TEST_ASSERT_EQUAL_FLOAT(0.8f, answer_to(&recorded));
    for (int k = 1; k <= SIGNING_STREAMS; k++) {   /* as many new hosts as the table holds */
        TEST_ASSERT_EQUAL_FLOAT(0.5f + 0.01f * (float)k, set_param_from((uint8_t)(HOST_A + k), "PID_KP",
                                                                        0.5f + 0.01f * (float)k));
    }
    float kept = 0.5f + 0.01f * (float)SIGNING_STREAMS;
    TEST_ASSERT_EQUAL_FLOAT(kept, answer_to(&recorded));   /* HOST_A was forgotten, still refused */
    TEST_ASSERT_EQUAL_FLOAT(0.75f, set_param("PID_KP", 0.75f));   /* and HOST_A itself goes on */
}

static void test_an_unsigned_estop_and_one_signed_with_another_key_are_obeyed(void)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT));
    run_ms(3000);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    host_signs(false, NULL, 0);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(77, MAV_CMD_TDCR_ESTOP, 0, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl()->state);
    TEST_ASSERT_EQUAL_INT16(0, fake_pwm(0));
    host_signs(true, KEY, HOST_T0 + 3000);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_CLEAR_FAULTS, 0, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_ARMED, ctl()->state);
    host_signs(true, OTHER_KEY, HOST_T0 + 3000);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command_from(78, MAV_CMD_TDCR_ESTOP, 0, 0));
    TEST_ASSERT_EQUAL_INT(CTRL_ESTOP, ctl()->state);
}

static void test_a_signed_frame_cut_inside_its_signature_does_not_take_the_estop_after_it(void)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_HOME, -1, TDCR_HOME_METHOD_CURRENT));
    run_ms(3000);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    for (uint16_t keep = 1; keep < MAVLINK_SIGNATURE_BLOCK_LEN; keep++) {
        wire_t cut = param_set_wire(HOST_A, "PID_KP", 0.5f);
        cut.len = (uint16_t)(cut.len - MAVLINK_SIGNATURE_BLOCK_LEN + keep);
        wire_t estop = command_wire(HOST_A, MAV_CMD_TDCR_ESTOP, 0, 0);
        fake_serial_inject(cut.bytes, cut.len);
        clear_received();
        deliver(&estop);
        char why[40];
        snprintf(why, sizeof why, "signature cut to %u bytes", (unsigned)keep);
        TEST_ASSERT_EQUAL_INT_MESSAGE(CTRL_ESTOP, ctl()->state, why);
        TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_TDCR_CLEAR_FAULTS, 0, 0));
        TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_COMPONENT_ARM_DISARM, 1, 0));
    }
}

/* ---- persistence ---- */

static void test_after_a_power_cycle_the_key_is_still_required_and_old_frames_stay_refused(void)
{
    wire_t recorded = param_set_wire(HOST_A, "PID_KP", 0.8f);
    TEST_ASSERT_EQUAL_FLOAT(0.8f, answer_to(&recorded));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0));
    fake_time_set_us(1000);   /* the clock restarts with the board */
    power_cycle();
    TEST_ASSERT_EQUAL_FLOAT(0.8f, answer_to(&recorded));   /* no change, no replay */
    TEST_ASSERT_TRUE(statustext_contains("replayed"));
    host_signs(false, NULL, 0);
    TEST_ASSERT_EQUAL_FLOAT(0.8f, set_param("PID_KP", 0.9f));
    host_signs(true, KEY, HOST_T0 + 100000);
    TEST_ASSERT_EQUAL_FLOAT(0.9f, set_param("PID_KP", 0.9f));
}

static void test_parameter_resets_keep_the_key_and_a_wipe_clears_it_only_on_the_local_port(void)
{
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_RESET_FACTORY_DEFAULT, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_RESET_ALL_DEFAULT, 0));
    TEST_ASSERT_TRUE(statustext_contains("signing key kept"));
    power_cycle();
    host_signs(false, NULL, 0);
    TEST_ASSERT_EQUAL_FLOAT(0.5f, set_param("PID_KP", 0.9f));   /* still keyed */
    /* Unsigned, over a network link: refused like any unsigned command. */
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_RESET_ALL_DEFAULT, 0));
    fake_set_link_local(true);   /* over the board's own serial port: the way back */
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_DENIED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_WRITE_PERSISTENT, 0));
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_RESET_ALL_DEFAULT, 0));
    TEST_ASSERT_TRUE(statustext_contains("signing key erased"));
    power_cycle();
    TEST_ASSERT_EQUAL_FLOAT(0.9f, set_param("PID_KP", 0.9f));   /* unsigned taken again */
}

static void test_removing_the_key_with_a_signed_setup_signing_takes_unsigned_frames_again(void)
{
    static const uint8_t zero[32];
    send_setup_signing(zero, 0);
    TEST_ASSERT_TRUE(statustext_contains("signing key removed"));
    host_signs(false, NULL, 0);
    TEST_ASSERT_EQUAL_FLOAT(0.9f, set_param("PID_KP", 0.9f));
    clear_received();
    run_ms(1100);
    const mavlink_message_t *hb = last_of(MAVLINK_MSG_ID_HEARTBEAT);
    TEST_ASSERT_NOT_NULL(hb);
    TEST_ASSERT_FALSE(hb->incompat_flags & MAVLINK_IFLAG_SIGNED);
}

static void test_a_corrupt_key_record_fails_closed_until_a_local_wipe(void)
{
    fake_flash_page(KEY_STORE_PAGE)[20] ^= 0x01;   /* a flipped bit in the stored key */
    power_cycle();
    TEST_ASSERT_TRUE_MESSAGE(isnan(set_param("PID_KP", 0.9f)), "even correctly signed: dropped");
    host_signs(false, NULL, 0);
    TEST_ASSERT_EQUAL_FLOAT(0.5f, set_param("PID_KP", 0.9f));
    fake_set_link_local(true);
    TEST_ASSERT_EQUAL_INT(MAV_RESULT_ACCEPTED, command(MAV_CMD_PREFLIGHT_STORAGE, PARAM_RESET_ALL_DEFAULT, 0));
    TEST_ASSERT_EQUAL_FLOAT(0.9f, set_param("PID_KP", 0.9f));
}

static void test_the_timestamp_log_fills_and_the_page_is_rewritten_with_the_key(void)
{
    key_store_contents_t c = {.keyed = true, .timestamp = HOST_T0};
    memcpy(c.key, KEY, 32);
    uint32_t entries = (2048u - KEY_STORE_LOG_OFFSET) / 8u;
    for (uint32_t i = 0; i < entries + 3u; i++) {
        c.timestamp++;
        TEST_ASSERT_TRUE(key_store_log_timestamp(&c));
    }
    key_store_contents_t back;
    TEST_ASSERT_EQUAL_INT(KEY_STORE_LOADED, key_store_load(&back));
    TEST_ASSERT_TRUE(back.keyed);
    TEST_ASSERT_EQUAL_HEX8_ARRAY(KEY, back.key, 32);
    TEST_ASSERT_EQUAL_UINT64(c.timestamp, back.timestamp);
    /* A torn entry (its second word never written) is skipped, not read as a timestamp. */
    fake_flash_set_program_budget(4);
    c.timestamp += 1000000;
    key_store_log_timestamp(&c);
    fake_flash_set_program_budget(SIZE_MAX);
    TEST_ASSERT_EQUAL_INT(KEY_STORE_LOADED, key_store_load(&back));
    TEST_ASSERT_EQUAL_UINT64(c.timestamp - 1000000, back.timestamp);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_sha256_matches_the_fips_180_4_examples_and_the_padding_boundaries);
    RUN_TEST(test_sha256_fed_in_pieces_equals_one_update_and_the_48_bit_form_is_its_prefix);
    RUN_TEST(test_a_frame_signed_by_pymavlink_verifies_and_any_changed_byte_does_not);
    RUN_TEST(test_our_frames_are_signed_with_the_key_once_keyed);
    RUN_TEST(test_unsigned_param_set_and_arm_change_nothing_and_are_counted);
    RUN_TEST(test_signed_commands_are_obeyed_and_a_replayed_frame_is_refused);
    RUN_TEST(test_a_new_stream_is_taken_only_within_a_minute_of_the_newest_timestamp);
    RUN_TEST(test_the_stream_table_forgets_the_oldest_without_opening_its_frames_to_replay);
    RUN_TEST(test_an_unsigned_estop_and_one_signed_with_another_key_are_obeyed);
    RUN_TEST(test_a_signed_frame_cut_inside_its_signature_does_not_take_the_estop_after_it);
    RUN_TEST(test_after_a_power_cycle_the_key_is_still_required_and_old_frames_stay_refused);
    RUN_TEST(test_parameter_resets_keep_the_key_and_a_wipe_clears_it_only_on_the_local_port);
    RUN_TEST(test_removing_the_key_with_a_signed_setup_signing_takes_unsigned_frames_again);
    RUN_TEST(test_a_corrupt_key_record_fails_closed_until_a_local_wipe);
    RUN_TEST(test_the_timestamp_log_fills_and_the_page_is_rewritten_with_the_key);
    return UNITY_END();
}
