/* Fault bits shared by every core module; the values are the dialect's TDCR_FAULT flags. */
#ifndef TDCR_CORE_FAULTS_H
#define TDCR_CORE_FAULTS_H

#include <stdint.h>

/*
 * Latched bits stay set until the clear-faults command (and their cause is gone), so a
 * transient problem is never lost between two telemetry samples. Any latched bit blocks
 * arming, and one raised while ARMED or HOMING switches the outputs off (state FAULT).
 * link.c checks at compile time that these equal the generated TDCR_FAULT_* values.
 */
enum {
    FAULT_WATCHDOG_EXPIRED = 1u << 0,   /* armed without a valid setpoint: held, disarmed  */
    FAULT_ENCODER_STALL = 1u << 1,      /* driven, encoder did not move                     */
    FAULT_ENCODER_JUMP = 1u << 2,       /* encoder moved more than physically possible      */
    FAULT_STROKE_LIMIT = 1u << 3,       /* beyond a soft stroke limit while driving outward */
    FAULT_SETPOINT_INVALID = 1u << 4,   /* setpoint rejected; the robot did not move on it  */
    FAULT_PARAM_STORE_CORRUPT = 1u << 5,/* no valid parameter set in flash: defaults in use */
    FAULT_OVERCURRENT = 1u << 6,        /* reserved for boards with current sensing         */
    FAULT_LOOP_OVERRUN = 1u << 7,       /* a control tick took longer than allowed          */
    FAULT_NOT_HOMED = 1u << 8,          /* condition, not latched: positions unreferenced   */
    FAULT_HW_WATCHDOG_RESET = 1u << 9,  /* last reset came from the hardware watchdog       */
    FAULT_CONFIG_INVALID = 1u << 10,    /* parameters inconsistent: outputs stay off        */
    FAULT_HOMING_FAILED = 1u << 11,     /* no end stop within the homing travel and time    */
    FAULT_PARAM_STORE_WRITE = 1u << 12, /* saving parameters failed; old copy kept          */
    FAULT_ESTOP = 1u << 13,             /* e-stop commanded or the e-stop input asserted    */
    FAULT_FOLLOWING_ERROR = 1u << 14,   /* measured stayed too far from the reference       */
    FAULT_ENCODER_DIRECTION = 1u << 15, /* driven one way, encoder moved the other or not   */
};

/* Bits that are conditions (recomputed, never latched, not cleared by command). */
#define FAULT_CONDITIONS (FAULT_NOT_HOMED)

typedef uint32_t fault_mask_t;

#endif /* TDCR_CORE_FAULTS_H */
