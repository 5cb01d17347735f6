/* Derives the controller's and actuators' run-time configuration from the parameter table. */
#ifndef TDCR_CORE_SETTINGS_H
#define TDCR_CORE_SETTINGS_H

#include "core/actuator.h"
#include "core/controller.h"

/* Fill settings and configs[MAX_ACTUATORS] from the current parameters. settings->config_valid
 * is false (and a STATUSTEXT names the problem, when announce is set) if they are inconsistent. */
void settings_from_params(controller_settings_t *settings, actuator_config_t configs[],
                          bool announce);

#endif /* TDCR_CORE_SETTINGS_H */
