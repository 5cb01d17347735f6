/* MAVLink link: parses the byte stream from the host, dispatches messages and commands, and
 * schedules everything the controller sends (heartbeat, telemetry, replies). */
#ifndef TDCR_CORE_LINK_H
#define TDCR_CORE_LINK_H

#include <stdbool.h>
#include <stdint.h>

/* One serial link, channel 0; only the link's own buffers, so the fuzzer can reset it. */
#define MAVLINK_COMM_NUM_BUFFERS 1
#include "tdcr/mavlink.h"
/* The resynchronizing receiver (hand-written, beside the dialect; relative to this file so every
 * build that compiles the core finds it without another include path). */
#include "../../protocol/c/tdcr_rx.h"

#include "core/commander.h"

#define LINK_TX_BUFFER 2048          /* bytes waiting for the serial port                    */
#define LINK_TX_RESERVE 600          /* kept free for replies: telemetry never fills it       */

typedef struct {
    uint8_t sysid, compid;
    tdcr_rx_t rx;                    /* parser: resynchronizes after any bad or cut frame       */
    mavlink_message_t rx_frame;      /* last complete frame                                    */
    commander_t commander;           /* the host that drives this controller, if any           */
    uint64_t foreign_setpoint_notice_us; /* last STATUSTEXT about another host's setpoints     */
    uint8_t tx[LINK_TX_BUFFER];      /* ring of serialized frames                              */
    uint16_t tx_head, tx_len;
    uint64_t next_heartbeat_us;
    int64_t cable_state_interval_us; /* <= 0: off                                               */
    int64_t status_interval_us;
    uint64_t next_cable_state_us, next_status_us;
    int32_t param_stream_next;       /* next index of a PARAM_REQUEST_LIST stream, -1 idle     */
    uint8_t segment_info_pending;    /* bit per local segment                                  */
    bool autopilot_version_pending;
    uint32_t frames_dropped_tx;      /* telemetry frames that found no room                     */
} link_t;

struct app;

/* Reset the link: parser, schedules (heartbeat due now), one SEGMENT_INFO per segment queued. */
void link_init(link_t *link, uint8_t sysid, uint8_t compid, uint64_t now_us);

/* Parse received bytes and act on every complete frame addressed to us. */
void link_receive(struct app *app, const uint8_t *bytes, uint32_t len, uint64_t now_us);

/* Queue what is due (heartbeat, telemetry, STATUSTEXT, parameter stream) and push queued bytes
 * to the serial port as far as it takes them. */
void link_transmit(struct app *app, uint64_t now_us);

/* Bytes still waiting to go out. */
uint16_t link_tx_pending(const link_t *link);

#endif /* TDCR_CORE_LINK_H */
