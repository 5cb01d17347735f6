/* Parameter table -> controller_settings_t / actuator_config_t, with the consistency rules that
 * single-parameter ranges cannot express. */
#include "core/settings.h"

#include <stdio.h>
#include <string.h>

#include "core/events.h"

/* A parameter change being judged: rules read it in place of the current value. */
typedef struct {
    bool active;
    param_id_t id;
    float value;
} candidate_t;

static float value_of(const candidate_t *c, param_id_t id)
{
    return (c->active && c->id == id) ? c->value : params_get(id);
}

/* A rule applies to a full check, or to a change of one of the parameters it ties together. */
static bool involves(const candidate_t *c, param_id_t a, param_id_t b)
{
    return !c->active || c->id == a || c->id == b;
}

static bool broken(char why[SETTINGS_WHY_LEN], const char *rule)
{
    snprintf(why, SETTINGS_WHY_LEN, "%s", rule);
    return true;
}

/* The first rule the parameters (with the candidate in place) break, in why[]; false if none.
 * A full check (no candidate) also covers the rules that are not refused per write. */
static bool first_broken_rule(const candidate_t *c, char why[SETTINGS_WHY_LEN])
{
    if (involves(c, P_STROKE_MIN, P_STROKE_MAX) &&
        !(value_of(c, P_STROKE_MIN) < value_of(c, P_STROKE_MAX))) {
        return broken(why, "STROKE_MIN < STROKE_MAX");
    }
    /* A stall (and a drive for the direction check) is only seen at a duty the controller
     * actually uses: homing would never find its end stop, a jam would never be noticed. */
    static const struct {
        param_id_t low, high;
        const char *rule;
    } duties[] = {
        {P_STALL_DUTY, P_HOME_DUTY, "STALL_DUTY <= HOME_DUTY"},
        {P_STALL_DUTY, P_PID_OUT_MAX, "STALL_DUTY <= PID_OUT_MAX"},
        {P_ENC_DIR_DUTY, P_HOME_DUTY, "ENC_DIR_DUTY <= HOME_DUTY"},
        {P_ENC_DIR_DUTY, P_PID_OUT_MAX, "ENC_DIR_DUTY <= PID_OUT_MAX"},
    };
    for (size_t k = 0; k < sizeof duties / sizeof duties[0]; k++) {
        if (involves(c, duties[k].low, duties[k].high) &&
            value_of(c, duties[k].low) > value_of(c, duties[k].high)) {
            return broken(why, duties[k].rule);
        }
    }
    if (involves(c, P_SPEED_MAX, P_SPEED_RATED) &&
        value_of(c, P_SPEED_MAX) > value_of(c, P_SPEED_RATED)) {
        return broken(why, "SPEED_MAX <= SPEED_RATED");
    }
    /* A 6-actuator board drives SEG_INDEX and SEG_INDEX + 1; 255 means "unassigned". */
    float segments = value_of(c, P_ACT_COUNT) / (float)ACTUATORS_PER_SEGMENT;
    float seg_index = value_of(c, P_SEG_INDEX);
    if (involves(c, P_SEG_INDEX, P_ACT_COUNT) && seg_index != (float)PARAM_UNASSIGNED &&
        seg_index + segments - 1.0f >= (float)PARAM_UNASSIGNED) {
        return broken(why, "SEG_INDEX + segments - 1 < 255");
    }
    if (c->active) {
        return false;
    }
    int count = params_get_int(P_ACT_COUNT);
    if (count != 3 && count != 6) {
        return broken(why, "ACT_COUNT 3 or 6");
    }
    float stroke_min = params_get(P_STROKE_MIN), stroke_max = params_get(P_STROKE_MAX);
    for (int i = 0; i < count; i++) {
        actuator_config_t mapping = {
            .cable_zero_mm = params_get(param_act(i, P_ACT1_CABLE0)),
            .cable_reversed = params_get_int(param_act(i, P_ACT1_REV)) != 0,
        };
        float home = actuator_position_from_cable(&mapping, params_get(param_act(i, P_ACT1_HOME)));
        if (home < stroke_min || home > stroke_max) {
            snprintf(why, SETTINGS_WHY_LEN, "ACT%d_HOME inside the stroke", i + 1);
            return true;
        }
    }
    return false;
}

bool settings_consistent(char why[SETTINGS_WHY_LEN])
{
    const candidate_t none = {0};
    return !first_broken_rule(&none, why);
}

bool settings_change_allowed(param_id_t id, float value, char why[SETTINGS_WHY_LEN])
{
    const candidate_t change = {.active = true, .id = id, .value = value};
    return !first_broken_rule(&change, why);
}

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
    s->in_position_mm = params_get(P_PID_TOL_MM);

    char why[SETTINGS_WHY_LEN];
    s->config_valid = settings_consistent(why);
    if (!s->config_valid && announce) {
        events_post(EVENT_ERROR, "config: needs %s", why);
    }
    if (s->actuator_count != 3 && s->actuator_count != 6) {
        s->actuator_count = s->actuator_count > MAX_ACTUATORS ? MAX_ACTUATORS : 3;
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
        c->min_mm = params_get(P_STROKE_MIN);
        c->max_mm = params_get(P_STROKE_MAX);
        c->limit_margin_mm = s->limit_tolerance_mm + 2.0f * params_get(P_PID_TOL_MM);
        c->speed_max_mm_s = params_get(P_SPEED_MAX);
        c->stall_duty = params_get(P_STALL_DUTY);
        c->stall_us = ms_to_us(P_STALL_MS);
        c->jump_mm = params_get(P_JUMP_MM);
        c->cable_zero_mm = params_get(param_act(i, P_ACT1_CABLE0));
        c->cable_reversed = params_get_int(param_act(i, P_ACT1_REV)) != 0;
        c->home_duty = params_get(P_HOME_DUTY);
        c->follow_error_mm = params_get(P_FOLLOW_ERR_MM);
        c->follow_error_us = ms_to_us(P_FOLLOW_ERR_MS);
        c->direction_duty = params_get(P_ENC_DIR_DUTY);
        c->direction_us = ms_to_us(P_ENC_DIR_MS);
        s->home_position_mm[i] =
            actuator_position_from_cable(c, params_get(param_act(i, P_ACT1_HOME)));
    }
}
