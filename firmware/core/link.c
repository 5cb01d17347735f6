/* MAVLink link: frame parsing, message and command dispatch, scheduled transmission. */
#include "core/link.h"

#include <math.h>
#include <string.h>

#include "core/app.h"
#include "core/events.h"
#include "core/faults.h"
#include "core/param_store.h"
#include "core/params.h"
#include "core/settings.h"
#include "tdcr_dialect.h"

/* The core's numbers are the dialect's: break the build if either side changes alone. */
_Static_assert((int)FAULT_WATCHDOG_EXPIRED == (int)TDCR_FAULT_WATCHDOG_EXPIRED, "fault bits");
_Static_assert((int)FAULT_ENCODER_STALL == (int)TDCR_FAULT_ENCODER_STALL, "fault bits");
_Static_assert((int)FAULT_ENCODER_JUMP == (int)TDCR_FAULT_ENCODER_JUMP, "fault bits");
_Static_assert((int)FAULT_STROKE_LIMIT == (int)TDCR_FAULT_STROKE_LIMIT, "fault bits");
_Static_assert((int)FAULT_SETPOINT_INVALID == (int)TDCR_FAULT_SETPOINT_INVALID, "fault bits");
_Static_assert((int)FAULT_PARAM_STORE_CORRUPT == (int)TDCR_FAULT_PARAM_STORE_CORRUPT, "fault bits");
_Static_assert((int)FAULT_OVERCURRENT == (int)TDCR_FAULT_OVERCURRENT, "fault bits");
_Static_assert((int)FAULT_LOOP_OVERRUN == (int)TDCR_FAULT_LOOP_OVERRUN, "fault bits");
_Static_assert((int)FAULT_NOT_HOMED == (int)TDCR_FAULT_NOT_HOMED, "fault bits");
_Static_assert((int)FAULT_HW_WATCHDOG_RESET == (int)TDCR_FAULT_HW_WATCHDOG_RESET, "fault bits");
_Static_assert((int)FAULT_CONFIG_INVALID == (int)TDCR_FAULT_CONFIG_INVALID, "fault bits");
_Static_assert((int)FAULT_HOMING_FAILED == (int)TDCR_FAULT_HOMING_FAILED, "fault bits");
_Static_assert((int)FAULT_PARAM_STORE_WRITE == (int)TDCR_FAULT_PARAM_STORE_WRITE, "fault bits");
_Static_assert((int)FAULT_ESTOP == (int)TDCR_FAULT_ESTOP, "fault bits");
_Static_assert((int)FAULT_FOLLOWING_ERROR == (int)TDCR_FAULT_FOLLOWING_ERROR, "fault bits");
_Static_assert((int)FAULT_ENCODER_DIRECTION == (int)TDCR_FAULT_ENCODER_DIRECTION, "fault bits");
_Static_assert((int)CTRL_BOOT == (int)TDCR_CONTROLLER_STATE_BOOT &&
                   (int)CTRL_DISARMED == (int)TDCR_CONTROLLER_STATE_DISARMED &&
                   (int)CTRL_HOMING == (int)TDCR_CONTROLLER_STATE_HOMING &&
                   (int)CTRL_ARMED == (int)TDCR_CONTROLLER_STATE_ARMED &&
                   (int)CTRL_FAULT == (int)TDCR_CONTROLLER_STATE_FAULT &&
                   (int)CTRL_ESTOP == (int)TDCR_CONTROLLER_STATE_ESTOP,
               "state values");
_Static_assert((int)HOME_END_STOP == (int)TDCR_HOME_METHOD_END_STOP &&
                   (int)HOME_CURRENT == (int)TDCR_HOME_METHOD_CURRENT,
               "home methods");
_Static_assert((int)HAL_RESET_HW_WATCHDOG == (int)TDCR_RESET_CAUSE_HW_WATCHDOG, "reset causes");

#define HEARTBEAT_INTERVAL_US 1000000
#define CABLE_STATE_DEFAULT_US 50000      /* 20 Hz */
#define STATUS_DEFAULT_US 1000000         /* 1 Hz  */
#define MESSAGE_INTERVAL_MIN_US 2000
#define TEST_HANG_MAGIC 4711
#define FOREIGN_SETPOINT_NOTICE_US 1000000   /* one STATUSTEXT a second about foreign setpoints */

#define FIRMWARE_VERSION_WORD                                                           \
    (((uint32_t)FIRMWARE_VERSION_MAJOR << 24) | ((uint32_t)FIRMWARE_VERSION_MINOR << 16) | \
     ((uint32_t)FIRMWARE_VERSION_PATCH << 8) | (uint32_t)FIRMWARE_VERSION_TYPE_DEV)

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

void link_init(link_t *link, uint8_t sysid, uint8_t compid, uint64_t now_us)
{
    memset(link, 0, sizeof *link);
    link->sysid = sysid;
    link->compid = compid;
    link->next_heartbeat_us = now_us;
    link->cable_state_interval_us = CABLE_STATE_DEFAULT_US;
    link->status_interval_us = STATUS_DEFAULT_US;
    link->next_cable_state_us = now_us;
    link->next_status_us = now_us;
    link->param_stream_next = -1;
    link->segment_info_pending = 0xFF;
    tdcr_rx_init(&link->rx);
    commander_reset(&link->commander);
    mavlink_get_channel_status(MAVLINK_COMM_0)->flags &= (uint8_t)~MAVLINK_STATUS_FLAG_OUT_MAVLINK1;
}

uint16_t link_tx_pending(const link_t *link)
{
    return link->tx_len;
}

/* ---- transmit side ---- */

static uint16_t tx_free(const link_t *link)
{
    return (uint16_t)(LINK_TX_BUFFER - link->tx_len);
}

/* Queue one frame whole or not at all; telemetry (!essential) leaves room for replies. */
static bool queue_frame(link_t *link, const mavlink_message_t *msg, bool essential)
{
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint16_t len = mavlink_msg_to_send_buffer(frame, msg);
    uint16_t needed = (uint16_t)(len + (essential ? 0 : LINK_TX_RESERVE));
    if (tx_free(link) < needed) {
        link->frames_dropped_tx++;
        return false;
    }
    for (uint16_t i = 0; i < len; i++) {
        link->tx[(link->tx_head + link->tx_len + i) % LINK_TX_BUFFER] = frame[i];
    }
    link->tx_len = (uint16_t)(link->tx_len + len);
    return true;
}

static void flush_tx(link_t *link)
{
    while (link->tx_len > 0) {
        uint16_t contiguous = (uint16_t)(LINK_TX_BUFFER - link->tx_head);
        uint16_t chunk = link->tx_len < contiguous ? link->tx_len : contiguous;
        size_t sent = hal_serial_write(&link->tx[link->tx_head], chunk);
        link->tx_head = (uint16_t)((link->tx_head + sent) % LINK_TX_BUFFER);
        link->tx_len = (uint16_t)(link->tx_len - sent);
        if (sent < chunk) {
            return;   /* the port is full: the rest goes next poll */
        }
    }
}

static void send_heartbeat(app_t *app)
{
    static const uint8_t status_of_state[] = {
        [CTRL_BOOT] = MAV_STATE_BOOT,       [CTRL_DISARMED] = MAV_STATE_STANDBY,
        [CTRL_HOMING] = MAV_STATE_ACTIVE,   [CTRL_ARMED] = MAV_STATE_ACTIVE,
        [CTRL_FAULT] = MAV_STATE_CRITICAL,  [CTRL_ESTOP] = MAV_STATE_EMERGENCY,
    };
    link_t *link = &app->link;
    controller_state_t state = app->controller.state;
    uint8_t base_mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED;
    if (controller_outputs_active(&app->controller)) {
        base_mode |= MAV_MODE_FLAG_SAFETY_ARMED;   /* homing drives the outputs too */
    }
    mavlink_message_t msg;
    mavlink_msg_heartbeat_pack_chan(link->sysid, link->compid, MAVLINK_COMM_0, &msg,
                                    MAV_TYPE_GENERIC, MAV_AUTOPILOT_GENERIC, base_mode,
                                    (uint32_t)state, status_of_state[state]);
    queue_frame(link, &msg, true);
}

static void send_statustext(link_t *link, const event_t *e)
{
    /* 50 chars, NUL-padded, not terminated when full (the MAVLink char[50] convention). */
    char text[MAVLINK_MSG_STATUSTEXT_FIELD_TEXT_LEN] = {0};
    for (size_t i = 0; i < sizeof text && e->text[i] != '\0'; i++) {
        text[i] = e->text[i];
    }
    mavlink_message_t msg;
    mavlink_msg_statustext_pack_chan(link->sysid, link->compid, MAVLINK_COMM_0, &msg,
                                     e->severity, text, 0, 0);
    queue_frame(link, &msg, true);
}

/* Queued STATUSTEXTs out now, so a reason reaches the host before the reply it explains. */
static void send_pending_events(link_t *link)
{
    event_t e;
    while (tx_free(link) >= MAVLINK_MAX_PACKET_LEN && events_pop(&e)) {
        send_statustext(link, &e);
    }
}

static bool send_param_value(link_t *link, int id)
{
    const param_def_t *def = params_def((param_id_t)id);
    if (def == NULL) {
        return false;
    }
    char name[PARAM_NAME_LEN] = {0};
    memcpy(name, def->name, strlen(def->name));
    uint8_t type = def->type == PARAM_FLOAT ? MAV_PARAM_TYPE_REAL32 : MAV_PARAM_TYPE_INT32;
    mavlink_message_t msg;
    mavlink_msg_param_value_pack_chan(link->sysid, link->compid, MAVLINK_COMM_0, &msg, name,
                                      params_get((param_id_t)id), type, PARAM_COUNT,
                                      (uint16_t)id);
    return queue_frame(link, &msg, true);
}

static void send_ack(link_t *link, const mavlink_message_t *request, uint16_t command,
                     uint8_t result)
{
    mavlink_message_t msg;
    mavlink_msg_command_ack_pack_chan(link->sysid, link->compid, MAVLINK_COMM_0, &msg, command,
                                      result, 0, 0, request->sysid, request->compid);
    queue_frame(link, &msg, true);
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

static void send_cable_state(app_t *app, uint8_t segment)
{
    const controller_t *c = &app->controller;
    float length[3], setpoint[3], velocity[3];
    int32_t counts[3];
    int16_t pwm[3];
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
    mavlink_message_t msg;
    mavlink_msg_tdcr_cable_state_pack_chan(
        app->link.sysid, app->link.compid, MAVLINK_COMM_0, &msg, app->now_us, length, setpoint,
        velocity, counts, controller_fault_flags(c), c->setpoint_seq[segment], pwm,
        robot_segment(c, segment), (uint8_t)c->state,
        setpoint_queue_depth(&c->queues[segment]));
    queue_frame(&app->link, &msg, false);
}

static void send_controller_status(app_t *app, bool essential)
{
    const controller_t *c = &app->controller;
    const link_t *link = &app->link;
    hal_link_counters_t lost;
    hal_link_counters(&lost);
    uint8_t commander_system, commander_component;
    commander_current(&link->commander, controller_outputs_active(c), &commander_system,
                      &commander_component);
    mavlink_message_t msg;
    mavlink_msg_tdcr_controller_status_pack_chan(
        link->sysid, link->compid, MAVLINK_COMM_0, &msg, app->now_us, app->ticks,
        controller_fault_flags(c), app->loop_time_max_us, c->setpoints_accepted,
        c->setpoints_rejected, c->setpoints_dropped, (uint16_t)app->period_us, app->loop_time_avg_us,
        (uint8_t)c->state, (uint8_t)app->reset_cause, link->rx.crc_errors,
        link->rx.frames_bad - link->rx.crc_errors, lost.rx_overruns + link->rx.overruns,
        lost.can_errors, events_dropped(), link->frames_dropped_tx, commander_system,
        commander_component);
    queue_frame(&app->link, &msg, essential);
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

static bool send_segment_info(app_t *app, uint8_t segment)
{
    const controller_t *c = &app->controller;
    uint32_t uid[3];
    unique_id_words(uid);
    float angle[3], length_min[3], length_max[3];
    float speed_max = 1e9f;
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
    mavlink_message_t msg;
    mavlink_msg_tdcr_segment_info_pack_chan(
        app->link.sysid, app->link.compid, MAVLINK_COMM_0, &msg, uid, FIRMWARE_VERSION_WORD,
        TDCR_DIALECT_HASH, params_get(param_seg(segment, P_SEG1_LENGTH)) * 1e-3f,
        params_get(param_seg(segment, P_SEG1_RADIUS)) * 1e-3f, angle, length_min, length_max,
        speed_max * 1e-3f, robot_segment(c, segment), c->segment_count,
        c->settings.actuator_count, (uint8_t)params_get_int(param_seg(segment, P_SEG1_SECTIONS)),
        (uint8_t)(BUILD_FLAG_TEST | BUILD_FLAG_SIM), board, SETPOINT_QUEUE_LEN,
        (uint16_t)(c->settings.lead_max_us / 1000u > UINT16_MAX ? UINT16_MAX
                                                                 : c->settings.lead_max_us / 1000u));
    return queue_frame(&app->link, &msg, true);
}

static bool send_autopilot_version(app_t *app)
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
        app->link.sysid, app->link.compid, MAVLINK_COMM_0, &msg,
        MAV_PROTOCOL_CAPABILITY_MAVLINK2 | MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST |
            MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
        FIRMWARE_VERSION_WORD, 0, 0, 0, custom, custom, custom, 0, 0, uid64, uid2);
    return queue_frame(&app->link, &msg, true);
}

void link_transmit(app_t *app, uint64_t now_us)
{
    link_t *link = &app->link;
    if (now_us >= link->next_heartbeat_us) {
        send_heartbeat(app);
        link->next_heartbeat_us = now_us + HEARTBEAT_INTERVAL_US;
    }
    send_pending_events(link);
    for (uint8_t s = 0; s < app->controller.segment_count; s++) {
        if ((link->segment_info_pending & (1u << s)) && send_segment_info(app, s)) {
            link->segment_info_pending &= (uint8_t)~(1u << s);
        }
    }
    link->segment_info_pending &= (uint8_t)((1u << app->controller.segment_count) - 1u);
    if (link->autopilot_version_pending && send_autopilot_version(app)) {
        link->autopilot_version_pending = false;
    }
    /* One parameter per poll: a full list never starves the control loop or the replies. */
    if (link->param_stream_next >= 0 && tx_free(link) >= LINK_TX_RESERVE) {
        if (send_param_value(link, link->param_stream_next)) {
            link->param_stream_next++;
            if (link->param_stream_next >= PARAM_COUNT) {
                link->param_stream_next = -1;
            }
        }
    }
    if (link->cable_state_interval_us > 0 && now_us >= link->next_cable_state_us) {
        for (uint8_t s = 0; s < app->controller.segment_count; s++) {
            send_cable_state(app, s);
        }
        link->next_cable_state_us = now_us + (uint64_t)link->cable_state_interval_us;
    }
    if (link->status_interval_us > 0 && now_us >= link->next_status_us) {
        send_controller_status(app, false);
        link->next_status_us = now_us + (uint64_t)link->status_interval_us;
    }
    flush_tx(link);
}

/* ---- receive side ---- */

static bool addressed_to_us(const link_t *link, uint8_t target_system, uint8_t target_component)
{
    return (target_system == 0 || target_system == link->sysid) &&
           (target_component == 0 || target_component == link->compid);
}

static uint8_t result_of(controller_result_t r, const char *what)
{
    switch (r) {
    case CTRL_OK:
        return MAV_RESULT_ACCEPTED;
    case CTRL_DENIED_STATE:
        return MAV_RESULT_TEMPORARILY_REJECTED;
    case CTRL_DENIED_FAULTS:
        events_post(EVENT_WARNING, "%s refused: clear faults first", what);
        return MAV_RESULT_DENIED;
    case CTRL_DENIED_NOT_HOMED:
        events_post(EVENT_WARNING, "%s refused: not homed (run home)", what);
        return MAV_RESULT_DENIED;
    case CTRL_DENIED_UNASSIGNED:
        events_post(EVENT_WARNING, "%s refused: SEG_INDEX not assigned", what);
        return MAV_RESULT_DENIED;
    case CTRL_DENIED_CONFIG: {
        char why[SETTINGS_WHY_LEN] = "parameters inconsistent";
        settings_consistent(why);
        events_post(EVENT_WARNING, "%s refused: needs %s", what, why);
        return MAV_RESULT_DENIED;
    }
    case CTRL_DENIED_LIMITS:
        return MAV_RESULT_DENIED;   /* the controller named actuator, position and limits */
    default:
        events_post(EVENT_WARNING, "%s refused: bad argument", what);
        return MAV_RESULT_DENIED;
    }
}

static uint8_t set_interval(link_t *link, float msg_id, float interval)
{
    int64_t *slot;
    uint64_t *next;
    int64_t fallback;
    if (msg_id == (float)MAVLINK_MSG_ID_TDCR_CABLE_STATE) {
        slot = &link->cable_state_interval_us;
        next = &link->next_cable_state_us;
        fallback = CABLE_STATE_DEFAULT_US;
    } else if (msg_id == (float)MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS) {
        slot = &link->status_interval_us;
        next = &link->next_status_us;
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

static uint8_t request_message(app_t *app, float msg_id, float param2)
{
    controller_t *c = &app->controller;
    if (msg_id == (float)MAVLINK_MSG_ID_TDCR_SEGMENT_INFO) {
        if (param2 == -1.0f || param2 == 0.0f /* unset: all */) {
            app->link.segment_info_pending = 0xFF;
            return MAV_RESULT_ACCEPTED;
        }
        float local = param2 - (float)c->settings.segment_base;
        if (local >= 0.0f && local < (float)c->segment_count && local == floorf(local)) {
            app->link.segment_info_pending |= (uint8_t)(1u << (int)local);
            return MAV_RESULT_ACCEPTED;
        }
        return MAV_RESULT_DENIED;
    }
    if (msg_id == (float)MAVLINK_MSG_ID_AUTOPILOT_VERSION) {
        app->link.autopilot_version_pending = true;
        return MAV_RESULT_ACCEPTED;
    }
    if (msg_id == (float)MAVLINK_MSG_ID_HEARTBEAT) {
        app->link.next_heartbeat_us = 0;
        return MAV_RESULT_ACCEPTED;
    }
    if (msg_id == (float)MAVLINK_MSG_ID_TDCR_CONTROLLER_STATUS) {
        send_controller_status(app, true);
        return MAV_RESULT_ACCEPTED;
    }
    if (msg_id == (float)MAVLINK_MSG_ID_TDCR_CABLE_STATE) {
        app->link.next_cable_state_us = 0;
        return MAV_RESULT_ACCEPTED;
    }
    return MAV_RESULT_UNSUPPORTED;
}

static uint8_t storage_command(app_t *app, float action)
{
    if (controller_outputs_active(&app->controller)) {
        return MAV_RESULT_TEMPORARILY_REJECTED;   /* flash erase stalls the CPU for ms */
    }
    if (action == (float)PARAM_READ_PERSISTENT) {
        return app_reload_params(app) ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED;
    }
    if (action == (float)PARAM_WRITE_PERSISTENT) {
        return app_save_params(app) ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED;
    }
    if (action == (float)PARAM_RESET_FACTORY_DEFAULT) {
        return app_reset_params(app, true) ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED;
    }
    if (action == (float)PARAM_RESET_ALL_DEFAULT) {
        return app_reset_params(app, false) ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED;
    }
    return MAV_RESULT_UNSUPPORTED;
}

/* Who sent a message: the host identity the commander rule compares. */
typedef struct {
    uint8_t system, component;
} sender_t;

static sender_t sender_of(const mavlink_message_t *msg)
{
    return (sender_t){msg->sysid, msg->compid};
}

/* Whether `from` may drive now; if not, say who does (the host tool shows this text). */
static bool commander_admits(app_t *app, sender_t from, const char *what)
{
    link_t *link = &app->link;
    bool active = controller_outputs_active(&app->controller);
    if (commander_allows(&link->commander, active, from.system, from.component)) {
        return true;
    }
    events_post(EVENT_WARNING, "%s denied: driven by host %u/%u", what,
                (unsigned)link->commander.system, (unsigned)link->commander.component);
    return false;
}

/* Execute one command; the caller sends the ACK with the returned MAV_RESULT. confirmation > 0
 * marks a retry of the same command (the host's ACK was lost). */
static uint8_t run_command(app_t *app, uint16_t command, const float p[7], sender_t from,
                           uint8_t confirmation)
{
    controller_t *c = &app->controller;
    uint64_t now = app->now_us;
    bool info_only = command == MAV_CMD_REQUEST_MESSAGE || command == MAV_CMD_SET_MESSAGE_INTERVAL;
    if (command == MAV_CMD_TDCR_ESTOP) {
        app_estop(app);   /* from anyone, in every state */
        return MAV_RESULT_ACCEPTED;
    }
    if (!info_only && !commander_admits(app, from, "command")) {
        return MAV_RESULT_DENIED;
    }
    if (c->state == CTRL_ESTOP && !info_only && command != MAV_CMD_TDCR_CLEAR_FAULTS &&
        command != MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) {
        return MAV_RESULT_TEMPORARILY_REJECTED;
    }
    switch (command) {
    case MAV_CMD_COMPONENT_ARM_DISARM:
        if (p[0] == 1.0f) {
            app_refresh_configuration(app);   /* a PARAM_SET just before counts */
            controller_result_t r = controller_arm(c, now);
            if (r == CTRL_OK) {
                /* Arming, re-arming by the commander, or claiming a released controller. */
                commander_take(&app->link.commander, from.system, from.component);
            }
            return result_of(r, "arm");
        }
        if (p[0] == 0.0f) {
            uint8_t result = result_of(controller_disarm(c), "disarm");
            app_write_outputs(app);   /* outputs off before the ACK, not at the next tick */
            return result;
        }
        return MAV_RESULT_DENIED;
    case MAV_CMD_TDCR_RELEASE:
        if (c->state != CTRL_ARMED) {
            return MAV_RESULT_TEMPORARILY_REJECTED;
        }
        commander_release(&app->link.commander);
        events_post(EVENT_INFO, "released: the next host to arm drives");
        return MAV_RESULT_ACCEPTED;
    case MAV_CMD_TDCR_HOME: {
        if (c->state == CTRL_HOMING && confirmation > 0) {
            return MAV_RESULT_IN_PROGRESS;   /* the first try started it; its ACK was lost */
        }
        /* Floats from the wire: range-check before any conversion to int. */
        bool all = p[0] == -1.0f;
        if (!(all || (p[0] >= 0.0f && p[0] <= 255.0f && p[0] == floorf(p[0]))) ||
            !(p[1] == (float)HOME_END_STOP || p[1] == (float)HOME_CURRENT)) {
            return result_of(CTRL_INVALID_ARGUMENT, "home");
        }
        int segment = all ? -1 : (int)p[0] - (int)c->settings.segment_base;
        if (!all && segment < 0) {
            segment = MAX_SEGMENTS;   /* not one of ours: refused as an invalid argument */
        }
        app_refresh_configuration(app);
        controller_result_t r = controller_home(c, segment, (home_method_t)(int)p[1], now);
        if (r == CTRL_OK && c->state == CTRL_HOMING) {
            commander_take(&app->link.commander, from.system, from.component);
        }
        return result_of(r, "home");
    }
    case MAV_CMD_TDCR_CLEAR_FAULTS: {
        if (!isfinite(p[0]) || p[0] < 0.0f || p[0] > 16777216.0f) {
            return MAV_RESULT_DENIED;
        }
        return controller_clear_faults(c, (fault_mask_t)p[0]) ? MAV_RESULT_ACCEPTED
                                                               : MAV_RESULT_FAILED;
    }
    case MAV_CMD_PREFLIGHT_STORAGE:
        return storage_command(app, p[0]);
    case MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
        if (p[0] != 1.0f) {
            return MAV_RESULT_UNSUPPORTED;   /* only "reboot autopilot" exists here */
        }
        if (controller_outputs_active(c)) {
            return MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if (app->reboot_pending && confirmation > 0) {
            return MAV_RESULT_IN_PROGRESS;
        }
        app_request_reboot(app);
        return MAV_RESULT_ACCEPTED;
    case MAV_CMD_SET_MESSAGE_INTERVAL:
        return set_interval(&app->link, p[0], p[1]);
    case MAV_CMD_REQUEST_MESSAGE:
        return request_message(app, p[0], p[1]);
    case MAV_CMD_TDCR_TEST_HANG:
#ifdef TDCR_ENABLE_TEST_COMMANDS
        if (c->state != CTRL_DISARMED || p[0] != (float)TEST_HANG_MAGIC) {
            return MAV_RESULT_DENIED;
        }
        app_test_hang(app);
        return MAV_RESULT_ACCEPTED;
#else
        return MAV_RESULT_UNSUPPORTED;
#endif
    default:
        return MAV_RESULT_UNSUPPORTED;
    }
}

/* No such parameter: say so (PARAM_ERROR to the requester, and a STATUSTEXT for people). */
static void answer_unknown_parameter(link_t *link, const mavlink_message_t *request,
                                     const char *param_id, int16_t index)
{
    if (index >= 0) {
        events_post(EVENT_WARNING, "no parameter at index %d", (int)index);
    } else {
        events_post(EVENT_WARNING, "no parameter %.16s", param_id);
    }
    send_pending_events(link);
    char name[PARAM_NAME_LEN] = {0};
    for (int i = 0; index < 0 && i < PARAM_NAME_LEN && param_id[i] != '\0'; i++) {
        name[i] = param_id[i];
    }
    mavlink_message_t msg;
    mavlink_msg_param_error_pack_chan(link->sysid, link->compid, MAVLINK_COMM_0, &msg,
                                      request->sysid, request->compid, name, index,
                                      MAV_PARAM_ERROR_DOES_NOT_EXIST);
    queue_frame(link, &msg, true);
}

/* Why a write of def = value is refused, posted; false when it may be written. */
static bool param_write_refused(app_t *app, sender_t from, param_id_t id, float value)
{
    const param_def_t *def = params_def(id);
    bool active = controller_outputs_active(&app->controller);
    if (!commander_admits(app, from, def->name)) {
        return true;
    }
    if (!params_value_valid(id, value)) {
        if (isfinite(value)) {
            events_post(EVENT_WARNING, "%s: %g rejected (range %g..%g)", def->name,
                        (double)value, (double)def->min, (double)def->max);
        } else {
            events_post(EVENT_WARNING, "%s: not a number, rejected", def->name);
        }
        return true;
    }
    if (active && (def->flags & PARAM_FLAG_DISARMED)) {
        events_post(EVENT_WARNING, "%s: read-only while armed/homing", def->name);
        return true;
    }
    char why[SETTINGS_WHY_LEN];
    if (!settings_change_allowed(id, value, why)) {
        events_post(EVENT_WARNING, "%s: needs %s", def->name, why);
        return true;
    }
    return false;
}

static void handle_param_set(app_t *app, const mavlink_message_t *msg)
{
    mavlink_param_set_t set;
    mavlink_msg_param_set_decode(msg, &set);
    if (!addressed_to_us(&app->link, set.target_system, set.target_component)) {
        return;
    }
    int id = params_find(set.param_id);
    if (id < 0) {
        answer_unknown_parameter(&app->link, msg, set.param_id, -1);
        return;
    }
    const param_def_t *def = params_def((param_id_t)id);
    if (!param_write_refused(app, sender_of(msg), (param_id_t)id, set.param_value) &&
        params_set((param_id_t)id, set.param_value, controller_outputs_active(&app->controller)) ==
            PARAM_SET_OK &&
        (def->flags & PARAM_FLAG_REBOOT)) {
        events_post(EVENT_NOTICE, "%s: takes effect after save + reboot", def->name);
    }
    send_pending_events(&app->link);
    send_param_value(&app->link, id);   /* always: the value now in force */
}

static void handle_param_read(app_t *app, const mavlink_message_t *msg)
{
    mavlink_param_request_read_t req;
    mavlink_msg_param_request_read_decode(msg, &req);
    if (!addressed_to_us(&app->link, req.target_system, req.target_component)) {
        return;
    }
    int id = req.param_index >= 0 ? req.param_index : params_find(req.param_id);
    if (id < 0 || id >= PARAM_COUNT) {
        answer_unknown_parameter(&app->link, msg, req.param_id, req.param_index);
        return;
    }
    send_param_value(&app->link, id);
}

static void handle_setpoint(app_t *app, const mavlink_message_t *msg)
{
    mavlink_tdcr_cable_setpoint_t sp;
    mavlink_msg_tdcr_cable_setpoint_decode(msg, &sp);
    if (!addressed_to_us(&app->link, sp.target_system, sp.target_component)) {
        return;
    }
    controller_t *c = &app->controller;
    link_t *link = &app->link;
    sender_t from = sender_of(msg);
    if (!commander_allows(&link->commander, controller_outputs_active(c), from.system,
                          from.component)) {
        /* Another host's stream: dropped and counted, never a fault of the commander's motion. */
        c->setpoints_rejected++;
        if (app->now_us - link->foreign_setpoint_notice_us >= FOREIGN_SETPOINT_NOTICE_US ||
            link->foreign_setpoint_notice_us == 0) {
            link->foreign_setpoint_notice_us = app->now_us;
            events_post(EVENT_WARNING, "setpoints of %u/%u denied: driven by %u/%u",
                        (unsigned)from.system, (unsigned)from.component,
                        (unsigned)link->commander.system, (unsigned)link->commander.component);
        }
        return;
    }
    int segment = (int)sp.segment - (int)c->settings.segment_base;
    float length_mm[3], velocity_mm_s[3];
    for (int k = 0; k < 3; k++) {
        length_mm[k] = sp.length[k] * 1000.0f;
        velocity_mm_s[k] = sp.velocity[k] * 1000.0f;
    }
    bool has_velocity = (sp.flags & TDCR_SETPOINT_FLAGS_VELOCITY_VALID) != 0;
    controller_result_t r = controller_setpoint(c, segment, sp.seq, sp.time_usec, length_mm,
                                                has_velocity ? velocity_mm_s : NULL,
                                                (sp.flags & TDCR_SETPOINT_FLAGS_CLEAR_QUEUE) != 0,
                                                app->now_us);
    if (r == CTRL_OK && !link->commander.held) {
        commander_take(&link->commander, from.system, from.component);   /* claimed by streaming */
    }
}

static void handle_command(app_t *app, const mavlink_message_t *msg)
{
    float p[7];
    uint16_t command;
    uint8_t confirmation = 0;
    if (msg->msgid == MAVLINK_MSG_ID_COMMAND_LONG) {
        mavlink_command_long_t cmd;
        mavlink_msg_command_long_decode(msg, &cmd);
        if (!addressed_to_us(&app->link, cmd.target_system, cmd.target_component)) {
            return;
        }
        float q[7] = {cmd.param1, cmd.param2, cmd.param3, cmd.param4, cmd.param5, cmd.param6, cmd.param7};
        memcpy(p, q, sizeof p);
        command = cmd.command;
        confirmation = cmd.confirmation;
    } else {
        mavlink_command_int_t cmd;
        mavlink_msg_command_int_decode(msg, &cmd);
        if (!addressed_to_us(&app->link, cmd.target_system, cmd.target_component)) {
            return;
        }
        float q[7] = {cmd.param1, cmd.param2, cmd.param3, cmd.param4, (float)cmd.x, (float)cmd.y, cmd.z};
        memcpy(p, q, sizeof p);
        command = cmd.command;
    }
    uint8_t result = run_command(app, command, p, sender_of(msg), confirmation);
    send_pending_events(&app->link);   /* the reason before the refusal it explains */
    send_ack(&app->link, msg, command, result);
}

static void dispatch(app_t *app, const mavlink_message_t *msg, uint64_t now_us)
{
    link_t *link = &app->link;
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_TDCR_CABLE_SETPOINT:
        handle_setpoint(app, msg);
        break;
    case MAVLINK_MSG_ID_COMMAND_LONG:
    case MAVLINK_MSG_ID_COMMAND_INT:
        handle_command(app, msg);
        break;
    case MAVLINK_MSG_ID_PARAM_REQUEST_LIST: {
        mavlink_param_request_list_t req;
        mavlink_msg_param_request_list_decode(msg, &req);
        if (addressed_to_us(link, req.target_system, req.target_component)) {
            link->param_stream_next = 0;
        }
        break;
    }
    case MAVLINK_MSG_ID_PARAM_REQUEST_READ:
        handle_param_read(app, msg);
        break;
    case MAVLINK_MSG_ID_PARAM_SET:
        handle_param_set(app, msg);
        break;
    case MAVLINK_MSG_ID_TIMESYNC: {
        mavlink_timesync_t ts;
        mavlink_msg_timesync_decode(msg, &ts);
        if (ts.tc1 == 0) {   /* a request; tc1 != 0 is someone's answer */
            mavlink_message_t reply;
            mavlink_msg_timesync_pack_chan(link->sysid, link->compid, MAVLINK_COMM_0, &reply,
                                           (int64_t)(now_us * 1000u), ts.ts1);
            queue_frame(link, &reply, true);
        }
        break;
    }
    default:
        break;   /* HEARTBEAT from the host and anything else: nothing to do */
    }
}

void link_receive(app_t *app, const uint8_t *bytes, uint32_t len, uint64_t now_us)
{
    link_t *link = &app->link;
    for (uint32_t i = 0; i < len; i++) {
        tdcr_rx_push(&link->rx, bytes[i]);   /* never full: drained after every byte */
        while (tdcr_rx_next(&link->rx, &link->rx_frame)) {
            dispatch(app, &link->rx_frame, now_us);
        }
    }
    /* The end of what arrived: a frame cut short that still waits for its claimed length must
     * not hold back a complete frame (an e-stop) received after it. */
    while (tdcr_rx_pause(&link->rx, &link->rx_frame)) {
        dispatch(app, &link->rx_frame, now_us);
        while (tdcr_rx_next(&link->rx, &link->rx_frame)) {
            dispatch(app, &link->rx_frame, now_us);
        }
    }
}
