/* What the controller does with each frame from a host: commands (with their ACK), parameter
 * reads and writes, cable setpoints, TIMESYNC; the commander rule and the safety checks on each. */
#ifndef TDCR_CORE_DISPATCH_H
#define TDCR_CORE_DISPATCH_H

#include "core/transport.h"

struct node;

/* A transport_handler_t: context is the node. Acts on frames addressed to us, ignores others. */
void dispatch_frame(void *node, const mavlink_message_t *frame);

#endif /* TDCR_CORE_DISPATCH_H */
