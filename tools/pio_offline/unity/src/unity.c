/* Offline stand-in for ThrowTheSwitch Unity: test runner, assertions and Unity's output format. */
#include "unity.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <string.h>

/* Output goes through the hooks PlatformIO's generated unity_config.h names, as in Unity. */
#ifndef UNITY_OUTPUT_CHAR
#define UNITY_OUTPUT_CHAR(c) putchar(c)
#endif
#ifndef UNITY_OUTPUT_FLUSH
#define UNITY_OUTPUT_FLUSH() fflush(stdout)
#endif
#ifndef UNITY_OUTPUT_START
#define UNITY_OUTPUT_START() ((void)0)
#endif
#ifndef UNITY_OUTPUT_COMPLETE
#define UNITY_OUTPUT_COMPLETE() ((void)0)
#endif

jmp_buf UnityAbortFrame;

static struct {
    const char *file;
    const char *test_name;
    int test_line;
    unsigned tests;
    unsigned failures;
    unsigned ignored;
    int current_failed;
    int current_ignored;
} unity;

static void put_str(const char *s)
{
    while (*s) {
        UNITY_OUTPUT_CHAR((unsigned char)*s++);
    }
}

static void put_fmt(const char *fmt, ...) __attribute__((format(printf, 1, 2)));
static void put_fmt(const char *fmt, ...)
{
    char buf[256];
    va_list ap;
    va_start(ap, fmt);
    vsnprintf(buf, sizeof buf, fmt, ap);
    va_end(ap);
    put_str(buf);
}

void UnityBegin(const char *filename)
{
    memset(&unity, 0, sizeof unity);
    unity.file = filename;
    UNITY_OUTPUT_START();
}

int UnityEnd(void)
{
    put_str("\n-----------------------\n");
    put_fmt("%u Tests %u Failures %u Ignored \n", unity.tests, unity.failures, unity.ignored);
    put_str(unity.failures == 0 ? "OK\n" : "FAIL\n");
    UNITY_OUTPUT_FLUSH();
    UNITY_OUTPUT_COMPLETE();
    return (int)unity.failures;
}

void UnityDefaultTestRun(UnityTestFunction func, const char *name, int line)
{
    unity.test_name = name;
    unity.test_line = line;
    unity.current_failed = 0;
    unity.current_ignored = 0;
    unity.tests++;
    if (TEST_PROTECT()) {
        setUp();
        func();
    }
    /* tearDown runs even after a failed assertion, as in Unity. */
    if (TEST_PROTECT()) {
        tearDown();
    }
    if (unity.current_failed) {
        unity.failures++;
    } else if (unity.current_ignored) {
        unity.ignored++;
        put_fmt("%s:%d:%s:IGNORE\n", unity.file, line, name);
    } else {
        put_fmt("%s:%d:%s:PASS\n", unity.file, line, name);
    }
    UNITY_OUTPUT_FLUSH();
}

static void fail_with(int line, const char *detail, const char *message)
{
    if (!unity.current_failed) {
        put_fmt("%s:%d:%s:FAIL: %s", unity.file, line, unity.test_name,
                detail ? detail : "Assertion failed");
        if (message) {
            put_fmt(". %s", message);
        }
        put_str("\n");
    }
    unity.current_failed = 1;
    longjmp(UnityAbortFrame, 1);
}

void UnityFail(const char *message, int line)
{
    fail_with(line, message ? message : "Fail", NULL);
}

void UnityIgnore(const char *message, int line)
{
    (void)message;
    (void)line;
    unity.current_ignored = 1;
    longjmp(UnityAbortFrame, 1);
}

void UnityAssertInt(int64_t expected, int64_t actual, const char *message, int line)
{
    if (expected != actual) {
        char d[96];
        snprintf(d, sizeof d, "Expected %lld Was %lld", (long long)expected, (long long)actual);
        fail_with(line, d, message);
    }
}

void UnityAssertUInt(uint64_t expected, uint64_t actual, int hex_digits, const char *message,
                     int line)
{
    if (expected != actual) {
        char d[96];
        if (hex_digits > 0) {
            snprintf(d, sizeof d, "Expected 0x%0*llX Was 0x%0*llX", hex_digits,
                     (unsigned long long)expected, hex_digits, (unsigned long long)actual);
        } else {
            snprintf(d, sizeof d, "Expected %llu Was %llu", (unsigned long long)expected,
                     (unsigned long long)actual);
        }
        fail_with(line, d, message);
    }
}

void UnityAssertIntWithin(uint64_t delta, int64_t expected, int64_t actual, const char *message,
                          int line)
{
    uint64_t diff = actual > expected ? (uint64_t)actual - (uint64_t)expected
                                      : (uint64_t)expected - (uint64_t)actual;
    if (diff > delta) {
        char d[128];
        snprintf(d, sizeof d, "Values Not Within Delta %llu. Expected %lld Was %lld",
                 (unsigned long long)delta, (long long)expected, (long long)actual);
        fail_with(line, d, message);
    }
}

void UnityAssertUIntWithin(uint64_t delta, uint64_t expected, uint64_t actual,
                           const char *message, int line)
{
    uint64_t diff = actual > expected ? actual - expected : expected - actual;
    if (diff > delta) {
        char d[128];
        snprintf(d, sizeof d, "Values Not Within Delta %llu. Expected %llu Was %llu",
                 (unsigned long long)delta, (unsigned long long)expected,
                 (unsigned long long)actual);
        fail_with(line, d, message);
    }
}

static int compare_holds(int sign, int compare)
{
    /* sign: -1 actual < threshold, 0 equal, +1 actual > threshold */
    switch (compare) {
    case -1: return sign < 0;
    case -2: return sign <= 0;
    case 1: return sign > 0;
    default: return sign >= 0;
    }
}

static const char *compare_word(int compare)
{
    switch (compare) {
    case -1: return "less than";
    case -2: return "less than or equal to";
    case 1: return "greater than";
    default: return "greater than or equal to";
    }
}

void UnityAssertIntCompare(int64_t threshold, int64_t actual, int compare, const char *message,
                           int line)
{
    int sign = actual < threshold ? -1 : (actual > threshold ? 1 : 0);
    if (!compare_holds(sign, compare)) {
        char d[128];
        snprintf(d, sizeof d, "Expected %s %lld Was %lld", compare_word(compare),
                 (long long)threshold, (long long)actual);
        fail_with(line, d, message);
    }
}

void UnityAssertUIntCompare(uint64_t threshold, uint64_t actual, int compare,
                            const char *message, int line)
{
    int sign = actual < threshold ? -1 : (actual > threshold ? 1 : 0);
    if (!compare_holds(sign, compare)) {
        char d[128];
        snprintf(d, sizeof d, "Expected %s %llu Was %llu", compare_word(compare),
                 (unsigned long long)threshold, (unsigned long long)actual);
        fail_with(line, d, message);
    }
}

void UnityAssertDoubleWithin(double delta, double expected, double actual, const char *message,
                             int line)
{
    /* NaN never lies within any delta, as in Unity; equal infinities do. */
    int ok = (expected == actual) || (fabs(actual - expected) <= delta);
    if (!ok) {
        char d[160];
        snprintf(d, sizeof d, "Values Not Within Delta %.9g. Expected %.9g Was %.9g", delta,
                 expected, actual);
        fail_with(line, d, message);
    }
}

void UnityAssertDoubleEqual(double expected, double actual, double relative,
                            const char *message, int line)
{
    double delta = fabs(expected) * relative;
    if (delta == 0.0) {
        delta = relative;
    }
    UnityAssertDoubleWithin(delta, expected, actual, message, line);
}

void UnityAssertDoubleCompare(double threshold, double actual, int compare, const char *message,
                              int line)
{
    int sign = actual < threshold ? -1 : (actual > threshold ? 1 : 0);
    if (isnan(actual) || !compare_holds(sign, compare)) {
        char d[128];
        snprintf(d, sizeof d, "Expected %s %.9g Was %.9g", compare_word(compare), threshold,
                 actual);
        fail_with(line, d, message);
    }
}

void UnityAssertDoubleSpecial(double actual, int which, const char *message, int line)
{
    static const char *const names[] = {"NaN", "Not NaN", "Infinity", "Determinate"};
    int ok = 0;
    switch (which) {
    case 0: ok = isnan(actual); break;
    case 1: ok = !isnan(actual); break;
    case 2: ok = isinf(actual); break;
    default: ok = isfinite(actual); break;
    }
    if (!ok) {
        char d[96];
        snprintf(d, sizeof d, "Expected %s Was %.9g", names[which], actual);
        fail_with(line, d, message);
    }
}

void UnityAssertMemory(const void *expected, const void *actual, size_t len, size_t count,
                       const char *message, int line)
{
    const unsigned char *e = (const unsigned char *)expected;
    const unsigned char *a = (const unsigned char *)actual;
    if (e == NULL || a == NULL) {
        fail_with(line, "Expected Non-NULL pointers", message);
    }
    for (size_t i = 0; i < len * count; i++) {
        if (e[i] != a[i]) {
            char d[128];
            snprintf(d, sizeof d, "Memory Mismatch at byte %zu. Expected 0x%02X Was 0x%02X", i,
                     e[i], a[i]);
            fail_with(line, d, message);
        }
    }
}

void UnityAssertString(const char *expected, const char *actual, const char *message, int line)
{
    if (expected == NULL || actual == NULL ? expected != actual : strcmp(expected, actual) != 0) {
        char d[240];
        snprintf(d, sizeof d, "Expected '%.100s' Was '%.100s'", expected ? expected : "(null)",
                 actual ? actual : "(null)");
        fail_with(line, d, message);
    }
}

static int64_t read_elem(const unsigned char *p, int size, int is_signed)
{
    switch (size) {
    case 1: return is_signed ? (int64_t) * (const int8_t *)p : (int64_t) * (const uint8_t *)p;
    case 2: {
        int16_t s; uint16_t u;
        memcpy(&s, p, 2); memcpy(&u, p, 2);
        return is_signed ? (int64_t)s : (int64_t)u;
    }
    case 4: {
        int32_t s; uint32_t u;
        memcpy(&s, p, 4); memcpy(&u, p, 4);
        return is_signed ? (int64_t)s : (int64_t)u;
    }
    default: {
        int64_t s;
        memcpy(&s, p, 8);
        return s;
    }
    }
}

void UnityAssertIntArray(const void *expected, const void *actual, size_t count, int elem_size,
                         int is_signed, const char *message, int line)
{
    const unsigned char *e = (const unsigned char *)expected;
    const unsigned char *a = (const unsigned char *)actual;
    if (e == NULL || a == NULL) {
        fail_with(line, "Expected Non-NULL pointers", message);
    }
    for (size_t i = 0; i < count; i++) {
        int64_t ev = read_elem(e + i * (size_t)elem_size, elem_size, is_signed);
        int64_t av = read_elem(a + i * (size_t)elem_size, elem_size, is_signed);
        if (ev != av) {
            char d[128];
            snprintf(d, sizeof d, "Element %zu Expected %lld Was %lld", i, (long long)ev,
                     (long long)av);
            fail_with(line, d, message);
        }
    }
}
