/* What the controller does with each frame from a host: commands (with their ACK), parameter
 * reads and writes, cable setpoints, TIMESYNC; the commander rule and the safety checks on each. */
#ifndef TDCR_CORE_DISPATCH_H
#define TDCR_CORE_DISPATCH_H

#include "core/transport.h"

struct node;

/* A transport_handler_t: context is the node. Acts on frames addressed to us, ignores others. */
void dispatch_frame(void *node, const mavlink_message_t *frame);

/* The receiver's check of signed frames (tdcr_rx_signed_check_t, context the node): the
 * signature made with our key; remembered for the dispatch_frame call that follows. */
bool dispatch_signature_ok(void *node, const mavlink_message_t *frame);

#endif /* TDCR_CORE_DISPATCH_H */
