/* Derives the controller's and actuators' run-time configuration from the parameter table, and
 * the cross-parameter rules that single-parameter ranges cannot express. */
#ifndef TDCR_CORE_SETTINGS_H
#define TDCR_CORE_SETTINGS_H

#include <stdbool.h>
#include <stddef.h>

#include "core/actuator.h"
#include "core/controller.h"
#include "core/params.h"

/* Room for a rule's name in a STATUSTEXT (50 characters in all). */
#define SETTINGS_WHY_LEN 40

/* Fill settings and configs[MAX_ACTUATORS] from the current parameters. settings->config_valid
 * is false if they break a rule (settings_consistent); announce posts the rule as a STATUSTEXT. */
void settings_from_params(controller_settings_t *settings, actuator_config_t configs[],
                          bool announce);

/* Whether the current parameters keep every rule; when not, why[] names the first one broken
 * (e.g. "ACT2_HOME outside the stroke"). */
bool settings_consistent(char why[SETTINGS_WHY_LEN]);

/*
 * Whether PARAM_SET id = value keeps the rules that involve id (stroke order, the stall and
 * direction duties against HOME_DUTY and PID_OUT_MAX, SPEED_MAX against SPEED_RATED, the
 * segments' indices below the unassigned marker); when not, why[] names the rule. Rules that
 * tie several parameters which must change together (a home length inside the stroke: its
 * cable offset and home both move when a robot file changes) are not refused one write at a
 * time; they make the configuration inconsistent until fixed (arming and homing refused).
 */
bool settings_change_allowed(param_id_t id, float value, char why[SETTINGS_WHY_LEN]);

#endif /* TDCR_CORE_SETTINGS_H */
