/* Cable-length PID: clamped integrator, filtered derivative on measurement, friction offset,
 * output and slew limits (pid_update itself is inline in pid.h). */
#include "core/pid.h"

void pid_reset(pid_state_t *pid)
{
    *pid = (pid_state_t){0};
}

void pid_scale(pid_scaled_t *k, const pid_config_t *cfg, float dt_s)
{
    float rc_s = cfg->d_cutoff_hz > 0.0f ? 1.0f / (6.2831853f * cfg->d_cutoff_hz) : 0.0f;
    k->dt_s = dt_s;
    k->alpha = dt_s / (dt_s + rc_s);
    k->ki_dt = cfg->ki * dt_s;
    k->slew_step = cfg->slew_per_s * dt_s;
}
