/* One commander per controller: the host that armed it or started homing, until that ends. */
#include "core/commander.h"

void commander_reset(commander_t *c)
{
    *c = (commander_t){0};
}

bool commander_allows(commander_t *c, bool outputs_active, uint8_t system, uint8_t component)
{
    if (!outputs_active) {
        c->held = false;   /* disarmed, faulted, e-stopped or done homing: command is over */
    }
    return !c->held || (c->system == system && c->component == component);
}

void commander_take(commander_t *c, uint8_t system, uint8_t component)
{
    c->held = true;
    c->system = system;
    c->component = component;
}

void commander_release(commander_t *c)
{
    c->held = false;
}

bool commander_current(const commander_t *c, bool outputs_active, uint8_t *system,
                       uint8_t *component)
{
    bool held = c->held && outputs_active;
    *system = held ? c->system : 0u;
    *component = held ? c->component : 0u;
    return held;
}
