/* Every generated LCM type round-trips: encode, decode, and all fields equal (the
 * decoded message re-encodes to the same bytes, and spot fields compare equal). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdlib.h>

#include "lcm_fill.h"
#include "harness/test_main.h"

#define ROUND_TRIP(T, FILL, CHECK)                                                  \
    static void test_##T(void **state)                                              \
    {                                                                               \
        (void)state;                                                                \
        for (int rep = 0; rep < 50; rep++) {                                        \
            duet_##T a, b;                                                          \
            memset(&a, 0, sizeof a);                                                \
            FILL(&a);                                                               \
            int n = duet_##T##_encoded_size(&a);                                    \
            assert_true(n > 0);                                                     \
            uint8_t *buf = malloc((size_t)n), *buf2 = malloc((size_t)n);            \
            assert_int_equal(duet_##T##_encode(buf, 0, n, &a), n);                  \
            assert_int_equal(duet_##T##_decode(buf, 0, n, &b), n);                  \
            assert_int_equal(duet_##T##_encoded_size(&b), n);                       \
            assert_int_equal(duet_##T##_encode(buf2, 0, n, &b), n);                 \
            assert_memory_equal(buf, buf2, (size_t)n);                              \
            CHECK;                                                                  \
            /* A truncated buffer is rejected, never read past. */                  \
            assert_true(duet_##T##_decode(buf, 0, n - 1, &b) < 0 ||                 \
                        (duet_##T##_decode_cleanup(&b), 0));                        \
            free(buf); free(buf2);                                                  \
        }                                                                           \
    }

static void fill_arm_plan0(duet_arm_plan_t *m) { fill_arm_plan(m, 0); }

ROUND_TRIP(heartbeat_t, fill_heartbeat,
           { assert_string_equal(a.process, b.process); assert_int_equal(a.pid, b.pid);
             duet_heartbeat_t_decode_cleanup(&b); })
ROUND_TRIP(arm_state_t, fill_arm_state,
           { assert_memory_equal(a.q, b.q, sizeof a.q); assert_string_equal(a.fault_text, b.fault_text);
             duet_arm_state_t_decode_cleanup(&b); })
ROUND_TRIP(twist_cmd_t, fill_twist,
           { assert_memory_equal(a.linear, b.linear, sizeof a.linear); assert_true(a.seq == b.seq); })
ROUND_TRIP(gripper_cmd_t, fill_gripper, { assert_true(a.position == b.position); })
ROUND_TRIP(arm_action_t, fill_action, { assert_int_equal(a.action, b.action); })
ROUND_TRIP(operator_cmd_t, fill_operator,
           { assert_string_equal(a.sender, b.sender); assert_true(a.seq == b.seq && a.speed == b.speed);
             duet_operator_cmd_t_decode_cleanup(&b); })
ROUND_TRIP(image_t, fill_image,
           { assert_int_equal(a.color_size, b.color_size);
             assert_memory_equal(a.depth, b.depth, (size_t)a.depth_size); duet_image_t_decode_cleanup(&b); })
ROUND_TRIP(detection_t, fill_detection, { assert_true(a.yaw == b.yaw && a.score == b.score); })
ROUND_TRIP(detection_list_t, fill_detection_list,
           { assert_int_equal(a.num, b.num);
             for (int i = 0; i < a.num; i++) assert_true(a.detections[i].size == b.detections[i].size);
             duet_detection_list_t_decode_cleanup(&b); })
ROUND_TRIP(arm_plan_t, fill_arm_plan0,
           { assert_memory_equal(a.f_rep, b.f_rep, sizeof a.f_rep); duet_arm_plan_t_decode_cleanup(&b); })
ROUND_TRIP(planner_status_t, fill_planner_status,
           { assert_memory_equal(a.dist, b.dist, sizeof a.dist); assert_string_equal(a.operator_sender, b.operator_sender);
             duet_planner_status_t_decode_cleanup(&b); })
ROUND_TRIP(sim_object_t, fill_sim_object, { assert_true(a.xyz[2] == b.xyz[2]); })
ROUND_TRIP(sim_truth_t, fill_sim_truth,
           { assert_int_equal(a.num_objects, b.num_objects); duet_sim_truth_t_decode_cleanup(&b); })

#define TESTS(X)             \
    X(test_heartbeat_t)      \
    X(test_arm_state_t)      \
    X(test_twist_cmd_t)      \
    X(test_gripper_cmd_t)    \
    X(test_arm_action_t)     \
    X(test_image_t)          \
    X(test_operator_cmd_t)   \
    X(test_detection_t)      \
    X(test_detection_list_t) \
    X(test_arm_plan_t)       \
    X(test_planner_status_t) \
    X(test_sim_object_t)     \
    X(test_sim_truth_t)
DUET_TEST_MAIN(TESTS)
