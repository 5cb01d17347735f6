/* The link's serial byte stream carried over the CAN transport, with the node-identity protocol. */
#include "core/can_serial.h"

#include <string.h>

#define MAVLINK2_STX 0xFDu
#define RX_FRAMES_PER_POLL 64u  /* bounds one poll's work so a flood cannot stall the control tick */

/* Wrap-safe "t has come" on the 32-bit microsecond clock. */
static bool reached(uint32_t now_us, uint32_t t_us)
{
    return (int32_t)(now_us - t_us) >= 0;
}

/* xorshift32 seeded by the uid: a different jitter each period, the same sequence every boot. */
static uint32_t next_jitter_us(can_serial_t *s)
{
    uint32_t x = s->jitter_state;
    x ^= x << 13;
    x ^= x >> 17;
    x ^= x << 5;
    s->jitter_state = x;
    return (x % (CAN_SERIAL_ANNOUNCE_JITTER_MS + 1u)) * 1000u;
}

static void schedule_announce(can_serial_t *s, uint32_t at_us)
{
    if (!s->announce_due) {
        s->announce_due = true;
        s->announce_at_us = at_us;
    }
}

static void set_node(can_serial_t *s, uint8_t node)
{
    s->node = node;
    s->tx.source = node;
    s->rx.node_id = node;
    /* Fragments of one frame must all carry one source, or receivers see a gap. */
    can_tx_restart_partial(&s->tx);
}

void can_serial_init(can_serial_t *s, const uint8_t uid[CAN_UID_BYTES], uint8_t node,
                     uint8_t max_data, uint32_t now_us)
{
    memset(s, 0, sizeof *s);
    memcpy(s->uid, uid, CAN_UID_BYTES);
    can_tx_init(&s->tx, node, max_data);
    can_rx_init(&s->rx, node, CAN_RX_TIMEOUT_DEFAULT_US);
    set_node(s, node);
    s->jitter_state = 0x9E3779B9u ^ ((uint32_t)can_uid_tag(uid) * 2654435761u);
    if (s->jitter_state == 0) {
        s->jitter_state = 1;  /* xorshift must not start at 0 */
    }
    /* Announce at boot, so the host sees a (re)started node at once. */
    schedule_announce(s, now_us);
    s->next_periodic_us = now_us + CAN_SERIAL_ANNOUNCE_PERIOD_US + next_jitter_us(s);
    s->next_expire_us = now_us + CAN_SERIAL_EXPIRE_US;
}

/* ---- write: byte stream -> whole MAVLink 2 frames -> TX queue ---------------------------- */

/* Drop the first byte of pending and resynchronise on the next start byte. */
static void resync(can_serial_t *s)
{
    uint16_t from = 1;
    while (from < s->pending_len && s->pending[from] != MAVLINK2_STX) {
        from++;
    }
    s->stats.bytes_skipped += from;
    memmove(s->pending, s->pending + from, (size_t)(s->pending_len - from));
    s->pending_len = (uint16_t)(s->pending_len - from);
}

/* Hand a completed frame on; false if the TX queue is full (keep it and retry later). */
static bool flush_pending(can_serial_t *s)
{
    if (s->node == CAN_NODE_UNASSIGNED) {
        s->stats.frames_dropped_unassigned++;  /* no MAVLink before the host gives us an id */
        s->pending_len = 0;
        return true;
    }
    uint32_t rejected = s->tx.stats.rejected;
    if (can_tx_queue(&s->tx, s->pending, s->pending_len, CAN_NODE_HOST) ||
        s->tx.stats.rejected != rejected) {
        s->pending_len = 0;  /* queued, or not a frame the transport can carry: gone either way */
        return true;
    }
    return false;
}

static size_t pending_expected(const can_serial_t *s)
{
    return s->pending_len >= 3 ? can_mavlink_frame_length(s->pending, s->pending_len) : 0;
}

size_t can_serial_write(can_serial_t *s, const uint8_t *buf, size_t len)
{
    size_t used = 0;
    while (true) {
        size_t expected = pending_expected(s);
        if (expected != 0 && s->pending_len == expected && !flush_pending(s)) {
            return used;  /* queue full: the link keeps the rest and offers it again */
        }
        if (used == len) {
            return used;
        }
        uint8_t byte = buf[used++];
        if (s->pending_len == 0 && byte != MAVLINK2_STX) {
            s->stats.bytes_skipped++;
            continue;
        }
        s->pending[s->pending_len++] = byte;
        if (s->pending_len == 3 && pending_expected(s) == 0) {
            resync(s);  /* a 0xFD that starts no MAVLink 2 header */
        }
    }
}

/* ---- read: reassembled frames as bytes ---------------------------------------------------- */

static size_t rx_used(const can_serial_t *s)
{
    return (size_t)((s->rx_head + CAN_SERIAL_RX_BYTES - s->rx_tail) % CAN_SERIAL_RX_BYTES);
}

static void rx_push(can_serial_t *s, const uint8_t *frame, size_t len)
{
    if (CAN_SERIAL_RX_BYTES - 1u - rx_used(s) < len) {
        s->stats.frames_dropped_rx_full++;  /* whole frames only: a torn one would cost two */
        return;
    }
    for (size_t i = 0; i < len; i++) {
        s->rx_bytes[s->rx_head] = frame[i];
        s->rx_head = (uint16_t)((s->rx_head + 1u) % CAN_SERIAL_RX_BYTES);
    }
}

size_t can_serial_read(can_serial_t *s, uint8_t *buf, size_t max)
{
    size_t n = 0;
    while (n < max && s->rx_tail != s->rx_head) {
        buf[n++] = s->rx_bytes[s->rx_tail];
        s->rx_tail = (uint16_t)((s->rx_tail + 1u) % CAN_SERIAL_RX_BYTES);
    }
    return n;
}

/* ---- poll ---------------------------------------------------------------------------------- */

static bool take_service(can_serial_t *s, const can_frame_t *frame, uint32_t now_us,
                         uint8_t *assigned)
{
    uint8_t new_node = 0;
    switch (can_service_receive(&s->assign, frame, s->uid, s->node, &new_node)) {
    case CAN_SERVICE_EVENT_QUERY:
        /* Spread the answers of many nodes over 64 ms so they do not pile up in arbitration. */
        schedule_announce(s, now_us + (uint32_t)(can_uid_tag(s->uid) % 64u) * 1000u);
        return false;
    case CAN_SERVICE_EVENT_ASSIGNED:
        set_node(s, new_node);
        s->stats.assignments++;
        /* The acknowledgement is an announcement with the new id, sent at once. */
        s->announce_due = true;
        s->announce_at_us = now_us;
        s->announce_sent = 0;
        s->next_periodic_us = now_us + CAN_SERIAL_ANNOUNCE_PERIOD_US + next_jitter_us(s);
        *assigned = new_node;
        return true;
    default:
        return false;
    }
}

static void send_announcement(can_serial_t *s, const can_driver_t *driver, uint32_t now_us)
{
    if (s->node == CAN_NODE_UNASSIGNED && reached(now_us, s->next_periodic_us)) {
        schedule_announce(s, now_us);
        s->next_periodic_us = now_us + CAN_SERIAL_ANNOUNCE_PERIOD_US + next_jitter_us(s);
    }
    if (!s->announce_due || !reached(now_us, s->announce_at_us)) {
        return;
    }
    can_frame_t pair[2];
    can_service_announce(s->uid, s->node, pair);
    while (s->announce_sent < 2) {
        if (!driver->send(driver->ctx, &pair[s->announce_sent])) {
            return;  /* the controller is full: the rest next poll */
        }
        s->announce_sent++;
    }
    s->announce_sent = 0;
    s->announce_due = false;
    s->stats.announcements++;
}

bool can_serial_poll(can_serial_t *s, const can_driver_t *driver, uint32_t now_us,
                     uint8_t *assigned)
{
    bool changed = false;
    can_frame_t frame;
    uint8_t out[CAN_MAVLINK_FRAME_MAX];
    for (unsigned i = 0; i < RX_FRAMES_PER_POLL && driver->receive(driver->ctx, &frame); i++) {
        can_id_fields_t f;
        if (!can_id_unpack(frame.id, &f)) {
            continue;  /* foreign equipment on the bus */
        }
        if (f.service) {
            changed = take_service(s, &frame, now_us, assigned) || changed;
            continue;
        }
        size_t n = can_rx_feed(&s->rx, &frame, now_us, out, NULL);
        if (n > 0) {
            rx_push(s, out, n);
        }
    }
    if (reached(now_us, s->next_expire_us)) {
        can_rx_expire(&s->rx, now_us);
        s->next_expire_us = now_us + CAN_SERIAL_EXPIRE_US;
    }
    send_announcement(s, driver, now_us);
    /* A frame that waited for room in the queue may fit now that fragments leave. */
    can_tx_poll(&s->tx, driver);
    size_t expected = pending_expected(s);
    if (expected != 0 && s->pending_len == expected && flush_pending(s)) {
        can_tx_poll(&s->tx, driver);
    }
    return changed;
}

void can_serial_restart_partial(can_serial_t *s)
{
    can_tx_restart_partial(&s->tx);
}

uint32_t can_serial_frames_lost(const can_serial_t *s)
{
    return s->rx.stats.frames_lost + s->stats.frames_dropped_rx_full;
}
