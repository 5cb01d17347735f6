/* What the controller sends on its own: heartbeat, cable state and controller status at their
 * rates, segment info, the parameter list stream, STATUSTEXT; and the replies other modules ask
 * for (PARAM_VALUE). Builds frames from a snapshot of the controller taken under the lock. */
#ifndef TDCR_CORE_TELEMETRY_H
#define TDCR_CORE_TELEMETRY_H

#include <stdbool.h>
#include <stdint.h>

#include "core/transport.h"

struct node;

typedef struct {
    uint64_t next_heartbeat_us;
    int64_t cable_state_interval_us; /* <= 0: off                                               */
    int64_t status_interval_us;
    uint64_t next_cable_state_us, next_status_us;
    int32_t param_stream_next;       /* next index of a PARAM_REQUEST_LIST stream, -1 idle     */
    uint8_t segment_info_pending;    /* bit per local segment                                  */
    bool autopilot_version_pending;
} telemetry_t;

/* Schedules reset: heartbeat and status due now, one SEGMENT_INFO per segment queued. */
void telemetry_init(telemetry_t *t, uint64_t now_us);

/* Queue what is due and push the ring to the board. */
void telemetry_service(struct node *n, uint64_t now_us);

/* Queued STATUSTEXTs out now, so a reason reaches the host before the reply it explains. */
void telemetry_send_events(transport_t *t);

/* PARAM_VALUE of parameter id (the value in force); false if it found no room. */
bool telemetry_send_param_value(transport_t *t, int id);

/* Start streaming every parameter (PARAM_REQUEST_LIST), one per main-loop pass. */
void telemetry_stream_params(telemetry_t *t);

/* MAV_CMD_SET_MESSAGE_INTERVAL and MAV_CMD_REQUEST_MESSAGE; a MAV_RESULT. */
uint8_t telemetry_set_interval(telemetry_t *t, float msg_id, float interval_us);
uint8_t telemetry_request_message(struct node *n, float msg_id, float param2);

#endif /* TDCR_CORE_TELEMETRY_H */
