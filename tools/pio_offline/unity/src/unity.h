/* Offline stand-in for ThrowTheSwitch Unity: the assertion API tdcr's tests use, same output. */
#ifndef TDCR_UNITY_STANDIN_H
#define TDCR_UNITY_STANDIN_H

/*
 * Used only when PlatformIO's registry (which serves the real Unity) cannot be reached.
 * Online, PlatformIO installs the real Unity and this folder is ignored, so tests must stick
 * to the public Unity API. Output matches Unity's: one "file:line:name:PASS|FAIL: msg|IGNORE"
 * line per test, then "N Tests M Failures K Ignored" and OK or FAIL, which is what
 * PlatformIO's test runner parses.
 */

#ifdef UNITY_INCLUDE_CONFIG_H
#include "unity_config.h"
#endif

#include <setjmp.h>
#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef void (*UnityTestFunction)(void);

void setUp(void);
void tearDown(void);

void UnityBegin(const char *filename);
int UnityEnd(void);
void UnityDefaultTestRun(UnityTestFunction func, const char *name, int line);

/* Assertion back ends; each records the failure and jumps out of the running test. */
void UnityFail(const char *message, int line);
void UnityIgnore(const char *message, int line);
void UnityAssertInt(int64_t expected, int64_t actual, const char *message, int line);
void UnityAssertUInt(uint64_t expected, uint64_t actual, int hex_digits, const char *message,
                     int line);
void UnityAssertIntWithin(uint64_t delta, int64_t expected, int64_t actual,
                          const char *message, int line);
void UnityAssertUIntWithin(uint64_t delta, uint64_t expected, uint64_t actual,
                           const char *message, int line);
/* compare: -1 actual must be < threshold, -2 <=, +1 >, +2 >= */
void UnityAssertIntCompare(int64_t threshold, int64_t actual, int compare, const char *message,
                           int line);
void UnityAssertUIntCompare(uint64_t threshold, uint64_t actual, int compare,
                            const char *message, int line);
void UnityAssertDoubleWithin(double delta, double expected, double actual, const char *message,
                             int line);
void UnityAssertDoubleEqual(double expected, double actual, double relative,
                            const char *message, int line);
void UnityAssertDoubleCompare(double threshold, double actual, int compare, const char *message,
                              int line);
void UnityAssertDoubleSpecial(double actual, int which, const char *message, int line);
void UnityAssertMemory(const void *expected, const void *actual, size_t len, size_t count,
                       const char *message, int line);
void UnityAssertString(const char *expected, const char *actual, const char *message, int line);
void UnityAssertIntArray(const void *expected, const void *actual, size_t count, int elem_size,
                         int is_signed, const char *message, int line);

extern jmp_buf UnityAbortFrame;

#define UNITY_BEGIN() UnityBegin(__FILE__)
#define UNITY_END() UnityEnd()
#define RUN_TEST(func) UnityDefaultTestRun(func, #func, __LINE__)
#define TEST_PROTECT() (setjmp(UnityAbortFrame) == 0)

#define TEST_PASS() ((void)0)
#define TEST_FAIL_MESSAGE(m) UnityFail((m), __LINE__)
#define TEST_FAIL() UnityFail(NULL, __LINE__)
#define TEST_IGNORE_MESSAGE(m) UnityIgnore((m), __LINE__)
#define TEST_IGNORE() UnityIgnore(NULL, __LINE__)
#define TEST_MESSAGE(m) ((void)(m))

/* A function, not `(m) ? (m) : ...`: a char array as the message would be a -Waddress error. */
static inline const char *UnityMessageOr(const char *message, const char *fallback)
{
    return message != NULL ? message : fallback;
}
#define TEST_ASSERT_MESSAGE(c, m) do { if (!(c)) UnityFail(UnityMessageOr((m), "Expression Evaluated To FALSE"), __LINE__); } while (0)
#define TEST_ASSERT(c) TEST_ASSERT_MESSAGE((c), "Expression Evaluated To FALSE")
#define TEST_ASSERT_TRUE_MESSAGE(c, m) TEST_ASSERT_MESSAGE((c), (m))
#define TEST_ASSERT_TRUE(c) do { if (!(c)) UnityFail("Expected TRUE Was FALSE", __LINE__); } while (0)
#define TEST_ASSERT_FALSE_MESSAGE(c, m) TEST_ASSERT_MESSAGE(!(c), (m))
#define TEST_ASSERT_FALSE(c) do { if (c) UnityFail("Expected FALSE Was TRUE", __LINE__); } while (0)
#define TEST_ASSERT_UNLESS(c) TEST_ASSERT_FALSE(c)
#define TEST_ASSERT_NULL(p) do { if ((p) != NULL) UnityFail("Expected NULL", __LINE__); } while (0)
#define TEST_ASSERT_NOT_NULL(p) do { if ((p) == NULL) UnityFail("Expected Non-NULL", __LINE__); } while (0)
#define TEST_ASSERT_NULL_MESSAGE(p, m) TEST_ASSERT_MESSAGE((p) == NULL, (m))
#define TEST_ASSERT_NOT_NULL_MESSAGE(p, m) TEST_ASSERT_MESSAGE((p) != NULL, (m))

#define TEST_ASSERT_EQUAL_INT_MESSAGE(e, a, m) UnityAssertInt((int64_t)(e), (int64_t)(a), (m), __LINE__)
#define TEST_ASSERT_EQUAL_INT(e, a) TEST_ASSERT_EQUAL_INT_MESSAGE((e), (a), NULL)
#define TEST_ASSERT_EQUAL(e, a) TEST_ASSERT_EQUAL_INT((e), (a))
#define TEST_ASSERT_EQUAL_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_INT_MESSAGE((e), (a), (m))
#define TEST_ASSERT_EQUAL_INT8(e, a) TEST_ASSERT_EQUAL_INT((int8_t)(e), (int8_t)(a))
#define TEST_ASSERT_EQUAL_INT16(e, a) TEST_ASSERT_EQUAL_INT((int16_t)(e), (int16_t)(a))
#define TEST_ASSERT_EQUAL_INT32(e, a) TEST_ASSERT_EQUAL_INT((int32_t)(e), (int32_t)(a))
#define TEST_ASSERT_EQUAL_INT64(e, a) TEST_ASSERT_EQUAL_INT((int64_t)(e), (int64_t)(a))
#define TEST_ASSERT_EQUAL_INT8_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_INT_MESSAGE((int8_t)(e), (int8_t)(a), (m))
#define TEST_ASSERT_EQUAL_INT16_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_INT_MESSAGE((int16_t)(e), (int16_t)(a), (m))
#define TEST_ASSERT_EQUAL_INT32_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_INT_MESSAGE((int32_t)(e), (int32_t)(a), (m))
#define TEST_ASSERT_EQUAL_INT64_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_INT_MESSAGE((int64_t)(e), (int64_t)(a), (m))

#define TEST_ASSERT_EQUAL_UINT_MESSAGE(e, a, m) UnityAssertUInt((uint64_t)(e), (uint64_t)(a), 0, (m), __LINE__)
#define TEST_ASSERT_EQUAL_UINT(e, a) TEST_ASSERT_EQUAL_UINT_MESSAGE((e), (a), NULL)
#define TEST_ASSERT_EQUAL_UINT8(e, a) TEST_ASSERT_EQUAL_UINT((uint8_t)(e), (uint8_t)(a))
#define TEST_ASSERT_EQUAL_UINT16(e, a) TEST_ASSERT_EQUAL_UINT((uint16_t)(e), (uint16_t)(a))
#define TEST_ASSERT_EQUAL_UINT32(e, a) TEST_ASSERT_EQUAL_UINT((uint32_t)(e), (uint32_t)(a))
#define TEST_ASSERT_EQUAL_UINT64(e, a) TEST_ASSERT_EQUAL_UINT((uint64_t)(e), (uint64_t)(a))
#define TEST_ASSERT_EQUAL_size_t(e, a) TEST_ASSERT_EQUAL_UINT((size_t)(e), (size_t)(a))
#define TEST_ASSERT_EQUAL_UINT8_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_UINT_MESSAGE((uint8_t)(e), (uint8_t)(a), (m))
#define TEST_ASSERT_EQUAL_UINT16_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_UINT_MESSAGE((uint16_t)(e), (uint16_t)(a), (m))
#define TEST_ASSERT_EQUAL_UINT32_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_UINT_MESSAGE((uint32_t)(e), (uint32_t)(a), (m))
#define TEST_ASSERT_EQUAL_UINT64_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_UINT_MESSAGE((uint64_t)(e), (uint64_t)(a), (m))
#define TEST_ASSERT_EQUAL_HEX8(e, a) UnityAssertUInt((uint8_t)(e), (uint8_t)(a), 2, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_HEX16(e, a) UnityAssertUInt((uint16_t)(e), (uint16_t)(a), 4, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_HEX32(e, a) UnityAssertUInt((uint32_t)(e), (uint32_t)(a), 8, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_HEX64(e, a) UnityAssertUInt((uint64_t)(e), (uint64_t)(a), 16, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_HEX(e, a) TEST_ASSERT_EQUAL_HEX32((e), (a))
#define TEST_ASSERT_EQUAL_HEX8_MESSAGE(e, a, m) UnityAssertUInt((uint8_t)(e), (uint8_t)(a), 2, (m), __LINE__)
#define TEST_ASSERT_EQUAL_HEX16_MESSAGE(e, a, m) UnityAssertUInt((uint16_t)(e), (uint16_t)(a), 4, (m), __LINE__)
#define TEST_ASSERT_EQUAL_HEX32_MESSAGE(e, a, m) UnityAssertUInt((uint32_t)(e), (uint32_t)(a), 8, (m), __LINE__)
#define TEST_ASSERT_EQUAL_HEX_MESSAGE(e, a, m) TEST_ASSERT_EQUAL_HEX32_MESSAGE((e), (a), (m))
#define TEST_ASSERT_BITS_HIGH(mask, a) UnityAssertUInt((uint32_t)(mask), (uint32_t)(a) & (uint32_t)(mask), 8, "Expected bits high", __LINE__)
#define TEST_ASSERT_BITS_LOW(mask, a) UnityAssertUInt(0u, (uint32_t)(a) & (uint32_t)(mask), 8, "Expected bits low", __LINE__)
#define TEST_ASSERT_BIT_HIGH(bit, a) TEST_ASSERT_BITS_HIGH(1u << (bit), (a))
#define TEST_ASSERT_BIT_LOW(bit, a) TEST_ASSERT_BITS_LOW(1u << (bit), (a))

#define TEST_ASSERT_INT_WITHIN_MESSAGE(d, e, a, m) UnityAssertIntWithin((uint64_t)(d), (int64_t)(e), (int64_t)(a), (m), __LINE__)
#define TEST_ASSERT_INT_WITHIN(d, e, a) TEST_ASSERT_INT_WITHIN_MESSAGE((d), (e), (a), NULL)
#define TEST_ASSERT_INT32_WITHIN(d, e, a) TEST_ASSERT_INT_WITHIN((d), (int32_t)(e), (int32_t)(a))
#define TEST_ASSERT_INT32_WITHIN_MESSAGE(d, e, a, m) TEST_ASSERT_INT_WITHIN_MESSAGE((d), (int32_t)(e), (int32_t)(a), (m))
#define TEST_ASSERT_UINT_WITHIN(d, e, a) UnityAssertUIntWithin((uint64_t)(d), (uint64_t)(e), (uint64_t)(a), NULL, __LINE__)
#define TEST_ASSERT_UINT32_WITHIN(d, e, a) TEST_ASSERT_UINT_WITHIN((d), (uint32_t)(e), (uint32_t)(a))
#define TEST_ASSERT_UINT64_WITHIN(d, e, a) TEST_ASSERT_UINT_WITHIN((d), (e), (a))
#define TEST_ASSERT_UINT_WITHIN_MESSAGE(d, e, a, m) UnityAssertUIntWithin((uint64_t)(d), (uint64_t)(e), (uint64_t)(a), (m), __LINE__)
#define TEST_ASSERT_UINT32_WITHIN_MESSAGE(d, e, a, m) TEST_ASSERT_UINT_WITHIN_MESSAGE((d), (uint32_t)(e), (uint32_t)(a), (m))

#define TEST_ASSERT_GREATER_THAN_MESSAGE(t, a, m) UnityAssertIntCompare((int64_t)(t), (int64_t)(a), 1, (m), __LINE__)
#define TEST_ASSERT_GREATER_THAN(t, a) TEST_ASSERT_GREATER_THAN_MESSAGE((t), (a), NULL)
#define TEST_ASSERT_GREATER_THAN_INT(t, a) TEST_ASSERT_GREATER_THAN((t), (a))
#define TEST_ASSERT_GREATER_THAN_INT32(t, a) TEST_ASSERT_GREATER_THAN((int32_t)(t), (int32_t)(a))
#define TEST_ASSERT_GREATER_OR_EQUAL_MESSAGE(t, a, m) UnityAssertIntCompare((int64_t)(t), (int64_t)(a), 2, (m), __LINE__)
#define TEST_ASSERT_GREATER_OR_EQUAL(t, a) TEST_ASSERT_GREATER_OR_EQUAL_MESSAGE((t), (a), NULL)
#define TEST_ASSERT_GREATER_OR_EQUAL_INT(t, a) TEST_ASSERT_GREATER_OR_EQUAL((t), (a))
#define TEST_ASSERT_GREATER_OR_EQUAL_INT32(t, a) TEST_ASSERT_GREATER_OR_EQUAL((int32_t)(t), (int32_t)(a))
#define TEST_ASSERT_LESS_THAN_MESSAGE(t, a, m) UnityAssertIntCompare((int64_t)(t), (int64_t)(a), -1, (m), __LINE__)
#define TEST_ASSERT_LESS_THAN(t, a) TEST_ASSERT_LESS_THAN_MESSAGE((t), (a), NULL)
#define TEST_ASSERT_LESS_THAN_INT(t, a) TEST_ASSERT_LESS_THAN((t), (a))
#define TEST_ASSERT_LESS_THAN_INT32(t, a) TEST_ASSERT_LESS_THAN((int32_t)(t), (int32_t)(a))
#define TEST_ASSERT_LESS_OR_EQUAL_MESSAGE(t, a, m) UnityAssertIntCompare((int64_t)(t), (int64_t)(a), -2, (m), __LINE__)
#define TEST_ASSERT_LESS_OR_EQUAL(t, a) TEST_ASSERT_LESS_OR_EQUAL_MESSAGE((t), (a), NULL)
#define TEST_ASSERT_LESS_OR_EQUAL_INT(t, a) TEST_ASSERT_LESS_OR_EQUAL((t), (a))
#define TEST_ASSERT_LESS_OR_EQUAL_INT32(t, a) TEST_ASSERT_LESS_OR_EQUAL((int32_t)(t), (int32_t)(a))
#define TEST_ASSERT_GREATER_THAN_UINT(t, a) UnityAssertUIntCompare((uint64_t)(t), (uint64_t)(a), 1, NULL, __LINE__)
#define TEST_ASSERT_GREATER_THAN_UINT32(t, a) TEST_ASSERT_GREATER_THAN_UINT((uint32_t)(t), (uint32_t)(a))
#define TEST_ASSERT_GREATER_OR_EQUAL_UINT(t, a) UnityAssertUIntCompare((uint64_t)(t), (uint64_t)(a), 2, NULL, __LINE__)
#define TEST_ASSERT_GREATER_OR_EQUAL_UINT32(t, a) TEST_ASSERT_GREATER_OR_EQUAL_UINT((uint32_t)(t), (uint32_t)(a))
#define TEST_ASSERT_LESS_THAN_UINT(t, a) UnityAssertUIntCompare((uint64_t)(t), (uint64_t)(a), -1, NULL, __LINE__)
#define TEST_ASSERT_LESS_THAN_UINT32(t, a) TEST_ASSERT_LESS_THAN_UINT((uint32_t)(t), (uint32_t)(a))
#define TEST_ASSERT_LESS_OR_EQUAL_UINT(t, a) UnityAssertUIntCompare((uint64_t)(t), (uint64_t)(a), -2, NULL, __LINE__)
#define TEST_ASSERT_LESS_OR_EQUAL_UINT32(t, a) TEST_ASSERT_LESS_OR_EQUAL_UINT((uint32_t)(t), (uint32_t)(a))

#define TEST_ASSERT_FLOAT_WITHIN_MESSAGE(d, e, a, m) UnityAssertDoubleWithin((double)(float)(d), (double)(float)(e), (double)(float)(a), (m), __LINE__)
#define TEST_ASSERT_FLOAT_WITHIN(d, e, a) TEST_ASSERT_FLOAT_WITHIN_MESSAGE((d), (e), (a), NULL)
#define TEST_ASSERT_EQUAL_FLOAT_MESSAGE(e, a, m) UnityAssertDoubleEqual((double)(float)(e), (double)(float)(a), 0.00001, (m), __LINE__)
#define TEST_ASSERT_EQUAL_FLOAT(e, a) TEST_ASSERT_EQUAL_FLOAT_MESSAGE((e), (a), NULL)
#define TEST_ASSERT_DOUBLE_WITHIN_MESSAGE(d, e, a, m) UnityAssertDoubleWithin((double)(d), (double)(e), (double)(a), (m), __LINE__)
#define TEST_ASSERT_DOUBLE_WITHIN(d, e, a) TEST_ASSERT_DOUBLE_WITHIN_MESSAGE((d), (e), (a), NULL)
#define TEST_ASSERT_EQUAL_DOUBLE_MESSAGE(e, a, m) UnityAssertDoubleEqual((double)(e), (double)(a), 1e-12, (m), __LINE__)
#define TEST_ASSERT_EQUAL_DOUBLE(e, a) TEST_ASSERT_EQUAL_DOUBLE_MESSAGE((e), (a), NULL)
#define TEST_ASSERT_GREATER_THAN_FLOAT(t, a) UnityAssertDoubleCompare((double)(t), (double)(a), 1, NULL, __LINE__)
#define TEST_ASSERT_LESS_THAN_FLOAT(t, a) UnityAssertDoubleCompare((double)(t), (double)(a), -1, NULL, __LINE__)
#define TEST_ASSERT_GREATER_OR_EQUAL_FLOAT(t, a) UnityAssertDoubleCompare((double)(t), (double)(a), 2, NULL, __LINE__)
#define TEST_ASSERT_LESS_OR_EQUAL_FLOAT(t, a) UnityAssertDoubleCompare((double)(t), (double)(a), -2, NULL, __LINE__)
#define TEST_ASSERT_GREATER_THAN_DOUBLE(t, a) TEST_ASSERT_GREATER_THAN_FLOAT((t), (a))
#define TEST_ASSERT_LESS_THAN_DOUBLE(t, a) TEST_ASSERT_LESS_THAN_FLOAT((t), (a))
#define TEST_ASSERT_FLOAT_IS_NAN(a) UnityAssertDoubleSpecial((double)(a), 0, NULL, __LINE__)
#define TEST_ASSERT_FLOAT_IS_NOT_NAN(a) UnityAssertDoubleSpecial((double)(a), 1, NULL, __LINE__)
#define TEST_ASSERT_FLOAT_IS_INF(a) UnityAssertDoubleSpecial((double)(a), 2, NULL, __LINE__)
#define TEST_ASSERT_FLOAT_IS_DETERMINATE(a) UnityAssertDoubleSpecial((double)(a), 3, NULL, __LINE__)
#define TEST_ASSERT_DOUBLE_IS_NAN(a) TEST_ASSERT_FLOAT_IS_NAN(a)
#define TEST_ASSERT_DOUBLE_IS_NOT_NAN(a) TEST_ASSERT_FLOAT_IS_NOT_NAN(a)

#define TEST_ASSERT_EQUAL_MEMORY_MESSAGE(e, a, len, m) UnityAssertMemory((e), (a), (size_t)(len), 1, (m), __LINE__)
#define TEST_ASSERT_EQUAL_MEMORY(e, a, len) TEST_ASSERT_EQUAL_MEMORY_MESSAGE((e), (a), (len), NULL)
#define TEST_ASSERT_EQUAL_MEMORY_ARRAY(e, a, len, n) UnityAssertMemory((e), (a), (size_t)(len), (size_t)(n), NULL, __LINE__)
#define TEST_ASSERT_EQUAL_STRING_MESSAGE(e, a, m) UnityAssertString((e), (a), (m), __LINE__)
#define TEST_ASSERT_EQUAL_STRING(e, a) TEST_ASSERT_EQUAL_STRING_MESSAGE((e), (a), NULL)
#define TEST_ASSERT_EQUAL_UINT8_ARRAY(e, a, n) UnityAssertIntArray((e), (a), (size_t)(n), 1, 0, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_HEX8_ARRAY(e, a, n) TEST_ASSERT_EQUAL_UINT8_ARRAY((e), (a), (n))
#define TEST_ASSERT_EQUAL_UINT16_ARRAY(e, a, n) UnityAssertIntArray((e), (a), (size_t)(n), 2, 0, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_UINT32_ARRAY(e, a, n) UnityAssertIntArray((e), (a), (size_t)(n), 4, 0, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_INT8_ARRAY(e, a, n) UnityAssertIntArray((e), (a), (size_t)(n), 1, 1, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_INT16_ARRAY(e, a, n) UnityAssertIntArray((e), (a), (size_t)(n), 2, 1, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_INT32_ARRAY(e, a, n) UnityAssertIntArray((e), (a), (size_t)(n), 4, 1, NULL, __LINE__)
#define TEST_ASSERT_EQUAL_INT_ARRAY(e, a, n) UnityAssertIntArray((e), (a), (size_t)(n), (int)sizeof(int), 1, NULL, __LINE__)

#ifdef __cplusplus
}
#endif

#endif /* TDCR_UNITY_STANDIN_H */
