/* The parameter table: typed, bounded, named values every module reads its configuration from. */
#ifndef TDCR_CORE_PARAMS_H
#define TDCR_CORE_PARAMS_H

#include <stdbool.h>
#include <stdint.h>

#include "core/config.h"

#define PARAM_NAME_LEN 16          /* MAVLink param_id: 16 chars, NUL-padded, not terminated */

typedef enum {
    PARAM_INT32 = 6,               /* values are MAV_PARAM_TYPE numbers (the dialect uses two) */
    PARAM_FLOAT = 9,
} param_type_t;

enum {
    PARAM_FLAG_REBOOT = 1u << 0,   /* read at boot only: takes effect after save + reboot     */
    PARAM_FLAG_IDENTITY = 1u << 1, /* which controller this is: kept by "reset config" (2)    */
    PARAM_FLAG_DISARMED = 1u << 2, /* read-only while the outputs are active (ARMED, HOMING)  */
};

/* Identity parameters read this when the controller has not been assigned yet. */
#define PARAM_UNASSIGNED 255

/* CAN_NODE_ID of a controller the host has not given a CAN node id yet (docs/can.md). */
#define PARAM_CAN_NODE_UNASSIGNED 0

/*
 * The table. Per-actuator entries are ACTn_*, per-segment SEGn_*; the enum below gives each a
 * constant id P_<NAME>, and param_act()/param_seg() index the per-actuator/segment blocks.
 * Units are in the names' docs (docs/firmware.md has the full table): lengths mm, times ms.
 * X(id, type, flags, default, min, max)
 */
#define PARAMS_PER_ACTUATOR 4
#define PARAMS_PER_SEGMENT 6
#define PARAM_ACTUATOR(n)                                                               \
    X(ACT##n##_CABLE0, PARAM_FLOAT, PFLAG_D, 145.0f, -2000.0f, 2000.0f)                 \
    X(ACT##n##_REV, PARAM_INT32, PFLAG_D, 0, 0, 1)                                      \
    X(ACT##n##_ENC_REV, PARAM_INT32, PFLAG_D, 0, 0, 1)                                  \
    X(ACT##n##_HOME, PARAM_FLOAT, PFLAG_D, 220.0f, -2000.0f, 2000.0f)
#define PARAM_SEGMENT(n)                                                                \
    X(SEG##n##_LENGTH, PARAM_FLOAT, PFLAG_D, 220.0f, 1.0f, 5000.0f)                     \
    X(SEG##n##_RADIUS, PARAM_FLOAT, PFLAG_D, 35.0f, 0.1f, 1000.0f)                      \
    X(SEG##n##_ANG1, PARAM_FLOAT, PFLAG_D, 90.0f, -360.0f, 360.0f)                      \
    X(SEG##n##_ANG2, PARAM_FLOAT, PFLAG_D, 210.0f, -360.0f, 360.0f)                     \
    X(SEG##n##_ANG3, PARAM_FLOAT, PFLAG_D, 330.0f, -360.0f, 360.0f)                     \
    X(SEG##n##_SECTIONS, PARAM_INT32, PFLAG_D, 7, 0, 100)

/* PFLAG_D: read-only while the outputs are active (ARMED or HOMING): identity, the
 * cable-to-position mapping, directions, limits, geometry and the supervision thresholds, so
 * nothing a move depends on changes under it. PID gains, telemetry and host-timing parameters
 * stay writable while armed. PFLAG_RID: identity read at boot, also read-only while armed. */
#define PFLAG_D PARAM_FLAG_DISARMED
#define PFLAG_RID (PARAM_FLAG_REBOOT | PARAM_FLAG_IDENTITY | PARAM_FLAG_DISARMED)

#define PARAM_TABLE                                                                     \
    X(SYSID, PARAM_INT32, PFLAG_RID, 1, 1, 255)                                         \
    X(CTRL_INDEX, PARAM_INT32, PFLAG_RID, 255, 0, 255)                                  \
    X(SEG_INDEX, PARAM_INT32, PARAM_FLAG_DISARMED | PARAM_FLAG_IDENTITY, 255, 0, 255)   \
    X(CAN_NODE_ID, PARAM_INT32, PFLAG_RID, 0, 0, 125)                                   \
    X(LINK_PORT, PARAM_INT32, PFLAG_RID, 0, 0, 1)                                       \
    X(ACT_COUNT, PARAM_INT32, PARAM_FLAG_REBOOT | PFLAG_D, 3, 3, 6)                     \
    X(LOOP_RATE_HZ, PARAM_INT32, PARAM_FLAG_REBOOT | PFLAG_D, 1000, 100, 2000)          \
    X(LOOP_OVR_US, PARAM_INT32, 0, 0, 0, 1000000)                                       \
    X(WDG_TIMEOUT_MS, PARAM_INT32, 0, 200, 20, 10000)                                   \
    X(WDG_HOLD_MS, PARAM_INT32, 0, 500, 0, 60000)                                       \
    X(ARM_IDLE_MS, PARAM_INT32, 0, 30000, 0, 600000)                                    \
    X(ENC_CPM, PARAM_FLOAT, PFLAG_D, 20.0f, 0.1f, 100000.0f)                            \
    X(ENC_VEL_WIN_MS, PARAM_INT32, 0, 100, 5, 2000)                                     \
    X(ENC_STILL_MS, PARAM_INT32, 0, 250, 10, 10000)                                     \
    X(STROKE_MIN, PARAM_FLOAT, PFLAG_D, 0.0f, -1000.0f, 1000.0f)                        \
    X(STROKE_MAX, PARAM_FLOAT, PFLAG_D, 150.0f, -1000.0f, 1000.0f)                      \
    X(SPEED_RATED, PARAM_FLOAT, PFLAG_D, 5.7f, 0.01f, 1000.0f)                          \
    X(SPEED_MAX, PARAM_FLOAT, PFLAG_D, 5.7f, 0.01f, 1000.0f)                            \
    X(SP_TOL_MM, PARAM_FLOAT, PFLAG_D, 0.5f, 0.0f, 50.0f)                               \
    X(SP_SPEED_TOL, PARAM_FLOAT, PFLAG_D, 1.5f, 1.0f, 100.0f)                           \
    X(SP_LEAD_MAX_MS, PARAM_INT32, 0, 2000, 10, 60000)                                  \
    X(SP_LATE_MAX_MS, PARAM_INT32, 0, 500, 0, 60000)                                    \
    X(STALL_DUTY, PARAM_FLOAT, PFLAG_D, 0.3f, 0.01f, 1.0f)                              \
    X(STALL_MS, PARAM_INT32, PFLAG_D, 500, 20, 60000)                                   \
    X(JUMP_MM, PARAM_FLOAT, PFLAG_D, 2.0f, 0.01f, 1000.0f)                              \
    X(FOLLOW_ERR_MM, PARAM_FLOAT, PFLAG_D, 2.0f, 0.1f, 1000.0f)                         \
    X(FOLLOW_ERR_MS, PARAM_INT32, PFLAG_D, 100, 1, 60000)                               \
    X(ENC_DIR_DUTY, PARAM_FLOAT, PFLAG_D, 0.15f, 0.01f, 1.0f)                            \
    X(ENC_DIR_MS, PARAM_INT32, PFLAG_D, 100, 10, 30000)                                 \
    X(HOME_DUTY, PARAM_FLOAT, PFLAG_D, 0.5f, 0.05f, 1.0f)                               \
    X(HOME_TIMEOUT_S, PARAM_FLOAT, PFLAG_D, 60.0f, 1.0f, 600.0f)                        \
    X(PID_KP, PARAM_FLOAT, 0, 0.5f, 0.0f, 100.0f)                                       \
    X(PID_KI, PARAM_FLOAT, 0, 0.2f, 0.0f, 100.0f)                                       \
    X(PID_KD, PARAM_FLOAT, 0, 0.0f, 0.0f, 100.0f)                                       \
    X(PID_D_HZ, PARAM_FLOAT, 0, 20.0f, 0.0f, 500.0f)                                    \
    X(PID_KFF, PARAM_FLOAT, 0, 0.175f, 0.0f, 100.0f)                                    \
    X(PID_OUT_MAX, PARAM_FLOAT, 0, 1.0f, 0.0f, 1.0f)                                    \
    X(PID_SLEW, PARAM_FLOAT, 0, 50.0f, 0.01f, 100000.0f)                                \
    X(PID_FRICTION, PARAM_FLOAT, 0, 0.05f, 0.0f, 1.0f)                                  \
    X(PID_TOL_MM, PARAM_FLOAT, 0, 0.05f, 0.0f, 10.0f)                                   \
    PARAM_ACTUATOR(1) PARAM_ACTUATOR(2) PARAM_ACTUATOR(3)                               \
    PARAM_ACTUATOR(4) PARAM_ACTUATOR(5) PARAM_ACTUATOR(6)                               \
    PARAM_SEGMENT(1) PARAM_SEGMENT(2)

typedef enum {
#define X(id, type, flags, def, min, max) P_##id,
    PARAM_TABLE
#undef X
    PARAM_COUNT
} param_id_t;

/* Per-actuator / per-segment parameter of actuator i (0-based): param_act(i, P_ACT1_HOME). */
#define param_act(i, first_actuator_id) ((param_id_t)((first_actuator_id) + (i) * PARAMS_PER_ACTUATOR))
#define param_seg(i, first_segment_id) ((param_id_t)((first_segment_id) + (i) * PARAMS_PER_SEGMENT))

typedef struct {
    char name[PARAM_NAME_LEN + 1];
    uint8_t type;                  /* param_type_t */
    uint8_t flags;
    float def, min, max;
} param_def_t;

typedef enum {
    PARAM_SET_OK = 0,
    PARAM_SET_UNKNOWN,             /* no such parameter                                       */
    PARAM_SET_OUT_OF_RANGE,        /* NaN/inf, outside min..max, not an integer for int types,
                                      or a value the parameter's rule forbids (ACT_COUNT 4)   */
    PARAM_SET_DENIED,              /* PARAM_FLAG_DISARMED while armed or homing                */
} param_set_result_t;

/* Load every default (keep_identity: leave PARAM_FLAG_IDENTITY values as they are). */
void params_reset_defaults(bool keep_identity);

/* Definition of one parameter, NULL if id is out of range. */
const param_def_t *params_def(param_id_t id);

/* Current value (integers are exact in a float up to 2^24, the MAVLink C-cast convention). */
float params_get(param_id_t id);
int32_t params_get_int(param_id_t id);

/* Whether value is acceptable for id: finite, in range, integral for integer types, rules. */
bool params_value_valid(param_id_t id, float value);

/* Set one value after params_value_valid; outputs_active denies PARAM_FLAG_DISARMED ones. */
param_set_result_t params_set(param_id_t id, float value, bool outputs_active);

/* Id of the parameter called name (up to 16 chars, need not be NUL-terminated), -1 if none. */
int params_find(const char *name);

/* Incremented by every change: modules re-read their configuration when it differs. */
uint32_t params_generation(void);

#endif /* TDCR_CORE_PARAMS_H */
