/* Timed setpoint queue: validated actuator positions on the controller clock, interpolated. */
#ifndef TDCR_CORE_SETPOINT_H
#define TDCR_CORE_SETPOINT_H

#include <stdbool.h>
#include <stdint.h>

#include "core/config.h"

/*
 * The host streams setpoints stamped with a time on this controller's clock (mapped through
 * TIMESYNC) a little ahead of when they are due, so host and link jitter never reach the
 * actuators: between two queued points the target moves linearly. The queue starts from an
 * anchor (time, positions) = where the target was when streaming began.
 */
#define SETPOINT_QUEUE_LEN 32   /* 0.64 s of lead at the host's 50 Hz default */

/* One queue per segment (the host sends one setpoint message per segment), so a point holds
 * the positions of one segment's actuators: sized for 3, not for the board's 6. */
#define SETPOINT_VALUES ACTUATORS_PER_SEGMENT

typedef struct {
    uint64_t time_us;
    float position_mm[SETPOINT_VALUES];
    float velocity_mm_s[SETPOINT_VALUES];  /* feed-forward at time_us, if velocity_valid       */
    bool velocity_valid;                 /* else the slope of the interpolation is used     */
} setpoint_t;

typedef enum {
    SETPOINT_ACCEPTED = 0,
    SETPOINT_REJECTED_INVALID,   /* NaN/inf or outside the limits by more than the tolerance */
    SETPOINT_REJECTED_FULL,      /* queue full: the host is too far ahead                    */
} setpoint_result_t;

typedef struct {
    float min_mm[SETPOINT_VALUES];
    float max_mm[SETPOINT_VALUES];
    float tolerance_mm;          /* beyond a limit by at most this: clamped, not rejected    */
} setpoint_limits_t;

typedef struct {
    uint8_t actuator_count;
    setpoint_t anchor;           /* the point the target moves from                          */
    setpoint_t items[SETPOINT_QUEUE_LEN];
    uint8_t head;
    uint8_t count;
    uint32_t accepted, rejected, late;  /* counters reported in telemetry                   */
    /* The piece being interpolated (anchor to the next point), derived once when either
     * changes rather than every tick: a tick then multiplies, never divides. */
    bool piece_ready;
    uint64_t piece_end_us;                 /* the next point's time                        */
    float piece_per_us;                    /* 1 / (next - anchor) time                     */
    float piece_delta_mm[SETPOINT_VALUES]; /* next - anchor position                       */
    /* velocity = piece_velocity_mm_s + fraction * piece_dvelocity_mm_s: the anchor's and the
     * change to the next point's with velocities, else the line's slope and 0 */
    float piece_velocity_mm_s[SETPOINT_VALUES];
    float piece_dvelocity_mm_s[SETPOINT_VALUES];
} setpoint_queue_t;

/* Empty the queue and hold position_mm from now_us on. */
void setpoint_queue_reset(setpoint_queue_t *q, uint8_t actuator_count, uint64_t now_us,
                          const float position_mm[]);

/*
 * Validate and queue one setpoint. Invalid values leave the queue untouched (so a rejected
 * setpoint never moves anything). A setpoint not later than the last queued one replaces
 * every queued point at or after its time (the host restarted its plan); one already due
 * (time <= now) is queued for now, the actuators' speed limit then governs the motion.
 */
setpoint_result_t setpoint_queue_push(setpoint_queue_t *q, const setpoint_t *sp,
                                      const setpoint_limits_t *limits, uint64_t now_us);

/* Target positions and velocities at now_us (actuator_count values each; velocity may be
 * NULL); consumes points now past. With no point ahead the target holds still. */
void setpoint_queue_sample(setpoint_queue_t *q, uint64_t now_us, float position_mm[],
                           float velocity_mm_s[]);

/* Drop every queued point and hold the current target (TDCR_SETPOINT_FLAGS_CLEAR_QUEUE,
 * watchdog hold). */
void setpoint_queue_flush(setpoint_queue_t *q, uint64_t now_us);

/* Time of the newest queued point, or of the anchor when the queue is empty. */
const setpoint_t *setpoint_queue_last(const setpoint_queue_t *q);

/* Points still waiting (not yet reached). */
uint8_t setpoint_queue_depth(const setpoint_queue_t *q);

#endif /* TDCR_CORE_SETPOINT_H */
