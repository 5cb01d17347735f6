/* MAVLink 2 over CAN (docs/can.md): id packing, fragmentation, per-source reassembly, TX scheduling. */
#include "core/can_transport.h"

#include <string.h>

#define MAVLINK2_STX 0xFDu
#define MAVLINK2_HEADER_LEN 10u
#define MAVLINK2_CRC_LEN 2u
#define MAVLINK2_SIGNATURE_LEN 13u
#define MAVLINK2_IFLAG_SIGNED 0x01u

/* ---- Id layout ------------------------------------------------------------------------ */

uint32_t can_id_pack(const can_id_fields_t *f)
{
    uint32_t id = ((uint32_t)(f->priority & 0x7u) << CAN_ID_PRIORITY_SHIFT) |
                  ((uint32_t)(f->service ? 1u : 0u) << CAN_ID_SERVICE_SHIFT) |
                  ((uint32_t)(f->source & CAN_ID_NODE_MASK) << CAN_ID_SOURCE_SHIFT) |
                  ((uint32_t)(f->destination & CAN_ID_NODE_MASK) << CAN_ID_DEST_SHIFT);
    if (f->service) {
        id |= (uint32_t)f->tag & CAN_ID_TAG_MASK;
    } else {
        id |= ((uint32_t)f->kind & 0x3u) << CAN_ID_KIND_SHIFT;
        id |= ((uint32_t)f->counter & CAN_ID_COUNTER_MASK) << CAN_ID_COUNTER_SHIFT;
    }
    return id;
}

bool can_id_unpack(uint32_t id, can_id_fields_t *f)
{
    if (id & ~CAN_ID_MASK) {
        return false;
    }
    *f = (can_id_fields_t){
        .priority = (uint8_t)((id >> CAN_ID_PRIORITY_SHIFT) & 0x7u),
        .service = ((id >> CAN_ID_SERVICE_SHIFT) & 1u) != 0,
        .source = (uint8_t)((id >> CAN_ID_SOURCE_SHIFT) & CAN_ID_NODE_MASK),
        .destination = (uint8_t)((id >> CAN_ID_DEST_SHIFT) & CAN_ID_NODE_MASK),
    };
    if (f->service) {
        f->tag = (uint16_t)(id & CAN_ID_TAG_MASK);
        return true;
    }
    f->kind = (can_kind_t)((id >> CAN_ID_KIND_SHIFT) & 0x3u);
    f->counter = (uint8_t)((id >> CAN_ID_COUNTER_SHIFT) & CAN_ID_COUNTER_MASK);
    /* Reserved bits set: a newer layout, or a foreign protocol on the same bus. */
    return (id & CAN_ID_RESERVED_MASK) == 0;
}

/* Message ids are fixed by common.xml and protocol/tdcr.xml; tests/host checks this table
 * against the Python one (tdcr.can.framing.PRIORITY_BY_NAME) through the golden vectors. */
static const struct {
    uint32_t msgid;
    uint8_t priority;
} priority_table[] = {
    {76, CAN_PRIORITY_COMMAND},       /* COMMAND_LONG (carries MAV_CMD_TDCR_ESTOP)      */
    {75, CAN_PRIORITY_COMMAND},       /* COMMAND_INT                                    */
    {31100, CAN_PRIORITY_SETPOINT},   /* TDCR_CABLE_SETPOINT                            */
    {77, CAN_PRIORITY_TIMING},        /* COMMAND_ACK                                    */
    {111, CAN_PRIORITY_TIMING},       /* TIMESYNC: queueing delay would skew the offset */
    {0, CAN_PRIORITY_LIVENESS},       /* HEARTBEAT                                      */
    {253, CAN_PRIORITY_LIVENESS},     /* STATUSTEXT (fault announcements)               */
    {31101, CAN_PRIORITY_TELEMETRY},  /* TDCR_CABLE_STATE                               */
    {31103, CAN_PRIORITY_TELEMETRY},  /* TDCR_CONTROLLER_STATUS                         */
    {20, CAN_PRIORITY_CONFIG},        /* PARAM_REQUEST_READ                             */
    {21, CAN_PRIORITY_CONFIG},        /* PARAM_REQUEST_LIST                             */
    {22, CAN_PRIORITY_CONFIG},        /* PARAM_VALUE                                    */
    {23, CAN_PRIORITY_CONFIG},        /* PARAM_SET                                      */
    {31102, CAN_PRIORITY_CONFIG},     /* TDCR_SEGMENT_INFO                              */
    {148, CAN_PRIORITY_CONFIG},       /* AUTOPILOT_VERSION                              */
};

uint8_t can_priority_for_msgid(uint32_t msgid)
{
    for (size_t i = 0; i < sizeof priority_table / sizeof priority_table[0]; i++) {
        if (priority_table[i].msgid == msgid) {
            return priority_table[i].priority;
        }
    }
    return CAN_PRIORITY_OTHER;
}

uint8_t can_fd_round_up(uint8_t n)
{
    static const uint8_t fd_lengths[] = {8, 12, 16, 20, 24, 32, 48, 64};
    if (n <= 8) {
        return n;
    }
    for (size_t i = 0; i < sizeof fd_lengths; i++) {
        if (n <= fd_lengths[i]) {
            return fd_lengths[i];
        }
    }
    return CAN_FD_MAX_DATA;
}

static bool valid_max_data(uint8_t max_data)
{
    return max_data == CAN_CLASSIC_MAX_DATA ||
           (max_data > CAN_CLASSIC_MAX_DATA && max_data <= CAN_FD_MAX_DATA &&
            can_fd_round_up(max_data) == max_data);
}

/* ---- Fragmentation -------------------------------------------------------------------- */

size_t can_mavlink_frame_length(const uint8_t *buf, size_t available)
{
    if (available < 3 || buf[0] != MAVLINK2_STX || (buf[2] & ~MAVLINK2_IFLAG_SIGNED) != 0) {
        return 0;
    }
    return MAVLINK2_HEADER_LEN + buf[1] + MAVLINK2_CRC_LEN +
           ((buf[2] & MAVLINK2_IFLAG_SIGNED) ? MAVLINK2_SIGNATURE_LEN : 0u);
}

size_t can_fragment_count(size_t len, uint8_t max_data)
{
    if (len == 0 || max_data == 0) {
        return 0;
    }
    return (len + max_data - 1u) / max_data;
}

bool can_fragment(const uint8_t *frame, size_t len, size_t index, uint8_t source,
                  uint8_t destination, uint8_t max_data, can_frame_t *out)
{
    if (!valid_max_data(max_data) || len < CAN_MAVLINK_FRAME_MIN || len > CAN_MAVLINK_FRAME_MAX ||
        can_mavlink_frame_length(frame, len) != len) {
        return false;
    }
    size_t count = can_fragment_count(len, max_data);
    if (index >= count) {
        return false;
    }
    uint32_t msgid = (uint32_t)frame[7] | ((uint32_t)frame[8] << 8) | ((uint32_t)frame[9] << 16);
    can_kind_t kind = count == 1 ? CAN_KIND_SINGLE
                      : index == 0 ? CAN_KIND_START
                      : index == count - 1 ? CAN_KIND_END
                                           : CAN_KIND_MIDDLE;
    can_id_fields_t fields = {
        .priority = can_priority_for_msgid(msgid),
        .source = source,
        .destination = destination,
        .kind = kind,
        .counter = (uint8_t)(index & CAN_ID_COUNTER_MASK),
    };
    size_t offset = index * max_data;
    size_t n = len - offset < max_data ? len - offset : max_data;
    memset(out, 0, sizeof *out);
    out->id = can_id_pack(&fields);
    memcpy(out->data, frame + offset, n);
    /* CAN FD carries only some lengths: pad the last fragment; the header length trims it. */
    out->dlc = max_data > CAN_CLASSIC_MAX_DATA ? can_fd_round_up((uint8_t)n) : (uint8_t)n;
    return true;
}

/* ---- Reassembly ----------------------------------------------------------------------- */

void can_rx_init(can_rx_t *rx, uint8_t node_id, uint32_t timeout_us)
{
    memset(rx, 0, sizeof *rx);
    rx->node_id = node_id;
    rx->timeout_us = timeout_us ? timeout_us : CAN_RX_TIMEOUT_DEFAULT_US;
}

static bool timed_out(const can_rx_t *rx, const can_rx_slot_t *slot, uint32_t now_us)
{
    return (uint32_t)(now_us - slot->last_us) > rx->timeout_us;
}

static can_rx_slot_t *find_slot(can_rx_t *rx, uint8_t source, uint8_t priority)
{
    for (size_t i = 0; i < CAN_RX_SLOTS; i++) {
        can_rx_slot_t *slot = &rx->slots[i];
        if (slot->state != CAN_SLOT_FREE && slot->source == source && slot->priority == priority) {
            return slot;
        }
    }
    return NULL;
}

/* A free slot, else the least recently used one not assembling, else a timed-out partial. */
static can_rx_slot_t *allocate_slot(can_rx_t *rx, uint8_t source, uint8_t priority,
                                    uint32_t now_us)
{
    can_rx_slot_t *best = NULL;
    for (size_t i = 0; i < CAN_RX_SLOTS; i++) {
        can_rx_slot_t *slot = &rx->slots[i];
        if (slot->state == CAN_SLOT_FREE) {
            best = slot;
            break;
        }
        bool reusable = slot->state != CAN_SLOT_ASSEMBLING || timed_out(rx, slot, now_us);
        if (reusable && (best == NULL || (int32_t)(slot->last_us - best->last_us) < 0)) {
            best = slot;
        }
    }
    if (best == NULL) {
        return NULL;
    }
    if (best->state == CAN_SLOT_ASSEMBLING) {
        rx->stats.dropped_timeout++;
        rx->stats.frames_lost++;
    }
    memset(best, 0, sizeof *best);
    best->state = CAN_SLOT_IDLE;
    best->source = source;
    best->priority = priority;
    best->last_us = now_us;
    return best;
}

/* Abandon the partial frame of slot; its remaining fragments are discarded without counting. */
static void drop_partial(can_rx_t *rx, can_rx_slot_t *slot, uint32_t *reason)
{
    (*reason)++;
    rx->stats.frames_lost++;
    slot->state = CAN_SLOT_DISCARDING;
}

/* The same fragment again (CAN can deliver a frame twice after an error in its last bit). */
static bool is_duplicate(const can_rx_slot_t *slot, const can_id_fields_t *f,
                         const can_frame_t *frame)
{
    if (slot->last_copied == 0 || f->counter != slot->last_counter || f->kind != slot->last_kind ||
        frame->dlc != slot->last_dlc) {
        return false;
    }
    return memcmp(slot->data + slot->len - slot->last_copied, frame->data, slot->last_copied) == 0;
}

static void remember_fragment(can_rx_slot_t *slot, const can_id_fields_t *f,
                              const can_frame_t *frame, size_t copied, uint32_t now_us)
{
    slot->last_counter = f->counter;
    slot->last_kind = f->kind;
    slot->last_dlc = frame->dlc;
    slot->last_copied = (uint8_t)copied;
    slot->last_us = now_us;
}

static size_t deliver(can_rx_t *rx, can_rx_slot_t *slot, uint8_t *out, uint8_t *source)
{
    slot->state = CAN_SLOT_IDLE;
    rx->stats.frames_delivered++;
    memcpy(out, slot->data, slot->len);
    if (source) {
        *source = slot->source;
    }
    return slot->len;
}

/* A start (or single) fragment: begin a new frame in slot. */
static size_t begin_frame(can_rx_t *rx, can_rx_slot_t *slot, const can_id_fields_t *f,
                          const can_frame_t *frame, uint32_t now_us, uint8_t *out, uint8_t *source)
{
    size_t expected = can_mavlink_frame_length(frame->data, frame->dlc);
    slot->len = 0;
    slot->last_copied = 0;
    slot->last_us = now_us;
    if (expected == 0 || f->counter != 0) {
        drop_partial(rx, slot, &rx->stats.dropped_bad_start);
        if (f->kind == CAN_KIND_SINGLE) {
            slot->state = CAN_SLOT_IDLE;
        }
        return 0;
    }
    slot->expected = (uint16_t)expected;
    size_t copied = frame->dlc < expected ? frame->dlc : expected;
    if (f->kind == CAN_KIND_START && frame->dlc >= expected) {
        /* The whole frame fits here, yet the sender announces more fragments. */
        drop_partial(rx, slot, &rx->stats.dropped_overlong);
        return 0;
    }
    memcpy(slot->data, frame->data, copied);
    slot->len = (uint16_t)copied;
    remember_fragment(slot, f, frame, copied, now_us);
    if (f->kind == CAN_KIND_SINGLE) {
        if (frame->dlc < expected) {
            slot->state = CAN_SLOT_IDLE;
            rx->stats.frames_lost++;
            rx->stats.dropped_overlong++; /* header claims more than was sent: cannot be ours */
            return 0;
        }
        return deliver(rx, slot, out, source);
    }
    slot->state = CAN_SLOT_ASSEMBLING;
    return 0;
}

/* A middle or end fragment for a slot that is assembling. */
static size_t continue_frame(can_rx_t *rx, can_rx_slot_t *slot, const can_id_fields_t *f,
                             const can_frame_t *frame, uint32_t now_us, uint8_t *out,
                             uint8_t *source)
{
    if (f->counter != ((slot->last_counter + 1u) & CAN_ID_COUNTER_MASK)) {
        drop_partial(rx, slot, &rx->stats.dropped_gap);
        slot->last_us = now_us;
        return 0;
    }
    size_t missing = (size_t)slot->expected - slot->len;
    if (f->kind == CAN_KIND_MIDDLE) {
        if (frame->dlc >= missing) { /* only an end may complete the frame */
            drop_partial(rx, slot, &rx->stats.dropped_overlong);
            slot->last_us = now_us;
            return 0;
        }
        memcpy(slot->data + slot->len, frame->data, frame->dlc);
        slot->len = (uint16_t)(slot->len + frame->dlc);
        remember_fragment(slot, f, frame, frame->dlc, now_us);
        return 0;
    }
    /* End: exactly the missing bytes, or (CAN FD) the missing bytes padded to a DLC length. */
    if (frame->dlc < missing) {
        drop_partial(rx, slot, &rx->stats.dropped_overlong); /* header and data disagree */
        slot->state = CAN_SLOT_IDLE;
        return 0;
    }
    if (frame->dlc != missing && frame->dlc != can_fd_round_up((uint8_t)missing)) {
        drop_partial(rx, slot, &rx->stats.dropped_overlong);
        slot->state = CAN_SLOT_IDLE;
        return 0;
    }
    memcpy(slot->data + slot->len, frame->data, missing);
    slot->len = slot->expected;
    remember_fragment(slot, f, frame, missing, now_us);
    return deliver(rx, slot, out, source);
}

size_t can_rx_feed(can_rx_t *rx, const can_frame_t *frame, uint32_t now_us, uint8_t *out,
                   uint8_t *source)
{
    can_id_fields_t f;
    if (!can_id_unpack(frame->id, &f) || f.service || frame->dlc > CAN_FRAME_MAX_DATA ||
        (!rx->promiscuous && f.destination != rx->node_id &&
         f.destination != CAN_NODE_BROADCAST)) {
        rx->stats.ignored++;
        return 0;
    }
    rx->stats.fragments++;
    bool starts = f.kind == CAN_KIND_START || f.kind == CAN_KIND_SINGLE;
    can_rx_slot_t *slot = find_slot(rx, f.source, f.priority);

    if (slot && slot->state == CAN_SLOT_ASSEMBLING && timed_out(rx, slot, now_us)) {
        drop_partial(rx, slot, &rx->stats.dropped_timeout);
        slot->last_us = now_us; /* discard the rest of the late frame, don't count it again */
    }
    if (slot && slot->state == CAN_SLOT_DISCARDING && timed_out(rx, slot, now_us)) {
        slot->state = CAN_SLOT_IDLE; /* the discarded frame is long over */
    }
    if (slot && slot->state != CAN_SLOT_DISCARDING && is_duplicate(slot, &f, frame)) {
        rx->stats.duplicates++;
        return 0;
    }

    if (starts) {
        if (slot && slot->state == CAN_SLOT_ASSEMBLING) {
            drop_partial(rx, slot, &rx->stats.dropped_restart);
        }
        if (slot == NULL) {
            slot = allocate_slot(rx, f.source, f.priority, now_us);
        }
        if (slot == NULL) {
            rx->stats.dropped_no_slot++;
            rx->stats.frames_lost++;
            return 0;
        }
        return begin_frame(rx, slot, &f, frame, now_us, out, source);
    }

    if (slot && slot->state == CAN_SLOT_ASSEMBLING) {
        return continue_frame(rx, slot, &f, frame, now_us, out, source);
    }
    if (slot && slot->state == CAN_SLOT_DISCARDING) {
        slot->last_us = now_us;
        if (f.kind == CAN_KIND_END) {
            slot->state = CAN_SLOT_IDLE;
        }
        return 0;
    }
    /* A middle or end with no frame begun: its start was lost. Count the frame once and
     * discard the rest of it. */
    if (slot == NULL) {
        slot = allocate_slot(rx, f.source, f.priority, now_us);
    }
    if (slot != NULL) {
        rx->stats.orphans++;
        rx->stats.frames_lost++;
        slot->last_us = now_us;
        slot->last_copied = 0;
        slot->state = f.kind == CAN_KIND_END ? CAN_SLOT_IDLE : CAN_SLOT_DISCARDING;
    } else if (f.kind == CAN_KIND_END) { /* no slot to remember it by: count at its end only */
        rx->stats.orphans++;
        rx->stats.frames_lost++;
    }
    return 0;
}

void can_rx_expire(can_rx_t *rx, uint32_t now_us)
{
    for (size_t i = 0; i < CAN_RX_SLOTS; i++) {
        can_rx_slot_t *slot = &rx->slots[i];
        if (slot->state == CAN_SLOT_ASSEMBLING && timed_out(rx, slot, now_us)) {
            drop_partial(rx, slot, &rx->stats.dropped_timeout);
        }
    }
}

/* ---- Transmission --------------------------------------------------------------------- */

void can_tx_init(can_tx_t *tx, uint8_t source, uint8_t max_data)
{
    memset(tx, 0, sizeof *tx);
    tx->source = source;
    tx->max_data = valid_max_data(max_data) ? max_data : CAN_CLASSIC_MAX_DATA;
}

bool can_tx_queue(can_tx_t *tx, const uint8_t *frame, size_t len, uint8_t destination)
{
    if (len < CAN_MAVLINK_FRAME_MIN || len > CAN_MAVLINK_FRAME_MAX ||
        can_mavlink_frame_length(frame, len) != len) {
        tx->stats.rejected++;
        return false;
    }
    for (size_t i = 0; i < CAN_TX_FRAMES; i++) {
        can_tx_entry_t *e = &tx->entries[i];
        if (!e->used) {
            uint32_t msgid = (uint32_t)frame[7] | ((uint32_t)frame[8] << 8) |
                             ((uint32_t)frame[9] << 16);
            e->used = true;
            e->priority = can_priority_for_msgid(msgid);
            e->destination = destination;
            e->len = (uint16_t)len;
            e->next_index = 0;
            e->order = tx->next_order++;
            memcpy(e->data, frame, len);
            tx->stats.frames_queued++;
            return true;
        }
    }
    tx->stats.queue_full++;
    return false;
}

static can_tx_entry_t *most_urgent(can_tx_t *tx)
{
    can_tx_entry_t *best = NULL;
    for (size_t i = 0; i < CAN_TX_FRAMES; i++) {
        can_tx_entry_t *e = &tx->entries[i];
        if (!e->used) {
            continue;
        }
        if (best == NULL || e->priority < best->priority ||
            (e->priority == best->priority && (int32_t)(e->order - best->order) < 0)) {
            best = e;
        }
    }
    return best;
}

size_t can_tx_poll(can_tx_t *tx, const can_driver_t *driver)
{
    size_t sent = 0;
    if (tx->source > CAN_NODE_LAST) {
        return 0; /* unassigned: only service frames may be sent (docs/can.md, node identity) */
    }
    for (;;) {
        can_tx_entry_t *e = most_urgent(tx);
        if (e == NULL) {
            return sent;
        }
        can_frame_t frame;
        if (!can_fragment(e->data, e->len, e->next_index, tx->source, e->destination,
                          tx->max_data, &frame)) {
            e->used = false; /* cannot happen for a frame can_tx_queue accepted */
            continue;
        }
        if (!driver->send(driver->ctx, &frame)) {
            return sent;
        }
        sent++;
        tx->stats.frames_sent++;
        e->next_index++;
        if (e->next_index >= can_fragment_count(e->len, tx->max_data)) {
            e->used = false;
        }
    }
}

void can_tx_restart_partial(can_tx_t *tx)
{
    for (size_t i = 0; i < CAN_TX_FRAMES; i++) {
        if (tx->entries[i].used && tx->entries[i].next_index != 0) {
            tx->entries[i].next_index = 0;
            tx->stats.restarts++;
        }
    }
}

bool can_tx_idle(const can_tx_t *tx)
{
    for (size_t i = 0; i < CAN_TX_FRAMES; i++) {
        if (tx->entries[i].used) {
            return false;
        }
    }
    return true;
}

/* ---- Node identity service frames ----------------------------------------------------- */

uint16_t can_uid_tag(const uint8_t uid[CAN_UID_BYTES])
{
    uint16_t crc = 0xFFFFu; /* CRC-16/CCITT-FALSE */
    for (size_t i = 0; i < CAN_UID_BYTES; i++) {
        crc ^= (uint16_t)(uid[i] << 8);
        for (int bit = 0; bit < 8; bit++) {
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
        }
    }
    return (uint16_t)(crc & CAN_ID_TAG_MASK);
}

void can_service_announce(const uint8_t uid[CAN_UID_BYTES], uint8_t node_id, can_frame_t out[2])
{
    can_id_fields_t fields = {
        .priority = CAN_PRIORITY_SERVICE,
        .service = true,
        .source = node_id,
        .destination = CAN_NODE_HOST,
        .tag = can_uid_tag(uid),
    };
    memset(out, 0, 2 * sizeof out[0]);
    out[0].id = out[1].id = can_id_pack(&fields);
    out[0].dlc = out[1].dlc = 8;
    out[0].data[0] = CAN_SERVICE_ANNOUNCE_LO;
    memcpy(&out[0].data[1], uid, 7);
    out[1].data[0] = CAN_SERVICE_ANNOUNCE_HI;
    memcpy(&out[1].data[1], uid + 7, 5);
    out[1].data[6] = node_id;
}

can_service_event_t can_service_receive(can_assign_rx_t *state, const can_frame_t *frame,
                                        const uint8_t uid[CAN_UID_BYTES], uint8_t current_node,
                                        uint8_t *new_node)
{
    can_id_fields_t f;
    if (!can_id_unpack(frame->id, &f) || !f.service || f.source != CAN_NODE_HOST ||
        (f.destination != CAN_NODE_BROADCAST && f.destination != current_node) ||
        frame->dlc < 2) {
        return CAN_SERVICE_EVENT_NONE;
    }
    uint8_t op = frame->data[0];
    bool lo_matched = state->lo_matched;
    state->lo_matched = false; /* an ASSIGN_HI must follow its ASSIGN_LO directly */
    switch (op) {
    case CAN_SERVICE_QUERY:
        return (frame->data[1] == 1 || current_node == CAN_NODE_UNASSIGNED)
                   ? CAN_SERVICE_EVENT_QUERY
                   : CAN_SERVICE_EVENT_NONE;
    case CAN_SERVICE_ASSIGN_LO:
        state->lo_matched = frame->dlc >= 8 && memcmp(&frame->data[1], uid, 7) == 0;
        return CAN_SERVICE_EVENT_NONE;
    case CAN_SERVICE_ASSIGN_HI: {
        uint8_t node = frame->dlc >= 7 ? frame->data[6] : 0;
        bool valid = (node >= CAN_NODE_FIRST && node <= CAN_NODE_LAST) ||
                     node == CAN_NODE_UNASSIGNED;
        if (lo_matched && valid && memcmp(&frame->data[1], uid + 7, 5) == 0) {
            *new_node = node;
            return CAN_SERVICE_EVENT_ASSIGNED;
        }
        return CAN_SERVICE_EVENT_NONE;
    }
    default:
        return CAN_SERVICE_EVENT_NONE;
    }
}
