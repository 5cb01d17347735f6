/* Quadrature encoder: 16-bit wrap handling, mm conversion and edge-timed velocity. */
#include "core/encoder.h"

#include <math.h>

/* After count, zero_count or mm_per_count changed. */
static void derive_position(encoder_t *enc)
{
    enc->position_mm = (float)(enc->count - enc->zero_count) * enc->mm_per_count;
}

static void record_edge(encoder_t *enc, uint64_t now_us)
{
    enc->edge_head = (uint8_t)((enc->edge_head + 1) % ENCODER_EDGE_HISTORY);
    enc->edges[enc->edge_head].time_us = now_us;
    enc->edges[enc->edge_head].count = enc->count;
    enc->last_edge_us = now_us;
    if (enc->edge_count < ENCODER_EDGE_HISTORY) {
        enc->edge_count++;
    }
}

/* Counts/s over the edges within the window, or over the last edge interval when edges are
 * sparser than the window (the only information there is at very low speed): from the newest
 * edge back to the oldest one within window_us of it, the previous edge at least. Edge times
 * only grow, so that oldest one is the first found searching from the oldest edge forward
 * (mostly the first one looked at). An interval beyond 2^32 us (71 minutes for one count)
 * reads as standing still: times are converted as 32-bit (one VCVT on the M4, where a 64-bit
 * conversion is a library call). */
static float velocity_from_edges(const encoder_t *enc)
{
    if (enc->edge_count < 2) {
        return 0.0f;
    }
    const encoder_edge_t *newest = &enc->edges[enc->edge_head];
    const encoder_edge_t *oldest_used = 0;
    for (uint8_t back = (uint8_t)(enc->edge_count - 1u); back > 1 && oldest_used == 0; back--) {
        const encoder_edge_t *e =
            &enc->edges[(enc->edge_head + ENCODER_EDGE_HISTORY - back) % ENCODER_EDGE_HISTORY];
        if (newest->time_us - e->time_us <= enc->config.window_us) {
            oldest_used = e;
        }
    }
    if (oldest_used == 0) {
        oldest_used = &enc->edges[(enc->edge_head + ENCODER_EDGE_HISTORY - 1u) % ENCODER_EDGE_HISTORY];
    }
    uint64_t span_us = newest->time_us - oldest_used->time_us;
    if (span_us == 0 || span_us > UINT32_MAX) {
        return 0.0f;
    }
    float dt_s = (float)(uint32_t)span_us * 1e-6f;
    return (float)(newest->count - oldest_used->count) / dt_s;
}

/* After edge_velocity, the latest edge or the configuration changed. The unbounded time is a
 * little short of one count at edge_velocity (0.1 %, far beyond float rounding), so within it
 * the bound surely does not clamp and the velocity is edge_velocity as it is. */
static void derive_velocity(encoder_t *enc)
{
    enc->edge_velocity_mm_s = enc->edge_velocity * enc->mm_per_count;
    float unbounded_us = 0.999e6f / fabsf(enc->edge_velocity);   /* inf at 0 */
    enc->unbounded_until_us =
        enc->last_edge_us + (unbounded_us < (float)enc->config.standstill_us
                                 ? (uint32_t)unbounded_us
                                 : enc->config.standstill_us);
}

void encoder_bound_velocity(encoder_t *enc, uint64_t since_edge_us)
{
    float velocity = enc->edge_velocity;
    if (since_edge_us >= enc->config.standstill_us) {
        velocity = 0.0f;
        if (enc->edge_velocity != 0.0f) {
            enc->edge_velocity = 0.0f;
            derive_velocity(enc);
        }
    } else if (since_edge_us > 0) {
        /* No edge for since_edge: the true speed is below one count per that time (less than
         * standstill_us, so 32 bits: one VCVT on the M4, a library call in 64). Compared as a
         * product: the bound's division is needed only when it clamps. */
        float since_s = (float)(uint32_t)since_edge_us * 1e-6f;
        if (fabsf(velocity) * since_s > 1.0f) {
            velocity = velocity > 0.0f ? 1.0f / since_s : -1.0f / since_s;
        }
    }
    enc->velocity_mm_s = velocity * enc->mm_per_count;
}

void encoder_configure(encoder_t *enc, const encoder_config_t *config)
{
    /* The actuator does not move when its parameters change: keep the position in mm. */
    float position_mm = encoder_position_mm(enc);
    if (enc->config.reversed != config->reversed) {
        enc->count = -enc->count;
        for (uint8_t i = 0; i < ENCODER_EDGE_HISTORY; i++) {
            enc->edges[i].count = -enc->edges[i].count;
        }
        enc->edge_velocity = -enc->edge_velocity;
    }
    enc->config = *config;
    enc->mm_per_count = 1.0f / config->counts_per_mm;
    encoder_set_position_mm(enc, position_mm);
    derive_velocity(enc);
    enc->velocity_mm_s = enc->edge_velocity_mm_s;
}

void encoder_init(encoder_t *enc, const encoder_config_t *config, uint16_t raw, uint64_t now_us)
{
    *enc = (encoder_t){0};
    enc->config = *config;
    enc->mm_per_count = 1.0f / config->counts_per_mm;
    enc->last_raw = raw;
    enc->edges[0].time_us = now_us;
    enc->last_edge_us = now_us;
    enc->edge_count = 1;
    derive_position(enc);
    derive_velocity(enc);
}

void encoder_edge(encoder_t *enc, int32_t delta, uint64_t now_us)
{
    enc->count += delta;
    derive_position(enc);
    record_edge(enc, now_us);
    enc->edge_velocity = velocity_from_edges(enc);
    derive_velocity(enc);
}

void encoder_set_position_mm(encoder_t *enc, float position_mm)
{
    float counts = position_mm * enc->config.counts_per_mm;
    enc->zero_count = enc->count - (int32_t)(counts >= 0.0f ? counts + 0.5f : counts - 0.5f);
    derive_position(enc);
}
