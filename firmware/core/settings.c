/* Parameter table -> controller_settings_t / actuator_config_t, with consistency checks that
 * single-parameter ranges cannot express. */
#include "core/settings.h"

#include "core/events.h"
#include "core/params.h"

static uint32_t ms_to_us(param_id_t id)
{
    return (uint32_t)params_get_int(id) * 1000u;
}

void settings_from_params(controller_settings_t *s, actuator_config_t configs[], bool announce)
{
    *s = (controller_settings_t){0};
    s->actuator_count = (uint8_t)params_get_int(P_ACT_COUNT);
    s->segment_base = (uint8_t)params_get_int(P_SEG_INDEX);
    s->watchdog_timeout_us = ms_to_us(P_WDG_TIMEOUT_MS);
    s->watchdog_hold_us = ms_to_us(P_WDG_HOLD_MS);
    s->arm_idle_us = ms_to_us(P_ARM_IDLE_MS);
    s->lead_max_us = ms_to_us(P_SP_LEAD_MAX_MS);
    s->late_max_us = ms_to_us(P_SP_LATE_MAX_MS);
    s->speed_tolerance = params_get(P_SP_SPEED_TOL);
    s->limit_tolerance_mm = params_get(P_SP_TOL_MM);
    s->home_timeout_us = (uint32_t)(params_get(P_HOME_TIMEOUT_S) * 1e6f);
    s->home_settle_mm = 2.0f * params_get(P_PID_TOL_MM) + 0.1f;

    float stroke_min = params_get(P_STROKE_MIN);
    float stroke_max = params_get(P_STROKE_MAX);
    s->config_valid = true;
    if (s->actuator_count != 3 && s->actuator_count != 6) {
        s->config_valid = false;
        if (announce) {
            events_post(EVENT_ERROR, "config: ACT_COUNT must be 3 or 6");
        }
        s->actuator_count = s->actuator_count > MAX_ACTUATORS ? MAX_ACTUATORS : 3;
    }
    if (!(stroke_min < stroke_max)) {
        s->config_valid = false;
        if (announce) {
            events_post(EVENT_ERROR, "config: STROKE_MIN must be below STROKE_MAX");
        }
    }

    for (uint8_t i = 0; i < MAX_ACTUATORS; i++) {
        actuator_config_t *c = &configs[i];
        *c = (actuator_config_t){0};
        c->encoder.counts_per_mm = params_get(P_ENC_CPM);
        c->encoder.reversed = params_get_int(param_act(i, P_ACT1_ENC_REV)) != 0;
        c->encoder.window_us = ms_to_us(P_ENC_VEL_WIN_MS);
        c->encoder.standstill_us = ms_to_us(P_ENC_STILL_MS);
        c->pid = (pid_config_t){
            .kp = params_get(P_PID_KP),
            .ki = params_get(P_PID_KI),
            .kd = params_get(P_PID_KD),
            .kff = params_get(P_PID_KFF),
            .d_cutoff_hz = params_get(P_PID_D_HZ),
            .out_max = params_get(P_PID_OUT_MAX),
            .slew_per_s = params_get(P_PID_SLEW),
            .friction_duty = params_get(P_PID_FRICTION),
            .tolerance_mm = params_get(P_PID_TOL_MM),
        };
        c->min_mm = stroke_min;
        c->max_mm = stroke_max;
        c->limit_margin_mm = s->limit_tolerance_mm + 2.0f * params_get(P_PID_TOL_MM);
        c->speed_max_mm_s = params_get(P_SPEED_MAX);
        c->stall_duty = params_get(P_STALL_DUTY);
        c->stall_us = ms_to_us(P_STALL_MS);
        c->jump_mm = params_get(P_JUMP_MM);
        c->cable_zero_mm = params_get(param_act(i, P_ACT1_CABLE0));
        c->cable_reversed = params_get_int(param_act(i, P_ACT1_REV)) != 0;
        c->home_duty = params_get(P_HOME_DUTY);

        float home = actuator_position_from_cable(c, params_get(param_act(i, P_ACT1_HOME)));
        s->home_position_mm[i] = home;
        if (i < s->actuator_count && (home < stroke_min || home > stroke_max)) {
            s->config_valid = false;
            if (announce) {
                events_post(EVENT_ERROR, "config: ACT%u_HOME outside the stroke", i + 1u);
            }
        }
    }
}
