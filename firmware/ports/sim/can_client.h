/* The sim port's CAN controller: a socketcand-protocol client of the bus simulator (tdcr.can.busim). */
#ifndef TDCR_SIM_CAN_CLIENT_H
#define TDCR_SIM_CAN_CLIENT_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/can_transport.h"

#define SIM_CAN_IN_BYTES 32768   /* received protocol text not parsed yet                    */
#define SIM_CAN_OUT_BYTES 65536  /* protocol text not yet taken by the socket                */
#define SIM_CAN_SEND_MAX 64      /* longest `< send ... >` line (8 data bytes)               */

typedef struct {
    int fd;                      /* -1 when not connected (never was, or the bus went away)  */
    char in[SIM_CAN_IN_BYTES];
    size_t in_len, in_pos;       /* text in in[in_pos..in_len) is not parsed yet             */
    char out[SIM_CAN_OUT_BYTES];
    size_t out_len;
    uint32_t frames_received, frames_sent, lines_ignored;
} sim_can_client_t;

/* Connect to HOST:PORT:CHANNEL (socketcand: `< hi >`, open CHANNEL, rawmode), waiting up to
 * timeout_ms for each step; false with a message on stderr on failure. Afterwards nothing
 * blocks: the socket is non-blocking. */
bool sim_can_connect(sim_can_client_t *c, const char *spec, int timeout_ms);

/* Take what the socket has received (call once per loop slice, before polling the transport). */
void sim_can_pump(sim_can_client_t *c);

/* Give queued `< send >` lines to the socket as far as it takes them (after the transport). */
void sim_can_flush(sim_can_client_t *c);

/* The driver seam over this client: send() queues a `< send >` line, receive() parses the next
 * `< frame >` line. Frames leave in send order (the bus simulator keeps a FIFO per node). */
can_driver_t sim_can_driver(sim_can_client_t *c);

void sim_can_close(sim_can_client_t *c);

#endif /* TDCR_SIM_CAN_CLIENT_H */
