/* One linear actuator: limits and supervision around the encoder and the PID. */
#include "core/actuator.h"

#include <math.h>

static float clampf(float x, float lo, float hi)
{
    return x < lo ? lo : (x > hi ? hi : x);
}

static void derive(actuator_t *act)
{
    const actuator_config_t *cfg = &act->config;
    act->jump_counts = cfg->jump_mm * cfg->encoder.counts_per_mm;
    act->jump_at_rest = 0.0f > act->jump_counts;
    act->stroke_fault_min_mm = cfg->min_mm - cfg->limit_margin_mm;
    act->stroke_fault_max_mm = cfg->max_mm + cfg->limit_margin_mm;
    act->direction_window_us = cfg->direction_us / 2u;
    act->direction_still_us = 2ull * cfg->direction_us;
    act->pid_scaled.dt_s = NAN;   /* scaled at the next step, for its dt */
}

static void scale(actuator_t *act, float dt_s)
{
    pid_scale(&act->pid_scaled, &act->config.pid, dt_s);
    act->max_step_mm = act->config.speed_max_mm_s * dt_s;
}

void actuator_init(actuator_t *act, const actuator_config_t *config, uint16_t raw,
                   uint64_t now_us)
{
    *act = (actuator_t){0};
    act->config = *config;
    derive(act);
    encoder_init(&act->encoder, &config->encoder, raw, now_us);
    pid_reset(&act->pid);
}

void actuator_configure(actuator_t *act, const actuator_config_t *config)
{
    act->config = *config;
    derive(act);
    encoder_configure(&act->encoder, &config->encoder);
}

/* Inlined into the loop over the actuators, the one caller (see actuator_sense_all). */
static inline __attribute__((always_inline)) void sense(actuator_t *act, uint16_t raw, uint64_t now_us)
{
    encoder_update(&act->encoder, raw, now_us);
    /* |delta| / counts_per_mm > jump_mm, in counts (for no count, known from the parameters) */
    int32_t delta = encoder_last_delta(&act->encoder);
    if (delta != 0 ? fabsf((float)delta) > act->jump_counts : act->jump_at_rest) {
        act->faults |= FAULT_ENCODER_JUMP;
    }
}

void actuator_sense(actuator_t *act, uint16_t raw, uint64_t now_us)
{
    (void)actuator_sense_all(act, 1, &raw, now_us);
}

fault_mask_t actuator_sense_all(actuator_t act[], uint8_t count, const uint16_t raw[],
                                uint64_t now_us)
{
    fault_mask_t seen = 0;
    for (uint8_t i = 0; i < count; i++) {
        sense(&act[i], raw[i], now_us);
        seen |= act[i].faults;
    }
    return seen;
}

/* Stall: driving hard enough to move, yet no edge since driving started or since the last
 * edge, whichever is later, for stall_us. */
/* |duty| at or above stall_duty: what the stall check and the hard drive both watch. */
static inline bool driving_hard(const actuator_t *act, float duty)
{
    return fabsf(duty) >= act->config.stall_duty;
}

static bool update_stall(actuator_t *act, bool driving, uint64_t now_us)
{
    if (driving && !act->driving) {
        act->driving_since_us = now_us;
    }
    act->driving = driving;
    if (!driving) {
        return false;
    }
    uint64_t last_edge = encoder_last_edge_us(&act->encoder);
    uint64_t quiet_since = last_edge > act->driving_since_us ? last_edge : act->driving_since_us;
    return now_us - quiet_since >= act->config.stall_us;
}

/* Counts the wrong way within one check window that are still taken for jitter (an actuator
 * pushing on its end stop may rock by a count), not for a reversed encoder. */
#define DIRECTION_JITTER_COUNTS 1

/* A drive: a run of ticks at |duty| >= threshold with one sign. Returns true when it began. */
static bool track_drive(actuator_drive_t *d, int8_t direction, int32_t count, uint32_t now_us)
{
    if (direction == d->direction) {
        return false;
    }
    *d = (actuator_drive_t){.direction = direction, .since_us = now_us, .start_count = count,
                            .window_count = count, .window_us = now_us};
    return true;
}

/*
 * Direction plausibility.
 * - Wrong way: driven at direction_duty or more, the counts of each window of direction_us / 2
 *   from the second one on must not go against the drive. The first window is left out: after
 *   a reversal the actuator's inertia still carries it the old way for a motor time constant or
 *   so (the sim's 50 ms lag), while a reversed encoder reads the wrong way all along, faster
 *   and faster. So a reversed encoder is seen direction_us after the drive began.
 * - Not at all (where standing still is not allowed): driven at stall_duty or more (the duty
 *   that surely moves it) for twice direction_us with no net count its way since the drive
 *   began. Unlike the stall check, counts rocking back and forth (a broken encoder channel) do
 *   not pass for motion.
 */
static inline bool direction_implausible(actuator_t *act, float duty, bool driving,
                                         uint64_t now_us, bool still_allowed)
{
    const actuator_config_t *cfg = &act->config;
    int32_t count = act->encoder.count;
    uint32_t now = (uint32_t)now_us;
    bool implausible = false;
    actuator_drive_t *d = &act->drive;
    const float threshold = cfg->direction_duty;
    int8_t direction = duty >= threshold ? 1 : (duty <= -threshold ? -1 : 0);
    if (!track_drive(d, direction, count, now) && d->direction != 0) {
        if ((uint32_t)(now - d->window_us) >= act->direction_window_us) {
            bool first = d->window_us == d->since_us;
            int32_t progress = (count - d->window_count) * d->direction;
            implausible = !first && progress < -DIRECTION_JITTER_COUNTS;
            d->window_count = count;
            d->window_us = now;
        }
    }
    /* As above at stall_duty: with |duty| >= stall_duty (driving), duty >= stall_duty or
     * duty <= -stall_duty, whatever the threshold's sign; without, neither. */
    actuator_drive_t *hard = &act->hard_drive;
    int8_t hard_direction = driving ? (duty >= cfg->stall_duty ? 1 : -1) : 0;
    if (!track_drive(hard, hard_direction, count, now) && hard->direction != 0 &&
        !still_allowed && (uint64_t)(uint32_t)(now - hard->since_us) >= act->direction_still_us &&
        (count - hard->start_count) * hard->direction <= 0) {
        implausible = true;
    }
    return implausible;
}

/* Following error: beyond follow_error_mm continuously for follow_error_us. */
static bool following_too_far(actuator_t *act, float position_mm, uint64_t now_us)
{
    bool far = fabsf(act->reference_mm - position_mm) > act->config.follow_error_mm;
    if (far && !act->following_far) {
        act->following_far_since_us = now_us;
    }
    act->following_far = far;
    return far && now_us - act->following_far_since_us >= act->config.follow_error_us;
}

/* Inlined into the loop over the actuators, the one caller (see actuator_sense_all). */
static inline __attribute__((always_inline)) float control(actuator_t *act, float target_mm, float target_velocity_mm_s,
                            float dt_s, uint64_t now_us)
{
    const actuator_config_t *cfg = &act->config;
    float goal = clampf(target_mm, cfg->min_mm, cfg->max_mm);
    if (!isfinite(goal + target_velocity_mm_s)) {   /* either non-finite (or absurd) */
        goal = act->reference_mm;   /* never chase a non-finite target: hold */
        target_velocity_mm_s = 0.0f;
    }
    if (!(dt_s == act->pid_scaled.dt_s)) {
        scale(act, dt_s);
    }
    float max_step = act->max_step_mm;
    float gap = goal - act->reference_mm;
    float step = clampf(gap, -max_step, max_step);
    act->reference_mm += step;
    /* Feed-forward velocity: the target's own while the reference is on it (none when the
     * target is clamped at a limit), the speed limit while the reference is catching up. */
    float velocity;
    if (step == gap) {
        velocity = goal == target_mm
                       ? clampf(target_velocity_mm_s, -cfg->speed_max_mm_s, cfg->speed_max_mm_s)
                       : 0.0f;
    } else {
        velocity = step / dt_s;
    }

    float position = encoder_position_mm(&act->encoder);
    float duty = pid_update_scaled(&act->pid, &cfg->pid, &act->pid_scaled, act->reference_mm,
                                   velocity, position, encoder_velocity_mm_s(&act->encoder));
    const bool driving = driving_hard(act, duty);
    if (update_stall(act, driving, now_us)) {
        act->faults |= FAULT_ENCODER_STALL;
    }
    if ((position > act->stroke_fault_max_mm && duty > 0.0f) ||
        (position < act->stroke_fault_min_mm && duty < 0.0f)) {
        act->faults |= FAULT_STROKE_LIMIT;
    }
    if (following_too_far(act, position, now_us)) {
        act->faults |= FAULT_FOLLOWING_ERROR;
    }
    if (direction_implausible(act, duty, driving, now_us, false)) {
        act->faults |= FAULT_ENCODER_DIRECTION;
    }
    act->duty = duty;
    return duty;
}

float actuator_control(actuator_t *act, float target_mm, float target_velocity_mm_s, float dt_s,
                       uint64_t now_us)
{
    float duty;
    (void)actuator_control_all(act, 1, &target_mm, &target_velocity_mm_s, dt_s, now_us, &duty);
    return duty;
}

fault_mask_t actuator_control_all(actuator_t act[], uint8_t count, const float target_mm[],
                                  const float target_velocity_mm_s[], float dt_s,
                                  uint64_t now_us, float duty[])
{
    fault_mask_t seen = 0;
    for (uint8_t i = 0; i < count; i++) {
        duty[i] = control(&act[i], target_mm[i], target_velocity_mm_s[i], dt_s, now_us);
        seen |= act[i].faults;
    }
    return seen;
}

bool actuator_home_step(actuator_t *act, uint64_t now_us)
{
    float duty = -act->config.home_duty;
    const bool driving = driving_hard(act, duty);
    if (direction_implausible(act, duty, driving, now_us, true)) {
        act->faults |= FAULT_ENCODER_DIRECTION;
    }
    if (update_stall(act, driving, now_us)) {
        /* The end stop is reached: this is position 0. */
        encoder_set_position_mm(&act->encoder, 0.0f);
        actuator_stop(act);
        return true;
    }
    act->duty = duty;
    return false;
}

void actuator_stop(actuator_t *act)
{
    act->duty = 0.0f;
    act->driving = false;
    act->following_far = false;
    act->drive.direction = 0;
    act->hard_drive.direction = 0;
    pid_reset(&act->pid);
    act->reference_mm = encoder_position_mm(&act->encoder);
}

float actuator_position_mm(const actuator_t *act)
{
    return encoder_position_mm(&act->encoder);
}

float actuator_velocity_mm_s(const actuator_t *act)
{
    return encoder_velocity_mm_s(&act->encoder);
}

float actuator_position_from_cable(const actuator_config_t *config, float cable_mm)
{
    float offset = cable_mm - config->cable_zero_mm;
    return config->cable_reversed ? -offset : offset;
}

float actuator_cable_from_position(const actuator_config_t *config, float position_mm)
{
    return config->cable_zero_mm + (config->cable_reversed ? -position_mm : position_mm);
}
