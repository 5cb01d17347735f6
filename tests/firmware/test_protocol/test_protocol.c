/* Unity suite for the generated tdcr dialect: golden frames byte for byte, and bad-frame streams. */
#include <stdbool.h>
#include <stdio.h>
#include <string.h>
#include <unity.h>

#define MAVLINK_USE_MESSAGE_INFO /* field names, to say which field differs */
#include "tdcr/mavlink.h"
#include "mavlink_get_info.h"
#include "tdcr_dialect.h"
#include "tdcr_vectors.h" /* generated from tests/vectors/tdcr_vectors.json */

#include "../../../protocol/c/tdcr_rx.h"

static char why[160];

void setUp(void) {}
void tearDown(void) {}

/* Size of one MAVLink field type in the packed struct. */
static size_t type_size(mavlink_message_type_t t)
{
    switch (t) {
    case MAVLINK_TYPE_CHAR: case MAVLINK_TYPE_UINT8_T: case MAVLINK_TYPE_INT8_T: return 1;
    case MAVLINK_TYPE_UINT16_T: case MAVLINK_TYPE_INT16_T: return 2;
    case MAVLINK_TYPE_UINT32_T: case MAVLINK_TYPE_INT32_T: case MAVLINK_TYPE_FLOAT: return 4;
    default: return 8;
    }
}

/* Bitwise comparison of two decoded structs (so -0.0 differs from 0.0); names the first differing field. */
static void assert_values_equal(const tdcr_vector_t *v, const void *got)
{
    const mavlink_message_info_t *info = mavlink_get_message_info_by_id(v->msgid);
    TEST_ASSERT_NOT_NULL_MESSAGE(info, v->name);
    for (unsigned i = 0; i < info->num_fields; i++) {
        const mavlink_field_info_t *f = &info->fields[i];
        const size_t n = type_size(f->type) * (f->array_length ? f->array_length : 1u);
        if (memcmp((const uint8_t *)v->values + f->structure_offset, (const uint8_t *)got + f->structure_offset, n) != 0) {
            snprintf(why, sizeof why, "%s: field %s differs", v->name, f->name);
            TEST_FAIL_MESSAGE(why);
        }
    }
    /* and every payload byte (the structs are not packed: their tail padding is not compared) */
    const mavlink_msg_entry_t *entry = mavlink_get_msg_entry(v->msgid);
    TEST_ASSERT_NOT_NULL_MESSAGE(entry, v->name);
    TEST_ASSERT_TRUE_MESSAGE(entry->max_msg_len <= v->values_size, v->name);
    TEST_ASSERT_EQUAL_MEMORY_MESSAGE(v->values, got, entry->max_msg_len, v->name);
}

/* Decode msg into out with the generated decoder of its message; false for an unknown id. */
static bool decode(const mavlink_message_t *msg, void *out)
{
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_TDCR_CABLE_SETPOINT: mavlink_msg_tdcr_cable_setpoint_decode(msg, out); return true;
    case MAVLINK_MSG_ID_TDCR_CABLE_STATE: mavlink_msg_tdcr_cable_state_decode(msg, out); return true;
    case MAVLINK_MSG_ID_TDCR_SEGMENT_INFO: mavlink_msg_tdcr_segment_info_decode(msg, out); return true;
    case MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS: mavlink_msg_tdcr_controller_status_decode(msg, out); return true;
    default: return false;
    }
}

/* Encode a vector's values with the generated encoder, with the vector's sequence number. */
static bool encode(const tdcr_vector_t *v, mavlink_message_t *msg)
{
    mavlink_get_channel_status(MAVLINK_COMM_1)->current_tx_seq = v->seq;
    switch (v->msgid) {
    case MAVLINK_MSG_ID_TDCR_CABLE_SETPOINT:
        mavlink_msg_tdcr_cable_setpoint_encode_chan(v->sysid, v->compid, MAVLINK_COMM_1, msg, v->values); return true;
    case MAVLINK_MSG_ID_TDCR_CABLE_STATE:
        mavlink_msg_tdcr_cable_state_encode_chan(v->sysid, v->compid, MAVLINK_COMM_1, msg, v->values); return true;
    case MAVLINK_MSG_ID_TDCR_SEGMENT_INFO:
        mavlink_msg_tdcr_segment_info_encode_chan(v->sysid, v->compid, MAVLINK_COMM_1, msg, v->values); return true;
    case MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS:
        mavlink_msg_tdcr_controller_status_encode_chan(v->sysid, v->compid, MAVLINK_COMM_1, msg, v->values); return true;
    default: return false;
    }
}

/* Index of the vector whose frame is exactly the serialized msg, or -1. */
static int vector_of(const mavlink_message_t *msg)
{
    uint8_t buf[MAVLINK_MAX_PACKET_LEN];
    const uint16_t n = mavlink_msg_to_send_buffer(buf, msg);
    for (unsigned i = 0; i < TDCR_VECTOR_COUNT; i++) {
        if (tdcr_vectors[i].frame_len == n && memcmp(tdcr_vectors[i].frame, buf, n) == 0) {
            return (int)i;
        }
    }
    return -1;
}

static void test_vectors_were_made_for_this_dialect(void)
{
    TEST_ASSERT_EQUAL_HEX32(TDCR_DIALECT_HASH, TDCR_VECTORS_DIALECT_HASH);
    TEST_ASSERT_TRUE(TDCR_VECTOR_COUNT >= 4u * 5u);
}

static void test_every_vector_decodes_byte_by_byte_with_mavlink_parse_char(void)
{
    for (unsigned i = 0; i < TDCR_VECTOR_COUNT; i++) {
        const tdcr_vector_t *v = &tdcr_vectors[i];
        mavlink_message_t msg;
        mavlink_status_t status;
        mavlink_reset_channel_status(MAVLINK_COMM_0);
        for (uint16_t k = 0; k < v->frame_len; k++) {
            const uint8_t r = mavlink_parse_char(MAVLINK_COMM_0, v->frame[k], &msg, &status);
            snprintf(why, sizeof why, "%s: byte %u of %u", v->name, k, v->frame_len);
            TEST_ASSERT_EQUAL_UINT8_MESSAGE(k + 1u == v->frame_len ? MAVLINK_FRAMING_OK : MAVLINK_FRAMING_INCOMPLETE, r, why);
        }
        TEST_ASSERT_EQUAL_UINT32_MESSAGE(v->msgid, msg.msgid, v->name);
        TEST_ASSERT_EQUAL_UINT8_MESSAGE(v->sysid, msg.sysid, v->name);
        TEST_ASSERT_EQUAL_UINT8_MESSAGE(v->compid, msg.compid, v->name);
        TEST_ASSERT_EQUAL_UINT8_MESSAGE(v->seq, msg.seq, v->name);
        union { mavlink_tdcr_cable_setpoint_t a; mavlink_tdcr_cable_state_t b;
                mavlink_tdcr_segment_info_t c; mavlink_tdcr_controller_status_t d; } got;
        memset(&got, 0xA5, sizeof got); /* a field the decoder forgets cannot pass by chance */
        TEST_ASSERT_TRUE_MESSAGE(decode(&msg, &got), v->name);
        assert_values_equal(v, &got);
    }
}

static void test_every_vector_encodes_to_the_exact_frame_bytes(void)
{
    for (unsigned i = 0; i < TDCR_VECTOR_COUNT; i++) {
        const tdcr_vector_t *v = &tdcr_vectors[i];
        mavlink_message_t msg;
        uint8_t buf[MAVLINK_MAX_PACKET_LEN];
        TEST_ASSERT_TRUE_MESSAGE(encode(v, &msg), v->name);
        const uint16_t n = mavlink_msg_to_send_buffer(buf, &msg);
        TEST_ASSERT_EQUAL_UINT16_MESSAGE(v->frame_len, n, v->name);
        TEST_ASSERT_EQUAL_MEMORY_MESSAGE(v->frame, buf, n, v->name);
    }
}

/* Run a byte stream through a tdcr_rx receiver; returns how many messages it gave, their vectors in idx. */
static unsigned receive(tdcr_rx_t *rx, const uint8_t *bytes, size_t len, int *idx, unsigned max)
{
    unsigned count = 0;
    mavlink_message_t msg;
    for (size_t k = 0; k < len; k++) {
        TEST_ASSERT_TRUE(tdcr_rx_push(rx, bytes[k]));
        while (tdcr_rx_next(rx, &msg)) {
            if (count < max) {
                idx[count] = vector_of(&msg);
            }
            count++;
        }
    }
    return count;
}

static void test_receiver_extracts_exactly_the_good_frames_of_every_stream(void)
{
    for (unsigned s = 0; s < TDCR_STREAM_COUNT; s++) {
        const tdcr_stream_t *st = &tdcr_streams[s];
        tdcr_rx_t rx;
        int got[64];
        tdcr_rx_init(&rx);
        const unsigned n = receive(&rx, st->bytes, st->len, got, 64);
        TEST_ASSERT_EQUAL_UINT_MESSAGE(st->expect_count, n, st->name);
        for (unsigned k = 0; k < n; k++) {
            snprintf(why, sizeof why, "%s: message %u", st->name, k);
            TEST_ASSERT_EQUAL_INT_MESSAGE(st->expect[k], got[k], why);
        }
        TEST_ASSERT_TRUE_MESSAGE(rx.frames_bad > 0u, st->name); /* every stream holds a bad frame */
        TEST_ASSERT_EQUAL_UINT32(0u, rx.overruns);
    }
}

static void test_plain_parser_never_accepts_a_bad_frame(void)
{
    /* mavlink_parse_char may lose the frame after a truncated one (why tdcr_rx exists), but
     * everything it accepts must be one of the good frames. */
    for (unsigned s = 0; s < TDCR_STREAM_COUNT; s++) {
        const tdcr_stream_t *st = &tdcr_streams[s];
        mavlink_message_t msg;
        mavlink_status_t status;
        mavlink_reset_channel_status(MAVLINK_COMM_2);
        for (uint16_t k = 0; k < st->len; k++) {
            if (mavlink_parse_char(MAVLINK_COMM_2, st->bytes[k], &msg, &status) == MAVLINK_FRAMING_OK) {
                TEST_ASSERT_TRUE_MESSAGE(vector_of(&msg) >= 0, st->name);
            }
        }
    }
}

/* xorshift32: reproducible noise without the C library's rand(). */
static uint32_t noise_state = 0x12345678u;
static uint8_t noise(void)
{
    noise_state ^= noise_state << 13;
    noise_state ^= noise_state >> 17;
    noise_state ^= noise_state << 5;
    return (uint8_t)noise_state;
}

static void test_receiver_keeps_every_frame_between_long_random_garbage(void)
{
    tdcr_rx_t rx;
    tdcr_rx_init(&rx);
    unsigned expected = 0, received = 0;
    mavlink_message_t msg;
    for (unsigned round = 0; round < 40; round++) {
        for (unsigned i = 0; i < TDCR_VECTOR_COUNT; i++) {
            const unsigned junk = noise() + (round & 1u ? 0u : 60u); /* 0 to 315 bytes */
            for (unsigned j = 0; j < junk; j++) {
                const uint8_t c = (j % 37u == 5u) ? MAVLINK_STX : noise(); /* plenty of false starts */
                TEST_ASSERT_TRUE(tdcr_rx_push(&rx, c));
                while (tdcr_rx_next(&rx, &msg)) { /* a frame delayed by a false start before it */
                    TEST_ASSERT_EQUAL_INT_MESSAGE((int)(received % TDCR_VECTOR_COUNT), vector_of(&msg), "order");
                    received++;
                }
            }
            const tdcr_vector_t *v = &tdcr_vectors[i];
            for (uint16_t k = 0; k < v->frame_len; k++) {
                TEST_ASSERT_TRUE(tdcr_rx_push(&rx, v->frame[k]));
                while (tdcr_rx_next(&rx, &msg)) {
                    snprintf(why, sizeof why, "round %u, %s", round, v->name);
                    TEST_ASSERT_EQUAL_INT_MESSAGE((int)(received % TDCR_VECTOR_COUNT), vector_of(&msg), why);
                    received++;
                }
            }
            expected++;
        }
    }
    for (unsigned j = 0; j < MAVLINK_MAX_PACKET_LEN; j++) { /* idle line: resolve any false start */
        tdcr_rx_push(&rx, 0);
        while (tdcr_rx_next(&rx, &msg)) {
            received++;
        }
    }
    TEST_ASSERT_EQUAL_UINT(expected, received);
    TEST_ASSERT_TRUE(rx.frames_bad > 0u);
}

static void test_receiver_counts_bytes_it_had_no_room_for(void)
{
    tdcr_rx_t rx;
    tdcr_rx_init(&rx);
    for (unsigned k = 0; k < TDCR_RX_BUF_LEN; k++) {
        TEST_ASSERT_TRUE(tdcr_rx_push(&rx, MAVLINK_STX));
    }
    TEST_ASSERT_FALSE(tdcr_rx_push(&rx, MAVLINK_STX)); /* the caller forgot tdcr_rx_next() */
    TEST_ASSERT_EQUAL_UINT32(1u, rx.overruns);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_vectors_were_made_for_this_dialect);
    RUN_TEST(test_every_vector_decodes_byte_by_byte_with_mavlink_parse_char);
    RUN_TEST(test_every_vector_encodes_to_the_exact_frame_bytes);
    RUN_TEST(test_receiver_extracts_exactly_the_good_frames_of_every_stream);
    RUN_TEST(test_plain_parser_never_accepts_a_bad_frame);
    RUN_TEST(test_receiver_keeps_every_frame_between_long_random_garbage);
    RUN_TEST(test_receiver_counts_bytes_it_had_no_room_for);
    return UNITY_END();
}
