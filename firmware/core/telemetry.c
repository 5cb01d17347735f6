/* Telemetry and replies: heartbeat, cable state, controller status, segment info, parameters. */
#include "core/telemetry.h"

#include <math.h>
#include <string.h>

#include "core/events.h"
#include "core/node.h"
#include "core/params.h"
#include "core/version.h"
#include "tdcr_dialect.h"

#define HEARTBEAT_INTERVAL_US 1000000
#define CABLE_STATE_DEFAULT_US 50000      /* 20 Hz */
#define STATUS_DEFAULT_US 1000000         /* 1 Hz  */
#define MESSAGE_INTERVAL_MIN_US 2000

#ifdef TDCR_ENABLE_TEST_COMMANDS
#define BUILD_FLAG_TEST TDCR_BUILD_FLAGS_TEST_COMMANDS
#else
#define BUILD_FLAG_TEST 0
#endif
#ifdef TDCR_SIMULATED
#define BUILD_FLAG_SIM TDCR_BUILD_FLAGS_SIMULATED
#else
#define BUILD_FLAG_SIM 0
#endif

void telemetry_init(telemetry_t *t, uint64_t now_us)
{
    *t = (telemetry_t){0};
    t->next_heartbeat_us = now_us;
    t->cable_state_interval_us = CABLE_STATE_DEFAULT_US;
    t->status_interval_us = STATUS_DEFAULT_US;
    t->next_cable_state_us = now_us;
    t->next_status_us = now_us;
    t->param_stream_next = -1;
    t->segment_info_pending = 0xFF;
}

static void send_heartbeat(node_t *n)
{
    static const uint8_t status_of_state[] = {
        [CTRL_BOOT] = MAV_STATE_BOOT,       [CTRL_DISARMED] = MAV_STATE_STANDBY,
        [CTRL_HOMING] = MAV_STATE_ACTIVE,   [CTRL_ARMED] = MAV_STATE_ACTIVE,
        [CTRL_FAULT] = MAV_STATE_CRITICAL,  [CTRL_ESTOP] = MAV_STATE_EMERGENCY,
    };
    uint32_t token = control_lock();
    controller_state_t state = n->control.controller.state;
    bool active = controller_outputs_active(&n->control.controller);
    control_unlock(token);
    uint8_t base_mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if (active) {
        base_mode |= MAV_MODE_FLAG_SAFETY_ARMED;   /* homing drives the outputs too */
    }
    transport_t *t = &n->transport;
    mavlink_message_t msg;
    mavlink_msg_heartbeat_pack_chan(t->sysid, t->compid, MAVLINK_COMM_0, &msg, MAV_TYPE_GENERIC,
                                    MAV_AUTOPILOT_GENERIC, base_mode, (uint32_t)state,
                                    status_of_state[state]);
    transport_send(t, &msg, TRANSPORT_REPLY);
}

static void send_statustext(transport_t *t, const event_t *e)
{
    /* 50 chars, NUL-padded, not terminated when full (the MAVLink char[50] convention). */
    char text[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN] = {0};
    for (size_t i = 0; i < sizeof text && e->text[i] != '\0'; i++) {
        text[i] = e->text[i];
    }
    mavlink_message_t msg;
    mavlink_msg_statustext_pack_chan(t->sysid, t->compid, MAVLINK_COMM_0, &msg, e->severity, text,
                                     0, 0);
    transport_send(t, &msg, TRANSPORT_REPLY);
}

void telemetry_send_events(transport_t *t)
{
    event_t e;
    while (transport_room(t) >= MAVLINK_MAX_PACKET_LEN && events_pop(&e)) {
        send_statustext(t, &e);
    }
}

bool telemetry_send_param_value(transport_t *t, int id)
{
    const param_def_t *def = params_def((param_id_t)id);
    if (def == NULL) {
        return false;
    }
    char name[PARAM_NAME_LEN] = {0};
    memcpy(name, def->name, strlen(def->name));
    uint8_t type = def->type == PARAM_FLOAT ? MAV_PARAM_TYPE_REAL32 : MAV_PARAM_TYPE_INT32;
    mavlink_message_t msg;
    mavlink_msg_param_value_pack_chan(t->sysid, t->compid, MAVLINK_COMM_0, &msg, name,
                                      params_get((param_id_t)id), type, PARAM_COUNT,
                                      (uint16_t)id);
    return transport_send(t, &msg, TRANSPORT_REPLY);
}

void telemetry_stream_params(telemetry_t *t)
{
    t->param_stream_next = 0;
}

/* Cable length (m) for actuator i at stroke position p (mm). */
static float cable_m(const controller_t *c, uint8_t i, float position_mm)
{
    return actuator_cable_from_position(&c->actuators[i].config, position_mm) * 1e-3f;
}

/* Robot-wide index of a local segment; an unassigned board reports every segment as
 * unassigned (255), so a fresh 6-actuator board never claims segment 0 with its second one. */
static uint8_t robot_segment(const controller_t *c, uint8_t segment)
{
    if (c->settings.segment_base == PARAM_UNASSIGNED) {
        return PARAM_UNASSIGNED;
    }
    return (uint8_t)(c->settings.segment_base + segment);
}

static void send_cable_state(node_t *n, uint8_t segment)
{
    float length[3], setpoint[3], velocity[3];
    int32_t counts[3];
    int16_t pwm[3];
    /* One tick's values: the tick may not run between reading a position and its duty. */
    uint32_t token = control_lock();
    const controller_t *c = &n->control.controller;
    uint64_t now = n->control.now_us;
    for (uint8_t k = 0; k < ACTUATORS_PER_SEGMENT; k++) {
        uint8_t i = (uint8_t)(segment * ACTUATORS_PER_SEGMENT + k);
        const actuator_t *a = &c->actuators[i];
        float sign = a->config.cable_reversed ? -1.0f : 1.0f;
        length[k] = cable_m(c, i, actuator_position_mm(a));
        setpoint[k] = cable_m(c, i, c->target_mm[i]);
        velocity[k] = sign * actuator_velocity_mm_s(a) * 1e-3f;
        counts[k] = a->encoder.count;
        pwm[k] = (int16_t)(sign * c->duty[i] * 10000.0f);   /* + = toward a longer cable */
    }
    uint32_t faults = controller_fault_flags(c);
    uint32_t seq = c->setpoint_seq[segment];
    uint8_t robot_seg = robot_segment(c, segment);
    uint8_t state = (uint8_t)c->state;
    uint8_t depth = setpoint_queue_depth(&c->queues[segment]);
    control_unlock(token);
    transport_t *t = &n->transport;
    mavlink_message_t msg;
    mavlink_msg_tdcr_cable_state_pack_chan(t->sysid, t->compid, MAVLINK_COMM_0, &msg, now, length,
                                           setpoint, velocity, counts, faults, seq, pwm, robot_seg,
                                           state, depth);
    transport_send(t, &msg, TRANSPORT_TELEMETRY);
}

static void send_controller_status(node_t *n, bool essential)
{
    hal_link_counters_t lost;
    hal_link_counters(&lost);
    control_health_t h = control_health(&n->control);
    uint32_t token = control_lock();
    const controller_t *c = &n->control.controller;
    bool active = controller_outputs_active(c);
    uint32_t faults = controller_fault_flags(c);
    uint32_t accepted = c->setpoints_accepted, rejected = c->setpoints_rejected;
    uint32_t dropped = c->setpoints_dropped;
    uint8_t state = (uint8_t)c->state;
    uint64_t now = n->control.now_us;
    control_unlock(token);
    uint8_t commander_system, commander_component;
    commander_current(&n->commander, active, &commander_system, &commander_component);
    transport_t *t = &n->transport;
    mavlink_message_t msg;
    mavlink_msg_tdcr_controller_status_pack_chan(
        t->sysid, t->compid, MAVLINK_COMM_0, &msg, now, h.ticks, faults, h.duration_max_us,
        accepted, rejected, dropped, (uint16_t)n->control.period_us, h.duration_avg_us, state,
        (uint8_t)n->reset_cause, t->rx.crc_errors, t->rx.frames_bad - t->rx.crc_errors,
        lost.rx_overruns + t->rx.overruns, lost.can_errors, events_dropped(), t->frames_dropped_tx,
        commander_system, commander_component, h.late_max_us, h.late_p99_us, h.missed,
        n->signing.keyed ? 1u : 0u, n->signing.unsigned_refused,
        n->signing.signature_refused + t->rx.signature_rejects);
    transport_send(t, &msg, essential ? TRANSPORT_REPLY : TRANSPORT_TELEMETRY);
}

static void unique_id_words(uint32_t words[3])
{
    uint8_t uid[HAL_UNIQUE_ID_BYTES];
    hal_unique_id(uid);
    for (int w = 0; w < 3; w++) {
        words[w] = (uint32_t)uid[4 * w] | ((uint32_t)uid[4 * w + 1] << 8) |
                   ((uint32_t)uid[4 * w + 2] << 16) | ((uint32_t)uid[4 * w + 3] << 24);
    }
}

static bool send_segment_info(node_t *n, uint8_t segment)
{
    uint32_t uid[3];
    unique_id_words(uid);
    float angle[3], length_min[3], length_max[3];
    float speed_max = 1e9f;
    /* The configuration changes only in the main loop (storage_refresh_configuration), so no
     * lock is needed to read it here. */
    const controller_t *c = &n->control.controller;
    for (uint8_t k = 0; k < ACTUATORS_PER_SEGMENT; k++) {
        uint8_t i = (uint8_t)(segment * ACTUATORS_PER_SEGMENT + k);
        const actuator_config_t *cfg = &c->actuators[i].config;
        angle[k] = params_get(param_seg(segment, (param_id_t)(P_SEG1_ANG1 + k))) *
                   (3.14159265f / 180.0f);
        float a = cable_m(c, i, cfg->min_mm), b = cable_m(c, i, cfg->max_mm);
        length_min[k] = a < b ? a : b;
        length_max[k] = a < b ? b : a;
        speed_max = cfg->speed_max_mm_s < speed_max ? cfg->speed_max_mm_s : speed_max;
    }
    char board[16] = {0};
    static const char board_name[] = TDCR_BOARD;
    memcpy(board, board_name, sizeof board_name < sizeof board ? sizeof board_name : sizeof board);
    transport_t *t = &n->transport;
    mavlink_message_t msg;
    mavlink_msg_tdcr_segment_info_pack_chan(
        t->sysid, t->compid, MAVLINK_COMM_0, &msg, uid, FIRMWARE_VERSION_WORD, TDCR_DIALECT_HASH,
        params_get(param_seg(segment, P_SEG1_LENGTH)) * 1e-3f,
        params_get(param_seg(segment, P_SEG1_RADIUS)) * 1e-3f, angle, length_min, length_max,
        speed_max * 1e-3f, robot_segment(c, segment), c->segment_count,
        c->settings.actuator_count, (uint8_t)params_get_int(param_seg(segment, P_SEG1_SECTIONS)),
        (uint8_t)(BUILD_FLAG_TEST | BUILD_FLAG_SIM), board, SETPOINT_QUEUE_LEN,
        (uint16_t)(c->settings.lead_max_us / 1000u > UINT16_MAX ? UINT16_MAX
                                                                 : c->settings.lead_max_us / 1000u));
    return transport_send(t, &msg, TRANSPORT_REPLY);
}

static bool send_autopilot_version(transport_t *t)
{
    uint8_t uid[HAL_UNIQUE_ID_BYTES];
    hal_unique_id(uid);
    uint8_t uid2[18] = {0};
    memcpy(uid2, uid, sizeof uid);
    uint64_t uid64 = 0;
    for (int b = 7; b >= 0; b--) {
        uid64 = (uid64 << 8) | uid[b];
    }
    uint8_t custom[8] = {0};
    mavlink_message_t msg;
    mavlink_msg_autopilot_version_pack_chan(
        t->sysid, t->compid, MAVLINK_COMM_0, &msg,
        MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST |
            MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        FIRMWARE_VERSION_WORD, 0, 0, 0, custom, custom, custom, 0, 0, uid64, uid2);
    return transport_send(t, &msg, TRANSPORT_REPLY);
}

void telemetry_service(node_t *n, uint64_t now_us)
{
    telemetry_t *tm = &n->telemetry;
    transport_t *t = &n->transport;
    uint8_t segments = n->control.controller.segment_count;   /* configuration: main loop's */
    if (now_us >= tm->next_heartbeat_us) {
        send_heartbeat(n);
        tm->next_heartbeat_us = now_us + HEARTBEAT_INTERVAL_US;
    }
    telemetry_send_events(t);
    for (uint8_t s = 0; s < segments; s++) {
        if ((tm->segment_info_pending & (1u << s)) && send_segment_info(n, s)) {
            tm->segment_info_pending &= (uint8_t)~(1u << s);
        }
    }
    tm->segment_info_pending &= (uint8_t)((1u << segments) - 1u);
    if (tm->autopilot_version_pending && send_autopilot_version(t)) {
        tm->autopilot_version_pending = false;
    }
    /* One parameter per pass: a full list never starves the replies. */
    if (tm->param_stream_next >= 0 && transport_room(t) >= TRANSPORT_TX_RESERVE) {
        if (telemetry_send_param_value(t, tm->param_stream_next)) {
            tm->param_stream_next++;
            if (tm->param_stream_next >= PARAM_COUNT) {
                tm->param_stream_next = -1;
            }
        }
    }
    if (tm->cable_state_interval_us > 0 && now_us >= tm->next_cable_state_us) {
        for (uint8_t s = 0; s < segments; s++) {
            send_cable_state(n, s);
        }
        tm->next_cable_state_us = now_us + (uint64_t)tm->cable_state_interval_us;
    }
    if (tm->status_interval_us > 0 && now_us >= tm->next_status_us) {
        send_controller_status(n, false);
        tm->next_status_us = now_us + (uint64_t)tm->status_interval_us;
    }
    transport_flush(t);
}

uint8_t telemetry_set_interval(telemetry_t *t, float msg_id, float interval)
{
    int64_t *slot;
    uint64_t *next;
    int64_t fallback;
    if (msg_id == (float)MAVLINK_MSG_ID_TDCR_CABLE_STATE) {
        slot = &t->cable_state_interval_us;
        next = &t->next_cable_state_us;
        fallback = CABLE_STATE_DEFAULT_US;
    } else if (msg_id == (float)MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS) {
        slot = &t->status_interval_us;
        next = &t->next_status_us;
        fallback = STATUS_DEFAULT_US;
    } else {
        return MAV_RESULT_UNSUPPORTED;
    }
    if (!isfinite(interval) || (interval > 0 && interval < MESSAGE_INTERVAL_MIN_US) ||
        interval > 60e6f || (interval < 0 && interval != -1.0f)) {
        return MAV_RESULT_DENIED;
    }
    *slot = interval == 0 ? fallback : (int64_t)interval;
    *next = 0;   /* the new rate starts now, not after the old interval ran out */
    return MAV_RESULT_ACCEPTED;
}

uint8_t telemetry_request_message(node_t *n, float msg_id, float param2)
{
    telemetry_t *t = &n->telemetry;
    const controller_t *c = &n->control.controller;   /* configuration only */
    if (msg_id == (float)MAVLINK_MSG_ID_TDCR_SEGMENT_INFO) {
        if (param2 == -1.0f || param2 == 0.0f /* unset: all */) {
            t->segment_info_pending = 0xFF;
            return MAV_RESULT_ACCEPTED;
        }
        float local = param2 - (float)c->settings.segment_base;
        if (local >= 0.0f && local < (float)c->segment_count && local == floorf(local)) {
            t->segment_info_pending |= (uint8_t)(1u << (int)local);
            return MAV_RESULT_ACCEPTED;
        }
        return MAV_RESULT_DENIED;
    }
    if (msg_id == (float)MAVLINK_MSG_ID_AUTOPILOT_VERSION) {
        t->autopilot_version_pending = true;
        return MAV_RESULT_ACCEPTED;
    }
    if (msg_id == (float)MAVLINK_MSG_ID_HEARTBEAT) {
        t->next_heartbeat_us = 0;
        return MAV_RESULT_ACCEPTED;
    }
    if (msg_id == (float)MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS) {
        send_controller_status(n, true);
        return MAV_RESULT_ACCEPTED;
    }
    if (msg_id == (float)MAVLINK_MSG_ID_TDCR_CABLE_STATE) {
        t->next_cable_state_us = 0;
        return MAV_RESULT_ACCEPTED;
    }
    return MAV_RESULT_UNSUPPORTED;
}
