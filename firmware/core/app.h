/* The firmware's main loop: boot, then receive -> dispatch -> configuration -> telemetry, with
 * the control tick in the board's timer interrupt (or run from here on a port without one).
 * A port's main() is app_init(options); for (;;) app_poll(); */
#ifndef TDCR_CORE_APP_H
#define TDCR_CORE_APP_H

#include <stdbool.h>
#include <stdint.h>

#include "core/node.h"
#include "core/version.h"

/* Boot: read the parameters (store, then overrides), bring up controller, link and the tick. */
void app_init(const app_options_t *options);

/* One pass of the main loop: whatever is due. Never blocks. */
void app_poll(void);

/* The single instance (for ports, tests and the bench). */
node_t *app_instance(void);

/* The port's timer interrupt, every control period: since_due_us is how long ago the timer
 * event that raised it happened (0 if the port cannot tell). */
void app_timer_interrupt(uint32_t since_due_us);

#endif /* TDCR_CORE_APP_H */
