/* Unity suite: firmware/core/can_transport.c against the golden vectors tests/vectors/can_frames.json.
 *
 * can_vectors.h is generated into build/ by tools/can_vectors.py; tests/host/test_can_vectors.py
 * generates it, builds this file with gcc and the Unity stand-in, and runs it. */
#include <string.h>
#include <unity.h>

#include "can_vectors.h"
#include "core/can_transport.h"

#define COUNT(a) (sizeof(a) / sizeof((a)[0]))

void setUp(void) {}
void tearDown(void) {}

static void assert_same_frame(const can_frame_t *expected, const can_frame_t *actual, const char *what)
{
    TEST_ASSERT_EQUAL_HEX32_MESSAGE(expected->id, actual->id, what);
    TEST_ASSERT_EQUAL_UINT8_MESSAGE(expected->dlc, actual->dlc, what);
    TEST_ASSERT_EQUAL_MEMORY_MESSAGE(expected->data, actual->data, expected->dlc, what);
}

static void test_fragmentation_matches_python(void)
{
    for (size_t c = 0; c < COUNT(vec_fragment_cases); c++) {
        const vec_fragment_case_t *v = &vec_fragment_cases[c];
        TEST_ASSERT_EQUAL_UINT_MESSAGE(v->n_frags, can_fragment_count(v->len, v->max_data), v->name);
        for (size_t i = 0; i < v->n_frags; i++) {
            can_frame_t frame;
            TEST_ASSERT_TRUE_MESSAGE(can_fragment(v->frame, v->len, i, v->source, v->destination,
                                                  v->max_data, &frame), v->name);
            assert_same_frame(&v->frags[i], &frame, v->name);
        }
    }
}

static void test_reassembly_of_python_fragments(void)
{
    static uint8_t out[CAN_MAVLINK_FRAME_MAX];
    static can_rx_t rx;
    for (size_t c = 0; c < COUNT(vec_fragment_cases); c++) {
        const vec_fragment_case_t *v = &vec_fragment_cases[c];
        can_rx_init(&rx, v->destination, 0);
        size_t got = 0;
        uint8_t source = 0xFF;
        for (size_t i = 0; i < v->n_frags; i++) {
            got = can_rx_feed(&rx, &v->frags[i], 0, out, &source);
        }
        TEST_ASSERT_EQUAL_UINT_MESSAGE(v->len, got, v->name);
        TEST_ASSERT_EQUAL_UINT8_MESSAGE(v->source, source, v->name);
        TEST_ASSERT_EQUAL_MEMORY_MESSAGE(v->frame, out, v->len, v->name);
    }
}

static void test_lossy_three_source_stream_gives_python_result(void)
{
    static uint8_t out[CAN_MAVLINK_FRAME_MAX];
    static can_rx_t rx;
    can_rx_init(&rx, CAN_NODE_HOST, 0);
    size_t delivered = 0;
    for (size_t i = 0; i < COUNT(vec_scenario_frames); i++) {
        uint8_t source = 0;
        size_t got = can_rx_feed(&rx, &vec_scenario_frames[i], 0, out, &source);
        if (got) {
            TEST_ASSERT_TRUE(delivered < COUNT(vec_scenario_delivered));
            const vec_delivery_t *want = &vec_scenario_delivered[delivered++];
            TEST_ASSERT_EQUAL_UINT8(want->source, source);
            TEST_ASSERT_EQUAL_size_t(want->len, got);
            TEST_ASSERT_EQUAL_MEMORY(want->frame, out, got);
        }
    }
    TEST_ASSERT_EQUAL_size_t(COUNT(vec_scenario_delivered), delivered);
    TEST_ASSERT_EQUAL_UINT32(VEC_SCENARIO_FRAMES_LOST, rx.stats.frames_lost);
    TEST_ASSERT_EQUAL_UINT32(VEC_SCENARIO_DUPLICATES, rx.stats.duplicates);
}

static void check_identity(const uint8_t uid[12], uint16_t tag, const can_frame_t announce[2],
                           const can_frame_t assign[2], uint8_t node)
{
    can_frame_t ours[2];
    TEST_ASSERT_EQUAL_HEX16(tag, can_uid_tag(uid));
    can_service_announce(uid, CAN_NODE_UNASSIGNED, ours);
    assert_same_frame(&announce[0], &ours[0], "announce lo");
    assert_same_frame(&announce[1], &ours[1], "announce hi");
    can_assign_rx_t state = {0};
    uint8_t new_node = 0;
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_NONE,
                      can_service_receive(&state, &assign[0], uid, CAN_NODE_UNASSIGNED, &new_node));
    TEST_ASSERT_EQUAL(CAN_SERVICE_EVENT_ASSIGNED,
                      can_service_receive(&state, &assign[1], uid, CAN_NODE_UNASSIGNED, &new_node));
    TEST_ASSERT_EQUAL_UINT8(node, new_node);
}

static void test_identity_frames_match_python(void)
{
    TEST_ASSERT_EQUAL_INT(2, VEC_IDENTITY_COUNT);
    check_identity(vec_uid_0, VEC_UID_TAG_0, vec_announce_0, vec_assign_0, VEC_ASSIGN_NODE_0);
    check_identity(vec_uid_1, VEC_UID_TAG_1, vec_announce_1, vec_assign_1, VEC_ASSIGN_NODE_1);
}

static void test_priority_table_matches_python(void)
{
    for (size_t i = 0; i < COUNT(vec_priorities); i++) {
        TEST_ASSERT_EQUAL_UINT8(vec_priorities[i].priority,
                                can_priority_for_msgid(vec_priorities[i].msgid));
    }
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_fragmentation_matches_python);
    RUN_TEST(test_reassembly_of_python_fragments);
    RUN_TEST(test_lossy_three_source_stream_gives_python_result);
    RUN_TEST(test_identity_frames_match_python);
    RUN_TEST(test_priority_table_matches_python);
    return UNITY_END();
}
