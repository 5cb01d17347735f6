/* Quadrature encoder: extends a 16-bit hardware counter, converts to mm, estimates velocity. */
#ifndef TDCR_CORE_ENCODER_H
#define TDCR_CORE_ENCODER_H

#include <math.h>
#include <stdbool.h>
#include <stdint.h>

/*
 * Velocity at the actuators' speeds is a few counts per 100 ms (5.7 mm/s at 20 counts/mm is
 * one count every 8.8 ms, i.e. 0.1 count per 1 kHz tick), so differencing two samples is
 * useless. Instead every tick that sees the count change records an edge (time, count);
 * velocity is the count change over the time spanned by the recent edges (up to
 * ENCODER_EDGE_HISTORY edges within the window). Between edges the speed cannot exceed one
 * count per time since the last edge, which makes the estimate decay to 0 at standstill.
 */
#define ENCODER_EDGE_HISTORY 8

typedef struct {
    float counts_per_mm;            /* > 0: quadrature edges per mm of actuator travel      */
    bool reversed;                  /* true: counter decreases when the actuator extends    */
    uint32_t window_us;             /* span of edges averaged for velocity                  */
    uint32_t standstill_us;         /* no edge for this long: velocity is exactly 0         */
} encoder_config_t;

typedef struct {
    uint64_t time_us;
    int32_t count;
} encoder_edge_t;

typedef struct {
    encoder_config_t config;
    uint16_t last_raw;
    int32_t count;                  /* extended signed count, direction applied             */
    int32_t zero_count;             /* count that reads as 0 mm                             */
    int32_t last_delta;             /* count change seen by the latest update               */
    encoder_edge_t edges[ENCODER_EDGE_HISTORY]; /* ring, newest at edge_head              */
    uint8_t edge_head;
    uint8_t edge_count;
    uint64_t last_edge_us;          /* edges[edge_head].time_us, read every tick             */
    float edge_velocity;            /* counts/s over the recent edges                       */
    float velocity_mm_s;
    /* Derived when the configuration or edge_velocity changes, so a tick without an edge
     * mostly copies a value (a division is 14 cycles on the M4's FPU): */
    float mm_per_count;             /* 1 / counts_per_mm                                    */
    float position_mm;              /* (count - zero_count) * mm_per_count                  */
    float edge_velocity_mm_s;       /* edge_velocity * mm_per_count                         */
    uint64_t unbounded_until_us;    /* until then (the latest edge's time plus a little less
                                       than one count at edge_velocity, or standstill_us if
                                       that is sooner) no bound applies to edge_velocity      */
} encoder_t;

/* Start from the current raw counter reading: position 0 mm, velocity 0. */
void encoder_init(encoder_t *enc, const encoder_config_t *config, uint16_t raw, uint64_t now_us);

/* Replace the configuration (counts/mm, direction, windows) keeping the extended count. */
void encoder_configure(encoder_t *enc, const encoder_config_t *config);

/* encoder_update's rare paths: the count moved by delta (!= 0) at now_us; the latest edge
 * is since_edge_us old, at or beyond unbounded_until_us. */
void encoder_edge(encoder_t *enc, int32_t delta, uint64_t now_us);
void encoder_bound_velocity(encoder_t *enc, uint64_t since_edge_us);

static inline uint64_t encoder_last_edge_us(const encoder_t *enc);

/* Take a new raw counter reading at time now_us; call at the control rate. Inline: the tick
 * runs it for every actuator every period, and most periods see no edge. */
static inline void encoder_update(encoder_t *enc, uint16_t raw, uint64_t now_us)
{
    /* Modular 16-bit difference: correct across wrap as long as the counter moves less than
     * 32767 counts between two updates (at 1 kHz that is 32 m/s). */
    int32_t delta = (int16_t)(uint16_t)(raw - enc->last_raw);
    if (delta != 0) {
        enc->last_raw = raw;
        delta = enc->config.reversed ? -delta : delta;
        encoder_edge(enc, delta, now_us);
    }
    enc->last_delta = delta;
    if (now_us < enc->unbounded_until_us) {
        enc->velocity_mm_s = enc->edge_velocity_mm_s;
    } else {
        encoder_bound_velocity(enc, now_us - encoder_last_edge_us(enc));
    }
}

/* Position in mm relative to the zero set by encoder_set_position_mm. */
static inline float encoder_position_mm(const encoder_t *enc)
{
    return enc->position_mm;
}

/* Declare the current position to be position_mm (homing). */
void encoder_set_position_mm(encoder_t *enc, float position_mm);

/* Velocity estimate in mm/s (positive = extending). */
static inline float encoder_velocity_mm_s(const encoder_t *enc)
{
    return enc->velocity_mm_s;
}

/* Count change (direction applied) seen by the latest encoder_update. */
static inline int32_t encoder_last_delta(const encoder_t *enc)
{
    return enc->last_delta;
}

/* Time of the latest count change (or of init if none). */
static inline uint64_t encoder_last_edge_us(const encoder_t *enc)
{
    return enc->last_edge_us;
}

#endif /* TDCR_CORE_ENCODER_H */
