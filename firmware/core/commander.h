/* One commander per controller: which host (MAVLink system and component id) may drive it. */
#ifndef TDCR_CORE_COMMANDER_H
#define TDCR_CORE_COMMANDER_H

#include <stdbool.h>
#include <stdint.h>

/*
 * The host that arms the controller, or starts its homing, is its commander until the
 * controller leaves ARMED / HOMING (disarm, host watchdog, fault, e-stop, homing done): only
 * that host's commands, setpoints and parameter writes are taken meanwhile. E-stop and the
 * informational requests are open to everyone, as are all reads. A commander may release the
 * controller while leaving it armed (MAV_CMD_TDCR_RELEASE, what `tdcr arm` does before it
 * exits); the next host to arm it or send it a setpoint then becomes the commander ("claim").
 * Hosts are told apart by (system id, component id) only: docs/protocol.md says how the host
 * tool gives each of its processes its own component id.
 */
typedef struct {
    bool held;                /* someone commands (meaningful only while outputs are active) */
    uint8_t system, component;
} commander_t;

void commander_reset(commander_t *c);

/* Whether host (system, component) may drive now: nobody holds the controller (outputs off,
 * or released) or it is the commander. Forgets a commander whose controller left ARMED /
 * HOMING (outputs_active false). */
bool commander_allows(commander_t *c, bool outputs_active, uint8_t system, uint8_t component);

/* host becomes the commander (it armed the controller, started homing or claimed it). */
void commander_take(commander_t *c, uint8_t system, uint8_t component);

/* Nobody commands any more (the controller may stay armed). */
void commander_release(commander_t *c);

/* The commander now, or false (and *system = *component = 0) when none. */
bool commander_current(const commander_t *c, bool outputs_active, uint8_t *system,
                       uint8_t *component);

#endif /* TDCR_CORE_COMMANDER_H */
