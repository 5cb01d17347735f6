/* Fault bits shared by every core module, reported in telemetry and cleared only by command. */
#ifndef TDCR_CORE_FAULTS_H
#define TDCR_CORE_FAULTS_H

#include <stdint.h>

/*
 * Bits latch: once set they stay set until the host sends the clear-faults command, so a
 * transient problem is never lost between two telemetry samples. Any latched bit blocks
 * arming. Bits marked "stops" also move the controller to FAULT (outputs off).
 */
enum {
    FAULT_STALL              = 1u << 0,  /* stops: driven but the encoder did not move       */
    FAULT_ENCODER_JUMP       = 1u << 1,  /* stops: encoder moved faster than physically possible */
    FAULT_HOMING_FAILED      = 1u << 2,  /* stops: homing did not find the end stop in time   */
    FAULT_LOOP_OVERRUN       = 1u << 3,  /* stops: control ticks were missed repeatedly       */
    FAULT_HOST_TIMEOUT       = 1u << 4,  /* armed without a valid setpoint: held, then disarmed */
    FAULT_SETPOINT_REJECTED  = 1u << 5,  /* a setpoint was NaN/inf/out of range: ignored      */
    FAULT_PARAM_STORE_CORRUPT = 1u << 6, /* stored parameters unreadable: booted with defaults */
    FAULT_PARAM_STORE_WRITE  = 1u << 7,  /* saving parameters to flash failed                 */
    FAULT_ESTOP              = 1u << 8,  /* e-stop commanded                                  */
};

/* Faults that take the controller to FAULT and switch the outputs off. */
#define FAULTS_STOPPING (FAULT_STALL | FAULT_ENCODER_JUMP | FAULT_HOMING_FAILED | FAULT_LOOP_OVERRUN)

typedef uint32_t fault_mask_t;

#endif /* TDCR_CORE_FAULTS_H */
