/* Compile-time capacities of the core: fixed array sizes, nothing allocated at run time. */
#ifndef TDCR_CORE_CONFIG_H
#define TDCR_CORE_CONFIG_H

#include "hal/hal.h"

/* One board drives one segment (3 actuators) or two (6); the count in use is the ACT_COUNT
 * parameter, the arrays are sized for the larger case. */
#define MAX_ACTUATORS HAL_MAX_CHANNELS

/* A segment has 3 cables, each pulled by its own actuator; a board drives 1 or 2 segments. */
#define ACTUATORS_PER_SEGMENT 3
#define MAX_SEGMENTS (MAX_ACTUATORS / ACTUATORS_PER_SEGMENT)

#define CONTROL_RATE_DEFAULT_HZ 1000

#endif /* TDCR_CORE_CONFIG_H */
