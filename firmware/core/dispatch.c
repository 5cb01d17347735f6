/* Frame dispatch: commands and ACKs, parameters, setpoints, TIMESYNC; one commander per robot. */
#include "core/dispatch.h"

#include <math.h>
#include <string.h>

#include "core/events.h"
#include "core/faults.h"
#include "core/node.h"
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
_Static_assert((int)HAL_RESET_HW_WATCHDOG == (int)TDCR_RESET_CAUSE_HW_WATCHDOG &&
                   (int)HAL_RESET_FAULT == (int)TDCR_RESET_CAUSE_FAULT,
               "reset causes");

#define TEST_HANG_MAGIC 4711
#define FOREIGN_SETPOINT_NOTICE_US 1000000   /* one STATUSTEXT a second about foreign setpoints */
#define REBOOT_ACK_WAIT_US 100000            /* let the ACK leave before a reboot, not forever */
#define SIGNING_NOTICE_US 1000000            /* one STATUSTEXT a second about refused frames   */

/* Who sent a message: the host identity the commander rule compares. */
typedef struct {
    uint8_t system, component;
} sender_t;

static sender_t sender_of(const mavlink_message_t *msg)
{
    return (sender_t){msg->sysid, msg->compid};
}

/* The outputs' state now (read under the lock: the tick may change it). */
static bool outputs_active(node_t *n)
{
    uint32_t token = control_lock();
    bool active = controller_outputs_active(&n->control.controller);
    control_unlock(token);
    return active;
}

static controller_state_t state_now(node_t *n)
{
    uint32_t token = control_lock();
    controller_state_t state = n->control.controller.state;
    control_unlock(token);
    return state;
}

static void send_ack(transport_t *t, const mavlink_message_t *request, uint16_t command,
                     uint8_t result)
{
    mavlink_message_t msg;
    mavlink_msg_command_ack_pack_chan(t->sysid, t->compid, MAVLINK_COMM_0, &msg, command, result,
                                      0, 0, request->sysid, request->compid);
    transport_send(t, &msg, TRANSPORT_REPLY);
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

static uint8_t storage_command(node_t *n, float action)
{
    if (outputs_active(n)) {
        return MAV_RESULT_TEMPORARILY_REJECTED;   /* flash erase stalls the CPU for ms */
    }
    if (action == (float)PARAM_READ_PERSISTENT) {
        return storage_reload(n) ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED;
    }
    if (action == (float)PARAM_WRITE_PERSISTENT) {
        return storage_save(n) ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED;
    }
    if (action == (float)PARAM_RESET_FACTORY_DEFAULT) {
        return storage_reset(n, true) ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED;
    }
    if (action == (float)PARAM_RESET_ALL_DEFAULT) {
        if (!storage_reset(n, false)) {
            return MAV_RESULT_FAILED;
        }
        /* The signing key goes too only when the wipe comes over the board's own serial port:
         * whoever holds that cable holds the board (and could reflash it). Over a network or a
         * bus the key stays: it is removed on purpose (SETUP_SIGNING), never as a side effect
         * of resetting parameters (docs/signing.md). */
        if (!n->signing.keyed) {
            return MAV_RESULT_ACCEPTED;
        }
        if (!hal_link_is_local()) {
            events_post(EVENT_NOTICE, "signing key kept: wipe it over the serial port");
            return MAV_RESULT_ACCEPTED;
        }
        if (!signing_wipe(&n->signing)) {
            events_post(EVENT_ERROR, "signing key not erased (flash)");
            return MAV_RESULT_FAILED;
        }
        events_post(EVENT_NOTICE, "signing key erased: unsigned commands taken");
        return MAV_RESULT_ACCEPTED;
    }
    return MAV_RESULT_UNSUPPORTED;
}

/* Whether `from` may drive now; if not, say who does (the host tool shows this text). */
static bool commander_admits(node_t *n, sender_t from, const char *what)
{
    if (commander_allows(&n->commander, outputs_active(n), from.system, from.component)) {
        return true;
    }
    events_post(EVENT_WARNING, "%s denied: driven by host %u/%u", what,
                (unsigned)n->commander.system, (unsigned)n->commander.component);
    return false;
}

static uint8_t arm_or_disarm(node_t *n, float how, sender_t from)
{
    controller_t *c = &n->control.controller;
    if (how == 1.0f) {
        storage_refresh_configuration(n);   /* a PARAM_SET just before counts */
        uint32_t token = control_lock();
        controller_result_t r = controller_arm(c, control_now_us(&n->control));
        control_unlock(token);
        if (r == CTRL_OK) {
            /* Arming, re-arming by the commander, or claiming a released controller. */
            commander_take(&n->commander, from.system, from.component);
        }
        return result_of(r, "arm");
    }
    if (how == 0.0f) {
        uint32_t token = control_lock();
        controller_result_t r = controller_disarm(c);
        control_write_outputs(&n->control);   /* outputs off before the ACK, not at the next tick */
        control_unlock(token);
        return result_of(r, "disarm");
    }
    return MAV_RESULT_DENIED;
}

static uint8_t home(node_t *n, const float p[7], sender_t from, uint8_t confirmation)
{
    controller_t *c = &n->control.controller;
    if (state_now(n) == CTRL_HOMING && confirmation > 0) {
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
    storage_refresh_configuration(n);
    uint32_t token = control_lock();
    controller_result_t r =
        controller_home(c, segment, (home_method_t)(int)p[1], control_now_us(&n->control));
    bool homing = c->state == CTRL_HOMING;
    control_unlock(token);
    if (r == CTRL_OK && homing) {
        commander_take(&n->commander, from.system, from.component);
    }
    return result_of(r, "home");
}

/* Execute one command; the caller sends the ACK with the returned MAV_RESULT. confirmation > 0
 * marks a retry of the same command (the host's ACK was lost). */
static uint8_t run_command(node_t *n, uint16_t command, const float p[7], sender_t from,
                           uint8_t confirmation)
{
    controller_t *c = &n->control.controller;
    bool info_only = command == MAV_CMD_REQUEST_MESSAGE || command == MAV_CMD_SET_MESSAGE_INTERVAL;
    if (command == MAV_CMD_TDCR_ESTOP) {
        uint32_t token = control_lock();   /* from anyone, in every state */
        controller_estop(c, control_now_us(&n->control));
        control_write_outputs(&n->control);
        control_unlock(token);
        return MAV_RESULT_ACCEPTED;
    }
    if (!info_only && !commander_admits(n, from, "command")) {
        return MAV_RESULT_DENIED;
    }
    if (state_now(n) == CTRL_ESTOP && !info_only && command != MAV_CMD_TDCR_CLEAR_FAULTS &&
        command != MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN) {
        return MAV_RESULT_TEMPORARILY_REJECTED;
    }
    switch (command) {
    case MAV_CMD_COMPONENT_ARM_DISARM:
        return arm_or_disarm(n, p[0], from);
    case MAV_CMD_TDCR_RELEASE:
        if (state_now(n) != CTRL_ARMED) {
            return MAV_RESULT_TEMPORARILY_REJECTED;
        }
        commander_release(&n->commander);
        events_post(EVENT_INFO, "released: the next host to arm drives");
        return MAV_RESULT_ACCEPTED;
    case MAV_CMD_TDCR_HOME:
        return home(n, p, from, confirmation);
    case MAV_CMD_TDCR_CLEAR_FAULTS: {
        if (!isfinite(p[0]) || p[0] < 0.0f || p[0] > 16777216.0f) {
            return MAV_RESULT_DENIED;
        }
        uint32_t token = control_lock();
        bool cleared = controller_clear_faults(c, (fault_mask_t)p[0]);
        control_unlock(token);
        return cleared ? MAV_RESULT_ACCEPTED : MAV_RESULT_FAILED;
    }
    case MAV_CMD_PREFLIGHT_STORAGE:
        return storage_command(n, p[0]);
    case MAV_CMD_PREFLIGHT_REBOOT_SHUTDOWN:
        if (p[0] != 1.0f) {
            return MAV_RESULT_UNSUPPORTED;   /* only "reboot autopilot" exists here */
        }
        if (outputs_active(n)) {
            return MAV_RESULT_TEMPORARILY_REJECTED;
        }
        if (n->reboot_pending && confirmation > 0) {
            return MAV_RESULT_IN_PROGRESS;
        }
        n->reboot_pending = true;
        n->reboot_at_us = control_now_us(&n->control) + REBOOT_ACK_WAIT_US;
        return MAV_RESULT_ACCEPTED;
    case MAV_CMD_SET_MESSAGE_INTERVAL:
        return telemetry_set_interval(&n->telemetry, p[0], p[1]);
    case MAV_CMD_REQUEST_MESSAGE:
        return telemetry_request_message(n, p[0], p[1]);
    case MAV_CMD_TDCR_TEST_HANG:
#ifdef TDCR_ENABLE_TEST_COMMANDS
        if (state_now(n) != CTRL_DISARMED || p[0] != (float)TEST_HANG_MAGIC) {
            return MAV_RESULT_DENIED;
        }
        n->hung = true;
        return MAV_RESULT_ACCEPTED;
#else
        return MAV_RESULT_UNSUPPORTED;
#endif
    case MAV_CMD_TDCR_TEST_STACK_OVERFLOW:
#ifdef TDCR_ENABLE_TEST_COMMANDS
        if (p[0] != (float)TEST_HANG_MAGIC) {
            return MAV_RESULT_DENIED;
        }
        n->stack_overflow_pending = true;   /* after the ACK has left (app.c) */
        return MAV_RESULT_ACCEPTED;
#else
        return MAV_RESULT_UNSUPPORTED;
#endif
    default:
        return MAV_RESULT_UNSUPPORTED;
    }
}

/* No such parameter: say so (PARAM_ERROR to the requester, and a STATUSTEXT for people). */
static void answer_unknown_parameter(transport_t *t, const mavlink_message_t *request,
                                     const char *param_id, int16_t index)
{
    if (index >= 0) {
        events_post(EVENT_WARNING, "no parameter at index %d", (int)index);
    } else {
        events_post(EVENT_WARNING, "no parameter %.16s", param_id);
    }
    telemetry_send_events(t);
    char name[PARAM_NAME_LEN] = {0};
    for (int i = 0; index < 0 && i < PARAM_NAME_LEN && param_id[i] != '\0'; i++) {
        name[i] = param_id[i];
    }
    mavlink_message_t msg;
    mavlink_msg_param_error_pack_chan(t->sysid, t->compid, MAVLINK_COMM_0, &msg, request->sysid,
                                      request->compid, name, index, MAV_PARAM_ERROR_DOES_NOT_EXIST);
    transport_send(t, &msg, TRANSPORT_REPLY);
}

/* Why a write of def = value is refused, posted; false when it may be written. */
static bool param_write_refused(node_t *n, sender_t from, param_id_t id, float value, bool active)
{
    const param_def_t *def = params_def(id);
    if (!commander_admits(n, from, def->name)) {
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

static void handle_param_set(node_t *n, const mavlink_message_t *msg)
{
    transport_t *t = &n->transport;
    mavlink_param_set_t set;
    mavlink_msg_param_set_decode(msg, &set);
    if (!transport_addressed_to_us(t, set.target_system, set.target_component)) {
        return;
    }
    int id = params_find(set.param_id);
    if (id < 0) {
        answer_unknown_parameter(t, msg, set.param_id, -1);
        return;
    }
    const param_def_t *def = params_def((param_id_t)id);
    /* The tick reads only the configuration built from the parameters (in the main loop), never
     * the parameters themselves: no lock around the write. A state change between the check and
     * the write is not possible either: only the main loop arms or starts homing. */
    bool active = outputs_active(n);
    if (!param_write_refused(n, sender_of(msg), (param_id_t)id, set.param_value, active) &&
        params_set((param_id_t)id, set.param_value, active) == PARAM_SET_OK &&
        (def->flags & PARAM_FLAG_REBOOT)) {
        events_post(EVENT_NOTICE, "%s: takes effect after save + reboot", def->name);
    }
    telemetry_send_events(t);
    telemetry_send_param_value(t, id);   /* always: the value now in force */
}

static void handle_param_read(node_t *n, const mavlink_message_t *msg)
{
    transport_t *t = &n->transport;
    mavlink_param_request_read_t req;
    mavlink_msg_param_request_read_decode(msg, &req);
    if (!transport_addressed_to_us(t, req.target_system, req.target_component)) {
        return;
    }
    int id = req.param_index >= 0 ? req.param_index : params_find(req.param_id);
    if (id < 0 || id >= PARAM_COUNT) {
        answer_unknown_parameter(t, msg, req.param_id, req.param_index);
        return;
    }
    telemetry_send_param_value(t, id);
}

static void handle_setpoint(node_t *n, const mavlink_message_t *msg)
{
    mavlink_tdcr_cable_setpoint_t sp;
    mavlink_msg_tdcr_cable_setpoint_decode(msg, &sp);
    if (!transport_addressed_to_us(&n->transport, sp.target_system, sp.target_component)) {
        return;
    }
    controller_t *c = &n->control.controller;
    sender_t from = sender_of(msg);
    uint64_t now = control_now_us(&n->control);
    if (!commander_allows(&n->commander, outputs_active(n), from.system, from.component)) {
        /* Another host's stream: dropped and counted, never a fault of the commander's motion. */
        uint32_t token = control_lock();
        c->setpoints_rejected++;
        control_unlock(token);
        if (now - n->foreign_setpoint_notice_us >= FOREIGN_SETPOINT_NOTICE_US ||
            n->foreign_setpoint_notice_us == 0) {
            n->foreign_setpoint_notice_us = now;
            events_post(EVENT_WARNING, "setpoints of %u/%u denied: driven by %u/%u",
                        (unsigned)from.system, (unsigned)from.component,
                        (unsigned)n->commander.system, (unsigned)n->commander.component);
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
    uint32_t token = control_lock();
    controller_result_t r = controller_setpoint(c, segment, sp.seq, sp.time_usec, length_mm,
                                                has_velocity ? velocity_mm_s : NULL,
                                                (sp.flags & TDCR_SETPOINT_FLAGS_CLEAR_QUEUE) != 0,
                                                now);
    control_unlock(token);
    if (r == CTRL_OK && !n->commander.held) {
        commander_take(&n->commander, from.system, from.component);   /* claimed by streaming */
    }
}

static void handle_command(node_t *n, const mavlink_message_t *msg)
{
    transport_t *t = &n->transport;
    float p[7];
    uint16_t command;
    uint8_t confirmation = 0;
    if (msg->msgid == MAVLINK_MSG_ID_COMMAND_LONG) {
        mavlink_command_long_t cmd;
        mavlink_msg_command_long_decode(msg, &cmd);
        if (!transport_addressed_to_us(t, cmd.target_system, cmd.target_component)) {
            return;
        }
        float q[7] = {cmd.param1, cmd.param2, cmd.param3, cmd.param4, cmd.param5, cmd.param6, cmd.param7};
        memcpy(p, q, sizeof p);
        command = cmd.command;
        confirmation = cmd.confirmation;
    } else {
        mavlink_command_int_t cmd;
        mavlink_msg_command_int_decode(msg, &cmd);
        if (!transport_addressed_to_us(t, cmd.target_system, cmd.target_component)) {
            return;
        }
        float q[7] = {cmd.param1, cmd.param2, cmd.param3, cmd.param4, (float)cmd.x, (float)cmd.y, cmd.z};
        memcpy(p, q, sizeof p);
        command = cmd.command;
    }
    uint8_t result = run_command(n, command, p, sender_of(msg), confirmation);
    telemetry_send_events(t);   /* the reason before the refusal it explains */
    send_ack(t, msg, command, result);
}

/* SETUP_SIGNING: install or (all-zero key) remove the signing key; disarmed only (flash). There
 * is no reply message in MAVLink: a STATUSTEXT says what happened, and the host checks with a
 * signed request. */
static void handle_setup_signing(node_t *n, const mavlink_message_t *msg)
{
    mavlink_setup_signing_t setup;
    mavlink_msg_setup_signing_decode(msg, &setup);
    if (!transport_addressed_to_us(&n->transport, setup.target_system, setup.target_component)) {
        return;
    }
    if (outputs_active(n)) {
        events_post(EVENT_WARNING, "signing key not changed: disarm first");
    } else if (!signing_setup(&n->signing, setup.secret_key, setup.initial_timestamp)) {
        events_post(EVENT_ERROR, "signing key not saved (flash): unchanged");
    } else if (n->signing.keyed) {
        events_post(EVENT_NOTICE, "signing key installed: unsigned commands refused");
    } else {
        events_post(EVENT_NOTICE, "signing key removed: unsigned commands taken");
    }
    memset(&setup, 0, sizeof setup);
    telemetry_send_events(&n->transport);
}

/* Messages that change the controller's state: refused unless correctly signed once keyed. */
static bool changes_state(uint32_t msgid)
{
    return msgid == MAVLINK_MSG_ID_TDCR_CABLE_SETPOINT || msgid == MAVLINK_MSG_ID_COMMAND_LONG ||
           msgid == MAVLINK_MSG_ID_COMMAND_INT || msgid == MAVLINK_MSG_ID_PARAM_SET ||
           msgid == MAVLINK_MSG_ID_SETUP_SIGNING;
}

/* Stopping is always allowed: an e-stop is obeyed signed or not (docs/signing.md). */
static bool is_estop(const mavlink_message_t *msg)
{
    if (msg->msgid == MAVLINK_MSG_ID_COMMAND_LONG) {
        return mavlink_msg_command_long_get_command(msg) == MAV_CMD_TDCR_ESTOP;
    }
    if (msg->msgid == MAVLINK_MSG_ID_COMMAND_INT) {
        return mavlink_msg_command_int_get_command(msg) == MAV_CMD_TDCR_ESTOP;
    }
    return false;
}

/* A factory wipe (MAV_CMD_PREFLIGHT_STORAGE, PARAM_RESET_ALL_DEFAULT) over the board's own serial
 * port is taken unsigned: the way back for a lab that lost its key (docs/signing.md). */
static bool is_local_wipe(const mavlink_message_t *msg)
{
    return msg->msgid == MAVLINK_MSG_ID_COMMAND_LONG && hal_link_is_local() &&
           mavlink_msg_command_long_get_command(msg) == MAV_CMD_PREFLIGHT_STORAGE &&
           mavlink_msg_command_long_get_param1(msg) == (float)PARAM_RESET_ALL_DEFAULT;
}

/* Whether the frame's target fields (if it has any) name us: only those are ours to count. */
static bool frame_for_us(const transport_t *t, const mavlink_message_t *msg)
{
    const mavlink_msg_entry_t *e = mavlink_get_msg_entry(msg->msgid);
    if (e == NULL) {
        return false;
    }
    const uint8_t *payload = (const uint8_t *)_MAV_PAYLOAD(msg);
    uint8_t system = (e->flags & MAV_MSG_ENTRY_FLAG_HAVE_TARGET_SYSTEM) ? payload[e->target_system_ofs] : 0;
    uint8_t component =
        (e->flags & MAV_MSG_ENTRY_FLAG_HAVE_TARGET_COMPONENT) ? payload[e->target_component_ofs] : 0;
    return transport_addressed_to_us(t, system, component);
}

/* A frame the signing rules refuse: counted, said (once a second), and answered the way the
 * message is always answered (a command's ACK, PARAM_SET's PARAM_VALUE with the value kept). */
static void refuse(node_t *n, const mavlink_message_t *msg, signing_verdict_t verdict)
{
    transport_t *t = &n->transport;
    if (!frame_for_us(t, msg)) {
        return;
    }
    if (verdict == SIGNING_UNSIGNED) {
        n->signing.unsigned_refused++;
    } else {
        n->signing.signature_refused++;
    }
    uint64_t now = control_now_us(&n->control);
    if (n->signing_notice_us == 0 || now - n->signing_notice_us >= SIGNING_NOTICE_US) {
        n->signing_notice_us = now;
        events_post(EVENT_WARNING, "%s msg %lu from %u/%u refused", signing_verdict_text(verdict),
                    (unsigned long)msg->msgid, (unsigned)msg->sysid, (unsigned)msg->compid);
    }
    if (msg->msgid == MAVLINK_MSG_ID_COMMAND_LONG || msg->msgid == MAVLINK_MSG_ID_COMMAND_INT) {
        uint16_t command = msg->msgid == MAVLINK_MSG_ID_COMMAND_LONG
                               ? mavlink_msg_command_long_get_command(msg)
                               : mavlink_msg_command_int_get_command(msg);
        telemetry_send_events(t);
        send_ack(t, msg, command, MAV_RESULT_DENIED);
    } else if (msg->msgid == MAVLINK_MSG_ID_PARAM_SET) {
        char name[PARAM_NAME_LEN + 1] = {0};
        mavlink_msg_param_set_get_param_id(msg, name);
        int id = params_find(name);
        telemetry_send_events(t);
        if (id >= 0) {
            telemetry_send_param_value(t, id);
        }
    }
}

bool dispatch_signature_ok(void *context, const mavlink_message_t *msg)
{
    node_t *n = context;
    n->signing.frame_verified = signing_signature_matches(&n->signing, msg);
    /* An e-stop signed with another key (or sent to a board without one) is still an e-stop. */
    return n->signing.frame_verified || is_estop(msg);
}

void dispatch_frame(void *context, const mavlink_message_t *msg)
{
    node_t *n = context;
    transport_t *t = &n->transport;
    bool verified = n->signing.frame_verified;   /* this frame's: the receiver checked it last */
    n->signing.frame_verified = false;
    signing_verdict_t verdict = signing_check(&n->signing, msg, verified);
    if (verdict != SIGNING_NOT_REQUIRED && verdict != SIGNING_VALID && !is_estop(msg) &&
        !is_local_wipe(msg) && (verdict != SIGNING_UNSIGNED || changes_state(msg->msgid))) {
        /* Reads (parameters, TIMESYNC, heartbeats) may come unsigned; a frame that is signed
         * must verify, whatever it is. */
        refuse(n, msg, verdict);
        return;
    }
    if (verdict == SIGNING_VALID && changes_state(msg->msgid) && !outputs_active(n)) {
        /* Its timestamp reaches flash before it takes effect: never replayable after a power
         * cycle. (While the outputs are on, flash waits: signing_service saves at the disarm.) */
        signing_persist(&n->signing);
    }
    switch (msg->msgid) {
    case MAVLINK_MSG_ID_SETUP_SIGNING:
        handle_setup_signing(n, msg);
        break;
    case MAVLINK_MSG_ID_TDCR_CABLE_SETPOINT:
        handle_setpoint(n, msg);
        break;
    case MAVLINK_MSG_ID_COMMAND_LONG:
    case MAVLINK_MSG_ID_COMMAND_INT:
        handle_command(n, msg);
        break;
    case MAVLINK_MSG_ID_PARAM_REQUEST_LIST: {
        mavlink_param_request_list_t req;
        mavlink_msg_param_request_list_decode(msg, &req);
        if (transport_addressed_to_us(t, req.target_system, req.target_component)) {
            telemetry_stream_params(&n->telemetry);
        }
        break;
    }
    case MAVLINK_MSG_ID_PARAM_REQUEST_READ:
        handle_param_read(n, msg);
        break;
    case MAVLINK_MSG_ID_PARAM_SET:
        handle_param_set(n, msg);
        break;
    case MAVLINK_MSG_ID_TIMESYNC: {
        mavlink_timesync_t ts;
        mavlink_msg_timesync_decode(msg, &ts);
        if (ts.tc1 == 0) {   /* a request; tc1 != 0 is someone's answer */
            mavlink_message_t reply;
            mavlink_msg_timesync_pack_chan(t->sysid, t->compid, MAVLINK_COMM_0, &reply,
                                           (int64_t)(control_now_us(&n->control) * 1000u), ts.ts1);
            transport_send(t, &reply, TRANSPORT_REPLY);
        }
        break;
    }
    default:
        break;   /* HEARTBEAT from the host and anything else: nothing to do */
    }
}
