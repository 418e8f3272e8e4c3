/* kortex_convert: rad/s -> deg/s, norm clamping with direction kept, rejection of
 * non-finite input, gripper clamping, and feedback -> SI with joint wrapping to
 * (-pi, pi] (the wire reports [0, 360) deg). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "core/math3d.h"
#include "kortex/kortex_convert.h"
#include "harness/test_main.h"

static void test_twist(void **state)
{
    static const struct {
        double l[3], w[3], max_l, max_w;
        int rc;
        double out_l[3], out_w_deg[3];
    } cases[] = {
        { { 0.1, 0, -0.05 }, { 0, 0, 0.5 }, 0.3, 0.85, KORTEX_CONV_OK,
          { 0.1, 0, -0.05 }, { 0, 0, 0.5 * 180 / M3D_PI } },
        { { 0.6, 0.8, 0 }, { 0, 0, 0 }, 0.3, 0.85, KORTEX_CONV_CLAMPED, { 0.18, 0.24, 0 }, { 0, 0, 0 } },
        { { 0, 0, 0 }, { 1.7, 0, 0 }, 0.3, 0.85, KORTEX_CONV_CLAMPED, { 0, 0, 0 }, { 0.85 * 180 / M3D_PI, 0, 0 } },
        { { 0.1, 0, 0 }, { 0, 0, 0 }, 0.0, 0.85, KORTEX_CONV_CLAMPED, { 0, 0, 0 }, { 0, 0, 0 } },
        { { NAN, 0, 0 }, { 0, 0, 0 }, 0.3, 0.85, KORTEX_CONV_REJECTED, { 0, 0, 0 }, { 0, 0, 0 } },
        { { 0, 0, 0 }, { 0, INFINITY, 0 }, 0.3, 0.85, KORTEX_CONV_REJECTED, { 0, 0, 0 }, { 0, 0, 0 } },
        { { 0, 0, 0 }, { 0, 0, 0 }, NAN, 0.85, KORTEX_CONV_REJECTED, { 0, 0, 0 }, { 0, 0, 0 } },
    };
    size_t i;
    int k;
    (void)state;
    for (i = 0; i < sizeof cases / sizeof cases[0]; i++) {
        kortex_twist_command_t t;
        int rc = kortex_twist_from_si(cases[i].l, cases[i].w, cases[i].max_l, cases[i].max_w, &t);
        assert_int_equal(rc, cases[i].rc);
        assert_int_equal(t.reference_frame, KORTEX_REF_FRAME_BASE);
        for (k = 0; k < 3; k++) {
            assert_true(fabs(t.linear[k] - cases[i].out_l[k]) < 1e-6);
            assert_true(fabs(t.angular[k] - cases[i].out_w_deg[k]) < 1e-4);
        }
    }
}

static void test_gripper(void **state)
{
    kortex_gripper_command_t g;
    (void)state;
    assert_int_equal(kortex_gripper_from_si(0.25, &g), KORTEX_CONV_OK);
    assert_int_equal(g.mode, KORTEX_GRIPPER_POSITION);
    assert_int_equal(g.gripper.n, 1);
    assert_int_equal(g.gripper.finger[0].finger_identifier, 1);
    assert_true(fabs(g.gripper.finger[0].value - 0.25) < 1e-7);
    assert_int_equal(kortex_gripper_from_si(1.5, &g), KORTEX_CONV_CLAMPED);
    assert_true(g.gripper.finger[0].value == 1.0f);
    assert_int_equal(kortex_gripper_from_si(-0.1, &g), KORTEX_CONV_CLAMPED);
    assert_true(g.gripper.finger[0].value == 0.0f);
    assert_int_equal(kortex_gripper_from_si(NAN, &g), KORTEX_CONV_REJECTED);
}

static void test_feedback(void **state)
{
    /* wire deg -> expected rad in (-pi, pi] */
    static const double pos[8][2] = {
        { 0.0, 0.0 }, { 90.0, M3D_PI / 2 }, { 180.0, M3D_PI }, { 180.5, -179.5 * M3D_PI / 180 },
        { 359.9, -0.1 * M3D_PI / 180 }, { 270.0, -M3D_PI / 2 }, { 360.0, 0.0 }, { -90.0, -M3D_PI / 2 },
    };
    kortex_feedback_t fb;
    kortex_state_si_t s;
    int i;
    (void)state;
    memset(&fb, 0, sizeof fb);
    fb.n_actuators = 8;
    for (i = 0; i < 8; i++) {
        fb.actuator[i].position = (float)pos[i][0];
        fb.actuator[i].velocity = 90.f;
    }
    fb.base.tool_pose[0] = 0.4f;
    fb.base.tool_pose[3] = 270.f;
    fb.base.tool_twist[5] = 180.f;
    fb.has_gripper = 1;
    fb.gripper_position = 42.f;
    fb.base.active_state = KORTEX_ARMSTATE_SERVOING_READY;
    kortex_feedback_to_si(&fb, &s);
    assert_int_equal(s.n_joints, 8);
    assert_true(s.finite);
    for (i = 0; i < 8; i++) {
        assert_true(s.q[i] > -M3D_PI && s.q[i] <= M3D_PI);
        assert_true(fabs(s.q[i] - pos[i][1]) < 1e-5);
        assert_true(fabs(s.qd[i] - M3D_PI / 2) < 1e-9);
    }
    assert_true(fabs(s.tool_xyz[0] - 0.4) < 1e-6);
    assert_true(fabs(s.tool_euler[0] + M3D_PI / 2) < 1e-6);
    assert_true(fabs(s.tool_twist[5] - M3D_PI) < 1e-6);
    assert_true(fabs(s.gripper - 0.42) < 1e-6);
    assert_false(s.faulted);

    fb.actuator[3].fault_bank_a = 4;
    kortex_feedback_to_si(&fb, &s);
    assert_true(s.faulted);
    assert_int_equal(s.fault_bank_a, 4);
    fb.actuator[3].fault_bank_a = 0;
    fb.base.active_state = KORTEX_ARMSTATE_IN_FAULT;
    kortex_feedback_to_si(&fb, &s);
    assert_true(s.faulted);

    fb.actuator[0].position = NAN;
    kortex_feedback_to_si(&fb, &s);
    assert_false(s.finite);
    assert_true(s.q[0] == 0.0);
}

#define TESTS(X)     \
    X(test_twist)    \
    X(test_gripper)  \
    X(test_feedback)
DUET_TEST_MAIN(TESTS)
