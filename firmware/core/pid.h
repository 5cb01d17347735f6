/* Cable-length PID for one actuator: mm in, normalized duty (-1..1) out. */
#ifndef TDCR_CORE_PID_H
#define TDCR_CORE_PID_H

#include <math.h>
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
} pid_state_t;

/* What a step of dt_s needs from the configuration, scaled by dt once (pid_scale) rather than
 * every step: a caller with a steady dt keeps it (the filter's division is 14 cycles on the
 * M4F) and derives it again when dt or the configuration changes. */
typedef struct {
    float dt_s;
    float alpha;            /* the derivative filter's dt / (dt + rc), rc = 1 / (2 pi cutoff) */
    float ki_dt;            /* ki * dt                                                       */
    float slew_step;        /* slew_per_s * dt                                               */
} pid_scaled_t;

/* Clear integrator, derivative and slew history; call on arming and whenever control resumes. */
void pid_reset(pid_state_t *pid);

void pid_scale(pid_scaled_t *k, const pid_config_t *cfg, float dt_s);

static inline float pid_clampf(float x, float lo, float hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

/* pid_update with the step's dt-scaled coefficients k (pid_scale(k, cfg, dt) for this cfg).
 * Inline: the tick runs it for every actuator every period, and a call costs a fifth of it. */
static inline float pid_update_scaled(pid_state_t *pid, const pid_config_t *cfg,
                                      const pid_scaled_t *k, float setpoint_mm,
                                      float setpoint_velocity_mm_s, float measurement_mm,
                                      float measurement_velocity_mm_s)
{
    /* One test for every input: a NaN or an infinity anywhere makes the sum non-finite (and
     * finite values so large that their sum overflows are nonsense too). */
    float inputs = setpoint_mm + setpoint_velocity_mm_s + measurement_mm + measurement_velocity_mm_s;
    if (!isfinite(inputs) || !(k->dt_s > 0.0f)) {
        pid_reset(pid);
        return 0.0f;
    }

    float error = setpoint_mm - measurement_mm;

    /* D on the measurement's velocity, as the encoder times it from its edges: differencing
     * 1 kHz positions of a 20 counts/mm encoder gives 0 or 50 mm/s spikes at creeping speeds.
     * Damping the measurement, not the error, gives no kick on a setpoint step. */
    pid->derivative += k->alpha * (measurement_velocity_mm_s - pid->derivative);

    float feedforward = cfg->kff * setpoint_velocity_mm_s;
    float target;
    if (fabsf(error) <= cfg->tolerance_mm && feedforward == 0.0f) {
        target = 0.0f;
    } else {
        float proportional = cfg->kp * error;
        float damping = -cfg->kd * pid->derivative;
        float candidate_integral =
            pid_clampf(pid->integral + k->ki_dt * error, -cfg->out_max, cfg->out_max);
        float unsaturated = feedforward + proportional + candidate_integral + damping;
        /* Anti-windup by conditional integration: accept the new integral unless the output is
         * already saturated in the direction the integral would push it further. */
        bool pushes_further = (unsaturated > cfg->out_max && error > 0.0f) ||
                              (unsaturated < -cfg->out_max && error < 0.0f);
        if (!pushes_further) {
            pid->integral = candidate_integral;
        }
        target = feedforward + proportional + pid->integral + damping;
        if (target > 0.0f) {
            target += cfg->friction_duty;
        } else if (target < 0.0f) {
            target -= cfg->friction_duty;
        }
        target = pid_clampf(target, -cfg->out_max, cfg->out_max);
    }

    float max_step = k->slew_step;
    float output = pid_clampf(target, pid->last_output - max_step, pid->last_output + max_step);
    pid->last_output = output;
    return output;
}

/* One control step of dt_s seconds (the measured time since the previous step) with the
 * reference velocity for feed-forward and the encoder's measured velocity for D; returns the
 * duty to apply. A non-finite input or dt <= 0 returns 0 and resets the state (the caller's
 * fault handling decides what happens next). */
static inline float pid_update(pid_state_t *pid, const pid_config_t *cfg, float setpoint_mm,
                               float setpoint_velocity_mm_s, float measurement_mm,
                               float measurement_velocity_mm_s, float dt_s)
{
    pid_scaled_t k;
    pid_scale(&k, cfg, dt_s);
    return pid_update_scaled(pid, cfg, &k, setpoint_mm, setpoint_velocity_mm_s, measurement_mm,
                             measurement_velocity_mm_s);
}

#endif /* TDCR_CORE_PID_H */
