/* The firmware main loop: boot sequence, the link, configuration and telemetry between ticks. */
#include "core/app.h"

#include <string.h>

#include "core/dispatch.h"
#include "core/events.h"
#include "core/params.h"
#include "core/settings.h"

static node_t the_node;

node_t *app_instance(void)
{
    return &the_node;
}

void app_init(const app_options_t *options)
{
    node_t *n = &the_node;
    memset(n, 0, sizeof *n);
    events_reset();
    hal_init();
    storage_load_at_boot(&n->storage, options);

    controller_settings_t settings;
    actuator_config_t configs[MAX_ACTUATORS];
    settings_from_params(&settings, configs, true);
    uint32_t period = 1000000u / (uint32_t)params_get_int(P_LOOP_RATE_HZ);
    uint32_t micros = hal_micros();
    control_init(&n->control, &settings, configs, period, micros, micros);
    uint32_t overrun_limit = (uint32_t)params_get_int(P_LOOP_OVR_US);
    n->control.overrun_limit_us = overrun_limit == 0 ? period : overrun_limit;
    n->reset_cause = hal_reset_cause();
    storage_announce_boot(n);
    if (n->reset_cause == HAL_RESET_HW_WATCHDOG) {
        controller_raise(&n->control.controller, FAULT_HW_WATCHDOG_RESET, "last reset");
    }

    int ctrl_index = params_get_int(P_CTRL_INDEX);
    uint8_t compid = (uint8_t)(ctrl_index == PARAM_UNASSIGNED ? 99 : 25 + ctrl_index);
    transport_init(&n->transport, (uint8_t)params_get_int(P_SYSID), compid);
    signing_init(&n->signing);   /* after the transport: it points the channel at the key */
    n->transport.rx.check_signed = dispatch_signature_ok;
    n->transport.rx.check_context = n;
    telemetry_init(&n->telemetry, micros);
    commander_reset(&n->commander);
    control_write_outputs(&n->control);
    n->boot_us = micros;
    /* Last: from here on the tick may interrupt the main loop. */
    n->tick_from_interrupt = hal_tick_start(period);
}

void app_timer_interrupt(uint32_t since_due_us)
{
    control_tick(&the_node.control, since_due_us);
}

static bool outputs_active_now(node_t *n)
{
    uint32_t token = control_lock();
    bool active = controller_outputs_active(&n->control.controller);
    control_unlock(token);
    return active;
}

void app_poll(void)
{
    node_t *n = &the_node;
    if (n->hung) {
        return;   /* test hang: the tick stops feeding the hardware watchdog, nothing serviced */
    }
    control_main_loop_alive(&n->control);
    transport_poll(&n->transport, dispatch_frame, n);
    storage_refresh_configuration(n);
    if (!n->tick_from_interrupt) {
        /* No timer interrupt on this port: the tick runs from here, due on the period grid. */
        uint64_t now = control_now_us(&n->control);
        control_tick(&n->control, (uint32_t)((now - n->boot_us) % n->control.period_us));
    }
    uint64_t now = control_now_us(&n->control);
    signing_service(&n->signing, outputs_active_now(n));
    telemetry_service(n, now);
    if (n->stack_overflow_pending && transport_pending(&n->transport) == 0) {
        n->stack_overflow_pending = false;
        if (!hal_test_stack_overflow()) {
            events_post(EVENT_WARNING, "no stack guard on this board");
        }
    }
    if (n->reboot_pending && (transport_pending(&n->transport) == 0 || now >= n->reboot_at_us)) {
        app_options_t options = n->storage.options;
        hal_reboot();
        app_init(&options);   /* only reached when a fake hal returns from the reboot */
    }
}
