/* Timed setpoint queue: validation, ordering and linear interpolation. */
#include "core/setpoint.h"

#include <math.h>
#include <stddef.h>

static setpoint_t *item(setpoint_queue_t *q, uint8_t i)
{
    return &q->items[(q->head + i) % SETPOINT_QUEUE_LEN];
}

/* Microseconds as float without the Cortex-M4's library call for a 64-bit conversion: spans
 * and elapsed times fit 32 bits (the controller takes points at most LEAD_MAX ahead). */
static float us_to_float(uint64_t us)
{
    return (us >> 32) == 0 ? (float)(uint32_t)us
                           : (float)(uint32_t)(us >> 32) * 4294967296.0f + (float)(uint32_t)us;
}

void setpoint_queue_reset(setpoint_queue_t *q, uint8_t actuator_count, uint64_t now_us,
                          const float position_mm[])
{
    q->actuator_count = actuator_count > SETPOINT_VALUES ? SETPOINT_VALUES : actuator_count;
    q->head = 0;
    q->count = 0;
    q->piece_ready = false;
    q->anchor.time_us = now_us;
    for (uint8_t i = 0; i < SETPOINT_VALUES; i++) {
        q->anchor.position_mm[i] = i < q->actuator_count ? position_mm[i] : 0.0f;
        q->anchor.velocity_mm_s[i] = 0.0f;
    }
    q->anchor.velocity_valid = false;
}

/* Fill out with the validated (and within-tolerance clamped) positions; false if invalid. */
static bool validate(const setpoint_queue_t *q, const setpoint_t *sp,
                     const setpoint_limits_t *limits, float out[])
{
    for (uint8_t i = 0; i < q->actuator_count; i++) {
        float x = sp->position_mm[i];
        if (sp->velocity_valid && !isfinite(sp->velocity_mm_s[i])) {
            return false;
        }
        if (!isfinite(x) || x < limits->min_mm[i] - limits->tolerance_mm ||
            x > limits->max_mm[i] + limits->tolerance_mm) {
            return false;
        }
        out[i] = x < limits->min_mm[i] ? limits->min_mm[i]
                 : (x > limits->max_mm[i] ? limits->max_mm[i] : x);
    }
    return true;
}

setpoint_result_t setpoint_queue_push(setpoint_queue_t *q, const setpoint_t *sp,
                                      const setpoint_limits_t *limits, uint64_t now_us)
{
    setpoint_t clean = {0};
    if (!validate(q, sp, limits, clean.position_mm)) {
        q->rejected++;
        return SETPOINT_REJECTED_INVALID;
    }
    clean.time_us = sp->time_us;
    clean.velocity_valid = sp->velocity_valid;
    for (uint8_t i = 0; i < q->actuator_count; i++) {
        clean.velocity_mm_s[i] = sp->velocity_valid ? sp->velocity_mm_s[i] : 0.0f;
    }
    if (clean.time_us <= now_us) {
        clean.time_us = now_us;
        q->late++;
    }
    /* Re-anchor at the current target: the interpolation line through "now" is unchanged,
     * and a plan restart below then continues from where the target really is. */
    float current[SETPOINT_VALUES];
    float current_velocity[SETPOINT_VALUES];
    setpoint_queue_sample(q, now_us, current, current_velocity);
    q->anchor.time_us = now_us;
    for (uint8_t i = 0; i < q->actuator_count; i++) {
        q->anchor.position_mm[i] = current[i];
        q->anchor.velocity_mm_s[i] = current_velocity[i];
    }
    q->piece_ready = false;
    /* A plan restart: drop queued points that are not before the new one. */
    while (q->count > 0 && item(q, (uint8_t)(q->count - 1))->time_us >= clean.time_us) {
        q->count--;
    }
    if (q->count == SETPOINT_QUEUE_LEN) {
        q->rejected++;
        return SETPOINT_REJECTED_FULL;
    }
    *item(q, q->count) = clean;
    q->count++;
    q->accepted++;
    return SETPOINT_ACCEPTED;
}

/* The piece from the anchor to the next point: anchor.time_us < next->time_us. */
static void derive_piece(setpoint_queue_t *q, const setpoint_t *next)
{
    float span_us = us_to_float(next->time_us - q->anchor.time_us);
    float per_s = 1e6f / span_us;
    q->piece_end_us = next->time_us;
    q->piece_per_us = 1.0f / span_us;
    for (uint8_t i = 0; i < q->actuator_count; i++) {
        float delta = next->position_mm[i] - q->anchor.position_mm[i];
        q->piece_delta_mm[i] = delta;
        if (next->velocity_valid) {
            q->piece_velocity_mm_s[i] = q->anchor.velocity_mm_s[i];
            q->piece_dvelocity_mm_s[i] = next->velocity_mm_s[i] - q->anchor.velocity_mm_s[i];
        } else {
            q->piece_velocity_mm_s[i] = delta * per_s;
            q->piece_dvelocity_mm_s[i] = 0.0f;
        }
    }
    q->piece_ready = true;
}

void setpoint_queue_sample(setpoint_queue_t *q, uint64_t now_us, float position_mm[],
                           float velocity_mm_s[])
{
    if (!q->piece_ready || now_us >= q->piece_end_us) {
        while (q->count > 0 && item(q, 0)->time_us <= now_us) {
            q->anchor = *item(q, 0);
            q->head = (uint8_t)((q->head + 1) % SETPOINT_QUEUE_LEN);
            q->count--;
            q->piece_ready = false;
        }
        if (q->count == 0) {
            for (uint8_t i = 0; i < q->actuator_count; i++) {
                position_mm[i] = q->anchor.position_mm[i];
                if (velocity_mm_s != NULL) {
                    velocity_mm_s[i] = 0.0f;
                }
            }
            return;
        }
        if (!q->piece_ready) {
            derive_piece(q, item(q, 0));
        }
    }
    /* Here anchor.time_us <= now_us < the next point's time, so 0 <= fraction < 1. */
    const float fraction = us_to_float(now_us - q->anchor.time_us) * q->piece_per_us;
    float unused[SETPOINT_VALUES];   /* one loop whether or not velocities are wanted */
    float *velocity = velocity_mm_s != NULL ? velocity_mm_s : unused;
    for (uint8_t i = 0; i < q->actuator_count; i++) {   /* <= SETPOINT_VALUES (reset) */
        position_mm[i] = q->anchor.position_mm[i] + fraction * q->piece_delta_mm[i];
        velocity[i] = q->piece_velocity_mm_s[i] + fraction * q->piece_dvelocity_mm_s[i];
    }
}

void setpoint_queue_flush(setpoint_queue_t *q, uint64_t now_us)
{
    float current[SETPOINT_VALUES];
    setpoint_queue_sample(q, now_us, current, NULL);
    setpoint_queue_reset(q, q->actuator_count, now_us, current);
}

const setpoint_t *setpoint_queue_last(const setpoint_queue_t *q)
{
    return q->count > 0 ? &q->items[(q->head + q->count - 1) % SETPOINT_QUEUE_LEN] : &q->anchor;
}

uint8_t setpoint_queue_depth(const setpoint_queue_t *q)
{
    return q->count;
}
