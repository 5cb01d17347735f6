/* Quadrature encoder: 16-bit wrap handling, mm conversion and edge-timed velocity. */
#include "core/encoder.h"

static void record_edge(encoder_t *enc, uint64_t now_us)
{
    enc->edge_head = (uint8_t)((enc->edge_head + 1) % ENCODER_EDGE_HISTORY);
    enc->edges[enc->edge_head].time_us = now_us;
    enc->edges[enc->edge_head].count = enc->count;
    if (enc->edge_count < ENCODER_EDGE_HISTORY) {
        enc->edge_count++;
    }
}

/* Counts/s over the edges within the window, or over the last edge interval when edges are
 * sparser than the window (the only information there is at very low speed). An interval
 * beyond 2^32 us (71 minutes for one count) reads as standing still: times are converted as
 * 32-bit (one VCVT on the M4, where a 64-bit conversion is a library call). */
static float velocity_from_edges(const encoder_t *enc)
{
    const encoder_edge_t *newest = &enc->edges[enc->edge_head];
    const encoder_edge_t *oldest_used = 0;
    for (uint8_t back = 1; back < enc->edge_count; back++) {
        const encoder_edge_t *e =
            &enc->edges[(enc->edge_head + ENCODER_EDGE_HISTORY - back) % ENCODER_EDGE_HISTORY];
        if (oldest_used != 0 && newest->time_us - e->time_us > enc->config.window_us) {
            break;
        }
        oldest_used = e;
    }
    if (oldest_used == 0 || newest->time_us == oldest_used->time_us ||
        newest->time_us - oldest_used->time_us > UINT32_MAX) {
        return 0.0f;
    }
    float dt_s = (float)(uint32_t)(newest->time_us - oldest_used->time_us) * 1e-6f;
    return (float)(newest->count - oldest_used->count) / dt_s;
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
    enc->velocity_mm_s = enc->edge_velocity * enc->mm_per_count;
}

void encoder_init(encoder_t *enc, const encoder_config_t *config, uint16_t raw, uint64_t now_us)
{
    *enc = (encoder_t){0};
    enc->config = *config;
    enc->mm_per_count = 1.0f / config->counts_per_mm;
    enc->last_raw = raw;
    enc->edges[0].time_us = now_us;
    enc->edge_count = 1;
}

void encoder_edge(encoder_t *enc, int32_t delta, uint64_t now_us)
{
    enc->count += delta;
    record_edge(enc, now_us);
    enc->edge_velocity = velocity_from_edges(enc);
}

void encoder_set_position_mm(encoder_t *enc, float position_mm)
{
    float counts = position_mm * enc->config.counts_per_mm;
    enc->zero_count = enc->count - (int32_t)(counts >= 0.0f ? counts + 0.5f : counts - 0.5f);
}
