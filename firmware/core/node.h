/* The segment controller's state in one place: the control tick's part, the link's, telemetry's
 * and storage's. Data only: each module's functions live in its own file. */
#ifndef TDCR_CORE_NODE_H
#define TDCR_CORE_NODE_H

#include <stdbool.h>
#include <stdint.h>

#include "core/commander.h"
#include "core/control.h"
#include "core/signing.h"
#include "core/storage.h"
#include "core/telemetry.h"
#include "core/transport.h"
#include "hal/hal.h"

typedef struct node {
    control_t control;               /* the tick's: touched by the main loop only under the lock */
    storage_t storage;
    transport_t transport;
    telemetry_t telemetry;
    commander_t commander;           /* the host that drives this controller, if any            */
    signing_t signing;               /* the key, stream timestamps, refused-frame counters      */
    uint64_t signing_notice_us;      /* last STATUSTEXT about a frame the signing rules refused */
    uint64_t foreign_setpoint_notice_us; /* last STATUSTEXT about another host's setpoints      */
    hal_reset_cause_t reset_cause;
    bool tick_from_interrupt;        /* the port runs control_tick from its timer interrupt      */
    uint64_t boot_us;                /* the cooperative schedule's origin (no timer interrupt)   */
    bool reboot_pending;             /* reboot once the ACK has left                            */
    uint64_t reboot_at_us;
    bool hung;                       /* test-only: the main loop stopped                        */
    bool stack_overflow_pending;     /* test-only: overflow the stack once the ACK has left      */
} node_t;

#endif /* TDCR_CORE_NODE_H */
