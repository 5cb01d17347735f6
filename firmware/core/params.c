/* The parameter table: definitions, values, validation and lookup by name. */
#include "core/params.h"

#include <math.h>
#include <string.h>

/* MAVLink carries 16 characters: a longer name must not compile. */
#define X(id, type, flags, def, min, max) \
    _Static_assert(sizeof(#id) <= PARAM_NAME_LEN + 1, "parameter name too long: " #id);
PARAM_TABLE
#undef X

static const param_def_t defs[PARAM_COUNT] = {
#define X(id, type, flags, def, min, max) {#id, type, flags, def, min, max},
    PARAM_TABLE
#undef X
};

static float values[PARAM_COUNT];
static uint32_t generation;

void params_reset_defaults(bool keep_identity)
{
    for (int i = 0; i < PARAM_COUNT; i++) {
        if (!(keep_identity && (defs[i].flags & PARAM_FLAG_IDENTITY))) {
            values[i] = defs[i].def;
        }
    }
    generation++;
}

const param_def_t *params_def(param_id_t id)
{
    return (unsigned)id < PARAM_COUNT ? &defs[id] : NULL;
}

float params_get(param_id_t id)
{
    return (unsigned)id < PARAM_COUNT ? values[id] : 0.0f;
}

int32_t params_get_int(param_id_t id)
{
    return (int32_t)params_get(id);
}

/* Rules a min/max cannot express. */
static bool rule_allows(param_id_t id, float value)
{
    switch (id) {
    case P_ACT_COUNT:
        return value == 3.0f || value == 6.0f;   /* one or two whole segments */
    case P_CTRL_INDEX:
        /* Component id = MAV_COMP_ID_USER1 (25) + index must stay <= 98; 99 is what an
         * unassigned controller uses. */
        return value <= 73.0f || value == (float)PARAM_UNASSIGNED;
    default:
        return true;
    }
}

bool params_value_valid(param_id_t id, float value)
{
    const param_def_t *def = params_def(id);
    if (def == NULL || !isfinite(value) || value < def->min || value > def->max) {
        return false;
    }
    if (def->type != PARAM_FLOAT && value != floorf(value)) {
        return false;
    }
    return rule_allows(id, value);
}

param_set_result_t params_set(param_id_t id, float value, bool outputs_active)
{
    const param_def_t *def = params_def(id);
    if (def == NULL) {
        return PARAM_SET_UNKNOWN;
    }
    if (!params_value_valid(id, value)) {
        return PARAM_SET_OUT_OF_RANGE;
    }
    if (outputs_active && (def->flags & PARAM_FLAG_DISARMED)) {
        return PARAM_SET_DENIED;
    }
    if (values[id] != value) {
        values[id] = value;
        generation++;
    }
    return PARAM_SET_OK;
}

int params_find(const char *name)
{
    char key[PARAM_NAME_LEN + 1] = {0};
    for (int i = 0; i < PARAM_NAME_LEN && name[i] != '\0'; i++) {
        key[i] = name[i];
    }
    for (int i = 0; i < PARAM_COUNT; i++) {
        if (strcmp(defs[i].name, key) == 0) {
            return i;
        }
    }
    return -1;
}

uint32_t params_generation(void)
{
    return generation;
}
