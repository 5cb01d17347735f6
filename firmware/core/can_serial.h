/* The link's serial byte stream carried over the CAN transport, with the node-identity protocol. */
#ifndef TDCR_CORE_CAN_SERIAL_H
#define TDCR_CORE_CAN_SERIAL_H

/*
 * A port with a CAN bus backs hal_serial_write/hal_serial_read with this (docs/can.md):
 * - write: the link's bytes are split into whole MAVLink 2 frames, each queued for the host in
 *   the transport's priority queue; a frame that finds the queue full waits (write accepts no
 *   more bytes meanwhile), so the link's own buffer absorbs bursts.
 * - read: frames reassembled from the bus, addressed to this node or broadcast, as bytes.
 * - identity: an unassigned controller (no node id) sends no MAVLink, announces its unique id at
 *   boot and every second (with jitter from the uid), answers QUERY after (tag mod 64) ms, and
 *   takes the node id an ASSIGN gives it; the port then stores it (CAN_NODE_ID) and saves.
 * Everything runs in the main loop: the driver seam is polled, never called from here in an ISR.
 */

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/can_transport.h"

#ifndef CAN_SERIAL_RX_BYTES
#define CAN_SERIAL_RX_BYTES 1024            /* reassembled bytes waiting for the link           */
#endif
#define CAN_SERIAL_ANNOUNCE_PERIOD_US 1000000u /* unassigned: announce this often ...          */
#define CAN_SERIAL_ANNOUNCE_JITTER_MS 100u    /* ... plus 0..100 ms drawn from the uid          */
#define CAN_SERIAL_EXPIRE_US 20000u           /* sweep for stalled partial frames this often    */

typedef struct {
    uint32_t frames_dropped_unassigned;  /* MAVLink frames written while we had no node id      */
    uint32_t frames_dropped_rx_full;     /* reassembled frames that did not fit the byte ring   */
    uint32_t bytes_skipped;              /* written bytes that began no MAVLink 2 frame         */
    uint32_t announcements;              /* ANNOUNCE pairs sent                                  */
    uint32_t assignments;                /* node ids taken from an ASSIGN                        */
} can_serial_stats_t;

typedef struct {
    can_tx_t tx;
    can_rx_t rx;
    can_assign_rx_t assign;
    uint8_t uid[CAN_UID_BYTES];
    uint8_t node;                        /* 1..125, or CAN_NODE_UNASSIGNED                      */
    uint32_t jitter_state;               /* per-node sequence of announce jitters               */

    uint8_t pending[CAN_MAVLINK_FRAME_MAX]; /* frame being collected from write()             */
    uint16_t pending_len;

    uint8_t rx_bytes[CAN_SERIAL_RX_BYTES];  /* ring: head = next write, tail = next read       */
    uint16_t rx_head, rx_tail;

    bool announce_due;
    uint32_t announce_at_us;             /* when announce_due: send at or after this time       */
    uint8_t announce_sent;               /* frames of the current ANNOUNCE pair already sent    */
    uint32_t next_periodic_us;           /* unassigned: time of the next periodic announcement  */
    uint32_t next_expire_us;
    can_serial_stats_t stats;
} can_serial_t;

/* Start with this chip's uid and node id (CAN_NODE_UNASSIGNED if none); the first announcement
 * goes out on the first poll. max_data is 8 (classic CAN) or a CAN FD length. */
void can_serial_init(can_serial_t *s, const uint8_t uid[CAN_UID_BYTES], uint8_t node,
                     uint8_t max_data, uint32_t now_us);

/* hal_serial_write: take up to len bytes of the link's MAVLink 2 stream; returns how many. */
size_t can_serial_write(can_serial_t *s, const uint8_t *buf, size_t len);

/* hal_serial_read: copy up to max reassembled bytes into buf; returns how many. */
size_t can_serial_read(can_serial_t *s, uint8_t *buf, size_t max);

/* Move frames between the bus and the buffers: every received frame (MAVLink fragments to
 * reassembly, identity frames to can_service_receive), then due announcements, then queued
 * fragments as far as the driver takes them. Returns true and sets *assigned when the host gave
 * this node a new id (CAN_NODE_UNASSIGNED: it took the id away); the port persists it. */
bool can_serial_poll(can_serial_t *s, const can_driver_t *driver, uint32_t now_us,
                     uint8_t *assigned);

/* MAVLink frames from the bus known lost on the way to the link (reassembly drops, orphans,
 * no room in the byte ring): the CAN share of the loss the controller reports. */
uint32_t can_serial_frames_lost(const can_serial_t *s);

/* Bus-off recovery or a mailbox abort: resend partly sent frames from their first fragment. */
void can_serial_restart_partial(can_serial_t *s);

#endif /* TDCR_CORE_CAN_SERIAL_H */
