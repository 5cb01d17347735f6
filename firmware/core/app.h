/* The firmware main loop: boot, the fixed-rate control tick driven by the hal clock, and the
 * link serviced in between. A port's main() is app_init(NULL); for (;;) app_poll(); */
#ifndef TDCR_CORE_APP_H
#define TDCR_CORE_APP_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "core/controller.h"
#include "core/link.h"
#include "hal/hal.h"

#define FIRMWARE_VERSION_MAJOR 0
#define FIRMWARE_VERSION_MINOR 1
#define FIRMWARE_VERSION_PATCH 0

/* Board name reported in TDCR_SEGMENT_INFO.board; each port's build defines its own. */
#ifndef TDCR_BOARD
#define TDCR_BOARD "native"
#endif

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

typedef struct app {
    controller_t controller;
    link_t link;
    uint32_t last_micros;            /* hal clock at the previous read (32-bit, wraps)         */
    uint64_t now_us;                 /* 64-bit extension of it                                 */
    uint32_t period_us;              /* control period, 1e6 / LOOP_RATE_HZ                     */
    uint64_t next_tick_us;
    uint32_t ticks;
    uint32_t missed_ticks;           /* periods skipped because the loop fell behind           */
    uint32_t loop_time_max_us;       /* worst control tick since boot                          */
    uint64_t loop_time_sum_us;       /* for the mean over the current second                   */
    uint32_t loop_time_count;
    uint16_t loop_time_avg_us;       /* mean over the last full second                         */
    uint64_t loop_avg_window_end_us;
    uint32_t params_seen;            /* params_generation() the configuration was built from   */
    hal_reset_cause_t reset_cause;
    bool reboot_pending;             /* reboot once the ACK has left                           */
    uint64_t reboot_at_us;
    bool hung;                       /* test-only: stopped feeding the hardware watchdog       */
    app_options_t options;
} app_t;

/* Boot: read the parameters (store, then overrides), bring up controller and link. */
void app_init(const app_options_t *options);

/* Do whatever is due: receive, control tick when its time has come, transmit. Never blocks. */
void app_poll(void);

/* The single instance (for ports, tests and the bench). */
app_t *app_instance(void);

/* Run one control tick at now_us regardless of the schedule (bench, tests). */
void app_control_tick(app_t *app, uint64_t now_us);

/* Rebuild the controller's configuration if a parameter changed since it was built (the tick
 * does it first thing; the link before arming or homing, so a PARAM_SET in the same poll
 * counts). */
void app_refresh_configuration(app_t *app);

/* Services the link invokes. */
void app_estop(app_t *app);                 /* outputs to 0 on the hal at once             */
void app_write_outputs(app_t *app);         /* the controller's duties and enable to the hal now
                                               (after a disarm: off before its ACK leaves) */
bool app_save_params(app_t *app);           /* false: saving failed (fault raised)        */
bool app_reload_params(app_t *app);
bool app_reset_params(app_t *app, bool keep_identity);
void app_request_reboot(app_t *app);
void app_test_hang(app_t *app);

/* The host assigned this controller a CAN node id: keep it as CAN_NODE_ID, saved to flash
 * unless the outputs are driven (a sector erase stalls a real MCU for milliseconds). */
void app_keep_can_node(app_t *app, uint8_t node);

#endif /* TDCR_CORE_APP_H */
