/* Cable-length PID: clamped integrator, filtered derivative on measurement, friction offset,
 * output and slew limits (pid_update itself is inline in pid.h). */
#include "core/pid.h"

void pid_reset(pid_state_t *pid)
{
    *pid = (pid_state_t){0};
}

void pid_derive_filter(pid_state_t *pid, const pid_config_t *cfg, float dt_s)
{
    float rc_s = cfg->d_cutoff_hz > 0.0f ? 1.0f / (6.2831853f * cfg->d_cutoff_hz) : 0.0f;
    pid->alpha = dt_s / (dt_s + rc_s);
    pid->alpha_dt_s = dt_s;
    pid->alpha_cutoff_hz = cfg->d_cutoff_hz;
}
