/* Unity suite for core/params: table integrity, validation rules, lookup by name. */
#include <math.h>
#include <string.h>
#include <unity.h>

#include "core/params.h"

void setUp(void) { params_reset_defaults(false); }
void tearDown(void) {}

static void test_every_default_is_valid_and_names_fit_mavlink(void)
{
    for (int i = 0; i < PARAM_COUNT; i++) {
        const param_def_t *d = params_def((param_id_t)i);
        TEST_ASSERT_NOT_NULL(d);
        TEST_ASSERT_TRUE_MESSAGE(strlen(d->name) <= 16, d->name);
        TEST_ASSERT_TRUE_MESSAGE(d->min <= d->def && d->def <= d->max, d->name);
        TEST_ASSERT_TRUE_MESSAGE(params_value_valid((param_id_t)i, d->def), d->name);
        TEST_ASSERT_EQUAL_INT_MESSAGE(i, params_find(d->name), d->name);  /* names unique */
    }
}

static void test_defaults_match_the_design(void)
{
    TEST_ASSERT_EQUAL_INT(3, params_get_int(P_ACT_COUNT));
    TEST_ASSERT_EQUAL_FLOAT(0.0f, params_get(P_STROKE_MIN));
    TEST_ASSERT_EQUAL_FLOAT(150.0f, params_get(P_STROKE_MAX));
    TEST_ASSERT_EQUAL_FLOAT(5.7f, params_get(P_SPEED_MAX));
    TEST_ASSERT_EQUAL_INT(200, params_get_int(P_WDG_TIMEOUT_MS));
    TEST_ASSERT_EQUAL_INT(1000, params_get_int(P_LOOP_RATE_HZ));
    TEST_ASSERT_EQUAL_INT(PARAM_UNASSIGNED, params_get_int(P_CTRL_INDEX));
    TEST_ASSERT_EQUAL_INT(PARAM_UNASSIGNED, params_get_int(P_SEG_INDEX));
}

static void test_actuator_count_accepts_only_whole_segments(void)
{
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OK, params_set(P_ACT_COUNT, 6, false));
    TEST_ASSERT_EQUAL_INT(6, params_get_int(P_ACT_COUNT));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_ACT_COUNT, 4, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_ACT_COUNT, 5, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_ACT_COUNT, 7, false));
    TEST_ASSERT_EQUAL_INT(6, params_get_int(P_ACT_COUNT));   /* unchanged by rejections */
}

static void test_rejects_out_of_range_non_finite_and_fractional_integers(void)
{
    uint32_t gen = params_generation();
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_WDG_TIMEOUT_MS, 5, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_WDG_TIMEOUT_MS, 1e9f, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_WDG_TIMEOUT_MS, 250.5f, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_PID_KP, NAN, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_PID_KP, INFINITY, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_PID_KP, -1.0f, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_UNKNOWN, params_set((param_id_t)PARAM_COUNT, 1, false));
    TEST_ASSERT_EQUAL_INT(200, params_get_int(P_WDG_TIMEOUT_MS));
    TEST_ASSERT_EQUAL_UINT32(gen, params_generation());
}

static void test_controller_index_leaves_room_for_the_unassigned_component_id(void)
{
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OK, params_set(P_CTRL_INDEX, 73, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OUT_OF_RANGE, params_set(P_CTRL_INDEX, 74, false));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OK, params_set(P_CTRL_INDEX, PARAM_UNASSIGNED, false));
}

static void test_disarmed_only_parameters_are_denied_while_outputs_active(void)
{
    TEST_ASSERT_EQUAL_INT(PARAM_SET_DENIED, params_set(P_ENC_CPM, 40.0f, true));
    TEST_ASSERT_EQUAL_FLOAT(20.0f, params_get(P_ENC_CPM));
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OK, params_set(P_PID_KP, 0.8f, true));   /* live tuning */
    TEST_ASSERT_EQUAL_INT(PARAM_SET_OK, params_set(P_ENC_CPM, 40.0f, false));
}

static void test_find_by_name_handles_16_chars_without_terminator(void)
{
    char raw[16];
    memcpy(raw, "WDG_TIMEOUT_MS\0\0", 16);
    TEST_ASSERT_EQUAL_INT(P_WDG_TIMEOUT_MS, params_find(raw));
    TEST_ASSERT_EQUAL_INT(P_ACT3_HOME, params_find("ACT3_HOME"));
    TEST_ASSERT_EQUAL_INT(-1, params_find("NO_SUCH_PARAM"));
    TEST_ASSERT_EQUAL_INT(-1, params_find(""));
    TEST_ASSERT_EQUAL_INT(-1, params_find("wdg_timeout_ms"));   /* names are case-sensitive */
}

static void test_per_actuator_indexing_reaches_the_right_entry(void)
{
    TEST_ASSERT_EQUAL_STRING("ACT5_HOME", params_def(param_act(4, P_ACT1_HOME))->name);
    TEST_ASSERT_EQUAL_STRING("ACT6_ENC_REV", params_def(param_act(5, P_ACT1_ENC_REV))->name);
    TEST_ASSERT_EQUAL_STRING("SEG2_ANG3", params_def(param_seg(1, P_SEG1_ANG3))->name);
}

static void test_reset_keeping_identity(void)
{
    params_set(P_SEG_INDEX, 2, false);
    params_set(P_PID_KP, 2.0f, false);
    params_reset_defaults(true);
    TEST_ASSERT_EQUAL_INT(2, params_get_int(P_SEG_INDEX));
    TEST_ASSERT_EQUAL_FLOAT(0.5f, params_get(P_PID_KP));
    params_reset_defaults(false);
    TEST_ASSERT_EQUAL_INT(PARAM_UNASSIGNED, params_get_int(P_SEG_INDEX));
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_every_default_is_valid_and_names_fit_mavlink);
    RUN_TEST(test_defaults_match_the_design);
    RUN_TEST(test_actuator_count_accepts_only_whole_segments);
    RUN_TEST(test_rejects_out_of_range_non_finite_and_fractional_integers);
    RUN_TEST(test_controller_index_leaves_room_for_the_unassigned_component_id);
    RUN_TEST(test_disarmed_only_parameters_are_denied_while_outputs_active);
    RUN_TEST(test_find_by_name_handles_16_chars_without_terminator);
    RUN_TEST(test_per_actuator_indexing_reaches_the_right_entry);
    RUN_TEST(test_reset_keeping_identity);
    return UNITY_END();
}
