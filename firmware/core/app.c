/* The firmware main loop: boot sequence, fixed-rate scheduler on the hal clock, loop timing. */
#include "core/app.h"

#include <string.h>

#include "core/can_transport.h"
#include "core/events.h"
#include "core/param_store.h"
#include "core/params.h"
#include "core/settings.h"

static app_t the_app;

app_t *app_instance(void)
{
    return &the_app;
}

/* The hal clock is 32-bit: extend it, which only needs a read at least every 71 minutes. */
static uint64_t clock_now(app_t *app)
{
    uint32_t micros = hal_micros();
    app->now_us += (uint32_t)(micros - app->last_micros);
    app->last_micros = micros;
    return app->now_us;
}

static void read_encoders(app_t *app, uint16_t raw[MAX_ACTUATORS])
{
    for (uint8_t i = 0; i < MAX_ACTUATORS; i++) {
        raw[i] = i < app->controller.settings.actuator_count ? hal_encoder_count(i) : 0;
    }
}

/* PWM, and the drivers' enable line: on only while the state may drive (ARMED, HOMING), so a
 * stray duty (a port bug, a glitch on the PWM pin) cannot move anything in any other state. */
static void write_outputs(const app_t *app)
{
    bool active = controller_outputs_active(&app->controller);
    if (!active) {
        hal_driver_enable(false);   /* off before the duties, which are 0 then anyway */
    }
    for (uint8_t i = 0; i < MAX_ACTUATORS; i++) {
        float duty = active ? app->controller.duty[i] : 0.0f;
        duty = duty > 1.0f ? 1.0f : (duty < -1.0f ? -1.0f : duty);
        hal_pwm_set(i, (int16_t)(duty * (float)HAL_PWM_MAX));
    }
    if (active) {
        hal_driver_enable(true);
    }
}

static void apply_overrides(const app_options_t *options)
{
    for (size_t k = 0; options != NULL && k < options->override_count; k++) {
        const app_param_override_t *o = &options->overrides[k];
        int id = params_find(o->name);
        if (id < 0 || params_set((param_id_t)id, o->value, false) != PARAM_SET_OK) {
            events_post(EVENT_ERROR, "bad boot override %.16s", o->name);
        }
    }
}

void app_refresh_configuration(app_t *app)
{
    if (app->params_seen == params_generation()) {
        return;
    }
    controller_settings_t settings;
    actuator_config_t configs[MAX_ACTUATORS];
    settings_from_params(&settings, configs, false);
    /* Say it once when the configuration turns inconsistent (provisioning passes through such
     * states between two writes: no message per write), and when it is consistent again. */
    if (settings.config_valid != app->controller.settings.config_valid) {
        char why[SETTINGS_WHY_LEN];
        if (settings_consistent(why)) {
            events_post(EVENT_NOTICE, "config consistent again");
        } else {
            events_post(EVENT_WARNING, "config: needs %s", why);
        }
    }
    controller_configure(&app->controller, &settings, configs);
    app->params_seen = params_generation();
}

static void announce_store(const param_store_report_t *r, app_t *app)
{
    switch (r->status) {
    case PARAM_STORE_LOADED:
        if (r->other_copy_bad) {
            events_post(EVENT_NOTICE, "params: backup copy invalid, using copy %u", r->slot);
        }
        if (r->entries_ignored > 0) {
            events_post(EVENT_WARNING, "params: %u stored values ignored (defaults used)",
                        r->entries_ignored);
        }
        break;
    case PARAM_STORE_BLANK:
        events_post(EVENT_INFO, "params: none saved yet, defaults");
        break;
    case PARAM_STORE_CORRUPT:
        controller_raise(&app->controller, FAULT_PARAM_STORE_CORRUPT, "booted with defaults");
        break;
    case PARAM_STORE_UNAVAILABLE:
        events_post(EVENT_WARNING, "params: no flash storage on this board");
        break;
    }
}

void app_init(const app_options_t *options)
{
    app_t *app = &the_app;
    memset(app, 0, sizeof *app);
    if (options != NULL) {
        app->options = *options;
    }
    events_reset();
    hal_init();
    app->last_micros = hal_micros();
    app->now_us = app->last_micros;
    app->reset_cause = hal_reset_cause();

    param_store_report_t store = param_store_load();
    apply_overrides(options);

    controller_settings_t settings;
    actuator_config_t configs[MAX_ACTUATORS];
    settings_from_params(&settings, configs, true);
    uint16_t raw[MAX_ACTUATORS];
    for (uint8_t i = 0; i < MAX_ACTUATORS; i++) {
        raw[i] = i < settings.actuator_count ? hal_encoder_count(i) : 0;
    }
    controller_init(&app->controller, &settings, configs, raw, app->now_us);
    app->params_seen = params_generation();
    announce_store(&store, app);
    if (app->reset_cause == HAL_RESET_HW_WATCHDOG) {
        controller_raise(&app->controller, FAULT_HW_WATCHDOG_RESET, "last reset");
    }

    app->period_us = 1000000u / (uint32_t)params_get_int(P_LOOP_RATE_HZ);
    app->next_tick_us = app->now_us + app->period_us;
    app->loop_avg_window_end_us = app->now_us + 1000000u;

    int ctrl_index = params_get_int(P_CTRL_INDEX);
    uint8_t compid = (uint8_t)(ctrl_index == PARAM_UNASSIGNED ? 99 : 25 + ctrl_index);
    link_init(&app->link, (uint8_t)params_get_int(P_SYSID), compid, app->now_us);
    write_outputs(app);
}

void app_control_tick(app_t *app, uint64_t now_us)
{
    uint16_t raw[MAX_ACTUATORS];
    read_encoders(app, raw);
    /* Sampled before the controller runs, so the tick that sees the button computes 0. */
    controller_estop_input(&app->controller, hal_estop_input(), now_us);
    controller_tick(&app->controller, raw, now_us, (float)app->period_us * 1e-6f);
    write_outputs(app);
    hal_watchdog_kick();
    app->ticks++;
}

/* Measure one tick; a tick longer than allowed breaks the timing promise: fault. */
static void account_tick_time(app_t *app, uint32_t elapsed_us)
{
    if (elapsed_us > app->loop_time_max_us) {
        app->loop_time_max_us = elapsed_us;
    }
    app->loop_time_sum_us += elapsed_us;
    app->loop_time_count++;
    if (app->now_us >= app->loop_avg_window_end_us) {
        app->loop_time_avg_us = (uint16_t)(app->loop_time_sum_us / app->loop_time_count);
        app->loop_time_sum_us = 0;
        app->loop_time_count = 0;
        app->loop_avg_window_end_us = app->now_us + 1000000u;
    }
    uint32_t allowed = (uint32_t)params_get_int(P_LOOP_OVR_US);
    if (allowed == 0) {
        allowed = app->period_us;
    }
    if (elapsed_us > allowed) {
        controller_raise(&app->controller, FAULT_LOOP_OVERRUN, NULL);
    }
}

void app_poll(void)
{
    app_t *app = &the_app;
    if (app->hung) {
        return;   /* test hang: no watchdog kicks, nothing serviced */
    }
    uint64_t now = clock_now(app);
    uint8_t rx[64];
    size_t n;
    while ((n = hal_serial_read(rx, sizeof rx)) > 0) {
        link_receive(app, rx, (uint32_t)n, now);
    }

    if (now >= app->next_tick_us) {
        app_refresh_configuration(app);
        uint32_t started = hal_micros();
        app_control_tick(app, now);
        account_tick_time(app, (uint32_t)(hal_micros() - started));
        app->next_tick_us += app->period_us;
        if (now >= app->next_tick_us) {
            /* Fell behind by whole periods: skip them rather than run a burst of late ticks. */
            uint64_t behind = (now - app->next_tick_us) / app->period_us + 1;
            app->missed_ticks += (uint32_t)behind;
            app->next_tick_us += behind * app->period_us;
        }
    }

    link_transmit(app, now);
    if (app->reboot_pending && (link_tx_pending(&app->link) == 0 || now >= app->reboot_at_us)) {
        app_options_t options = app->options;
        hal_reboot();
        app_init(&options);   /* only reached when a fake hal returns from the reboot */
    }
}

void app_estop(app_t *app)
{
    controller_estop(&app->controller, app->now_us);
    write_outputs(app);
}

void app_write_outputs(app_t *app)
{
    write_outputs(app);
}

bool app_save_params(app_t *app)
{
    if (param_store_save()) {
        events_post(EVENT_INFO, "params saved");
        return true;
    }
    controller_raise(&app->controller, FAULT_PARAM_STORE_WRITE, "old copy kept");
    return false;
}

bool app_reload_params(app_t *app)
{
    param_store_report_t r = param_store_load();
    apply_overrides(&app->options);
    announce_store(&r, app);
    return r.status == PARAM_STORE_LOADED || r.status == PARAM_STORE_BLANK;
}

bool app_reset_params(app_t *app, bool keep_identity)
{
    params_reset_defaults(keep_identity);
    if (keep_identity) {
        /* Defaults plus identity as one new copy, the way every save goes (the other page,
         * header last): a power cut at any point leaves either the old copy or the new one,
         * both with the identity. Erasing first would leave none between erase and write. */
        return app_save_params(app);
    }
    if (!param_store_erase()) {
        controller_raise(&app->controller, FAULT_PARAM_STORE_WRITE, "erase failed");
        return false;
    }
    return true;
}

void app_request_reboot(app_t *app)
{
    app->reboot_pending = true;
    app->reboot_at_us = app->now_us + 100000u;   /* let the ACK leave, but not forever */
}

void app_test_hang(app_t *app)
{
    app->hung = true;
}

void app_keep_can_node(app_t *app, uint8_t node)
{
    float value = node == CAN_NODE_UNASSIGNED ? (float)PARAM_CAN_NODE_UNASSIGNED : (float)node;
    params_set(P_CAN_NODE_ID, value, false);
    if (controller_outputs_active(&app->controller)) {
        events_post(EVENT_WARNING, "CAN node id %u in use, not saved: armed", (unsigned)node);
        return;
    }
    app_save_params(app);
}
