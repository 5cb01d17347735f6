/* Unity suite for core/can_transport: id layout, round trips, loss, reordering, interleaving, TX, identity. */
#include <string.h>
#include <unity.h>

#include "core/can_transport.h"

#define MSG_HEARTBEAT 0u
#define MSG_PARAM_VALUE 22u
#define MSG_COMMAND_LONG 76u
#define MSG_CABLE_SETPOINT 31100u
#define MSG_CABLE_STATE 31101u

#define MAX_FRAGMENTS 40

static can_rx_t rx;
static uint8_t out[CAN_MAVLINK_FRAME_MAX];

void setUp(void)
{
    can_rx_init(&rx, CAN_NODE_HOST, 0);
    memset(out, 0, sizeof out);
}

void tearDown(void) {}

/* A MAVLink 2 frame of exactly total bytes (12..280) with a recognisable pattern. The CRC is
 * not computed: the transport never looks at it. Totals above 267 need the signature. */
static size_t make_frame(uint8_t *buf, size_t total, uint32_t msgid, uint8_t seq)
{
    bool signed_frame = total > 12 + 255;
    size_t payload = total - 12 - (signed_frame ? 13 : 0);
    buf[0] = 0xFD;
    buf[1] = (uint8_t)payload;
    buf[2] = signed_frame ? 0x01 : 0x00;
    buf[3] = 0;
    buf[4] = seq;
    buf[5] = 1;
    buf[6] = 25;
    buf[7] = (uint8_t)msgid;
    buf[8] = (uint8_t)(msgid >> 8);
    buf[9] = (uint8_t)(msgid >> 16);
    for (size_t i = 10; i < total; i++) {
        buf[i] = (uint8_t)(i * 7u + seq);
    }
    return total;
}

/* Every fragment of one frame into frags; returns the count. */
static size_t fragment_all(const uint8_t *frame, size_t len, uint8_t source, uint8_t dest,
                           uint8_t max_data, can_frame_t *frags)
{
    size_t n = can_fragment_count(len, max_data);
    TEST_ASSERT_TRUE(n <= MAX_FRAGMENTS);
    for (size_t i = 0; i < n; i++) {
        TEST_ASSERT_TRUE(can_fragment(frame, len, i, source, dest, max_data, &frags[i]));
    }
    return n;
}

/* Feed fragments; returns the length of the last frame they completed (0 if none). */
static size_t feed_all(const can_frame_t *frags, size_t n, uint32_t now_us)
{
    size_t delivered = 0;
    for (size_t i = 0; i < n; i++) {
        size_t got = can_rx_feed(&rx, &frags[i], now_us, out, NULL);
        if (got) {
            delivered = got;
        }
    }
    return delivered;
}

static uint8_t kind_of(const can_frame_t *f)
{
    can_id_fields_t fields;
    TEST_ASSERT_TRUE(can_id_unpack(f->id, &fields));
    return (uint8_t)fields.kind;
}

/* ---- id layout ------------------------------------------------------------------------ */

static void test_id_fields_sit_where_docs_can_md_says(void)
{
    can_id_fields_t f = {.priority = 5, .source = 3, .destination = 0,
                         .kind = CAN_KIND_END, .counter = 17};
    uint32_t id = can_id_pack(&f);
    TEST_ASSERT_EQUAL_HEX32((5u << 26) | (3u << 18) | (0u << 11) | (2u << 9) | (17u << 4), id);
    can_id_fields_t back;
    TEST_ASSERT_TRUE(can_id_unpack(id, &back));
    TEST_ASSERT_EQUAL_UINT8(5, back.priority);
    TEST_ASSERT_FALSE(back.service);
    TEST_ASSERT_EQUAL_UINT8(3, back.source);
    TEST_ASSERT_EQUAL_UINT8(0, back.destination);
    TEST_ASSERT_EQUAL_UINT8(CAN_KIND_END, back.kind);
    TEST_ASSERT_EQUAL_UINT8(17, back.counter);
    TEST_ASSERT_FALSE(can_id_unpack(id | 0x1u, &back));        /* reserved bit */
    TEST_ASSERT_FALSE(can_id_unpack(id | 0x20000000u, &back)); /* not 29 bits */
}

static void test_estop_and_setpoints_win_arbitration_over_telemetry_and_params(void)
{
    TEST_ASSERT_EQUAL_UINT8(CAN_PRIORITY_COMMAND, can_priority_for_msgid(MSG_COMMAND_LONG));
    TEST_ASSERT_EQUAL_UINT8(CAN_PRIORITY_SETPOINT, can_priority_for_msgid(MSG_CABLE_SETPOINT));
    TEST_ASSERT_EQUAL_UINT8(CAN_PRIORITY_TELEMETRY, can_priority_for_msgid(MSG_CABLE_STATE));
    TEST_ASSERT_EQUAL_UINT8(CAN_PRIORITY_CONFIG, can_priority_for_msgid(MSG_PARAM_VALUE));
    TEST_ASSERT_EQUAL_UINT8(CAN_PRIORITY_OTHER, can_priority_for_msgid(12345));

    /* Lower id wins: a setpoint from the host beats telemetry from node 1 and a parameter
     * from node 1, whatever the other fields hold. */
    uint8_t frame[64];
    can_frame_t setpoint, state, param;
    size_t len = make_frame(frame, 12 + 42, MSG_CABLE_SETPOINT, 0);
    TEST_ASSERT_TRUE(can_fragment(frame, len, 6, CAN_NODE_HOST, 9, 8, &setpoint));
    len = make_frame(frame, 12 + 40, MSG_CABLE_STATE, 0);
    TEST_ASSERT_TRUE(can_fragment(frame, len, 0, 1, CAN_NODE_HOST, 8, &state));
    len = make_frame(frame, 12 + 25, MSG_PARAM_VALUE, 0);
    TEST_ASSERT_TRUE(can_fragment(frame, len, 0, 1, CAN_NODE_HOST, 8, &param));
    TEST_ASSERT_TRUE(setpoint.id < state.id);
    TEST_ASSERT_TRUE(state.id < param.id);
}

/* ---- fragmentation and round trips ----------------------------------------------------- */

static void test_round_trip_every_size_classic(void)
{
    uint8_t frame[CAN_MAVLINK_FRAME_MAX];
    can_frame_t frags[MAX_FRAGMENTS];
    for (size_t size = 1; size <= CAN_MAVLINK_FRAME_MAX; size++) {
        if (size < CAN_MAVLINK_FRAME_MIN) {
            memset(frame, 0xFD, sizeof frame);
            TEST_ASSERT_FALSE_MESSAGE(can_fragment(frame, size, 0, 1, 0, 8, &frags[0]),
                                      "a frame shorter than a MAVLink 2 header was fragmented");
            continue;
        }
        make_frame(frame, size, MSG_CABLE_STATE, (uint8_t)size);
        size_t n = fragment_all(frame, size, 1, CAN_NODE_HOST, 8, frags);
        TEST_ASSERT_EQUAL_size_t((size + 7) / 8, n);
        TEST_ASSERT_EQUAL_size_t(size, feed_all(frags, n, 1000));
        TEST_ASSERT_EQUAL_MEMORY(frame, out, size);
    }
    TEST_ASSERT_EQUAL_UINT32(CAN_MAVLINK_FRAME_MAX - CAN_MAVLINK_FRAME_MIN + 1,
                             rx.stats.frames_delivered);
    TEST_ASSERT_EQUAL_UINT32(0, rx.stats.frames_lost);
}

static void test_round_trip_every_size_can_fd(void)
{
    uint8_t frame[CAN_MAVLINK_FRAME_MAX];
    can_frame_t frags[MAX_FRAGMENTS];
    for (size_t size = CAN_MAVLINK_FRAME_MIN; size <= CAN_MAVLINK_FRAME_MAX; size++) {
        make_frame(frame, size, MSG_CABLE_STATE, (uint8_t)size);
        size_t n = fragment_all(frame, size, 2, CAN_NODE_HOST, 64, frags);
        TEST_ASSERT_EQUAL_size_t((size + 63) / 64, n);
        for (size_t i = 0; i < n; i++) {
            TEST_ASSERT_EQUAL_UINT8(can_fd_round_up(frags[i].dlc), frags[i].dlc);
        }
        TEST_ASSERT_EQUAL_size_t(size, feed_all(frags, n, 1000));
        TEST_ASSERT_EQUAL_MEMORY(frame, out, size);
    }
    TEST_ASSERT_EQUAL_UINT32(0, rx.stats.frames_lost);
}

static void test_fragment_kinds_counters_and_fd_padding(void)
{
    uint8_t frame[CAN_MAVLINK_FRAME_MAX];
    can_frame_t frags[MAX_FRAGMENTS];
    size_t len = make_frame(frame, 12, MSG_HEARTBEAT, 0);
    TEST_ASSERT_EQUAL_size_t(2, fragment_all(frame, len, 1, 0, 8, frags));
    TEST_ASSERT_EQUAL_UINT8(CAN_KIND_START, kind_of(&frags[0]));
    TEST_ASSERT_EQUAL_UINT8(CAN_KIND_END, kind_of(&frags[1]));
    TEST_ASSERT_EQUAL_UINT8(4, frags[1].dlc);

    len = make_frame(frame, 13, MSG_HEARTBEAT, 0); /* FD: one frame, 13 bytes padded to 16 */
    TEST_ASSERT_EQUAL_size_t(1, fragment_all(frame, len, 1, 0, 64, frags));
    TEST_ASSERT_EQUAL_UINT8(CAN_KIND_SINGLE, kind_of(&frags[0]));
    TEST_ASSERT_EQUAL_UINT8(16, frags[0].dlc);
    TEST_ASSERT_EQUAL_UINT8(0, frags[0].data[13]);

    len = make_frame(frame, 280, MSG_PARAM_VALUE, 0); /* 35 fragments: counter wraps at 32 */
    TEST_ASSERT_EQUAL_size_t(35, fragment_all(frame, len, 1, 0, 8, frags));
    can_id_fields_t f;
    TEST_ASSERT_TRUE(can_id_unpack(frags[33].id, &f));
    TEST_ASSERT_EQUAL_UINT8(1, f.counter);
    TEST_ASSERT_EQUAL_UINT8(CAN_KIND_MIDDLE, f.kind);

    /* Not one whole MAVLink 2 frame: wrong start byte, header length disagreeing, bad max. */
    frame[0] = 0xFE;
    TEST_ASSERT_FALSE(can_fragment(frame, len, 0, 1, 0, 8, &frags[0]));
    make_frame(frame, 40, MSG_PARAM_VALUE, 0);
    TEST_ASSERT_FALSE(can_fragment(frame, 41, 0, 1, 0, 8, &frags[0]));
    TEST_ASSERT_FALSE(can_fragment(frame, 40, 0, 1, 0, 10, &frags[0]));
    TEST_ASSERT_FALSE(can_fragment(frame, 40, 5, 1, 0, 8, &frags[0]));
}

/* ---- loss, reordering, duplicates ------------------------------------------------------ */

static void test_lost_middle_fragment_drops_frame_and_next_frame_arrives(void)
{
    uint8_t a[CAN_MAVLINK_FRAME_MAX], b[CAN_MAVLINK_FRAME_MAX];
    can_frame_t fa[MAX_FRAGMENTS], fb[MAX_FRAGMENTS];
    size_t na = fragment_all(a, make_frame(a, 52, MSG_CABLE_STATE, 1), 1, 0, 8, fa);
    size_t nb = fragment_all(b, make_frame(b, 52, MSG_CABLE_STATE, 2), 1, 0, 8, fb);
    for (size_t i = 0; i < na; i++) {
        if (i != 3) {
            TEST_ASSERT_EQUAL_size_t(0, can_rx_feed(&rx, &fa[i], 1000, out, NULL));
        }
    }
    TEST_ASSERT_EQUAL_size_t(52, feed_all(fb, nb, 2000));
    TEST_ASSERT_EQUAL_MEMORY(b, out, 52);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.dropped_gap);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.frames_lost);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.frames_delivered);
}

static void test_lost_start_or_end_loses_only_that_frame(void)
{
    uint8_t a[64], b[64], c[64];
    can_frame_t fa[MAX_FRAGMENTS], fb[MAX_FRAGMENTS], fc[MAX_FRAGMENTS];
    size_t na = fragment_all(a, make_frame(a, 40, MSG_CABLE_STATE, 1), 1, 0, 8, fa);
    size_t nb = fragment_all(b, make_frame(b, 40, MSG_CABLE_STATE, 2), 1, 0, 8, fb);
    size_t nc = fragment_all(c, make_frame(c, 40, MSG_CABLE_STATE, 3), 1, 0, 8, fc);
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fa + 1, na - 1, 1000)); /* start of a lost      */
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fb, nb - 1, 2000));     /* end of b lost        */
    TEST_ASSERT_EQUAL_size_t(40, feed_all(fc, nc, 3000));        /* c starts over b      */
    TEST_ASSERT_EQUAL_MEMORY(c, out, 40);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.orphans);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.dropped_restart);
    TEST_ASSERT_EQUAL_UINT32(2, rx.stats.frames_lost);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.frames_delivered);
}

static void test_reordered_fragments_drop_the_frame_not_the_next(void)
{
    uint8_t a[64], b[64];
    can_frame_t fa[MAX_FRAGMENTS], fb[MAX_FRAGMENTS];
    size_t na = fragment_all(a, make_frame(a, 60, MSG_CABLE_STATE, 1), 1, 0, 8, fa);
    size_t nb = fragment_all(b, make_frame(b, 60, MSG_CABLE_STATE, 2), 1, 0, 8, fb);
    can_frame_t swap = fa[2];
    fa[2] = fa[3];
    fa[3] = swap;
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fa, na, 1000));
    TEST_ASSERT_EQUAL_size_t(60, feed_all(fb, nb, 2000));
    TEST_ASSERT_EQUAL_MEMORY(b, out, 60);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.frames_lost);
    TEST_ASSERT_EQUAL_UINT32(0, rx.stats.orphans); /* the rest of a was discarded silently */
}

static void test_duplicated_fragments_are_ignored(void)
{
    uint8_t a[64];
    can_frame_t fa[MAX_FRAGMENTS];
    size_t na = fragment_all(a, make_frame(a, 44, MSG_CABLE_STATE, 9), 1, 0, 8, fa);
    size_t delivered = 0;
    for (size_t i = 0; i < na; i++) {
        for (int twice = 0; twice < 2; twice++) {
            size_t got = can_rx_feed(&rx, &fa[i], 1000, out, NULL);
            if (got) {
                delivered++;
                TEST_ASSERT_EQUAL_size_t(44, got);
                TEST_ASSERT_EQUAL_MEMORY(a, out, 44);
            }
        }
    }
    TEST_ASSERT_EQUAL_size_t(1, delivered);
    TEST_ASSERT_EQUAL_UINT32(na, rx.stats.duplicates);
    TEST_ASSERT_EQUAL_UINT32(0, rx.stats.frames_lost);
}

static void test_new_start_while_partial_drops_partial_and_takes_new_frame(void)
{
    uint8_t a[64], b[64];
    can_frame_t fa[MAX_FRAGMENTS], fb[MAX_FRAGMENTS];
    fragment_all(a, make_frame(a, 60, MSG_CABLE_STATE, 1), 1, 0, 8, fa);
    size_t nb = fragment_all(b, make_frame(b, 30, MSG_CABLE_STATE, 2), 1, 0, 8, fb);
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fa, 3, 1000));
    TEST_ASSERT_EQUAL_size_t(30, feed_all(fb, nb, 1100));
    TEST_ASSERT_EQUAL_MEMORY(b, out, 30);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.dropped_restart);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.frames_lost);
}

static void test_overlong_frames_are_dropped(void)
{
    uint8_t a[64], b[64];
    can_frame_t fa[MAX_FRAGMENTS], fb[MAX_FRAGMENTS];
    size_t na = fragment_all(a, make_frame(a, 40, MSG_CABLE_STATE, 1), 1, 0, 8, fa);
    size_t nb = fragment_all(b, make_frame(b, 36, MSG_CABLE_STATE, 2), 1, 0, 8, fb);

    /* One more middle than the header allows: the frame would exceed its declared length. */
    can_frame_t longer[MAX_FRAGMENTS];
    memcpy(longer, fa, na * sizeof fa[0]);
    can_id_fields_t f;
    for (size_t i = 3; i < na; i++) { /* shift the last two down, renumber */
        TEST_ASSERT_TRUE(can_id_unpack(fa[i].id, &f));
        f.counter = (uint8_t)(i + 1);
        longer[i + 1] = fa[i];
        longer[i + 1].id = can_id_pack(&f);
    }
    TEST_ASSERT_TRUE(can_id_unpack(fa[2].id, &f));
    f.counter = 3;
    longer[3] = fa[2];
    longer[3].id = can_id_pack(&f);
    TEST_ASSERT_EQUAL_size_t(0, feed_all(longer, na + 1, 1000));
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.dropped_overlong);

    /* An end carrying more bytes than missing (classic CAN has no padding). */
    can_frame_t padded[MAX_FRAGMENTS];
    memcpy(padded, fb, nb * sizeof fb[0]);
    padded[nb - 1].dlc = 8;
    TEST_ASSERT_EQUAL_size_t(0, feed_all(padded, nb, 2000));
    TEST_ASSERT_EQUAL_UINT32(2, rx.stats.dropped_overlong);

    TEST_ASSERT_EQUAL_size_t(36, feed_all(fb, nb, 3000)); /* and the link carries on */
    TEST_ASSERT_EQUAL_MEMORY(b, out, 36);
    TEST_ASSERT_EQUAL_UINT32(2, rx.stats.frames_lost);
}

static void test_bad_start_is_dropped_with_its_fragments(void)
{
    uint8_t a[64];
    can_frame_t fa[MAX_FRAGMENTS];
    size_t na = fragment_all(a, make_frame(a, 40, MSG_CABLE_STATE, 1), 1, 0, 8, fa);
    fa[0].data[0] = 0xFE; /* MAVLink 1 start byte */
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fa, na, 1000));
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.dropped_bad_start);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.frames_lost);
    TEST_ASSERT_EQUAL_UINT32(0, rx.stats.orphans);
}

static void test_partial_frame_times_out(void)
{
    uint8_t a[64], b[64];
    can_frame_t fa[MAX_FRAGMENTS], fb[MAX_FRAGMENTS];
    size_t na = fragment_all(a, make_frame(a, 40, MSG_CABLE_STATE, 1), 1, 0, 8, fa);
    size_t nb = fragment_all(b, make_frame(b, 40, MSG_CABLE_STATE, 2), 1, 0, 8, fb);
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fa, 2, 1000));
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fa + 2, na - 2, 1000 + CAN_RX_TIMEOUT_DEFAULT_US + 1));
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.dropped_timeout);

    TEST_ASSERT_EQUAL_size_t(0, feed_all(fb, 2, 500000));
    can_rx_expire(&rx, 500000 + CAN_RX_TIMEOUT_DEFAULT_US / 2);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.dropped_timeout);  /* not yet */
    can_rx_expire(&rx, 500000 + CAN_RX_TIMEOUT_DEFAULT_US + 1);
    TEST_ASSERT_EQUAL_UINT32(2, rx.stats.dropped_timeout);
    TEST_ASSERT_EQUAL_UINT32(2, rx.stats.frames_lost);
    TEST_ASSERT_EQUAL_size_t(40, feed_all(fb, nb, 700000)); /* a slow but whole frame is fine */
}

static void test_timeout_is_safe_across_microsecond_wrap(void)
{
    uint8_t a[64];
    can_frame_t fa[MAX_FRAGMENTS];
    size_t na = fragment_all(a, make_frame(a, 40, MSG_CABLE_STATE, 1), 1, 0, 8, fa);
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fa, 2, 0xFFFFFF00u));
    TEST_ASSERT_EQUAL_size_t(40, feed_all(fa + 2, na - 2, 0x00000100u));
    TEST_ASSERT_EQUAL_UINT32(0, rx.stats.frames_lost);
}

/* ---- several sources ------------------------------------------------------------------- */

static void test_four_sources_interleaved_fragment_by_fragment(void)
{
    enum { SOURCES = 4 };
    uint8_t frames[SOURCES][CAN_MAVLINK_FRAME_MAX];
    can_frame_t frags[SOURCES][MAX_FRAGMENTS];
    size_t counts[SOURCES], lens[SOURCES];
    size_t longest = 0;
    for (int s = 0; s < SOURCES; s++) {
        lens[s] = 30 + 61 * (size_t)s; /* 30, 91, 152, 213 bytes */
        make_frame(frames[s], lens[s], MSG_CABLE_STATE, (uint8_t)(s * 16));
        counts[s] = fragment_all(frames[s], lens[s], (uint8_t)(s + 1), 0, 8, frags[s]);
        longest = counts[s] > longest ? counts[s] : longest;
    }
    bool seen[SOURCES] = {false};
    for (size_t i = 0; i < longest; i++) {
        for (int s = SOURCES - 1; s >= 0; s--) {
            if (i >= counts[s]) {
                continue;
            }
            uint8_t source = 0;
            size_t got = can_rx_feed(&rx, &frags[s][i], 1000, out, &source);
            if (got) {
                TEST_ASSERT_EQUAL_UINT8(s + 1, source);
                TEST_ASSERT_EQUAL_size_t(lens[s], got);
                TEST_ASSERT_EQUAL_MEMORY(frames[s], out, got);
                seen[s] = true;
            }
        }
    }
    for (int s = 0; s < SOURCES; s++) {
        TEST_ASSERT_TRUE(seen[s]);
    }
    TEST_ASSERT_EQUAL_UINT32(0, rx.stats.frames_lost);
}

static void test_one_source_two_priorities_interleaved(void)
{
    /* A sender lets an e-stop overtake a parameter frame mid-way: both must arrive. */
    uint8_t param[CAN_MAVLINK_FRAME_MAX], cmd[64];
    can_frame_t fp[MAX_FRAGMENTS], fc[MAX_FRAGMENTS];
    size_t np = fragment_all(param, make_frame(param, 37, MSG_PARAM_VALUE, 1), 0, 4, 8, fp);
    size_t nc = fragment_all(cmd, make_frame(cmd, 45, MSG_COMMAND_LONG, 2), 0, 4, 8, fc);
    can_rx_init(&rx, 4, 0);
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fp, 2, 1000));
    TEST_ASSERT_EQUAL_size_t(45, feed_all(fc, nc, 1000));
    TEST_ASSERT_EQUAL_MEMORY(cmd, out, 45);
    TEST_ASSERT_EQUAL_size_t(37, feed_all(fp + 2, np - 2, 1000));
    TEST_ASSERT_EQUAL_MEMORY(param, out, 37);
    TEST_ASSERT_EQUAL_UINT32(0, rx.stats.frames_lost);
}

static void test_frames_for_other_nodes_are_ignored_broadcast_is_taken(void)
{
    uint8_t a[64];
    can_frame_t fa[MAX_FRAGMENTS];
    can_rx_init(&rx, 3, 0);
    size_t na = fragment_all(a, make_frame(a, 40, MSG_COMMAND_LONG, 1), 0, 5, 8, fa);
    TEST_ASSERT_EQUAL_size_t(0, feed_all(fa, na, 1000));
    TEST_ASSERT_EQUAL_UINT32(na, rx.stats.ignored);
    na = fragment_all(a, 40, 0, CAN_NODE_BROADCAST, 8, fa);
    TEST_ASSERT_EQUAL_size_t(40, feed_all(fa, na, 1000));
    na = fragment_all(a, 40, 0, 3, 8, fa);
    TEST_ASSERT_EQUAL_size_t(40, feed_all(fa, na, 1000));
}

static void test_more_sources_than_slots_loses_only_the_excess(void)
{
    uint8_t a[64];
    can_frame_t frags[CAN_RX_SLOTS + 1][MAX_FRAGMENTS];
    size_t n = 0;
    make_frame(a, 40, MSG_CABLE_STATE, 1);
    for (int s = 0; s <= CAN_RX_SLOTS; s++) {
        n = fragment_all(a, 40, (uint8_t)(s + 1), 0, 8, frags[s]);
    }
    for (int s = 0; s <= CAN_RX_SLOTS; s++) { /* every start first: all slots assembling */
        can_rx_feed(&rx, &frags[s][0], 1000, out, NULL);
    }
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.dropped_no_slot);
    size_t delivered = 0;
    for (size_t i = 1; i < n; i++) {
        for (int s = 0; s <= CAN_RX_SLOTS; s++) {
            delivered += can_rx_feed(&rx, &frags[s][i], 1000, out, NULL) ? 1 : 0;
        }
    }
    TEST_ASSERT_EQUAL_size_t(CAN_RX_SLOTS, delivered);
}

/* ---- transmission ---------------------------------------------------------------------- */

/* A fake controller: accepts up to budget frames per poll into a log. */
typedef struct {
    can_frame_t log[4 * MAX_FRAGMENTS];
    size_t count;
    size_t budget;
} fake_bus_t;

static bool fake_send(void *ctx, const can_frame_t *frame)
{
    fake_bus_t *bus = ctx;
    if (bus->budget == 0 || bus->count >= sizeof bus->log / sizeof bus->log[0]) {
        return false;
    }
    bus->budget--;
    bus->log[bus->count++] = *frame;
    return true;
}

static bool fake_receive(void *ctx, can_frame_t *frame)
{
    (void)ctx;
    (void)frame;
    return false;
}

static fake_bus_t bus;
static const can_driver_t fake_driver = {.send = fake_send, .receive = fake_receive, .ctx = &bus};

static void test_tx_lets_a_command_overtake_a_parameter_between_fragments(void)
{
    can_tx_t tx;
    uint8_t param[CAN_MAVLINK_FRAME_MAX], cmd[64];
    memset(&bus, 0, sizeof bus);
    can_tx_init(&tx, 3, 8);
    size_t lp = make_frame(param, 37, MSG_PARAM_VALUE, 1);
    size_t lc = make_frame(cmd, 45, MSG_COMMAND_LONG, 2);
    TEST_ASSERT_TRUE(can_tx_queue(&tx, param, lp, CAN_NODE_HOST));
    bus.budget = 2;
    TEST_ASSERT_EQUAL_size_t(2, can_tx_poll(&tx, &fake_driver));
    TEST_ASSERT_TRUE(can_tx_queue(&tx, cmd, lc, CAN_NODE_HOST));
    bus.budget = 100;
    can_tx_poll(&tx, &fake_driver);
    TEST_ASSERT_TRUE(can_tx_idle(&tx));
    TEST_ASSERT_EQUAL_size_t(5 + 6, bus.count);
    TEST_ASSERT_EQUAL_UINT8(CAN_KIND_START, kind_of(&bus.log[2])); /* the command went next */
    can_id_fields_t f;
    TEST_ASSERT_TRUE(can_id_unpack(bus.log[2].id, &f));
    TEST_ASSERT_EQUAL_UINT8(CAN_PRIORITY_COMMAND, f.priority);
    TEST_ASSERT_EQUAL_UINT8(3, f.source);

    uint8_t sources[2] = {0};
    size_t got = 0, n_out = 0;
    for (size_t i = 0; i < bus.count; i++) {
        got = can_rx_feed(&rx, &bus.log[i], 1000, out, &sources[n_out]);
        if (got) {
            TEST_ASSERT_EQUAL_MEMORY(n_out == 0 ? cmd : param, out, got);
            n_out++;
        }
    }
    TEST_ASSERT_EQUAL_size_t(2, n_out);
    TEST_ASSERT_EQUAL_UINT8(3, sources[0]);
}

static void test_tx_never_interleaves_frames_of_one_priority(void)
{
    can_tx_t tx;
    uint8_t a[64], b[64];
    memset(&bus, 0, sizeof bus);
    can_tx_init(&tx, 1, 8);
    TEST_ASSERT_TRUE(can_tx_queue(&tx, a, make_frame(a, 52, MSG_CABLE_STATE, 1), 0));
    TEST_ASSERT_TRUE(can_tx_queue(&tx, b, make_frame(b, 52, MSG_CABLE_STATE, 2), 0));
    for (int i = 0; i < 20; i++) { /* one fragment per poll, like a busy mailbox */
        bus.budget = 1;
        can_tx_poll(&tx, &fake_driver);
    }
    TEST_ASSERT_EQUAL_size_t(14, bus.count);
    for (size_t i = 0; i < 7; i++) {
        TEST_ASSERT_EQUAL_MEMORY(a + 8 * i, bus.log[i].data, bus.log[i].dlc);
        TEST_ASSERT_EQUAL_MEMORY(b + 8 * i, bus.log[7 + i].data, bus.log[7 + i].dlc);
    }
}

static void test_tx_queue_full_and_invalid_frames_are_refused(void)
{
    can_tx_t tx;
    uint8_t a[64];
    memset(&bus, 0, sizeof bus);
    can_tx_init(&tx, 1, 8);
    size_t len = make_frame(a, 20, MSG_HEARTBEAT, 0);
    for (int i = 0; i < CAN_TX_FRAMES; i++) {
        TEST_ASSERT_TRUE(can_tx_queue(&tx, a, len, 0));
    }
    TEST_ASSERT_FALSE(can_tx_queue(&tx, a, len, 0));
    TEST_ASSERT_EQUAL_UINT32(1, tx.stats.queue_full);
    TEST_ASSERT_FALSE(can_tx_queue(&tx, a, len - 1, 0));
    TEST_ASSERT_EQUAL_UINT32(1, tx.stats.rejected);
    TEST_ASSERT_EQUAL_size_t(0, can_tx_poll(&tx, &fake_driver)); /* driver full: kept */
    bus.budget = 100;
    TEST_ASSERT_EQUAL_size_t(3 * CAN_TX_FRAMES, can_tx_poll(&tx, &fake_driver));
    TEST_ASSERT_TRUE(can_tx_idle(&tx));
}

static void test_tx_restart_after_bus_off_delivers_the_whole_frame(void)
{
    can_tx_t tx;
    uint8_t a[64];
    memset(&bus, 0, sizeof bus);
    can_tx_init(&tx, 2, 8);
    size_t len = make_frame(a, 52, MSG_CABLE_STATE, 5);
    TEST_ASSERT_TRUE(can_tx_queue(&tx, a, len, 0));
    bus.budget = 3;
    can_tx_poll(&tx, &fake_driver); /* 3 fragments out, then the bus went off */
    can_tx_restart_partial(&tx);
    TEST_ASSERT_EQUAL_UINT32(1, tx.stats.restarts);
    bus.budget = 100;
    can_tx_poll(&tx, &fake_driver);
    TEST_ASSERT_EQUAL_size_t(3 + 7, bus.count);
    TEST_ASSERT_EQUAL_size_t(len, feed_all(bus.log, bus.count, 1000));
    TEST_ASSERT_EQUAL_MEMORY(a, out, len);
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.dropped_restart);
}

static void test_tx_unassigned_node_sends_no_mavlink(void)
{
    can_tx_t tx;
    uint8_t a[64];
    memset(&bus, 0, sizeof bus);
    bus.budget = 100;
    can_tx_init(&tx, CAN_NODE_UNASSIGNED, 8);
    TEST_ASSERT_TRUE(can_tx_queue(&tx, a, make_frame(a, 20, MSG_HEARTBEAT, 0), 0));
    TEST_ASSERT_EQUAL_size_t(0, can_tx_poll(&tx, &fake_driver));
    tx.source = 7; /* assigned: the queued frame goes out */
    TEST_ASSERT_EQUAL_size_t(3, can_tx_poll(&tx, &fake_driver));
}

/* ---- node identity --------------------------------------------------------------------- */

static const uint8_t uid[CAN_UID_BYTES] = {0x10, 0x11, 0x12, 0x13, 0x14, 0x15,
                                           0x16, 0x17, 0x18, 0x19, 0x1A, 0x1B};

static can_frame_t host_service(uint8_t op, const uint8_t *bytes, uint8_t n, uint8_t dlc)
{
    can_id_fields_t f = {.priority = CAN_PRIORITY_SERVICE, .service = true,
                         .source = CAN_NODE_HOST, .destination = CAN_NODE_BROADCAST};
    can_frame_t frame = {.id = can_id_pack(&f), .dlc = dlc};
    frame.data[0] = op;
    memcpy(&frame.data[1], bytes, n);
    return frame;
}

static void test_announce_carries_the_whole_uid_and_a_tag_in_the_id(void)
{
    can_frame_t ann[2];
    can_service_announce(uid, CAN_NODE_UNASSIGNED, ann);
    TEST_ASSERT_EQUAL_HEX16(0x6E1, can_uid_tag(uid)); /* CRC-16/CCITT-FALSE & 0x7FF */
    can_id_fields_t f;
    TEST_ASSERT_TRUE(can_id_unpack(ann[0].id, &f));
    TEST_ASSERT_TRUE(f.service);
    TEST_ASSERT_EQUAL_UINT8(CAN_PRIORITY_SERVICE, f.priority);
    TEST_ASSERT_EQUAL_UINT8(CAN_NODE_UNASSIGNED, f.source);
    TEST_ASSERT_EQUAL_HEX16(0x6E1, f.tag);
    TEST_ASSERT_EQUAL_UINT8(CAN_SERVICE_ANNOUNCE_LO, ann[0].data[0]);
    TEST_ASSERT_EQUAL_MEMORY(uid, &ann[0].data[1], 7);
    TEST_ASSERT_EQUAL_UINT8(CAN_SERVICE_ANNOUNCE_HI, ann[1].data[0]);
    TEST_ASSERT_EQUAL_MEMORY(uid + 7, &ann[1].data[1], 5);
    TEST_ASSERT_EQUAL_UINT8(CAN_NODE_UNASSIGNED, ann[1].data[6]);
    /* The reassembler leaves service frames to the identity code. */
    TEST_ASSERT_EQUAL_size_t(0, can_rx_feed(&rx, &ann[0], 0, out, NULL));
    TEST_ASSERT_EQUAL_UINT32(1, rx.stats.ignored);
}

static void test_assignment_needs_both_halves_of_this_uid(void)
{
    can_assign_rx_t st = {0};
    uint8_t node = 0;
    uint8_t hi[6] = {0x17, 0x18, 0x19, 0x1A, 0x1B, 9};
    uint8_t other_hi[6] = {0x17, 0x18, 0x19, 0x1A, 0x1C, 9};
    can_frame_t lo_f = host_service(CAN_SERVICE_ASSIGN_LO, uid, 7, 8);
    can_frame_t hi_f = host_service(CAN_SERVICE_ASSIGN_HI, hi, 6, 7);
    can_frame_t other_f = host_service(CAN_SERVICE_ASSIGN_HI, other_hi, 6, 7);

    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_NONE, can_service_receive(&st, &hi_f, uid, 126, &node));
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_NONE, can_service_receive(&st, &lo_f, uid, 126, &node));
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_NONE, can_service_receive(&st, &other_f, uid, 126, &node));
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_NONE, can_service_receive(&st, &hi_f, uid, 126, &node));
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_NONE, can_service_receive(&st, &lo_f, uid, 126, &node));
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_ASSIGNED, can_service_receive(&st, &hi_f, uid, 126, &node));
    TEST_ASSERT_EQUAL_UINT8(9, node);

    uint8_t bad_node[6] = {0x17, 0x18, 0x19, 0x1A, 0x1B, CAN_NODE_BROADCAST};
    can_frame_t bad_f = host_service(CAN_SERVICE_ASSIGN_HI, bad_node, 6, 7);
    can_service_receive(&st, &lo_f, uid, 126, &node);
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_NONE, can_service_receive(&st, &bad_f, uid, 126, &node));
}

static void test_query_wakes_unassigned_nodes_or_all(void)
{
    can_assign_rx_t st = {0};
    uint8_t node = 0, unassigned_only = 0, all = 1;
    can_frame_t q0 = host_service(CAN_SERVICE_QUERY, &unassigned_only, 1, 2);
    can_frame_t q1 = host_service(CAN_SERVICE_QUERY, &all, 1, 2);
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_QUERY, can_service_receive(&st, &q0, uid, 126, &node));
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_NONE, can_service_receive(&st, &q0, uid, 4, &node));
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_QUERY, can_service_receive(&st, &q1, uid, 4, &node));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_id_fields_sit_where_docs_can_md_says);
    RUN_TEST(test_estop_and_setpoints_win_arbitration_over_telemetry_and_params);
    RUN_TEST(test_round_trip_every_size_classic);
    RUN_TEST(test_round_trip_every_size_can_fd);
    RUN_TEST(test_fragment_kinds_counters_and_fd_padding);
    RUN_TEST(test_lost_middle_fragment_drops_frame_and_next_frame_arrives);
    RUN_TEST(test_lost_start_or_end_loses_only_that_frame);
    RUN_TEST(test_reordered_fragments_drop_the_frame_not_the_next);
    RUN_TEST(test_duplicated_fragments_are_ignored);
    RUN_TEST(test_new_start_while_partial_drops_partial_and_takes_new_frame);
    RUN_TEST(test_overlong_frames_are_dropped);
    RUN_TEST(test_bad_start_is_dropped_with_its_fragments);
    RUN_TEST(test_partial_frame_times_out);
    RUN_TEST(test_timeout_is_safe_across_microsecond_wrap);
    RUN_TEST(test_four_sources_interleaved_fragment_by_fragment);
    RUN_TEST(test_one_source_two_priorities_interleaved);
    RUN_TEST(test_frames_for_other_nodes_are_ignored_broadcast_is_taken);
    RUN_TEST(test_more_sources_than_slots_loses_only_the_excess);
    RUN_TEST(test_tx_lets_a_command_overtake_a_parameter_between_fragments);
    RUN_TEST(test_tx_never_interleaves_frames_of_one_priority);
    RUN_TEST(test_tx_queue_full_and_invalid_frames_are_refused);
    RUN_TEST(test_tx_restart_after_bus_off_delivers_the_whole_frame);
    RUN_TEST(test_tx_unassigned_node_sends_no_mavlink);
    RUN_TEST(test_announce_carries_the_whole_uid_and_a_tag_in_the_id);
    RUN_TEST(test_assignment_needs_both_halves_of_this_uid);
    RUN_TEST(test_query_wakes_unassigned_nodes_or_all);
    return UNITY_END();
}
