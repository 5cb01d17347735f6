/* Unity suite for the stm32f4 port's hardware-free logic: IWDG timing, reset causes, snprintf,
 * CAN bit timing. */
#include <float.h>
#include <math.h>
#include <stdio.h>
#include <string.h>
#include <unity.h>

/* The native env does not build the stm32f4 port (it needs the ARM toolchain), so the port's
 * pure files are compiled into this test directly. format.c keeps the C library's names here:
 * it is compared against them. */
#define PORT_FORMAT_KEEP_LIBC_NAMES
#include "ports/stm32f4/format.c"
#include "ports/stm32f4/watchdog_logic.c"
#include "ports/stm32f4/can_timing.c"

void setUp(void) {}
void tearDown(void) {}

static uint32_t timeout_at(const iwdg_plan_t *p, uint32_t reload, uint32_t lsi_hz)
{
    return (uint32_t)((uint64_t)(reload + 1u) * (4u << p->prescaler_code) * 1000000u / lsi_hz);
}

static void test_watchdog_plan_of_the_firmware_timeout(void)
{
    iwdg_plan_t p;
    TEST_ASSERT_TRUE(iwdg_plan(50000, &p));
    TEST_ASSERT_TRUE(p.shortest_us >= 50000);             /* never resets a healthy loop   */
    TEST_ASSERT_TRUE(timeout_at(&p, p.reload - 1u, IWDG_LSI_MAX_HZ) < 50000); /* tightest reload */
    TEST_ASSERT_EQUAL_UINT(0, p.prescaler_code);           /* /4: 85 us steps, 4096 of them */
    TEST_ASSERT_UINT_WITHIN(1000, 50000u * 47u / 32u, p.typical_us);
    TEST_ASSERT_UINT_WITHIN(1000, 50000u * 47u / 17u, p.longest_us);
    TEST_ASSERT_TRUE(p.shortest_us <= p.typical_us && p.typical_us <= p.longest_us);
}

static void test_watchdog_plan_is_minimal_and_fits_for_every_timeout(void)
{
    for (uint32_t t = 10; t <= 22000000u; t = t + t / 7u + 1u) {
        iwdg_plan_t p;
        TEST_ASSERT_TRUE_MESSAGE(iwdg_plan(t, &p), "a timeout below 22 s must be reachable");
        TEST_ASSERT_TRUE(p.reload <= IWDG_RELOAD_MAX && p.prescaler_code <= IWDG_PRESCALER_CODE_MAX);
        TEST_ASSERT_TRUE(p.shortest_us >= t);
        if (p.reload > 0) {
            TEST_ASSERT_TRUE(timeout_at(&p, p.reload - 1u, IWDG_LSI_MAX_HZ) < t);
        }
        if (p.prescaler_code > 0) {  /* the finer prescaler could not reach t */
            uint64_t finest_max_us = (uint64_t)(IWDG_RELOAD_MAX + 1u) * (4u << (p.prescaler_code - 1u)) *
                                     1000000u / IWDG_LSI_MAX_HZ;
            TEST_ASSERT_TRUE(finest_max_us < t);
        }
    }
}

static void test_watchdog_plan_refuses_what_the_iwdg_cannot_do(void)
{
    iwdg_plan_t p;
    TEST_ASSERT_FALSE(iwdg_plan(23000000u, &p));   /* 4096 * 256 / 47 kHz = 22.3 s at most */
    TEST_ASSERT_TRUE(iwdg_plan(0, &p));
    TEST_ASSERT_EQUAL_UINT(0, p.reload);
}

static void test_reset_cause_from_the_flags_each_reset_leaves(void)
{
    TEST_ASSERT_EQUAL(HAL_RESET_POWER_ON,
                      reset_cause_from_rcc_csr(RCC_CSR_PORRSTF | RCC_CSR_PINRSTF | RCC_CSR_BORRSTF));
    TEST_ASSERT_EQUAL(HAL_RESET_POWER_ON, reset_cause_from_rcc_csr(RCC_CSR_BORRSTF | RCC_CSR_PINRSTF));
    TEST_ASSERT_EQUAL(HAL_RESET_HW_WATCHDOG, reset_cause_from_rcc_csr(RCC_CSR_IWDGRSTF | RCC_CSR_PINRSTF));
    TEST_ASSERT_EQUAL(HAL_RESET_HW_WATCHDOG, reset_cause_from_rcc_csr(RCC_CSR_WWDGRSTF | RCC_CSR_PINRSTF));
    TEST_ASSERT_EQUAL(HAL_RESET_SOFTWARE, reset_cause_from_rcc_csr(RCC_CSR_SFTRSTF | RCC_CSR_PINRSTF));
    TEST_ASSERT_EQUAL(HAL_RESET_PIN, reset_cause_from_rcc_csr(RCC_CSR_PINRSTF));
    TEST_ASSERT_EQUAL(HAL_RESET_UNKNOWN, reset_cause_from_rcc_csr(0));
    TEST_ASSERT_EQUAL(HAL_RESET_UNKNOWN, reset_cause_from_rcc_csr(RCC_CSR_LPWRRSTF | RCC_CSR_PINRSTF));
    /* Flags not cleared since power-on: the watchdog reset is the later event. */
    TEST_ASSERT_EQUAL(HAL_RESET_HW_WATCHDOG,
                      reset_cause_from_rcc_csr(RCC_CSR_IWDGRSTF | RCC_CSR_PORRSTF | RCC_CSR_PINRSTF));
}

/* Truncation is what some cases test; the C library must do it too, without a warning. */
#pragma GCC diagnostic ignored "-Wformat-truncation"

/* Format with both implementations and compare text and return value. */
#define SAME_AS_LIBC(size, ...)                                                   \
    do {                                                                          \
        char ours[96], libc[96];                                                  \
        memset(ours, '#', sizeof ours);                                           \
        memset(libc, '#', sizeof libc);                                           \
        int n_ours = port_snprintf(ours, (size), __VA_ARGS__);                    \
        int n_libc = snprintf(libc, (size), __VA_ARGS__);                         \
        TEST_ASSERT_EQUAL_STRING_MESSAGE(libc, ours, #__VA_ARGS__);               \
        TEST_ASSERT_EQUAL_INT_MESSAGE(n_libc, n_ours, #__VA_ARGS__);              \
    } while (0)

static void test_snprintf_integers_and_strings_match_the_c_library(void)
{
    SAME_AS_LIBC(96, "ACT%u seg %u", 3u, 0u);
    SAME_AS_LIBC(96, "no setpoint for %lu ms: holding", 250ul);
    SAME_AS_LIBC(96, "seg %d setpoint rejected: %s", -1, "NaN length");
    SAME_AS_LIBC(96, "no parameter %.16s", "A_NAME_LONGER_THAN_SIXTEEN");
    SAME_AS_LIBC(96, "%s%s%s", "a", "", "c");
    SAME_AS_LIBC(96, "[%5d|%-5d|%05d|%+d|% d]", 42, 42, -42, 7, 7);
    SAME_AS_LIBC(96, "[%x|%X|%08x|%o|%c|%%]", 0xBEEFu, 0xBEEFu, 0x1Fu, 8u, 'z');
    SAME_AS_LIBC(96, "[%lld|%llu|%zu|%hhu|%hd]", -9000000000ll, 18000000000ull, (size_t)12, 300, 70000);
    SAME_AS_LIBC(96, "[%.3d|%.0d|%*d|%-*s|%.*s]", 5, 0, 4, 9, 3, "ab", 2, "xyz");
    SAME_AS_LIBC(96, "[%d|%d]", INT32_MIN, INT32_MAX);
}

static void test_snprintf_truncates_and_reports_the_full_length(void)
{
    SAME_AS_LIBC(8, "params: %u stored values ignored", 12u);
    SAME_AS_LIBC(1, "%s", "anything");
    char untouched[4] = "abc";
    TEST_ASSERT_EQUAL_INT(5, port_snprintf(untouched, 0, "%d", 12345));
    TEST_ASSERT_EQUAL_STRING("abc", untouched);
}

static void test_snprintf_floats_match_the_c_library_to_float_precision(void)
{
    /* Values a float holds exactly or far from a rounding tie: float and double agree. */
    SAME_AS_LIBC(96, "%s: %g rejected (range %g..%g)", "KP", 2500.0, 0.0, 1000.0);
    SAME_AS_LIBC(96, "%g|%g|%g|%g|%g", 0.5, 1.5, -2.25, 150.0, 1e6);
    SAME_AS_LIBC(96, "%g|%g|%g|%g", 1234567.0, 0.0001, 0.00001, 1e-10);
    SAME_AS_LIBC(96, "%g|%g|%g", (double)5.7f, (double)0.14f, (double)3.14159265f);
    SAME_AS_LIBC(96, "%g|%g|%g", 999999.0, 9999995.0, (double)FLT_MAX);
    SAME_AS_LIBC(96, "%.3g|%.1g|%.0g|%10g|%-10g|", 3.14159, 0.25, 7.0, 1.5, 1.5);
    SAME_AS_LIBC(96, "%f|%.2f|%.0f|%8.3f|%f", 0.5, 1.005f * 1.0, 2.5, -3.25, 123456.75);
    SAME_AS_LIBC(96, "%e|%.2e|%E", 1234.5, 0.000125, 1e20);
    SAME_AS_LIBC(96, "%g|%g|%f|%g", (double)NAN, (double)INFINITY, -(double)INFINITY, -0.0);
}

static void test_snprintf_copies_unknown_conversions_literally(void)
{
    char out[32];
    TEST_ASSERT_EQUAL_INT(6, port_snprintf(out, sizeof out, "a %q b", 1));
    TEST_ASSERT_EQUAL_STRING("a %q b", out);
    TEST_ASSERT_EQUAL_INT(3, port_snprintf(out, sizeof out, "50%"));
    TEST_ASSERT_EQUAL_STRING("50%", out);
}

static void test_can_timing_from_the_40_mhz_hse_clock_tree(void)
{
    /* 1 Mbit/s from APB1 = 40 MHz (HSE 8 MHz -> 160 MHz / 4): 2 clocks per quantum, 20 quanta,
     * sample point 17/20 = 85 %, SJW 3 (docs/can.md works it out). */
    can_timing_t t;
    TEST_ASSERT_TRUE(can_timing_plan(40000000u, 1000000u, 875, 3, &t));
    TEST_ASSERT_EQUAL_UINT16(2, t.prescaler);
    TEST_ASSERT_EQUAL_UINT8(20, t.quanta);
    TEST_ASSERT_EQUAL_UINT8(16, t.tseg1);
    TEST_ASSERT_EQUAL_UINT8(3, t.tseg2);
    TEST_ASSERT_EQUAL_UINT8(3, t.sjw);
    TEST_ASSERT_EQUAL_UINT16(850, t.sample_permille);
    TEST_ASSERT_EQUAL_HEX32(0x022F0001u, can_timing_btr(&t));
    /* min(3 / (20 * 20), 3 / (2 * (13 * 20 - 3))) = min(0.75 %, 0.584 %) */
    TEST_ASSERT_EQUAL_UINT32(5836, t.tolerance_ppm);
}

static void test_can_timing_of_the_old_hsi_tree_had_a_third_of_a_percent(void)
{
    /* The timing the port used on the HSI (42 MHz, 14 quanta 1 + 11 + 2, SJW 1): 0.357 %,
     * less than the HSI's own 1 % at 25 C. */
    TEST_ASSERT_EQUAL_UINT32(3571, can_timing_tolerance_ppm(14, 2, 1));
    /* With SJW >= 3 from 42 MHz the best is 21 quanta, sample point 17/21 = 80.9 %. */
    can_timing_t t;
    TEST_ASSERT_TRUE(can_timing_plan(42000000u, 1000000u, 875, 3, &t));
    TEST_ASSERT_EQUAL_UINT8(21, t.quanta);
    TEST_ASSERT_EQUAL_UINT16(809, t.sample_permille);
    TEST_ASSERT_EQUAL_UINT8(4, t.sjw);
}

static void test_can_timing_refuses_rates_it_cannot_make_exactly(void)
{
    can_timing_t t;
    TEST_ASSERT_FALSE(can_timing_plan(40000000u, 3000000u, 875, 3, &t));   /* < 8 quanta */
    TEST_ASSERT_FALSE(can_timing_plan(16000000u, 1000000u, 875, 5, &t));   /* SJW <= 4 */
    TEST_ASSERT_FALSE(can_timing_plan(40000000u, 0u, 875, 3, &t));
    TEST_ASSERT_TRUE(can_timing_plan(16000000u, 500000u, 875, 1, &t));     /* 16 quanta */
    TEST_ASSERT_EQUAL_UINT16(875, t.sample_permille);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_watchdog_plan_of_the_firmware_timeout);
    RUN_TEST(test_watchdog_plan_is_minimal_and_fits_for_every_timeout);
    RUN_TEST(test_watchdog_plan_refuses_what_the_iwdg_cannot_do);
    RUN_TEST(test_reset_cause_from_the_flags_each_reset_leaves);
    RUN_TEST(test_snprintf_integers_and_strings_match_the_c_library);
    RUN_TEST(test_snprintf_truncates_and_reports_the_full_length);
    RUN_TEST(test_snprintf_floats_match_the_c_library_to_float_precision);
    RUN_TEST(test_snprintf_copies_unknown_conversions_literally);
    RUN_TEST(test_can_timing_from_the_40_mhz_hse_clock_tree);
    RUN_TEST(test_can_timing_of_the_old_hsi_tree_had_a_third_of_a_percent);
    RUN_TEST(test_can_timing_refuses_rates_it_cannot_make_exactly);
    return UNITY_END();
}
