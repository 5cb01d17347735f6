/* libFuzzer harness: random bytes and random-but-well-framed MAVLink messages into the
 * firmware's link parser and dispatcher, running on the native fake board. */
#include <stddef.h>
#include <stdint.h>
#include <string.h>

#include "core/app.h"
#include "ports/native/hal_native.h"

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
};
#define COUNT(a) (sizeof(a) / sizeof((a)[0]))

static void inject_frame(uint32_t msgid, const uint8_t *payload, size_t len, uint8_t selector)
{
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(msgid);
    if (entry == NULL) {
        return;
    }
    mavlink_message_t msg;
    memset(&msg, 0, sizeof msg);
    len = len < entry->max_msg_len ? len : entry->max_msg_len;
    memcpy(_MAV_PAYLOAD_NON_CONST(&msg), payload, len);
    msg.msgid = msgid;
    if (msgid == MAVLINK_MSG_ID_COMMAND_LONG && entry->max_msg_len >= 30) {
        uint16_t cmd = commands[selector % COUNT(commands)];
        memcpy(_MAV_PAYLOAD_NON_CONST(&msg) + 28, &cmd, 2);   /* command field offset */
        _MAV_PAYLOAD_NON_CONST(&msg)[30] = 1;                  /* target_system         */
    }
    mavlink_finalize_message_chan(&msg, 255, 190, MAVLINK_COMM_0, entry->min_msg_len,
                                  entry->max_msg_len, entry->crc_extra);
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint16_t n = mavlink_msg_to_send_buffer(frame, &msg);
    fake_serial_inject(frame, n);
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    fake_reset();
    fake_time_set_us(1000);
    app_init(NULL);
    while (size > 0) {
        uint8_t op = data[0];
        data++;
        size--;
        size_t take;
        if (op < 0x80) {            /* raw bytes, as line noise */
            take = (size_t)(op & 0x3F) + 1;
            take = take < size ? take : size;
            fake_serial_inject(data, take);
        } else {                    /* a well-framed message with fuzzed payload */
            take = size < 64 ? size : 64;
            uint8_t selector = take > 0 ? data[0] : 0;
            inject_frame(handled_ids[op % COUNT(handled_ids)], data, take, selector);
        }
        data += take;
        size -= take;
        for (int ms = 0; ms <= (op & 0x7); ms++) {
            fake_time_advance_us(1000);
            app_poll();
        }
        uint8_t sink[512];
        while (fake_serial_take(sink, sizeof sink) > 0) {
        }
    }
    /* Invariant: outputs are never driven outside HOMING/ARMED. */
    const controller_t *c = &app_instance()->controller;
    if (!controller_outputs_active(c)) {
        for (uint8_t i = 0; i < HAL_MAX_CHANNELS; i++) {
            if (fake_pwm(i) != 0) {
                __builtin_trap();
            }
        }
    }
    return 0;
}
