/* Controller state machine: arming, homing, faults, host watchdog and the per-tick control of
 * every actuator of this board. */
#ifndef TDCR_CORE_CONTROLLER_H
#define TDCR_CORE_CONTROLLER_H

#include <stdbool.h>
#include <stdint.h>

#include "core/actuator.h"
#include "core/config.h"
#include "core/faults.h"
#include "core/setpoint.h"

/*
 *   BOOT --first tick--> DISARMED <--------------------------------+
 *                          |  ^  \--home--> HOMING --done---------/|
 *                        arm  disarm / watchdog        |fault      |
 *                          v  |                        v           |
 *                         ARMED --latched fault-----> FAULT --clear+
 *   any state --estop--> ESTOP --clear--> DISARMED
 * Outputs are driven only in HOMING and ARMED. Values equal TDCR_CONTROLLER_STATE.
 */
typedef enum {
    CTRL_BOOT = 0,
    CTRL_DISARMED = 1,
    CTRL_HOMING = 2,
    CTRL_ARMED = 3,
    CTRL_FAULT = 4,
    CTRL_ESTOP = 5,
} controller_state_t;

typedef enum {
    HOME_END_STOP = 0,   /* TDCR_HOME_METHOD_END_STOP */
    HOME_CURRENT = 1,    /* TDCR_HOME_METHOD_CURRENT  */
} home_method_t;

typedef enum {
    CTRL_OK = 0,
    CTRL_DENIED_STATE,       /* not allowed in the current state       */
    CTRL_DENIED_FAULTS,      /* latched faults must be cleared first    */
    CTRL_DENIED_NOT_HOMED,   /* positions are not referenced           */
    CTRL_DENIED_UNASSIGNED,  /* segment index not configured           */
    CTRL_DENIED_CONFIG,      /* parameters inconsistent (settings say which rule) */
    CTRL_DENIED_LIMITS,      /* an actuator is outside its soft limits (STATUSTEXT says which) */
    CTRL_INVALID_ARGUMENT,   /* unknown segment or method              */
    CTRL_REJECTED,           /* setpoint refused (reason in a STATUSTEXT) */
    CTRL_DROPPED,            /* setpoint ignored for its timing (late, queue full): no fault */
} controller_result_t;

/* Everything the controller needs that is not per actuator (derived from parameters). */
typedef struct {
    uint8_t actuator_count;          /* 3 or 6                                            */
    uint8_t segment_base;            /* robot-wide index of local segment 0; 255 unassigned */
    bool config_valid;               /* false: FAULT_CONFIG_INVALID, outputs stay off      */
    uint32_t watchdog_timeout_us;    /* armed without a valid setpoint this long: hold     */
    uint32_t watchdog_hold_us;       /* ... then after this much longer: disarm + fault    */
    uint32_t arm_idle_us;            /* armed, before the first setpoint: hold this long    */
    uint32_t lead_max_us;            /* setpoints further ahead than this are rejected     */
    uint32_t late_max_us;            /* setpoints older than this are rejected             */
    float speed_tolerance;           /* allowed ratio of commanded speed over speed_max    */
    float limit_tolerance_mm;        /* clamp, don't reject, this close beyond a limit     */
    uint32_t home_timeout_us;        /* whole homing procedure                             */
    float home_position_mm[MAX_ACTUATORS]; /* where homing leaves each actuator (stroke mm) */
    float home_settle_mm;            /* homing return is done within this of home          */
    float in_position_mm;            /* PID band with output 0: arming this far beyond a soft
                                        limit holds still, further would drive to the limit  */
} controller_settings_t;

typedef enum { HOMING_SEEK, HOMING_RETURN } homing_phase_t;

typedef struct {
    controller_settings_t settings;
    controller_state_t state;
    uint8_t segment_count;
    actuator_t actuators[MAX_ACTUATORS];
    setpoint_queue_t queues[MAX_SEGMENTS];
    uint32_t setpoint_seq[MAX_SEGMENTS];   /* seq of the newest accepted setpoint          */
    float target_mm[MAX_ACTUATORS];        /* position commanded this tick                  */
    float duty[MAX_ACTUATORS];             /* output this tick, -1..1 (0 unless driving)    */
    fault_mask_t faults;                   /* latched bits                                   */
    bool homed[MAX_ACTUATORS];
    uint64_t last_setpoint_us;             /* watchdog: latest valid setpoint (or arm time) */
    uint64_t plan_end_us;                  /* ... and the time of the latest point queued   */
    bool watchdog_holding;
    bool streaming;                        /* a setpoint was accepted since arming           */
    homing_phase_t homing_phase;
    uint8_t homing_mask;                   /* actuators being homed                          */
    uint8_t homing_seek_done;              /* of those, the ones at their end stop           */
    uint64_t homing_started_us;
    uint32_t setpoints_accepted, setpoints_rejected;
    uint32_t setpoints_dropped;            /* late or queue full: ignored, not a fault      */
    uint64_t drop_reported_us;             /* last STATUSTEXT about dropped setpoints       */
    bool estop_input;                      /* the board's e-stop input is asserted now      */
} controller_t;

/* Start in BOOT with outputs off, unhomed; raw[] are the encoder counters now. */
void controller_init(controller_t *c, const controller_settings_t *settings,
                     const actuator_config_t configs[], const uint16_t raw[], uint64_t now_us);

/* Apply changed parameters (the actuator count only changes through init). */
void controller_configure(controller_t *c, const controller_settings_t *settings,
                          const actuator_config_t configs[]);

/* One control tick: read raw[] encoder counters, run the state machine, fill c->duty. */
void controller_tick(controller_t *c, const uint16_t raw[], uint64_t now_us, float dt_s);

/* Arm: hold the measured positions. Refused (and why posted, except for CTRL_DENIED_CONFIG,
 * whose rule the caller names) unless DISARMED, fault-free, assigned, homed, consistently
 * configured and every actuator within its soft limits. */
controller_result_t controller_arm(controller_t *c, uint64_t now_us);
controller_result_t controller_disarm(controller_t *c);
/* Home the actuators of local segment `segment` (-1 = all of this controller). */
controller_result_t controller_home(controller_t *c, int segment, home_method_t method,
                                    uint64_t now_us);
/* Outputs off at once, queues emptied, state ESTOP. Always succeeds. */
void controller_estop(controller_t *c, uint64_t now_us);
/* The board's hardware e-stop input as sampled this tick: asserted latches ESTOP at once (as
 * controller_estop); while it stays asserted, clearing faults keeps ESTOP. */
void controller_estop_input(controller_t *c, bool asserted, uint64_t now_us);
/* Clear the latched faults in mask (0 = all); leaves FAULT/ESTOP for DISARMED. Returns true
 * when every requested fault is gone (a present cause keeps its bit: an inconsistent
 * configuration, an asserted e-stop input, which also keeps the state ESTOP). */
bool controller_clear_faults(controller_t *c, fault_mask_t mask);

/* Latch fault bits (announcing each new one); in ARMED or HOMING this stops the outputs. */
void controller_raise(controller_t *c, fault_mask_t faults, const char *why);

/* A timed setpoint for local segment `segment`: cable lengths (mm) and optionally cable
 * velocities (mm/s, NULL = none) for its 3 tendons. clear_queue drops queued points first. */
controller_result_t controller_setpoint(controller_t *c, int segment, uint32_t seq,
                                        uint64_t time_us, const float length_mm[],
                                        const float velocity_mm_s[], bool clear_queue,
                                        uint64_t now_us);

/* Latched faults plus current conditions (NOT_HOMED, CONFIG_INVALID), as sent in telemetry. */
fault_mask_t controller_fault_flags(const controller_t *c);

/* Whether outputs may be non-zero in the current state. */
static inline bool controller_outputs_active(const controller_t *c)
{
    return c->state == CTRL_ARMED || c->state == CTRL_HOMING;
}

#endif /* TDCR_CORE_CONTROLLER_H */
