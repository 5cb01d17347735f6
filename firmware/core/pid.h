/* Cable-length PID for one actuator: mm in, normalized duty (-1..1) out. */
#ifndef TDCR_CORE_PID_H
#define TDCR_CORE_PID_H

#include <stdbool.h>

typedef struct {
    float kp;               /* duty per mm of error                                          */
    float ki;               /* duty per mm*s                                                 */
    float kd;               /* duty per mm/s of the measured velocity (not of the error)     */
    float kff;              /* duty per mm/s of reference velocity (feed-forward: a lead-screw
                               actuator's speed is about proportional to duty)              */
    float d_cutoff_hz;      /* first-order low-pass on the derivative (hall counts are coarse) */
    float out_max;          /* |duty| limit, 0..1                                            */
    float slew_per_s;       /* max change of duty per second (protects gearbox and supply)   */
    float friction_duty;    /* added in the direction of motion: duty the actuator needs to
                               break static friction, so small corrections still move it     */
    float tolerance_mm;     /* |error| at or below this: output 0 and integrator frozen, so
                               the friction offset does not make the actuator hunt           */
} pid_config_t;

typedef struct {
    float integral;         /* integral term in duty units (already multiplied by ki)       */
    float derivative;       /* the measured velocity, low-pass filtered, mm/s                */
    float last_output;
    float rc_s;             /* the derivative filter's time constant, for rc_for_cutoff_hz   */
    float rc_for_cutoff_hz;
} pid_state_t;

/* Clear integrator, derivative and slew history; call on arming and whenever control resumes. */
void pid_reset(pid_state_t *pid);

/* One control step of dt_s seconds (the measured time since the previous step) with the
 * reference velocity for feed-forward and the encoder's measured velocity for D; returns the
 * duty to apply. A non-finite input or dt <= 0 returns 0 and resets the state (the caller's
 * fault handling decides what happens next). */
float pid_update(pid_state_t *pid, const pid_config_t *cfg, float setpoint_mm,
                 float setpoint_velocity_mm_s, float measurement_mm,
                 float measurement_velocity_mm_s, float dt_s);

#endif /* TDCR_CORE_PID_H */
