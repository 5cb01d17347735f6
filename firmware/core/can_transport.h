/* MAVLink 2 over CAN (docs/can.md): 29-bit id layout, fragmentation, per-source reassembly, TX scheduling. */
#ifndef TDCR_CORE_CAN_TRANSPORT_H
#define TDCR_CORE_CAN_TRANSPORT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

/* ---- Sizes ---------------------------------------------------------------------------- */
#define CAN_CLASSIC_MAX_DATA 8      /* classic CAN 2.0B payload                              */
#define CAN_FD_MAX_DATA 64          /* CAN FD payload                                        */
#define CAN_FRAME_MAX_DATA CAN_FD_MAX_DATA
#define CAN_MAVLINK_FRAME_MAX 280   /* MAVLink 2: 10 header + 255 payload + 2 CRC + 13 signature */
#define CAN_MAVLINK_FRAME_MIN 12    /* header + CRC with an empty payload                    */

#ifndef CAN_RX_SLOTS
#define CAN_RX_SLOTS 8              /* (source, priority) pairs reassembled at the same time */
#endif
#ifndef CAN_TX_FRAMES
#define CAN_TX_FRAMES 6             /* MAVLink frames waiting to be sent                     */
#endif
#define CAN_RX_TIMEOUT_DEFAULT_US 100000u

/* ---- Node ids (7 bits) ---------------------------------------------------------------- */
#define CAN_NODE_HOST 0
#define CAN_NODE_FIRST 1
#define CAN_NODE_LAST 125
#define CAN_NODE_UNASSIGNED 126     /* source of a controller that has no node id yet       */
#define CAN_NODE_BROADCAST 127      /* destination: every node                               */

/* ---- The 29-bit extended id ------------------------------------------------------------
 *   28..26 priority (0 wins arbitration)   25 service (1: node-identity frame)
 *   24..18 source node                      17..11 destination node
 *   10..9  kind (fragment position)          8..4  counter (fragment index mod 32)
 *    3..0  reserved, sent as 0 (frames with other values are ignored)
 * Service frames use bits 10..0 for the sender's uid tag instead of kind/counter/reserved. */
#define CAN_ID_PRIORITY_SHIFT 26
#define CAN_ID_SERVICE_SHIFT 25
#define CAN_ID_SOURCE_SHIFT 18
#define CAN_ID_DEST_SHIFT 11
#define CAN_ID_KIND_SHIFT 9
#define CAN_ID_COUNTER_SHIFT 4
#define CAN_ID_NODE_MASK 0x7Fu
#define CAN_ID_COUNTER_MASK 0x1Fu
#define CAN_ID_RESERVED_MASK 0xFu
#define CAN_ID_TAG_MASK 0x7FFu
#define CAN_ID_MASK 0x1FFFFFFFu

#define CAN_PRIORITY_COMMAND 0      /* COMMAND_LONG/INT: e-stop, arm, home                   */
#define CAN_PRIORITY_SETPOINT 1     /* TDCR_CABLE_SETPOINT                                   */
#define CAN_PRIORITY_TIMING 2       /* COMMAND_ACK, TIMESYNC                                 */
#define CAN_PRIORITY_LIVENESS 3     /* HEARTBEAT, STATUSTEXT                                 */
#define CAN_PRIORITY_TELEMETRY 4    /* TDCR_CABLE_STATE, TDCR_CONTROLLER_STATUS              */
#define CAN_PRIORITY_CONFIG 5       /* PARAM_*, TDCR_SEGMENT_INFO, AUTOPILOT_VERSION         */
#define CAN_PRIORITY_OTHER 6        /* every other message                                   */
#define CAN_PRIORITY_SERVICE 7      /* node-identity service frames                          */

typedef enum {
    CAN_KIND_MIDDLE = 0,            /* neither first nor last fragment                       */
    CAN_KIND_START = 1,             /* first fragment of several                             */
    CAN_KIND_END = 2,               /* last fragment of several                              */
    CAN_KIND_SINGLE = 3,            /* the whole frame in one CAN frame (CAN FD only)        */
} can_kind_t;

/* One CAN frame as the driver seam moves it; dlc is the byte count (0..8, FD up to 64). */
typedef struct {
    uint32_t id;                    /* 29-bit extended id                                    */
    uint8_t dlc;
    uint8_t data[CAN_FRAME_MAX_DATA];
} can_frame_t;

/* The board's CAN controller (bxCAN driver, sim bus client, test fake). Frames of one node
 * must leave in the order send() accepted them (bxCAN: TXFP = 1). Neither call blocks. */
typedef struct {
    bool (*send)(void *ctx, const can_frame_t *frame);  /* false: no room, nothing queued    */
    bool (*receive)(void *ctx, can_frame_t *frame);     /* false: nothing received           */
    void *ctx;
} can_driver_t;

typedef struct {
    uint8_t priority;
    bool service;
    uint8_t source;
    uint8_t destination;
    can_kind_t kind;                /* MAVLink fragments only                                */
    uint8_t counter;                /* MAVLink fragments only                                */
    uint16_t tag;                   /* service frames only                                   */
} can_id_fields_t;

uint32_t can_id_pack(const can_id_fields_t *fields);

/* Split an id into its fields; false if it is not one of ours (reserved bits set). */
bool can_id_unpack(uint32_t id, can_id_fields_t *fields);

/* Arbitration priority of a MAVLink message id (the table in docs/can.md). */
uint8_t can_priority_for_msgid(uint32_t msgid);

/* Payload size rounded up to the next length CAN FD can carry (8..64); n <= 8 stays n. */
uint8_t can_fd_round_up(uint8_t n);

/* ---- Fragmentation -------------------------------------------------------------------- */
/* Total length a MAVLink 2 frame declares in its header, or 0 if buf is not a MAVLink 2 start
 * (needs 3 bytes). */
size_t can_mavlink_frame_length(const uint8_t *buf, size_t available);

/* Fragments needed for a frame of len bytes with max_data bytes per CAN frame. */
size_t can_fragment_count(size_t len, uint8_t max_data);

/* Build fragment index of frame (one whole MAVLink 2 frame, len as its header says) into out.
 * max_data is 8 (classic) or a CAN FD length up to 64. False if the frame or index is invalid. */
bool can_fragment(const uint8_t *frame, size_t len, size_t index, uint8_t source,
                  uint8_t destination, uint8_t max_data, can_frame_t *out);

/* ---- Reassembly ----------------------------------------------------------------------- */
typedef struct {
    uint32_t fragments;             /* MAVLink fragments addressed to us                     */
    uint32_t frames_delivered;      /* complete MAVLink frames handed out                    */
    uint32_t frames_lost;           /* frames known lost: sum of the drop reasons below + orphans */
    uint32_t dropped_gap;           /* partial dropped: counter gap (lost or reordered fragment) */
    uint32_t dropped_restart;       /* partial dropped: a new start from the same source     */
    uint32_t dropped_timeout;       /* partial dropped: no fragment for timeout_us           */
    uint32_t dropped_overlong;      /* more bytes than the header declared or than 280       */
    uint32_t dropped_bad_start;     /* a start that is no MAVLink 2 header                   */
    uint32_t dropped_no_slot;       /* start ignored: every slot busy with a younger partial */
    uint32_t orphans;               /* frames whose start never arrived (seen from the rest) */
    uint32_t duplicates;            /* repeated fragments ignored                            */
    uint32_t ignored;               /* not for us, service frames, foreign ids               */
} can_rx_stats_t;

typedef enum { CAN_SLOT_FREE, CAN_SLOT_IDLE, CAN_SLOT_ASSEMBLING, CAN_SLOT_DISCARDING } can_slot_state_t;

typedef struct {
    can_slot_state_t state;
    uint8_t source;
    uint8_t priority;
    uint8_t last_counter;           /* counter of the newest accepted fragment               */
    uint8_t last_dlc;
    uint8_t last_copied;            /* bytes of the newest fragment stored (FD padding is not) */
    can_kind_t last_kind;
    uint16_t len;                   /* bytes assembled                                       */
    uint16_t expected;              /* length the MAVLink header declares                    */
    uint32_t last_us;               /* time of the newest fragment (timeouts, eviction)      */
    uint8_t data[CAN_MAVLINK_FRAME_MAX];
} can_rx_slot_t;

typedef struct {
    uint8_t node_id;                /* frames to this node or to broadcast are ours          */
    bool promiscuous;               /* take frames to any destination (bus monitor)          */
    uint32_t timeout_us;
    can_rx_slot_t slots[CAN_RX_SLOTS];
    can_rx_stats_t stats;
} can_rx_t;

void can_rx_init(can_rx_t *rx, uint8_t node_id, uint32_t timeout_us);

/* Feed one received CAN frame. When it completes a MAVLink frame, copies it into out (room for
 * CAN_MAVLINK_FRAME_MAX bytes), sets *source (may be NULL) and returns its length; else 0. */
size_t can_rx_feed(can_rx_t *rx, const can_frame_t *frame, uint32_t now_us, uint8_t *out,
                   uint8_t *source);

/* Drop partial frames that have waited longer than the timeout (call now and then). */
void can_rx_expire(can_rx_t *rx, uint32_t now_us);

/* ---- Transmission --------------------------------------------------------------------- */
typedef struct {
    bool used;
    uint8_t priority;
    uint8_t destination;
    uint16_t len;
    uint16_t next_index;            /* next fragment to hand to the driver                   */
    uint32_t order;                 /* queue order: FIFO within one priority                 */
    uint8_t data[CAN_MAVLINK_FRAME_MAX];
} can_tx_entry_t;

typedef struct {
    uint32_t frames_queued;
    uint32_t frames_sent;           /* every fragment accepted by the driver                 */
    uint32_t queue_full;            /* can_tx_queue refused: no free entry                   */
    uint32_t rejected;              /* can_tx_queue refused: not one MAVLink 2 frame         */
    uint32_t restarts;              /* partially sent frames rewound (bus-off recovery)      */
} can_tx_stats_t;

typedef struct {
    uint8_t source;                 /* our node id (CAN_NODE_UNASSIGNED sends nothing)       */
    uint8_t max_data;               /* 8, or a CAN FD length                                 */
    uint32_t next_order;
    can_tx_entry_t entries[CAN_TX_FRAMES];
    can_tx_stats_t stats;
} can_tx_t;

void can_tx_init(can_tx_t *tx, uint8_t source, uint8_t max_data);

/* Copy one whole MAVLink 2 frame into the queue for destination; false if full or invalid. */
bool can_tx_queue(can_tx_t *tx, const uint8_t *frame, size_t len, uint8_t destination);

/* Hand fragments to the driver until it refuses or the queue is empty: always the next fragment
 * of the most urgent frame (lowest priority number, oldest first), so an e-stop overtakes a
 * parameter frame between two fragments and frames of one priority never interleave.
 * Returns the number of fragments sent. */
size_t can_tx_poll(can_tx_t *tx, const can_driver_t *driver);

/* Rewind partially sent frames to their first fragment (after bus-off recovery or a mailbox
 * abort: receivers dropped the partial, a fresh start lets them take the whole frame). */
void can_tx_restart_partial(can_tx_t *tx);

/* True if nothing waits to be sent. */
bool can_tx_idle(const can_tx_t *tx);

/* ---- Node identity service frames (single CAN frames, see docs/can.md) ----------------- */
#define CAN_UID_BYTES 12

typedef enum {
    CAN_SERVICE_QUERY = 1,          /* host -> broadcast: data[1] = 0 unassigned, 1 every node */
    CAN_SERVICE_ANNOUNCE_LO = 2,    /* node -> host: uid[0..6]                               */
    CAN_SERVICE_ANNOUNCE_HI = 3,    /* node -> host: uid[7..11], node id                     */
    CAN_SERVICE_ASSIGN_LO = 4,      /* host -> broadcast: uid[0..6]                          */
    CAN_SERVICE_ASSIGN_HI = 5,      /* host -> broadcast: uid[7..11], new node id            */
} can_service_op_t;

/* 11-bit tag of a uid carried in the id of a node's service frames, so that two unassigned
 * nodes announcing at once send different ids (CRC-16/CCITT-FALSE of the uid, low 11 bits). */
uint16_t can_uid_tag(const uint8_t uid[CAN_UID_BYTES]);

/* The two ANNOUNCE frames of a node (node_id = CAN_NODE_UNASSIGNED when it has none). */
void can_service_announce(const uint8_t uid[CAN_UID_BYTES], uint8_t node_id, can_frame_t out[2]);

/* Controller side of an assignment: keeps the ASSIGN_LO match between two frames. */
typedef struct {
    bool lo_matched;
} can_assign_rx_t;

typedef enum {
    CAN_SERVICE_EVENT_NONE = 0,
    CAN_SERVICE_EVENT_QUERY,        /* the host asks this node to announce itself now        */
    CAN_SERVICE_EVENT_ASSIGNED,     /* the host gave this uid a node id (*new_node)          */
} can_service_event_t;

/* Feed a service frame as a controller with this uid and current node id. */
can_service_event_t can_service_receive(can_assign_rx_t *state, const can_frame_t *frame,
                                        const uint8_t uid[CAN_UID_BYTES], uint8_t current_node,
                                        uint8_t *new_node);

#endif /* TDCR_CORE_CAN_TRANSPORT_H */
