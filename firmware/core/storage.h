/* Parameters and flash: boot-time load with the port's overrides, save, reload, factory reset,
 * and the controller's configuration rebuilt whenever a parameter changed. */
#ifndef TDCR_CORE_STORAGE_H
#define TDCR_CORE_STORAGE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

struct node;

/* A parameter value a port imposes at boot after the store is read (e.g. the sim's command
 * line: controller index, actuator count); not saved unless the host saves. */
typedef struct {
    const char *name;
    float value;
} app_param_override_t;

typedef struct {
    const app_param_override_t *overrides;
    size_t override_count;
} app_options_t;

typedef struct {
    app_options_t options;
    uint32_t params_seen;            /* params_generation() the configuration was built from   */
} storage_t;

/* Boot: the store, then the overrides; announce what was found (STATUSTEXT, faults raised on
 * the controller by storage_announce_boot once it exists). */
void storage_load_at_boot(storage_t *s, const app_options_t *options);
void storage_announce_boot(struct node *n);

/* Rebuild the controller's configuration if a parameter changed since it was built (the main
 * loop after every message; commands before arming or homing, so a PARAM_SET just before
 * counts). Installed under the control lock. */
void storage_refresh_configuration(struct node *n);

/* MAV_CMD_PREFLIGHT_STORAGE and friends (disarmed only: a sector erase stalls the CPU). False:
 * it failed, and the fault is raised. */
bool storage_save(struct node *n);
bool storage_reload(struct node *n);
bool storage_reset(struct node *n, bool keep_identity);

/* The host assigned this controller a CAN node id: keep it as CAN_NODE_ID, saved to flash
 * unless the outputs are driven (a sector erase stalls a real MCU for milliseconds). */
void storage_keep_can_node(struct node *n, uint8_t node_id);

#endif /* TDCR_CORE_STORAGE_H */
