/* MAVLink frames over the board's byte stream: the resynchronizing receiver in, whole frames out
 * through a ring that keeps room for replies. Knows nothing of what the frames mean. */
#ifndef TDCR_CORE_TRANSPORT_H
#define TDCR_CORE_TRANSPORT_H

#include <stdbool.h>
#include <stdint.h>

/* One serial link, channel 0; only the transport's own buffers, so the fuzzer can reset it. */
#define MAVLINK_COMM_NUM_BUFFERS 1
/* Signing: mavgen's code signs our frames (mavlink_finalize_message_buffer, with the one
 * channel status below) using our SHA-256; incoming signatures are checked by core/signing.c,
 * which also evicts streams and keeps a floor across reboots (mavgen's check does neither). */
#define MAVLINK_NO_SIGNATURE_CHECK
#define MAVLINK_GET_CHANNEL_STATUS
#include "core/sha256.h"
#include "mavlink_types.h"
/* One channel status for every file (mavgen's default is a static copy per translation unit). */
mavlink_status_t *mavlink_get_channel_status(uint8_t chan);
#include "tdcr/mavlink.h"
/* The resynchronizing receiver (hand-written, beside the dialect; relative to this file so every
 * build that compiles the core finds it without another include path). */
#include "../../protocol/c/tdcr_rx.h"

#define TRANSPORT_TX_BUFFER 2048     /* bytes waiting for the serial port                     */
#define TRANSPORT_TX_RESERVE 600     /* kept free for replies: telemetry never fills it        */

/* What a frame is, for the transmit ring: a reply (ACK, PARAM_VALUE, STATUSTEXT, heartbeat) may
 * use the whole ring, telemetry leaves TRANSPORT_TX_RESERVE free and is dropped (counted). */
typedef enum { TRANSPORT_REPLY, TRANSPORT_TELEMETRY } transport_class_t;

typedef struct {
    uint8_t sysid, compid;           /* our MAVLink address                                    */
    tdcr_rx_t rx;                    /* parser: resynchronizes after any bad or cut frame       */
    mavlink_message_t rx_frame;      /* last complete frame                                    */
    uint8_t tx[TRANSPORT_TX_BUFFER]; /* ring of serialized frames                              */
    uint16_t tx_head, tx_len;
    uint32_t frames_dropped_tx;      /* telemetry frames that found no room                     */
} transport_t;

/* Called for every complete frame, in the order received. */
typedef void (*transport_handler_t)(void *context, const mavlink_message_t *frame);

/* Reset the receiver and the ring; frames go out as sysid/compid, MAVLink 2 only. */
void transport_init(transport_t *t, uint8_t sysid, uint8_t compid);

/* Parse received bytes and hand every complete frame to handler. */
void transport_receive(transport_t *t, const uint8_t *bytes, uint32_t len,
                       transport_handler_t handler, void *context);

/* Read what the board received (hal_serial_read) into transport_receive. */
void transport_poll(transport_t *t, transport_handler_t handler, void *context);

/* Serialize a packed frame into the ring, whole or not at all; false when it found no room. */
bool transport_send(transport_t *t, const mavlink_message_t *msg, transport_class_t kind);

/* Bytes free in the ring, and bytes waiting in it. */
uint16_t transport_room(const transport_t *t);
uint16_t transport_pending(const transport_t *t);

/* Push queued bytes to the board (hal_serial_write) as far as it takes them. */
void transport_flush(transport_t *t);

/* Whether a message's target (system, component; 0 = any) is us. */
bool transport_addressed_to_us(const transport_t *t, uint8_t target_system,
                               uint8_t target_component);

#endif /* TDCR_CORE_TRANSPORT_H */
