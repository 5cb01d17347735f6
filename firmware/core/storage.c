/* Parameter persistence services of the main loop, and the configuration derived from them. */
#include "core/storage.h"

#include "core/can_transport.h"
#include "core/events.h"
#include "core/node.h"
#include "core/param_store.h"
#include "core/params.h"
#include "core/settings.h"

static param_store_report_t boot_report;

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

/* Latch a fault on the controller from the main loop. */
static void raise(struct node *n, fault_mask_t fault, const char *why)
{
    uint32_t token = control_lock();
    controller_raise(&n->control.controller, fault, why);
    control_write_outputs(&n->control);
    control_unlock(token);
}

static void announce(struct node *n, const param_store_report_t *r)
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
        raise(n, FAULT_PARAM_STORE_CORRUPT, "booted with defaults");
        break;
    case PARAM_STORE_UNAVAILABLE:
        events_post(EVENT_WARNING, "params: no flash storage on this board");
        break;
    }
}

void storage_load_at_boot(storage_t *s, const app_options_t *options)
{
    *s = (storage_t){0};
    if (options != NULL) {
        s->options = *options;
    }
    boot_report = param_store_load();
    apply_overrides(options);
    s->params_seen = params_generation();
}

void storage_announce_boot(struct node *n)
{
    announce(n, &boot_report);
}

void storage_refresh_configuration(struct node *n)
{
    storage_t *s = &n->storage;
    if (s->params_seen == params_generation()) {
        return;
    }
    controller_settings_t settings;
    actuator_config_t configs[MAX_ACTUATORS];
    settings_from_params(&settings, configs, false);
    uint32_t overrun_limit = (uint32_t)params_get_int(P_LOOP_OVR_US);
    uint32_t token = control_lock();
    controller_t *c = &n->control.controller;
    bool was_valid = c->settings.config_valid;
    controller_configure(c, &settings, configs);
    n->control.overrun_limit_us = overrun_limit == 0 ? n->control.period_us : overrun_limit;
    control_write_outputs(&n->control);
    control_unlock(token);
    /* Say it once when the configuration turns inconsistent (provisioning passes through such
     * states between two writes: no message per write), and when it is consistent again. */
    if (settings.config_valid != was_valid) {
        char why[SETTINGS_WHY_LEN];
        if (settings_consistent(why)) {
            events_post(EVENT_NOTICE, "config consistent again");
        } else {
            events_post(EVENT_WARNING, "config: needs %s", why);
        }
    }
    s->params_seen = params_generation();
}

bool storage_save(struct node *n)
{
    control_expect_stall(&n->control, true);
    bool ok = param_store_save();
    control_expect_stall(&n->control, false);
    if (ok) {
        events_post(EVENT_INFO, "params saved");
        return true;
    }
    raise(n, FAULT_PARAM_STORE_WRITE, "old copy kept");
    return false;
}

bool storage_reload(struct node *n)
{
    control_expect_stall(&n->control, true);
    param_store_report_t r = param_store_load();
    control_expect_stall(&n->control, false);
    apply_overrides(&n->storage.options);
    announce(n, &r);
    return r.status == PARAM_STORE_LOADED || r.status == PARAM_STORE_BLANK;
}

bool storage_reset(struct node *n, bool keep_identity)
{
    params_reset_defaults(keep_identity);
    if (keep_identity) {
        /* Defaults plus identity as one new copy, the way every save goes (the other page,
         * header last): a power cut at any point leaves either the old copy or the new one,
         * both with the identity. Erasing first would leave none between erase and write. */
        return storage_save(n);
    }
    control_expect_stall(&n->control, true);
    bool ok = param_store_erase();
    control_expect_stall(&n->control, false);
    if (!ok) {
        raise(n, FAULT_PARAM_STORE_WRITE, "erase failed");
        return false;
    }
    return true;
}

void storage_keep_can_node(struct node *n, uint8_t node_id)
{
    float value = node_id == CAN_NODE_UNASSIGNED ? (float)PARAM_CAN_NODE_UNASSIGNED : (float)node_id;
    params_set(P_CAN_NODE_ID, value, false);
    uint32_t token = control_lock();
    bool active = controller_outputs_active(&n->control.controller);
    control_unlock(token);
    if (active) {
        events_post(EVENT_WARNING, "CAN node id %u in use, not saved: armed", (unsigned)node_id);
        return;
    }
    storage_save(n);
}
