/* Unity suite for core/can_serial: the byte stream over CAN, back-pressure, and node identity. */
#include <string.h>
#include <unity.h>

#include "core/can_serial.h"

#define MSG_HEARTBEAT 0u
#define MSG_CABLE_STATE 31101u
#define BUS_FRAMES 512

/* The fake controller: what the node sent, what the bus delivers to it, and a room limit. */
static struct {
    can_frame_t sent[BUS_FRAMES];
    size_t sent_count;
    size_t room;              /* frames send() still accepts */
    can_frame_t inbox[BUS_FRAMES];
    size_t inbox_count, inbox_next;
} bus;

static bool fake_send(void *ctx, const can_frame_t *frame)
{
    (void)ctx;
    if (bus.room == 0 || bus.sent_count == BUS_FRAMES) {
        return false;
    }
    bus.room--;
    bus.sent[bus.sent_count++] = *frame;
    return true;
}

static bool fake_receive(void *ctx, can_frame_t *frame)
{
    (void)ctx;
    if (bus.inbox_next == bus.inbox_count) {
        return false;
    }
    *frame = bus.inbox[bus.inbox_next++];
    return true;
}

static const can_driver_t driver = {fake_send, fake_receive, NULL};
static const uint8_t uid[CAN_UID_BYTES] = {'T', 'D', 'C', 'R', 'S', 'I', 'M', 0, 2, 0, 0, 0};
static can_serial_t node;

void setUp(void)
{
    memset(&bus, 0, sizeof bus);
    bus.room = BUS_FRAMES;
}

void tearDown(void) {}

static size_t make_frame(uint8_t *buf, uint8_t payload, uint32_t msgid, uint8_t seq)
{
    buf[0] = 0xFD;
    buf[1] = payload;
    buf[2] = 0;
    buf[3] = 0;
    buf[4] = seq;
    buf[5] = 1;
    buf[6] = 25;
    buf[7] = (uint8_t)msgid;
    buf[8] = (uint8_t)(msgid >> 8);
    buf[9] = (uint8_t)(msgid >> 16);
    for (size_t i = 10; i < 12u + payload; i++) {
        buf[i] = (uint8_t)(i * 5u + seq);
    }
    return 12u + payload;
}

/* Queue for the node every fragment of frame, sent by source to destination. */
static void deliver(const uint8_t *frame, size_t len, uint8_t source, uint8_t destination)
{
    size_t n = can_fragment_count(len, CAN_CLASSIC_MAX_DATA);
    for (size_t i = 0; i < n; i++) {
        TEST_ASSERT_TRUE(can_fragment(frame, len, i, source, destination, CAN_CLASSIC_MAX_DATA,
                                      &bus.inbox[bus.inbox_count++]));
    }
}

static void deliver_service(const uint8_t *data)
{
    can_id_fields_t f = {.priority = CAN_PRIORITY_SERVICE, .service = true,
                         .source = CAN_NODE_HOST, .destination = CAN_NODE_BROADCAST};
    can_frame_t *frame = &bus.inbox[bus.inbox_count++];
    frame->id = can_id_pack(&f);
    frame->dlc = 8;
    memcpy(frame->data, data, 8);
}

static void deliver_assign(const uint8_t *who, uint8_t new_node)
{
    uint8_t lo[8] = {CAN_SERVICE_ASSIGN_LO};
    uint8_t hi[8] = {CAN_SERVICE_ASSIGN_HI};
    memcpy(&lo[1], who, 7);
    memcpy(&hi[1], who + 7, 5);
    hi[6] = new_node;
    deliver_service(lo);
    deliver_service(hi);
}

/* Count sent ANNOUNCE pairs from sent[from..] and check their fields; returns the pair count. */
static size_t announcements_since(size_t from, uint8_t expect_node)
{
    size_t pairs = 0;
    for (size_t i = from; i < bus.sent_count; i++) {
        can_id_fields_t f;
        TEST_ASSERT_TRUE(can_id_unpack(bus.sent[i].id, &f));
        if (!f.service) {
            continue;
        }
        TEST_ASSERT_EQUAL_UINT8(expect_node, f.source);
        TEST_ASSERT_EQUAL_UINT8(CAN_NODE_HOST, f.destination);
        TEST_ASSERT_EQUAL_UINT16(can_uid_tag(uid), f.tag);
        if (bus.sent[i].data[0] == CAN_SERVICE_ANNOUNCE_HI) {
            TEST_ASSERT_EQUAL_UINT8(expect_node, bus.sent[i].data[6]);
            pairs++;
        }
    }
    return pairs;
}

static size_t mavlink_fragments_sent(void)
{
    size_t n = 0;
    for (size_t i = 0; i < bus.sent_count; i++) {
        can_id_fields_t f;
        if (can_id_unpack(bus.sent[i].id, &f) && !f.service) {
            n++;
        }
    }
    return n;
}

/* Reassemble what the node sent as the host would; returns the bytes of every frame in order. */
static size_t host_receive(uint8_t *out, size_t max)
{
    static can_rx_t host;
    can_rx_init(&host, CAN_NODE_HOST, 0);
    size_t total = 0;
    uint8_t frame[CAN_MAVLINK_FRAME_MAX];
    for (size_t i = 0; i < bus.sent_count; i++) {
        size_t n = can_rx_feed(&host, &bus.sent[i], 0, frame, NULL);
        TEST_ASSERT_TRUE(total + n <= max);
        memcpy(out + total, frame, n);
        total += n;
    }
    return total;
}

static uint8_t poll(uint32_t now_us)
{
    uint8_t assigned = 0;
    bool changed = can_serial_poll(&node, &driver, now_us, &assigned);
    return changed ? assigned : 0;
}

static void test_unassigned_node_announces_at_boot_and_every_second_and_sends_no_mavlink(void)
{
    can_serial_init(&node, uid, CAN_NODE_UNASSIGNED, CAN_CLASSIC_MAX_DATA, 0);
    uint8_t frame[64];
    size_t len = make_frame(frame, 9, MSG_HEARTBEAT, 0);
    TEST_ASSERT_EQUAL_size_t(len, can_serial_write(&node, frame, len));
    poll(0);
    TEST_ASSERT_EQUAL_size_t(1, announcements_since(0, CAN_NODE_UNASSIGNED));
    TEST_ASSERT_EQUAL_size_t(0, mavlink_fragments_sent());
    TEST_ASSERT_EQUAL_UINT32(1, node.stats.frames_dropped_unassigned);

    for (uint32_t t = 1000; t < 1000000; t += 1000) {
        poll(t);  /* nothing more within the first second */
    }
    TEST_ASSERT_EQUAL_size_t(1, announcements_since(0, CAN_NODE_UNASSIGNED));
    uint32_t t = 1000000;
    while (announcements_since(0, CAN_NODE_UNASSIGNED) < 2) {
        poll(t);
        t += 1000;
        TEST_ASSERT_TRUE_MESSAGE(t <= 1000000 + 1000 * (CAN_SERIAL_ANNOUNCE_JITTER_MS + 1),
                                 "periodic announcement later than 1 s + jitter");
    }
    /* Three periods later: three more, never faster than one a second. */
    for (uint32_t k = 0; k < 3300; k++) {
        poll(t + k * 1000);
    }
    size_t pairs = announcements_since(0, CAN_NODE_UNASSIGNED);
    TEST_ASSERT_TRUE(pairs >= 4 && pairs <= 5);
}

static void test_assignment_takes_the_id_acknowledges_and_opens_the_mavlink_path(void)
{
    can_serial_init(&node, uid, CAN_NODE_UNASSIGNED, CAN_CLASSIC_MAX_DATA, 0);
    poll(0);
    size_t before = bus.sent_count;
    uint8_t other[CAN_UID_BYTES];
    memcpy(other, uid, sizeof other);
    other[8] = 3;
    deliver_assign(other, 9);           /* another node's uid: not us */
    TEST_ASSERT_EQUAL_UINT8(0, poll(1000));
    TEST_ASSERT_EQUAL_UINT8(CAN_NODE_UNASSIGNED, node.node);

    deliver_assign(uid, 5);
    TEST_ASSERT_EQUAL_UINT8(5, poll(2000));
    TEST_ASSERT_EQUAL_UINT8(5, node.node);
    TEST_ASSERT_EQUAL_size_t(1, announcements_since(before, 5));

    bus.sent_count = 0;
    uint8_t frame[64];
    size_t len = make_frame(frame, 40, MSG_CABLE_STATE, 7);
    TEST_ASSERT_EQUAL_size_t(len, can_serial_write(&node, frame, len));
    poll(3000);
    can_id_fields_t f;
    TEST_ASSERT_TRUE(can_id_unpack(bus.sent[0].id, &f));
    TEST_ASSERT_EQUAL_UINT8(5, f.source);
    TEST_ASSERT_EQUAL_UINT8(CAN_NODE_HOST, f.destination);
    uint8_t got[512];
    TEST_ASSERT_EQUAL_size_t(len, host_receive(got, sizeof got));
    TEST_ASSERT_EQUAL_MEMORY(frame, got, len);

    /* An assigned node no longer announces by itself. */
    bus.sent_count = 0;
    for (uint32_t t = 4000; t < 3000000; t += 1000) {
        poll(t);
    }
    TEST_ASSERT_EQUAL_size_t(0, announcements_since(0, 5));
}

static void test_query_is_answered_after_the_tag_delay(void)
{
    can_serial_init(&node, uid, 4, CAN_CLASSIC_MAX_DATA, 0);
    poll(0);
    bus.sent_count = 0;
    const uint8_t query_all[8] = {CAN_SERVICE_QUERY, 1};
    deliver_service(query_all);
    uint32_t delay_us = (uint32_t)(can_uid_tag(uid) % 64u) * 1000u;
    poll(10000);
    if (delay_us > 0) {
        TEST_ASSERT_EQUAL_size_t(0, announcements_since(0, 4));
        poll(10000 + delay_us - 1);
        TEST_ASSERT_EQUAL_size_t(0, announcements_since(0, 4));
    }
    poll(10000 + delay_us);
    TEST_ASSERT_EQUAL_size_t(1, announcements_since(0, 4));

    /* QUERY(unassigned only) is not for an assigned node. */
    bus.sent_count = 0;
    const uint8_t query_unassigned[8] = {CAN_SERVICE_QUERY, 0};
    deliver_service(query_unassigned);
    for (uint32_t t = 100000; t < 200000; t += 1000) {
        poll(t);
    }
    TEST_ASSERT_EQUAL_size_t(0, announcements_since(0, 4));
}

static void test_frames_to_us_and_broadcast_are_read_others_are_not(void)
{
    can_serial_init(&node, uid, 5, CAN_CLASSIC_MAX_DATA, 0);
    uint8_t a[64], b[64], c[300];
    size_t la = make_frame(a, 30, MSG_HEARTBEAT, 1);
    size_t lb = make_frame(b, 20, MSG_HEARTBEAT, 2);
    size_t lc = make_frame(c, 45, MSG_HEARTBEAT, 3);
    deliver(a, la, CAN_NODE_HOST, 5);
    deliver(b, lb, CAN_NODE_HOST, 6);                 /* another controller's */
    deliver(c, lc, CAN_NODE_HOST, CAN_NODE_BROADCAST);
    for (uint32_t t = 0; bus.inbox_next < bus.inbox_count; t += 1000) {
        poll(t);
    }
    uint8_t got[512];
    size_t n = can_serial_read(&node, got, sizeof got);
    TEST_ASSERT_EQUAL_size_t(la + lc, n);
    TEST_ASSERT_EQUAL_MEMORY(a, got, la);
    TEST_ASSERT_EQUAL_MEMORY(c, got + la, lc);
    TEST_ASSERT_EQUAL_size_t(0, can_serial_read(&node, got, sizeof got));
}

static void test_full_queue_pushes_back_and_every_frame_arrives_in_order(void)
{
    can_serial_init(&node, uid, 5, CAN_CLASSIC_MAX_DATA, 0);
    poll(0);
    bus.sent_count = 0;
    /* Twenty frames with garbage between them, offered while the controller takes nothing. */
    uint8_t stream[4000], expect[4000];
    size_t slen = 0, elen = 0;
    for (uint8_t k = 0; k < 20; k++) {
        size_t len = make_frame(stream + slen, (uint8_t)(10 + 7 * k), MSG_CABLE_STATE, k);
        memcpy(expect + elen, stream + slen, len);
        slen += len;
        elen += len;
        stream[slen++] = 0x55;                     /* a stray byte between frames */
        stream[slen++] = 0xFD;                     /* a false start byte ...          */
        stream[slen++] = 0xFF;                     /* ... whose "header" is no MAVLink 2 */
        stream[slen++] = 0xFF;
    }
    bus.room = 0;
    size_t offered = 0;
    offered += can_serial_write(&node, stream, slen);
    TEST_ASSERT_TRUE_MESSAGE(offered < slen, "write must refuse bytes when the queue is full");
    size_t stalled = can_serial_write(&node, stream + offered, slen - offered);
    TEST_ASSERT_EQUAL_size_t(0, stalled);
    /* The bus frees up a few frames at a time; the writer offers the rest as the link would. */
    for (uint32_t t = 1000; offered < slen || !can_tx_idle(&node.tx); t += 1000) {
        bus.room = 5;
        poll(t);
        offered += can_serial_write(&node, stream + offered, slen - offered);
        TEST_ASSERT_TRUE(t < 2000000);
    }
    uint8_t got[4000];
    TEST_ASSERT_EQUAL_size_t(elen, host_receive(got, sizeof got));
    TEST_ASSERT_EQUAL_MEMORY(expect, got, elen);
    TEST_ASSERT_EQUAL_UINT32(20 * 4, node.stats.bytes_skipped);
}

static void test_reassigning_mid_frame_resends_it_whole_with_the_new_source(void)
{
    can_serial_init(&node, uid, 5, CAN_CLASSIC_MAX_DATA, 0);
    poll(0);
    bus.sent_count = 0;
    uint8_t frame[128];
    size_t len = make_frame(frame, 60, MSG_CABLE_STATE, 9);
    can_serial_write(&node, frame, len);
    bus.room = 3;                                  /* three fragments leave as node 5 */
    poll(1000);
    deliver_assign(uid, 8);
    bus.room = BUS_FRAMES;
    TEST_ASSERT_EQUAL_UINT8(8, poll(2000));
    uint8_t got[512];
    /* The host drops node 5's partial (timeout) and takes the whole frame from node 8. */
    TEST_ASSERT_EQUAL_size_t(len, host_receive(got, sizeof got));
    TEST_ASSERT_EQUAL_MEMORY(frame, got, len);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_unassigned_node_announces_at_boot_and_every_second_and_sends_no_mavlink);
    RUN_TEST(test_assignment_takes_the_id_acknowledges_and_opens_the_mavlink_path);
    RUN_TEST(test_query_is_answered_after_the_tag_delay);
    RUN_TEST(test_frames_to_us_and_broadcast_are_read_others_are_not);
    RUN_TEST(test_full_queue_pushes_back_and_every_frame_arrives_in_order);
    RUN_TEST(test_reassigning_mid_frame_resends_it_whole_with_the_new_source);
    return UNITY_END();
}
