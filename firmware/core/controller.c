/* Controller state machine: what may move when, and what stops it. */
#include "core/controller.h"

#include <math.h>
#include <stddef.h>
#include <stdio.h>

#include "core/events.h"

static const char *fault_name(fault_mask_t bit)
{
    switch (bit) {
    case FAULT_WATCHDOG_EXPIRED: return "host watchdog expired";
    case FAULT_ENCODER_STALL: return "encoder stall";
    case FAULT_ENCODER_JUMP: return "encoder jump";
    case FAULT_STROKE_LIMIT: return "stroke limit";
    case FAULT_SETPOINT_INVALID: return "setpoint rejected";
    case FAULT_PARAM_STORE_CORRUPT: return "param store corrupt";
    case FAULT_OVERCURRENT: return "overcurrent";
    case FAULT_LOOP_OVERRUN: return "loop overrun";
    case FAULT_HW_WATCHDOG_RESET: return "hw watchdog reset";
    case FAULT_CONFIG_INVALID: return "config invalid";
    case FAULT_HOMING_FAILED: return "homing failed";
    case FAULT_PARAM_STORE_WRITE: return "param save failed";
    case FAULT_ESTOP: return "E-STOP";
    case FAULT_FOLLOWING_ERROR: return "following error";
    case FAULT_ENCODER_DIRECTION: return "encoder direction";
    default: return "fault";
    }
}

/* Robot-wide segment index of an actuator, for messages (255 when unassigned). */
static int segment_of(const controller_t *c, uint8_t actuator)
{
    if (c->settings.segment_base == 255) {
        return 255;
    }
    return c->settings.segment_base + actuator / ACTUATORS_PER_SEGMENT;
}

static void stop_outputs(controller_t *c)
{
    for (uint8_t i = 0; i < MAX_ACTUATORS; i++) {
        if (i < c->settings.actuator_count) {
            actuator_stop(&c->actuators[i]);
            c->target_mm[i] = actuator_position_mm(&c->actuators[i]);
        }
        c->duty[i] = 0.0f;
    }
}

/* Empty every queue and hold the measured positions from now on. */
static void hold_measured(controller_t *c, uint64_t now_us)
{
    for (uint8_t s = 0; s < c->segment_count; s++) {
        float pos[ACTUATORS_PER_SEGMENT];
        for (uint8_t k = 0; k < ACTUATORS_PER_SEGMENT; k++) {
            pos[k] = actuator_position_mm(&c->actuators[s * ACTUATORS_PER_SEGMENT + k]);
        }
        setpoint_queue_reset(&c->queues[s], ACTUATORS_PER_SEGMENT, now_us, pos);
    }
}

static void enter(controller_t *c, controller_state_t state)
{
    if (state != CTRL_ARMED && state != CTRL_HOMING) {
        stop_outputs(c);
    }
    c->state = state;
}

void controller_configure(controller_t *c, const controller_settings_t *settings,
                          const actuator_config_t configs[])
{
    uint8_t count = c->settings.actuator_count;
    c->settings = *settings;
    c->settings.actuator_count = count;
    for (uint8_t i = 0; i < count; i++) {
        actuator_configure(&c->actuators[i], &configs[i]);
    }
    if (!c->settings.config_valid && controller_outputs_active(c)) {
        /* Unreachable through PARAM_SET (what a rule ties is read-only while active), but
         * never drive on an inconsistent configuration. */
        controller_raise(c, FAULT_CONFIG_INVALID, "while driving");
    }
}

void controller_init(controller_t *c, const controller_settings_t *settings,
                     const actuator_config_t configs[], const uint16_t raw[], uint64_t now_us)
{
    *c = (controller_t){0};
    c->settings = *settings;
    if (c->settings.actuator_count > MAX_ACTUATORS) {
        c->settings.actuator_count = MAX_ACTUATORS;
        c->settings.config_valid = false;
    }
    c->segment_count = (uint8_t)(c->settings.actuator_count / ACTUATORS_PER_SEGMENT);
    for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
        actuator_init(&c->actuators[i], &configs[i], raw[i], now_us);
    }
    hold_measured(c, now_us);
    c->state = CTRL_BOOT;
    stop_outputs(c);
}

fault_mask_t controller_fault_flags(const controller_t *c)
{
    fault_mask_t flags = c->faults;
    if (!c->settings.config_valid) {
        flags |= FAULT_CONFIG_INVALID;
    }
    for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
        if (!c->homed[i]) {
            flags |= FAULT_NOT_HOMED;
        }
    }
    return flags;
}

void controller_raise(controller_t *c, fault_mask_t faults, const char *why)
{
    faults &= ~(fault_mask_t)FAULT_CONDITIONS;
    fault_mask_t fresh = faults & ~c->faults;
    for (fault_mask_t bit = 1; bit != 0 && bit <= fresh; bit <<= 1) {
        if (fresh & bit) {
            events_post(EVENT_ERROR, "%s%s%s", fault_name(bit), why ? ": " : "", why ? why : "");
        }
    }
    c->faults |= faults;
    if (faults != 0 && controller_outputs_active(c)) {
        enter(c, CTRL_FAULT);
    }
}

/* Collect what the actuators detected this tick, naming actuator and segment. */
static void collect_actuator_faults(controller_t *c)
{
    for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
        actuator_t *a = &c->actuators[i];
        if (a->faults == 0) {
            continue;
        }
        fault_mask_t f = a->faults;
        a->faults = 0;
        if (f & FAULT_ENCODER_JUMP) {
            c->homed[i] = false;   /* the position can no longer be trusted */
        }
        char where[32];
        snprintf(where, sizeof where, "ACT%u seg %u", (unsigned)(i + 1),
                 (unsigned)segment_of(c, i));
        controller_raise(c, f, where);
    }
}

/* ---- commands ---- */

controller_result_t controller_arm(controller_t *c, uint64_t now_us)
{
    if (c->state != CTRL_DISARMED) {
        return c->state == CTRL_ARMED ? CTRL_OK : CTRL_DENIED_STATE;
    }
    if (c->faults != 0) {
        return CTRL_DENIED_FAULTS;
    }
    if (c->settings.segment_base == 255) {
        return CTRL_DENIED_UNASSIGNED;
    }
    if (!c->settings.config_valid) {
        return CTRL_DENIED_CONFIG;
    }
    if (controller_fault_flags(c) & FAULT_NOT_HOMED) {
        return CTRL_DENIED_NOT_HOMED;
    }
    /* Arming holds the measured positions, but the reference is clamped to the soft limits: an
     * actuator beyond one (limits changed while disarmed) would drive to it with no setpoint. */
    for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
        const actuator_config_t *cfg = &c->actuators[i].config;
        float at = actuator_position_mm(&c->actuators[i]);
        float band = c->settings.in_position_mm;
        if (at < cfg->min_mm - band || at > cfg->max_mm + band) {
            events_post(EVENT_WARNING, "arm refused: ACT%u at %.1f mm, limits %.1f..%.1f",
                        (unsigned)(i + 1), (double)at, (double)cfg->min_mm, (double)cfg->max_mm);
            events_post(EVENT_WARNING, "remedy: home again, or fix STROKE_MIN/MAX");
            return CTRL_DENIED_LIMITS;
        }
    }
    stop_outputs(c);                 /* PID reset, references = measured positions */
    hold_measured(c, now_us);
    c->last_setpoint_us = now_us;
    c->plan_end_us = now_us;
    c->watchdog_holding = false;
    c->streaming = false;
    c->state = CTRL_ARMED;
    events_post(EVENT_INFO, "armed");
    return CTRL_OK;
}

controller_result_t controller_disarm(controller_t *c)
{
    if (c->state == CTRL_ARMED || c->state == CTRL_HOMING) {
        enter(c, CTRL_DISARMED);
        events_post(EVENT_INFO, "disarmed");
        return CTRL_OK;
    }
    return c->state == CTRL_DISARMED ? CTRL_OK : CTRL_DENIED_STATE;
}

controller_result_t controller_home(controller_t *c, int segment, home_method_t method,
                                    uint64_t now_us)
{
    if (c->state != CTRL_DISARMED) {
        return CTRL_DENIED_STATE;
    }
    if (c->faults != 0) {
        return CTRL_DENIED_FAULTS;
    }
    if (segment < -1 || segment >= c->segment_count ||
        (method != HOME_END_STOP && method != HOME_CURRENT)) {
        return CTRL_INVALID_ARGUMENT;
    }
    if (!c->settings.config_valid) {
        return CTRL_DENIED_CONFIG;
    }
    uint8_t mask = 0;
    for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
        if (segment < 0 || i / ACTUATORS_PER_SEGMENT == segment) {
            mask |= (uint8_t)(1u << i);
        }
    }
    if (method == HOME_CURRENT) {
        for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
            if (mask & (1u << i)) {
                encoder_set_position_mm(&c->actuators[i].encoder,
                                        c->settings.home_position_mm[i]);
                c->homed[i] = true;
            }
        }
        stop_outputs(c);
        events_post(EVENT_INFO, "homed at current position");
        return CTRL_OK;
    }
    c->homing_mask = mask;
    c->homing_seek_done = 0;
    c->homing_phase = HOMING_SEEK;
    c->homing_started_us = now_us;
    for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
        if (mask & (1u << i)) {
            c->homed[i] = false;
            encoder_set_position_mm(&c->actuators[i].encoder, 0.0f);  /* measure travel */
        }
    }
    stop_outputs(c);
    c->state = CTRL_HOMING;
    events_post(EVENT_INFO, "homing to end stops");
    return CTRL_OK;
}

static void estop(controller_t *c, uint64_t now_us, const char *why)
{
    stop_outputs(c);
    hold_measured(c, now_us);
    controller_raise(c, FAULT_ESTOP, why);
    c->state = CTRL_ESTOP;
}

void controller_estop(controller_t *c, uint64_t now_us)
{
    estop(c, now_us, "commanded");
}

void controller_estop_input(controller_t *c, bool asserted, uint64_t now_us)
{
    if (asserted && !(c->estop_input && c->state == CTRL_ESTOP)) {
        estop(c, now_us, "hardware input");
    }
    c->estop_input = asserted;
}

bool controller_clear_faults(controller_t *c, fault_mask_t mask)
{
    if (mask == 0) {
        mask = ~(fault_mask_t)0;
    }
    c->faults &= ~mask;
    if (!c->settings.config_valid) {
        c->faults |= FAULT_CONFIG_INVALID;   /* its cause is still there */
    }
    if (c->estop_input) {
        c->faults |= FAULT_ESTOP;            /* the button is still pressed: stay stopped */
        events_post(EVENT_WARNING, "E-STOP input still asserted: release it first");
        return false;
    }
    if (c->state == CTRL_FAULT || c->state == CTRL_ESTOP) {
        enter(c, CTRL_DISARMED);
    }
    return (c->faults & mask) == 0;
}

/* ---- setpoints ---- */

static controller_result_t reject(controller_t *c, const char *why, int segment)
{
    c->setpoints_rejected++;
    events_post(EVENT_WARNING, "seg %d setpoint rejected: %s", segment, why);
    controller_raise(c, FAULT_SETPOINT_INVALID, NULL);
    return CTRL_REJECTED;
}

/* A setpoint whose timing, not its content, is wrong: it arrived after SP_LATE_MAX_MS past its
 * time (a stalled host or link: its target is history) or finds the queue full (the host ran
 * ahead of the controller's clock). Ignoring it moves nothing; the queued plan and, when the
 * host stays away, the watchdog decide what happens. So it is counted and reported (once a
 * second at most), not latched: a fault would e-stop a robot that only had a late packet. */
#define DROP_REPORT_US 1000000u

static controller_result_t drop(controller_t *c, const char *why, int segment, uint64_t now_us)
{
    c->setpoints_dropped++;
    if (c->drop_reported_us == 0 || now_us - c->drop_reported_us >= DROP_REPORT_US) {
        c->drop_reported_us = now_us;
        events_post(EVENT_WARNING, "seg %d setpoint dropped: %s (%lu so far)", segment, why,
                    (unsigned long)c->setpoints_dropped);
    }
    return CTRL_DROPPED;
}

controller_result_t controller_setpoint(controller_t *c, int segment, uint32_t seq,
                                        uint64_t time_us, const float length_mm[],
                                        const float velocity_mm_s[], bool clear_queue,
                                        uint64_t now_us)
{
    int robot_segment = c->settings.segment_base + segment;
    if (c->state != CTRL_ARMED) {
        c->setpoints_rejected++;   /* normal after a disarm: counted, not a fault */
        return CTRL_DENIED_STATE;
    }
    if (segment < 0 || segment >= c->segment_count) {
        return reject(c, "segment not driven here", robot_segment);
    }
    if (time_us > now_us + c->settings.lead_max_us) {
        return reject(c, "time too far ahead", robot_segment);
    }
    if (time_us + c->settings.late_max_us < now_us) {
        return drop(c, "too late", robot_segment, now_us);
    }
    setpoint_t sp = {.time_us = time_us, .velocity_valid = velocity_mm_s != NULL};
    const uint8_t first = (uint8_t)(segment * ACTUATORS_PER_SEGMENT);
    setpoint_queue_t *q = &c->queues[segment];
    const setpoint_t *last = setpoint_queue_last(q);
    for (uint8_t k = 0; k < ACTUATORS_PER_SEGMENT; k++) {
        const actuator_config_t *cfg = &c->actuators[first + k].config;
        float speed_limit = cfg->speed_max_mm_s * c->settings.speed_tolerance;
        if (!isfinite(length_mm[k]) || (velocity_mm_s && !isfinite(velocity_mm_s[k]))) {
            return reject(c, "not a number", robot_segment);
        }
        sp.position_mm[k] = actuator_position_from_cable(cfg, length_mm[k]);
        if (velocity_mm_s != NULL) {
            sp.velocity_mm_s[k] = cfg->cable_reversed ? -velocity_mm_s[k] : velocity_mm_s[k];
            if (fabsf(sp.velocity_mm_s[k]) > speed_limit) {
                return reject(c, "velocity above speed limit", robot_segment);
            }
        }
        /* Between two queued points the implied speed must be feasible too (a point queued
         * after the anchor only: the first move from rest is paced by the speed limit). */
        if (!clear_queue && setpoint_queue_depth(q) > 0 && time_us > last->time_us) {
            float dt_s = (float)(time_us - last->time_us) * 1e-6f;
            if (fabsf(sp.position_mm[k] - last->position_mm[k]) > speed_limit * dt_s) {
                return reject(c, "implies speed above limit", robot_segment);
            }
        }
    }
    setpoint_limits_t limits = {.tolerance_mm = c->settings.limit_tolerance_mm};
    for (uint8_t k = 0; k < ACTUATORS_PER_SEGMENT; k++) {
        limits.min_mm[k] = c->actuators[first + k].config.min_mm;
        limits.max_mm[k] = c->actuators[first + k].config.max_mm;
    }
    if (clear_queue) {
        setpoint_queue_flush(q, now_us);
    }
    setpoint_result_t r = setpoint_queue_push(q, &sp, &limits, now_us);
    if (r == SETPOINT_REJECTED_INVALID) {
        return reject(c, "length outside the cable limits", robot_segment);
    }
    if (r == SETPOINT_REJECTED_FULL) {
        return drop(c, "queue full", robot_segment, now_us);
    }
    c->setpoint_seq[segment] = seq;
    c->setpoints_accepted++;
    c->last_setpoint_us = now_us;
    const uint64_t due_us = setpoint_queue_last(q)->time_us;  /* as queued: a late one is due now */
    c->plan_end_us = due_us > c->plan_end_us ? due_us : c->plan_end_us;
    c->streaming = true;
    if (c->watchdog_holding) {
        c->watchdog_holding = false;
        events_post(EVENT_NOTICE, "setpoints resumed");
    }
    return CTRL_OK;
}

/* ---- the tick ---- */

/* Since when the host has been silent: its newest setpoint's arrival or, when later, the time
 * its plan ends (the latest point it queued). A host streams ahead of time (as much as the
 * queue holds, for a planned motion), so a host that stalls for a moment (design.md 7.5:
 * 250 ms) leaves a plan that goes on; the watchdog counts from where that plan ends. */
static uint64_t silent_since(const controller_t *c)
{
    return c->plan_end_us > c->last_setpoint_us ? c->plan_end_us : c->last_setpoint_us;
}

/* Returns the faults the actuators saw (for collect_actuator_faults). */
static fault_mask_t run_armed(controller_t *c, uint64_t now_us, float dt_s)
{
    uint64_t since = silent_since(c);
    uint64_t quiet = now_us > since ? now_us - since : 0;
    /* Armed by one command and moved by the next (`tdcr arm`, then `tdcr move`): until the first
     * setpoint the controller holds its position for ARM_IDLE_MS; once a stream has started,
     * a gap of WDG_TIMEOUT_MS past the end of the plan means the host is gone. */
    uint32_t timeout_us = c->streaming ? c->settings.watchdog_timeout_us : c->settings.arm_idle_us;
    if (!c->watchdog_holding && quiet > timeout_us) {
        /* Host silent: stop where the target is now and wait a little for it to return. */
        c->watchdog_holding = true;
        for (uint8_t s = 0; s < c->segment_count; s++) {
            setpoint_queue_flush(&c->queues[s], now_us);
        }
        /* In 32 bits: the M4 divides 64-bit integers in a library call. */
        events_post(EVENT_WARNING, "no setpoint for %lu ms: holding",
                    (unsigned long)((quiet > UINT32_MAX ? UINT32_MAX : (uint32_t)quiet) / 1000u));
    }
    if (c->watchdog_holding &&
        quiet > (uint64_t)timeout_us + c->settings.watchdog_hold_us) {
        enter(c, CTRL_DISARMED);
        controller_raise(c, FAULT_WATCHDOG_EXPIRED, "disarmed");
        return 0;
    }
    float vel[MAX_ACTUATORS];
    for (uint8_t s = 0; s < c->segment_count; s++) {
        setpoint_queue_sample(&c->queues[s], now_us, &c->target_mm[s * ACTUATORS_PER_SEGMENT],
                              &vel[s * ACTUATORS_PER_SEGMENT]);
    }
    return actuator_control_all(c->actuators, (uint8_t)(c->segment_count * ACTUATORS_PER_SEGMENT),
                                c->target_mm, vel, dt_s, now_us, c->duty);
}

static void run_homing(controller_t *c, uint64_t now_us, float dt_s)
{
    if (now_us - c->homing_started_us > c->settings.home_timeout_us) {
        controller_raise(c, FAULT_HOMING_FAILED, "timed out");
        return;
    }
    bool all_done = true;
    for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
        actuator_t *a = &c->actuators[i];
        uint8_t bit = (uint8_t)(1u << i);
        if (!(c->homing_mask & bit)) {
            c->duty[i] = 0.0f;
            continue;
        }
        if (c->homing_phase == HOMING_SEEK) {
            if (!(c->homing_seek_done & bit)) {
                float stroke = a->config.max_mm - a->config.min_mm;
                if (-actuator_position_mm(a) > stroke + 2.0f * c->settings.limit_tolerance_mm +
                                                   a->config.jump_mm) {
                    controller_raise(c, FAULT_HOMING_FAILED, "no end stop within the stroke");
                    return;
                }
                if (actuator_home_step(a, now_us)) {
                    c->homing_seek_done |= bit;
                }
            }
            c->duty[i] = a->duty;
            all_done = all_done && (c->homing_seek_done & bit);
        } else {
            float home = c->settings.home_position_mm[i];
            c->target_mm[i] = home;
            c->duty[i] = actuator_control(a, home, 0.0f, dt_s, now_us);
            all_done = all_done && fabsf(actuator_position_mm(a) - home) <= c->settings.home_settle_mm;
        }
    }
    if (!all_done) {
        return;
    }
    if (c->homing_phase == HOMING_SEEK) {
        /* Every actuator sits at its end stop (position 0): drive back to home together. */
        c->homing_phase = HOMING_RETURN;
        for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
            if (c->homing_mask & (1u << i)) {
                actuator_stop(&c->actuators[i]);
            }
        }
        return;
    }
    for (uint8_t i = 0; i < c->settings.actuator_count; i++) {
        if (c->homing_mask & (1u << i)) {
            c->homed[i] = true;
        }
    }
    enter(c, CTRL_DISARMED);
    events_post(EVENT_INFO, "homing done");
}

void controller_tick(controller_t *c, const uint16_t raw[], uint64_t now_us, float dt_s)
{
    /* Only the actuator functions of this tick set actuator faults (and collecting clears
     * them): collect when one of them saw something. */
    fault_mask_t seen = actuator_sense_all(c->actuators, c->settings.actuator_count, raw, now_us);
    if (c->state == CTRL_BOOT) {
        if (!c->settings.config_valid) {
            controller_raise(c, FAULT_CONFIG_INVALID, "see parameters");
            enter(c, CTRL_FAULT);
        } else {
            enter(c, CTRL_DISARMED);
        }
    }
    if (seen != 0) {
        collect_actuator_faults(c);
    }

    switch (c->state) {
    case CTRL_ARMED:
        seen = run_armed(c, now_us, dt_s);
        break;
    case CTRL_HOMING:
        run_homing(c, now_us, dt_s);
        seen = ~(fault_mask_t)0;   /* not the streaming path: always look */
        break;
    default:
        seen = 0;
        break;
    }
    if (seen != 0) {
        collect_actuator_faults(c);
    }
    if (!controller_outputs_active(c)) {
        for (uint8_t i = 0; i < MAX_ACTUATORS; i++) {
            c->duty[i] = 0.0f;
        }
    }
}
