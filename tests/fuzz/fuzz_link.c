/* libFuzzer harness: random bytes, well-framed, signed and cut-short MAVLink messages into the
 * firmware's link parser and dispatcher on the native fake board, then an e-stop that must be
 * obeyed. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "core/app.h"
#include "ports/native/hal_native.h"

/*
 * Input grammar, one operation after another (tests/fuzz/seeds.py writes a corpus in it):
 *   op 0x00-0x3F  raw bytes: the next op + 1 bytes, as line noise
 *   op 0x40-0x7F  a signed message (MAVLink 2 signing, docs/signing.md): id signed_ids[op %
 *                 count], then a byte s, then the payload as below; s picks how it is signed:
 *                 s & 0x40 with a wrong key, s & 0x20 the previous signed frame again (a replay),
 *                 else with the controller's key at the next timestamp. SETUP_SIGNING instead
 *                 installs its secret_key field (payload bytes 10-41; all zero: removes the key),
 *                 sent unsigned when s & 0x02 or the controller has no key, else signed with it.
 *   op 0x80-0xBF  a well-framed unsigned message the link handles (id chosen by op), payload =
 *                 the next up to 64 bytes (its first byte also picks the host; a COMMAND_LONG's
 *                 command is picked by its param7's first byte, payload byte 24, a parameter no
 *                 command here uses, so that commands with exact float arguments are reached)
 *   op 0xC0-0xFF  a message of any id of the dialect cut short: sel_lo sel_hi cut, then up to
 *                 64 payload bytes; the id is entry sel % count, the frame loses 1 + cut %
 *                 (length - 1) bytes at its end (cut 0-10: the 1-11 bytes a USART overrun costs)
 * Each operation is followed by (op & 7) + 1 ms of polling. The controller boots provisioned
 * (SEG_INDEX 0, CTRL_INDEX 0), so homing and arming are reachable.
 *
 * Properties checked on every input:
 *  - no output is driven and the driver-enable line is off outside HOMING/ARMED;
 *  - once the controller has a key, only a correctly signed fresh frame starts HOMING or ARMED:
 *    no unsigned, wrongly signed, replayed or cut frame, and no line noise;
 *  - after the input, an e-stop from a host that never commanded is acted on at once (its ACK
 *    ACCEPTED, outputs off). The one exception MAVLink's framing allows: the bytes the receiver
 *    still holds, completed by the e-stop's, pass a 16-bit CRC by chance (about 1 in 65536,
 *    checked here by brute force); then its retry, which every host sends, must be obeyed.
 *    A controller hung by the test-only MAV_CMD_TDCR_TEST_HANG is left to its watchdog.
 */

/* Messages the link handles: framed with a valid CRC so the fuzzer reaches the dispatcher,
 * not only the parser (random bytes almost never carry a valid CRC). */
static const uint32_t handled_ids[] = {
    MAVLINK_MSG_ID_HEARTBEAT,          MAVLINK_MSG_ID_PARAM_REQUEST_LIST,
    MAVLINK_MSG_ID_PARAM_REQUEST_READ, MAVLINK_MSG_ID_PARAM_SET,
    MAVLINK_MSG_ID_COMMAND_LONG,       MAVLINK_MSG_ID_COMMAND_INT,
    MAVLINK_MSG_ID_TIMESYNC,           MAVLINK_MSG_ID_TDCR_CABLE_SETPOINT,
};
static const uint16_t commands[] = {
    MAV_CMD_COMPONENT_ARM_DISARM, MAV_CMD_TDCR_HOME,          MAV_CMD_TDCR_CLEAR_FAULTS,
    MAV_CMD_TDCR_ESTOP,           MAV_CMD_PREFLIGHT_STORAGE,  MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN,
    MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE,    MAV_CMD_TDCR_TEST_HANG,
    MAV_CMD_TDCR_RELEASE,
};
static const mavlink_msg_entry_t entries[] = MAVLINK_MESSAGE_CRCS;
#define COUNT(a) (sizeof(a) / sizeof((a)[0]))

static const uint32_t signed_ids[] = {
    MAVLINK_MSG_ID_COMMAND_LONG,       MAVLINK_MSG_ID_TDCR_CABLE_SETPOINT,
    MAVLINK_MSG_ID_PARAM_SET,          MAVLINK_MSG_ID_SETUP_SIGNING,
    MAVLINK_MSG_ID_COMMAND_INT,        MAVLINK_MSG_ID_PARAM_REQUEST_READ,
    MAVLINK_MSG_ID_HEARTBEAT,
};

#define HOST_SYS 255
#define ESTOP_HOST 77   /* a component id no fuzzed message uses: never the commander */

/* The hosts' own channel states: never the controller's (MAVLINK_COMM_0 is its, and signs with
 * its key once it has one). */
static mavlink_status_t unsigned_host;
static mavlink_status_t signed_host;
static mavlink_signing_t host_signing;
static uint8_t last_signed[MAVLINK_MAX_PACKET_LEN];
static uint16_t last_signed_len;

static void frame_with(mavlink_status_t *host_status, uint32_t msgid, const uint8_t *payload,
                       size_t len, uint8_t selector, uint8_t *frame, uint16_t *frame_len)
{
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(msgid);
    mavlink_message_t msg;
    memset(&msg, 0, sizeof msg);
    len = len < entry->max_msg_len ? len : entry->max_msg_len;
    memcpy(_MAV_PAYLOAD_NON_CONST(&msg), payload, len);
    msg.msgid = msgid;
    if (msgid == MAVLINK_MSG_ID_COMMAND_LONG && entry->max_msg_len >= 30) {
        uint8_t pick = len > 24 ? payload[24] : selector;
        uint16_t cmd = commands[pick % COUNT(commands)];
        memcpy(_MAV_PAYLOAD_NON_CONST(&msg) + 28, &cmd, 2);   /* command field offset */
        _MAV_PAYLOAD_NON_CONST(&msg)[30] = 1;                  /* target_system         */
    }
    if (msgid == MAVLINK_MSG_ID_SETUP_SIGNING && entry->max_msg_len >= 10) {
        _MAV_PAYLOAD_NON_CONST(&msg)[8] = 1;                   /* target_system         */
        _MAV_PAYLOAD_NON_CONST(&msg)[9] = 0;                   /* target_component: any */
    }
    uint8_t host = (selector & 0x80) ? 191 : 190;              /* two hosts: the commander rule */
    mavlink_finalize_message_buffer(&msg, HOST_SYS, host, host_status, entry->min_msg_len,
                                    entry->max_msg_len, entry->crc_extra);
    *frame_len = mavlink_msg_to_send_buffer(frame, &msg);
}

static void frame_message(uint32_t msgid, const uint8_t *payload, size_t len, uint8_t selector,
                          uint8_t *frame, uint16_t *frame_len)
{
    frame_with(&unsigned_host, msgid, payload, len, selector, frame, frame_len);
}

/* A signed op (see the grammar); true when the controller must refuse the frame for its
 * signature (a wrong key, or unsigned to a keyed controller). A replay is left unjudged: the
 * frame it repeats may never have arrived whole (cut by the bytes before it). */
static bool frame_signed(uint8_t op, uint8_t s, const uint8_t *payload, size_t len, uint8_t *frame,
                         uint16_t *frame_len)
{
    const signing_t *keys = &app_instance()->signing;
    uint32_t msgid = signed_ids[op % COUNT(signed_ids)];
    if (msgid == MAVLINK_MSG_ID_SETUP_SIGNING && ((s & 0x02) || !keys->keyed)) {
        frame_message(msgid, payload, len, s, frame, frame_len);
        return keys->keyed;
    }
    if ((s & 0x20) && last_signed_len > 0) {
        memcpy(frame, last_signed, last_signed_len);
        *frame_len = last_signed_len;
        return false;
    }
    memcpy(host_signing.secret_key, keys->mav.secret_key, sizeof host_signing.secret_key);
    if (s & 0x40) {
        host_signing.secret_key[s & 31] ^= (uint8_t)(1u + (s >> 1));
    }
    host_signing.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
    signed_host.signing = &host_signing;
    frame_with(&signed_host, msgid, payload, len, s, frame, frame_len);
    memcpy(last_signed, frame, *frame_len);
    last_signed_len = *frame_len;
    return keys->keyed && (s & 0x40) != 0;
}

static bool active(void)
{
    return controller_outputs_active(&app_instance()->control.controller);
}

static void drain_output(void)
{
    uint8_t sink[512];
    while (fake_serial_take(sink, sizeof sink) > 0) {
    }
}

static void check_outputs_safe(void)
{
    const controller_t *c = &app_instance()->control.controller;
    if (!controller_outputs_active(c)) {
        for (uint8_t i = 0; i < HAL_MAX_CHANNELS; i++) {
            if (fake_pwm(i) != 0) {
                __builtin_trap();
            }
        }
        if (fake_driver_enabled()) {
            __builtin_trap();
        }
    }
}

/* Whether the controller's output since the last drain holds COMMAND_ACK(ESTOP, ACCEPTED). */
static bool estop_acknowledged(void)
{
    mavlink_status_t status;
    mavlink_message_t work, msg;
    memset(&status, 0, sizeof status);
    uint8_t buf[512];
    size_t n;
    bool acked = false;
    while ((n = fake_serial_take(buf, sizeof buf)) > 0) {
        for (size_t k = 0; k < n; k++) {
            mavlink_status_t st;
            if (mavlink_frame_char_buffer(&work, &status, buf[k], &msg, &st) == MAVLINK_FRAMING_OK &&
                msg.msgid == MAVLINK_MSG_ID_COMMAND_ACK &&
                mavlink_msg_command_ack_get_command(&msg) == MAV_CMD_TDCR_ESTOP &&
                mavlink_msg_command_ack_get_result(&msg) == MAV_RESULT_ACCEPTED &&
                mavlink_msg_command_ack_get_target_component(&msg) == ESTOP_HOST) {
                acked = true;
            }
        }
    }
    return acked;
}

/* Brute force, independent of the receiver: does a frame starting in bytes[0, held) pass its
 * CRC with bytes that reach beyond held (into the e-stop)? */
static bool held_bytes_complete_by_crc_coincidence(const uint8_t *bytes, size_t held, size_t len)
{
    for (size_t s = 0; s < held; s++) {
        if (bytes[s] != MAVLINK_STX) {
            continue;
        }
        mavlink_message_t msg;
        mavlink_status_t st;
        memset(&st, 0, sizeof st);
        for (size_t k = s; k < len; k++) {
            if (mavlink_frame_char_buffer(&msg, &st, bytes[k], NULL, NULL) == MAVLINK_FRAMING_OK) {
                if (k >= held) {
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

static void send_estop_and_check(void)
{
    node_t *app = app_instance();
    if (app->hung) {
        return;   /* test-only hang: the hardware watchdog's job */
    }
    drain_output();
    mavlink_message_t msg;   /* unsigned: obeyed with or without a key */
    mavlink_msg_command_long_pack_status(HOST_SYS, ESTOP_HOST, &unsigned_host, &msg, 0, 0,
                                         MAV_CMD_TDCR_ESTOP, 0, 0, 0, 0, 0, 0, 0, 0);
    uint8_t stream[2 * MAVLINK_MAX_PACKET_LEN + 1];
    size_t held = app->transport.rx.len;
    memcpy(stream, app->transport.rx.buf, held);
    uint16_t estop_len = mavlink_msg_to_send_buffer(stream + held, &msg);
    fake_serial_inject(stream + held, estop_len);
    fake_time_advance_us(1000);
    app_poll();
    if (!estop_acknowledged()) {
        if (!held_bytes_complete_by_crc_coincidence(stream, held, held + estop_len)) {
            __builtin_trap();   /* an e-stop after these bytes was lost */
        }
        fake_serial_inject(stream + held, estop_len);   /* the host's retry */
        fake_time_advance_us(1000);
        app_poll();
        if (!estop_acknowledged()) {
            __builtin_trap();
        }
    }
    check_outputs_safe();
    if (!app->reboot_pending && app->control.controller.state != CTRL_ESTOP &&
        app->control.controller.state != CTRL_BOOT) {
        __builtin_trap();   /* acknowledged, yet not stopped */
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static const app_param_override_t provisioned[] = {{"SEG_INDEX", 0.0f}, {"CTRL_INDEX", 0.0f}};
    static const app_options_t options = {provisioned, 2};
    fake_reset();
    fake_time_set_us(1000);
    app_init(&options);
    memset(&unsigned_host, 0, sizeof unsigned_host);
    memset(&signed_host, 0, sizeof signed_host);
    memset(&host_signing, 0, sizeof host_signing);
    host_signing.timestamp = 100000000000ull;   /* 2015 + 11.6 days, in 10 us units */
    last_signed_len = 0;
    while (size > 0) {
        uint8_t op = data[0];
        data++;
        size--;
        size_t take;
        uint8_t frame[MAVLINK_MAX_PACKET_LEN];
        uint16_t frame_len = 0;
        bool keyed = app_instance()->signing.keyed;
        bool was_active = active();
        bool may_start = !keyed;   /* whether this op may arm or start homing */
        if (op < 0x40) {            /* raw bytes, as line noise */
            take = (size_t)op + 1;
            take = take < size ? take : size;
            fake_serial_inject(data, take);
        } else if (op < 0x80) {     /* a signed message */
            if (size < 1) {
                break;
            }
            take = size - 1 < 64 ? size - 1 : 64;
            bool must_refuse = frame_signed(op, data[0], data + 1, take, frame, &frame_len);
            may_start = !keyed || !must_refuse;
            fake_serial_inject(frame, frame_len);
            take += 1;
        } else if (op < 0xC0) {     /* a well-framed message with fuzzed payload */
            take = size < 64 ? size : 64;
            uint8_t selector = take > 0 ? data[0] : 0;
            frame_message(handled_ids[op % COUNT(handled_ids)], data, take, selector, frame,
                          &frame_len);
            fake_serial_inject(frame, frame_len);
        } else {                    /* any message, cut short */
            if (size < 3) {
                break;
            }
            size_t sel = (size_t)data[0] | ((size_t)data[1] << 8);
            uint8_t cut = data[2];
            take = size - 3 < 64 ? size - 3 : 64;
            frame_message(entries[sel % COUNT(entries)].msgid, data + 3, take, data[0], frame,
                          &frame_len);
            uint16_t lost = (uint16_t)(1u + cut % (frame_len - 1u));
            fake_serial_inject(frame, (size_t)(frame_len - lost));
            take += 3;
        }
        data += take;
        size -= take;
        for (int ms = 0; ms <= (op & 0x7); ms++) {
            fake_time_advance_us(1000);
            app_poll();
            check_outputs_safe();
            if (keyed && !may_start && !was_active && active()) {
                __builtin_trap();   /* moved on a frame that was not correctly signed */
            }
        }
        drain_output();
    }
    send_estop_and_check();
    return 0;
}
