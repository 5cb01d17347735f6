/* Cable-length PID: clamped integrator, filtered derivative on measurement, friction offset,
 * output and slew limits. */
#include "core/pid.h"

#include <math.h>

static float clampf(float x, float lo, float hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

void pid_reset(pid_state_t *pid)
{
    *pid = (pid_state_t){0};
}

float pid_update(pid_state_t *pid, const pid_config_t *cfg, float setpoint_mm,
                 float setpoint_velocity_mm_s, float measurement_mm,
                 float measurement_velocity_mm_s, float dt_s)
{
    /* One test for every input: a NaN or an infinity anywhere makes the sum non-finite (and
     * finite values so large that their sum overflows are nonsense too). */
    float inputs = setpoint_mm + setpoint_velocity_mm_s + measurement_mm + measurement_velocity_mm_s;
    if (!isfinite(inputs) || !(dt_s > 0.0f)) {
        pid_reset(pid);
        return 0.0f;
    }

    float error = setpoint_mm - measurement_mm;

    /* D on the measurement's velocity, as the encoder times it from its edges: differencing
     * 1 kHz positions of a 20 counts/mm encoder gives 0 or 50 mm/s spikes at creeping speeds.
     * Damping the measurement, not the error, gives no kick on a setpoint step. */
    if (cfg->d_cutoff_hz != pid->rc_for_cutoff_hz) {   /* once per configuration, not per tick */
        pid->rc_for_cutoff_hz = cfg->d_cutoff_hz;
        pid->rc_s = cfg->d_cutoff_hz > 0.0f ? 1.0f / (6.2831853f * cfg->d_cutoff_hz) : 0.0f;
    }
    float alpha = dt_s / (dt_s + pid->rc_s);
    pid->derivative += alpha * (measurement_velocity_mm_s - pid->derivative);

    float feedforward = cfg->kff * setpoint_velocity_mm_s;
    float target;
    if (fabsf(error) <= cfg->tolerance_mm && feedforward == 0.0f) {
        target = 0.0f;
    } else {
        float proportional = cfg->kp * error;
        float damping = -cfg->kd * pid->derivative;
        float candidate_integral =
            clampf(pid->integral + cfg->ki * error * dt_s, -cfg->out_max, cfg->out_max);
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
        target = clampf(target, -cfg->out_max, cfg->out_max);
    }

    float max_step = cfg->slew_per_s * dt_s;
    float output = clampf(target, pid->last_output - max_step, pid->last_output + max_step);
    pid->last_output = output;
    return output;
}
