/* One linear actuator: encoder + PID + soft limits, speed limit, stall and jump detection. */
#ifndef TDCR_CORE_ACTUATOR_H
#define TDCR_CORE_ACTUATOR_H

#include <stdbool.h>
#include <stdint.h>

#include "core/encoder.h"
#include "core/faults.h"
#include "core/pid.h"

/* Positions are mm along the stroke from the retracted end (0) as measured by the encoder
 * since homing. Cable lengths are what the host's kinematics speak:
 *     length = cable_zero_mm + sign * position, sign = reversed ? -1 : +1,
 * so each actuator's mounting (which way pulls the cable) is a parameter, not code. */
typedef struct {
    encoder_config_t encoder;
    pid_config_t pid;
    float min_mm, max_mm;       /* soft stroke limits the reference is clamped to           */
    float limit_margin_mm;      /* measured this far beyond a limit while driving further out:
                                   FAULT_STROKE_LIMIT (a sign or offset error, not noise)    */
    float speed_max_mm_s;       /* the reference never moves faster than this               */
    float stall_duty;           /* |duty| at or above this counts as "driving"              */
    uint32_t stall_us;          /* driving without a single encoder edge this long: stall   */
    float jump_mm;              /* more than this in one update: encoder fault              */
    float cable_zero_mm;        /* cable length when the actuator is at position 0          */
    bool cable_reversed;        /* true: extending the actuator shortens the cable          */
    float home_duty;            /* |duty| used to drive into the retracted end stop         */
    float follow_error_mm;      /* |reference - measured| beyond this ...                   */
    uint32_t follow_error_us;   /* ... for this long: FAULT_FOLLOWING_ERROR                 */
    float direction_duty;       /* driven at |duty| >= this, the counts must not go the other
                                   way over any half of direction_us after the first ...    */
    uint32_t direction_us;      /* ... and at stall_duty not stand still for twice this, else
                                   FAULT_ENCODER_DIRECTION                                  */
} actuator_config_t;

/* A run of control ticks driven one way (direction plausibility, actuator.c). Times are the low
 * 32 bits of the clock: only differences under 71 minutes are taken. */
typedef struct {
    int8_t direction;           /* +1 / -1 while driven at or above a duty, else 0          */
    uint32_t since_us;          /* when the drive began, with the count then                */
    int32_t start_count;
    uint32_t window_us;         /* start of the current check window, with the count then   */
    int32_t window_count;
} actuator_drive_t;

typedef struct {
    actuator_config_t config;
    encoder_t encoder;
    pid_state_t pid;
    float reference_mm;         /* speed-limited target the PID follows                     */
    float duty;                 /* last output, -1..1                                       */
    bool driving;               /* |duty| >= stall_duty at the last step                    */
    uint64_t driving_since_us;
    bool following_far;         /* the following error is beyond its limit ...              */
    uint64_t following_far_since_us; /* ... since this time                                 */
    actuator_drive_t drive;     /* at direction_duty or more: must not count the wrong way  */
    actuator_drive_t hard_drive; /* at stall_duty or more: must count its way at all        */
    fault_mask_t faults;        /* faults seen by this actuator since the controller took them */
    /* From config, by actuator_init and actuator_configure (the only writers of config), so
     * the tick compares instead of converting and dividing every time. */
    float jump_counts;          /* jump_mm in encoder counts                                */
    bool jump_at_rest;          /* 0 > jump_counts: what the jump test gives for no count   */
    float stroke_fault_min_mm;  /* min_mm - limit_margin_mm                                 */
    float stroke_fault_max_mm;  /* max_mm + limit_margin_mm                                 */
    uint32_t direction_window_us; /* direction_us / 2: the wrong-way check's window         */
    uint64_t direction_still_us;  /* 2 * direction_us: the not-at-all check's time          */
    /* From config and the step's dt, derived again when either changes (dt is the measured
     * period: steady in the sim, within a few us on a board). pid.dt_s is NaN until then. */
    pid_scaled_t pid_scaled;
    float max_step_mm;          /* speed_max_mm_s * dt: the reference's step limit          */
} actuator_t;

/* Start at the current raw encoder count (position 0, unhomed), reference there, output 0. */
void actuator_init(actuator_t *act, const actuator_config_t *config, uint16_t raw,
                   uint64_t now_us);

/* Apply new configuration without losing the position. */
void actuator_configure(actuator_t *act, const actuator_config_t *config);

/* Read the encoder; sets FAULT_ENCODER_JUMP if it moved implausibly far since the last read. */
void actuator_sense(actuator_t *act, uint16_t raw, uint64_t now_us);

/* actuator_sense for act[0..count) with raw[i]; returns the faults they hold now. One call
 * for all of the tick's actuators: a call per actuator cost the tick a tenth of its time. */
fault_mask_t actuator_sense_all(actuator_t act[], uint8_t count, const uint16_t raw[],
                                uint64_t now_us);

/* Follow target_mm moving at target_velocity_mm_s (clamped to the soft limits, rate-limited
 * to speed_max) for dt_s seconds; returns the duty -1..1. Sets FAULT_ENCODER_STALL when
 * driving without motion, FAULT_STROKE_LIMIT when driving outward beyond a limit,
 * FAULT_FOLLOWING_ERROR when the measured position stays too far from the reference and
 * FAULT_ENCODER_DIRECTION when a drive does not move the encoder its way.
 *
 * Why the last two: a reversed encoder (ACTn_ENC_REV wrong, swapped A/B wires) reads the
 * actuator moving away from the target while it moves toward it, so the PID drives harder and
 * the actuator runs at full speed past the target; the measured position, which the stroke
 * check trusts, goes the other way. Only the reference and the drive direction, which do not
 * come from the encoder, reveal it. */
float actuator_control(actuator_t *act, float target_mm, float target_velocity_mm_s, float dt_s,
                       uint64_t now_us);

/* actuator_control for act[0..count), duty[i] its result; returns the faults they hold now. */
fault_mask_t actuator_control_all(actuator_t act[], uint8_t count, const float target_mm[],
                                  const float target_velocity_mm_s[], float dt_s,
                                  uint64_t now_us, float duty[]);

/* Drive toward the retracted end stop at home_duty; returns true once it has stalled there
 * (no edge for stall_us), at which point the position is set to 0 and the output to 0. Sets
 * FAULT_ENCODER_DIRECTION when the encoder moves the other way (standing still is what the
 * end stop looks like, so only a wrong-way count is a fault here). */
bool actuator_home_step(actuator_t *act, uint64_t now_us);

/* Stop: output 0, PID cleared, reference = measured position (so re-arming holds still). */
void actuator_stop(actuator_t *act);

/* Measured position and velocity. */
float actuator_position_mm(const actuator_t *act);
float actuator_velocity_mm_s(const actuator_t *act);

/* Mapping between cable length and actuator position for this actuator's mounting. */
float actuator_position_from_cable(const actuator_config_t *config, float cable_mm);
float actuator_cable_from_position(const actuator_config_t *config, float position_mm);

#endif /* TDCR_CORE_ACTUATOR_H */
