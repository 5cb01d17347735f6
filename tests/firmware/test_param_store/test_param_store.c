/* Unity suite for core/param_store: round trip, blank, corrupt, power cut during save. */
#include <string.h>
#include <unity.h>

#include "core/crc32.h"
#include "core/param_store.h"
#include "core/params.h"
#include "ports/native/hal_native.h"

void setUp(void)
{
    fake_reset();
    params_reset_defaults(false);
}
void tearDown(void) {}

static void test_crc32_matches_the_standard_check_value(void)
{
    TEST_ASSERT_EQUAL_HEX32(0xCBF43926u, crc32_final(crc32_update(CRC32_INIT, "123456789", 9)));
}

static void test_blank_flash_boots_with_defaults_and_no_fault(void)
{
    params_set(P_PID_KP, 3.0f, false);
    param_store_report_t r = param_store_load();
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_BLANK, r.status);
    TEST_ASSERT_EQUAL_FLOAT(0.5f, params_get(P_PID_KP));
}

static void test_blank_qemu_style_zero_flash_is_blank_too(void)
{
    fake_flash_configure(2, 2048, 0x00);
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_BLANK, param_store_load().status);
    TEST_ASSERT_TRUE(param_store_save());
    params_set(P_PID_KP, 3.0f, false);
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_LOADED, param_store_load().status);
}

static void test_save_then_load_round_trips_every_value(void)
{
    params_set(P_ACT_COUNT, 6, false);
    params_set(P_SEG_INDEX, 1, false);
    params_set(P_ACT4_CABLE0, 123.25f, false);
    TEST_ASSERT_TRUE(param_store_save());
    params_reset_defaults(false);
    param_store_report_t r = param_store_load();
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_LOADED, r.status);
    TEST_ASSERT_EQUAL_INT(PARAM_COUNT, r.entries_applied);
    TEST_ASSERT_EQUAL_INT(0, r.entries_ignored);
    TEST_ASSERT_EQUAL_INT(6, params_get_int(P_ACT_COUNT));
    TEST_ASSERT_EQUAL_INT(1, params_get_int(P_SEG_INDEX));
    TEST_ASSERT_EQUAL_FLOAT(123.25f, params_get(P_ACT4_CABLE0));
}

static void test_saves_alternate_pages_and_newest_wins(void)
{
    params_set(P_PID_KP, 1.0f, false);
    TEST_ASSERT_TRUE(param_store_save());
    params_set(P_PID_KP, 2.0f, false);
    TEST_ASSERT_TRUE(param_store_save());
    param_store_report_t r = param_store_load();
    TEST_ASSERT_EQUAL_INT(1, r.slot);
    TEST_ASSERT_EQUAL_UINT32(2, r.sequence);
    TEST_ASSERT_EQUAL_FLOAT(2.0f, params_get(P_PID_KP));
    params_set(P_PID_KP, 3.0f, false);
    TEST_ASSERT_TRUE(param_store_save());          /* overwrites the older page 0 */
    r = param_store_load();
    TEST_ASSERT_EQUAL_INT(0, r.slot);
    TEST_ASSERT_EQUAL_FLOAT(3.0f, params_get(P_PID_KP));
}

static void test_power_cut_at_every_point_of_a_save_keeps_a_good_set(void)
{
    params_set(P_PID_KP, 1.0f, false);
    TEST_ASSERT_TRUE(param_store_save());
    uint32_t total = param_store_bytes_needed();
    for (size_t cut = 0; cut <= total; cut += 7) {
        fake_flash_set_program_budget(SIZE_MAX);
        /* Reboot into the old state: page 0 holds KP=1 (seq 1), page 1 whatever the last cut left. */
        params_reset_defaults(false);
        param_store_report_t before = param_store_load();
        TEST_ASSERT_EQUAL_INT(PARAM_STORE_LOADED, before.status);
        float expected_old = params_get(P_PID_KP);

        params_set(P_PID_KP, 9.0f, false);
        fake_flash_set_program_budget(cut);
        param_store_save();                         /* power dies after `cut` bytes */
        fake_flash_set_program_budget(SIZE_MAX);

        param_store_report_t after = param_store_load();
        TEST_ASSERT_EQUAL_INT(PARAM_STORE_LOADED, after.status);
        float kp = params_get(P_PID_KP);
        TEST_ASSERT_TRUE(kp == expected_old || (kp == 9.0f && cut >= total));
        /* Restore the one-good-copy start for the next cut point. */
        if (kp == 9.0f) {
            params_set(P_PID_KP, 1.0f, false);
            TEST_ASSERT_TRUE(param_store_save());
        }
    }
}

static void test_power_cut_before_the_header_then_recovers_on_next_save(void)
{
    TEST_ASSERT_TRUE(param_store_save());
    params_set(P_PID_KI, 0.9f, false);
    fake_flash_set_program_budget(param_store_bytes_needed() - 20);   /* payload, no header */
    param_store_save();
    fake_flash_set_program_budget(SIZE_MAX);
    param_store_report_t r = param_store_load();
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_LOADED, r.status);
    TEST_ASSERT_EQUAL_FLOAT(0.2f, params_get(P_PID_KI));
    params_set(P_PID_KI, 0.9f, false);
    TEST_ASSERT_TRUE(param_store_save());
    params_reset_defaults(false);
    param_store_load();
    TEST_ASSERT_EQUAL_FLOAT(0.9f, params_get(P_PID_KI));
}

static void test_a_flipped_bit_in_the_newest_copy_falls_back_to_the_older(void)
{
    params_set(P_PID_KP, 1.0f, false);
    TEST_ASSERT_TRUE(param_store_save());          /* page 0 */
    params_set(P_PID_KP, 2.0f, false);
    TEST_ASSERT_TRUE(param_store_save());          /* page 1 */
    fake_flash_page(1)[100] ^= 0x04;
    param_store_report_t r = param_store_load();
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_LOADED, r.status);
    TEST_ASSERT_EQUAL_INT(0, r.slot);
    TEST_ASSERT_TRUE(r.other_copy_bad);
    TEST_ASSERT_EQUAL_FLOAT(1.0f, params_get(P_PID_KP));
}

static void test_both_copies_corrupt_boots_with_defaults_and_says_corrupt(void)
{
    params_set(P_PID_KP, 1.0f, false);
    TEST_ASSERT_TRUE(param_store_save());
    TEST_ASSERT_TRUE(param_store_save());
    fake_flash_page(0)[30] ^= 0x01;
    fake_flash_page(1)[0] ^= 0x01;                 /* bad magic */
    param_store_report_t r = param_store_load();
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_CORRUPT, r.status);
    TEST_ASSERT_EQUAL_FLOAT(0.5f, params_get(P_PID_KP));
}

static void test_garbage_with_a_plausible_header_is_corrupt(void)
{
    uint8_t *p = fake_flash_page(0);
    for (int i = 0; i < 2048; i++) {
        p[i] = (uint8_t)(i * 37 + 11);
    }
    memcpy(p, "TDCP", 4);                          /* right magic, nonsense after it */
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_CORRUPT, param_store_load().status);
}

static void test_stored_values_now_out_of_range_are_ignored(void)
{
    TEST_ASSERT_TRUE(param_store_save());
    /* Rewrite entry WDG_TIMEOUT_MS with an invalid value and fix up the CRC: the store is
     * valid but one value is not acceptable to this firmware. */
    uint8_t *p = fake_flash_page(0);
    int idx = P_WDG_TIMEOUT_MS;
    float bad = 1.0f;   /* below the 20 ms minimum */
    memcpy(p + 20 + idx * 20 + 16, &bad, 4);
    uint32_t len;
    memcpy(&len, p + 8, 4);
    uint32_t crc = crc32_update(CRC32_INIT, p, 16);
    crc = crc32_final(crc32_update(crc, p + 20, len));
    memcpy(p + 16, &crc, 4);
    param_store_report_t r = param_store_load();
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_LOADED, r.status);
    TEST_ASSERT_EQUAL_INT(1, r.entries_ignored);
    TEST_ASSERT_EQUAL_INT(200, params_get_int(P_WDG_TIMEOUT_MS));
}

static void test_failed_flash_writes_report_failure_and_keep_old_copy(void)
{
    params_set(P_PID_KP, 1.0f, false);
    TEST_ASSERT_TRUE(param_store_save());
    params_set(P_PID_KP, 4.0f, false);
    fake_flash_fail_program(true);
    TEST_ASSERT_FALSE(param_store_save());
    fake_flash_fail_program(false);
    fake_flash_fail_erase(true);
    TEST_ASSERT_FALSE(param_store_save());
    fake_flash_fail_erase(false);
    param_store_load();
    TEST_ASSERT_EQUAL_FLOAT(1.0f, params_get(P_PID_KP));
}

static void test_too_small_flash_is_unavailable_not_a_crash(void)
{
    fake_flash_configure(1, 2048, 0xFF);
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_UNAVAILABLE, param_store_load().status);
    TEST_ASSERT_FALSE(param_store_save());
    fake_flash_configure(2, 256, 0xFF);
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_UNAVAILABLE, param_store_load().status);
}

static void test_erase_makes_the_next_boot_blank(void)
{
    TEST_ASSERT_TRUE(param_store_save());
    TEST_ASSERT_TRUE(param_store_erase());
    TEST_ASSERT_EQUAL_INT(PARAM_STORE_BLANK, param_store_load().status);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_crc32_matches_the_standard_check_value);
    RUN_TEST(test_blank_flash_boots_with_defaults_and_no_fault);
    RUN_TEST(test_blank_qemu_style_zero_flash_is_blank_too);
    RUN_TEST(test_save_then_load_round_trips_every_value);
    RUN_TEST(test_saves_alternate_pages_and_newest_wins);
    RUN_TEST(test_power_cut_at_every_point_of_a_save_keeps_a_good_set);
    RUN_TEST(test_power_cut_before_the_header_then_recovers_on_next_save);
    RUN_TEST(test_a_flipped_bit_in_the_newest_copy_falls_back_to_the_older);
    RUN_TEST(test_both_copies_corrupt_boots_with_defaults_and_says_corrupt);
    RUN_TEST(test_garbage_with_a_plausible_header_is_corrupt);
    RUN_TEST(test_stored_values_now_out_of_range_are_ignored);
    RUN_TEST(test_failed_flash_writes_report_failure_and_keep_old_copy);
    RUN_TEST(test_too_small_flash_is_unavailable_not_a_crash);
    RUN_TEST(test_erase_makes_the_next_boot_blank);
    return UNITY_END();
}
