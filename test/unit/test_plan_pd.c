/* pd: the axis-angle error and PD law of Eq. 18 with saturation, the closed loop
 * converging, tool-down yaw round trips, Eq. 20, and grasp yaw selection honouring the
 * object's symmetry and the joint-6 limits. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>

#include "common/config.h"
#include "core/kin.h"
#include "plan/pd.h"

#define PLAN_FIXTURE_SEED 0x243F6A8885A308D3ull /* this test's own sequence */
#include "plan_fixture.h"
#include "harness/test_main.h"


static void test_proportional_exact(void **st)
{
    (void)st;
    pd_params_t p;
    pd_from_config(sim_cfg(), &p);
    p.kd = 0.0;
    pd_state_t s;
    pd_reset(&s);
    /* 0.3 rad about z: omega = kp * 0.3 * z. */
    v3_t err;
    v3_t w = pd_omega(&p, &s, m3_rotz(0.3), m3_identity(), 0.01, &err);
    assert_true(fabs(err.z - 0.3) < 1e-12 && fabs(err.x) < 1e-12 && fabs(err.y) < 1e-12);
    assert_true(fabs(w.z - 1.5 * 0.3) < 1e-12);
    /* R_e = R_d R_c^T: the error is in the base frame. */
    m3_t Rc = m3_roty(0.7), Rd = m3_mul(m3_rotx(0.2), Rc);
    w = pd_omega(&p, &s, Rd, Rc, 0.01, &err);
    assert_true(fabs(err.x - 0.2) < 1e-12 && fabs(err.y) < 1e-12 && fabs(err.z) < 1e-12);
    /* Saturation: 2 rad error -> 0.85 rad/s, same direction. */
    w = pd_omega(&p, &s, m3_from_axis_angle(v3_unit_or(v3(1, 2, 3), v3(1, 0, 0)), 2.0),
                 m3_identity(), 0.01, NULL);
    assert_true(fabs(v3_norm(w) - 0.85) < 1e-12);
}

/* sim.conf's gains but kd 1 s, the derivative unfiltered, saturation at w_max rad/s. */
static pd_params_t derivative_params(double w_max)
{
    pd_params_t p;
    pd_from_config(sim_cfg(), &p);
    p.kd = 1.0;
    p.d_lpf = 1.0;
    p.w_max = w_max;
    return p;
}

static void test_derivative(void **st)
{
    (void)st;
    pd_params_t p = derivative_params(10.0);
    p.kp = 0.0;
    pd_state_t s;
    pd_reset(&s);
    v3_t w = pd_omega(&p, &s, m3_rotz(0.10), m3_identity(), 0.01, NULL);
    assert_true(v3_norm(w) == 0.0);                 /* no derivative on the first sample */
    w = pd_omega(&p, &s, m3_rotz(0.11), m3_identity(), 0.01, NULL);
    assert_true(fabs(w.z - 1.0) < 1e-9);            /* d(theta)/dt = 0.01 / 0.01 s */
    /* NaN in: zero out, state untouched. */
    m3_t bad = m3_identity();
    bad.m[0][1] = NAN;
    w = pd_omega(&p, &s, bad, m3_identity(), 0.01, NULL);
    assert_true(v3_norm(w) == 0.0);
}

/* An error of almost pi: the rotation vector flips from +(pi - 0.001) z to
 * -(pi - 0.001) z when the arm turns 0.002 rad through pi. The jump (about 2 pi in one
 * tick) is not a rate: the derivative must stay what it was (0 here), so the command is
 * the proportional term alone, not kd * 2 pi / dt. */
static void test_derivative_pi_flip(void **st)
{
    (void)st;
    pd_params_t p = derivative_params(1000.0);
    pd_state_t s;
    pd_reset(&s);
    v3_t e;
    v3_t w = pd_omega(&p, &s, m3_rotz(M3D_PI - 0.001), m3_identity(), 0.01, &e);
    assert_true(fabs(e.z - (M3D_PI - 0.001)) < 1e-9);
    w = pd_omega(&p, &s, m3_rotz(M3D_PI + 0.001), m3_identity(), 0.01, &e);
    assert_true(fabs(e.z + (M3D_PI - 0.001)) < 1e-9);          /* flipped */
    assert_true(fabs(w.z - p.kp * e.z) < 1e-9);                 /* no derivative kick */
    assert_true(fabs(w.x) < 1e-9 && fabs(w.y) < 1e-9);
    /* A genuine rate right after the flip is still seen: 0.01 rad in 0.01 s. */
    w = pd_omega(&p, &s, m3_rotz(M3D_PI + 0.011), m3_identity(), 0.01, &e);
    assert_true(fabs(w.z - (p.kp * e.z + 1.0)) < 1e-6);
}

static void test_closed_loop_converges(void **st)
{
    (void)st;
    pd_params_t p;
    pd_from_config(sim_cfg(), &p);
    for (int trial = 0; trial < 100; trial++) {
        pd_state_t s;
        pd_reset(&s);
        m3_t Rc = m3_from_euler(v3(urand(-3, 3), urand(-1.5, 1.5), urand(-3, 3)));
        m3_t Rd = pd_tool_down(urand(-3, 3));
        for (int k = 0; k < 2000; k++) {
            v3_t w = pd_omega(&p, &s, Rd, Rc, 0.01, NULL);
            assert_true(v3_norm(w) <= 0.85 + 1e-12);
            Rc = m3_orthonormalize(m3_mul(m3_from_rotvec(v3_scale(w, 0.01)), Rc));
        }
        v3_t e = m3_to_rotvec(m3_mul(Rd, m3_transpose(Rc)));
        assert_true(v3_norm(e) < 1e-4);
    }
}

static void test_tool_down_yaw(void **st)
{
    (void)st;
    for (int k = 0; k < 100; k++) {
        double y = urand(-M3D_PI + 1e-6, M3D_PI);
        m3_t R = pd_tool_down(y);
        assert_true(fabs(R.m[2][2] + 1.0) < 1e-12);   /* tool z points down */
        assert_true(fabs(ang_wrap(pd_tool_yaw(R) - y)) < 1e-12);
    }
    /* Eq. 20 as published. */
    assert_true(fabs(pd_eq20_yaw_deg(30.0) - 240.0) < 1e-12);
    assert_true(fabs(pd_eq20_yaw_deg(-90.0) - 360.0) < 1e-12);
}

/* Kinematic check of the joint-6 rule: with the tool down, turning q6 by +d turns the
 * tool yaw by -d (q6_per_yaw = -1). */
static void test_q6_sign(void **st)
{
    (void)st;
    double q[6] = { 0.0, 0.2347, 2.1408, -1.5708, -1.2355, 0.3 };
    tf_t a = kin_fk(q, KIN_TOOL_GRIPPER, NULL);
    assert_true(a.R.m[2][2] < -0.99);
    q[5] += 0.1;
    tf_t b = kin_fk(q, KIN_TOOL_GRIPPER, NULL);
    assert_true(fabs(ang_wrap(pd_tool_yaw(b.R) - pd_tool_yaw(a.R)) + 0.1) < 1e-6);
}

static void test_grasp_yaw_symmetry(void **st)
{
    (void)st;
    const double lo = -2.60, hi = 2.60, m = 0.2;
    /* Bolt (180 deg): from yaw 0, object at 100 deg + 90 deg offset = 190 deg, the
     * nearest equivalent is 10 deg. */
    double y = pd_grasp_yaw(100 * M3D_PI / 180, PD_PERIOD_BOLT, M3D_PI / 2, 0.0, 0.0, lo, hi, m, -1.0);
    assert_true(fabs(y - 10 * M3D_PI / 180) < 1e-12);
    /* Nut (60 deg): object 50 deg, offset 0, from 0: equivalents ..., -10, 50: -10 wins. */
    y = pd_grasp_yaw(50 * M3D_PI / 180, PD_PERIOD_NUT, 0.0, 0.0, 0.0, lo, hi, m, -1.0);
    assert_true(fabs(y + 10 * M3D_PI / 180) < 1e-12);
    /* Every choice is within half a period of the current yaw when the wrist is free. */
    for (int k = 0; k < 1000; k++) {
        double per = (k % 2) ? PD_PERIOD_BOLT : PD_PERIOD_NUT;
        double cur = urand(-3, 3), obj = urand(-10, 10);
        y = pd_grasp_yaw(obj, per, M3D_PI / 2, cur, 0.0, -100, 100, 0.0, -1.0);
        assert_true(fabs(y - cur) <= per / 2 + 1e-9);
        double d = (y - (obj + M3D_PI / 2)) / per;
        assert_true(fabs(d - floor(d + 0.5)) < 1e-9);   /* an equivalent of the object yaw */
    }
}

static void test_grasp_yaw_joint_limits(void **st)
{
    (void)st;
    /* Bolt: from yaw 0 with q6 = 2.3 (near +2.6), the nearest equivalent +80 deg would
     * need q6 = 2.3 - 1.396 = 0.90: fine. The -100 deg one needs 4.05: out. */
    double y = pd_grasp_yaw(-10 * M3D_PI / 180, PD_PERIOD_BOLT, M3D_PI / 2, 0.0, 2.3, -2.6, 2.6, 0.2, -1.0);
    assert_true(fabs(y - 80 * M3D_PI / 180) < 1e-12);
    /* Now q6 = -2.0: +80 deg would need -3.40 (out); -100 deg needs -0.25 (in). */
    y = pd_grasp_yaw(-10 * M3D_PI / 180, PD_PERIOD_BOLT, M3D_PI / 2, 0.0, -2.0, -2.6, 2.6, 0.2, -1.0);
    assert_true(fabs(y + 100 * M3D_PI / 180) < 1e-12);
    /* A yaw with no symmetry (full turn): nothing fits -> smallest violation. */
    y = pd_grasp_yaw(3.0, PD_PERIOD_NONE, 0.0, 0.0, 2.5, -2.6, 2.6, 0.2, -1.0);
    double q6 = 2.5 - (y - 0.0);
    assert_true(q6 <= 2.4 + 1e-9 && q6 >= -2.4 - 1e-9);
    /* Non-finite object yaw: keep the current yaw. */
    assert_true(pd_grasp_yaw(NAN, PD_PERIOD_BOLT, 0.0, 0.7, 0.0, -2.6, 2.6, 0.2, -1.0) == 0.7);
}

/* Neighbour-aware choice: a nut with a bolt 3 cm away at 31 deg (conflict2 scenario).
 * Closing along yaw + 90 deg, fingers 15 mm out: yaw 0 puts a finger 1.8 cm from the
 * bolt; the equivalent 30 deg (closing at 120 deg) keeps both 3 cm+ away. */
static void test_grasp_yaw_clear(void **st)
{
    (void)st;
    const double nb[1][2] = { { 0.025, 0.015 } };
    double y0 = pd_grasp_yaw(0.0, PD_PERIOD_NUT, M3D_PI / 6, 0.0, 0.0, -2.6, 2.6, 0.2, -1.0);
    double y = pd_grasp_yaw_clear(0.0, PD_PERIOD_NUT, M3D_PI / 6, 0.0, 0.0, -2.6, 2.6, 0.2, -1.0,
                                  nb, 1, 0.015, M3D_PI / 2, 0.03);
    /* Clearance of the chosen yaw must be the best of the three closing directions. */
    double best = 0.0, got = 0.0;
    for (int k = 0; k < 3; k++) {
        double yy = y0 + k * PD_PERIOD_NUT, c = cos(yy + M3D_PI / 2) * 0.015, s = sin(yy + M3D_PI / 2) * 0.015;
        double cl = fmin(hypot(nb[0][0] - c, nb[0][1] - s), hypot(nb[0][0] + c, nb[0][1] + s));
        best = fmax(best, fmin(cl, 0.03));
    }
    {
        double c = cos(y + M3D_PI / 2) * 0.015, s = sin(y + M3D_PI / 2) * 0.015;
        got = fmin(hypot(nb[0][0] - c, nb[0][1] - s), hypot(nb[0][0] + c, nb[0][1] + s));
    }
    assert_true(fmin(got, 0.03) >= best - 1e-12);
    assert_true(got > 0.025);
    /* It is still an equivalent of the object yaw. */
    double d = (y - M3D_PI / 6) / PD_PERIOD_NUT;
    assert_true(fabs(d - floor(d + 0.5)) < 1e-9);
    /* No neighbours, or all far: the nearest yaw, as pd_grasp_yaw. */
    assert_true(pd_grasp_yaw_clear(0.0, PD_PERIOD_NUT, M3D_PI / 6, 0.0, 0.0, -2.6, 2.6, 0.2, -1.0,
                                   NULL, 0, 0.015, M3D_PI / 2, 0.03) == y0);
    const double far[1][2] = { { 0.09, 0.0 } };
    assert_true(fabs(pd_grasp_yaw_clear(0.0, PD_PERIOD_NUT, M3D_PI / 6, 0.0, 0.0, -2.6, 2.6, 0.2,
                                        -1.0, far, 1, 0.015, M3D_PI / 2, 0.03) - y0) < 1e-12);
}

/* Each parameter comes from its own key. */
static void test_from_config(void **st)
{
    (void)st;
    duet_config_t cfg = *sim_cfg();
    cfg.control.kp_rot = 1.25;
    cfg.control.kd_rot = 0.07;
    cfg.limits.angular = 0.6;
    pd_params_t p;
    pd_from_config(&cfg, &p);
    assert_true(p.kp == 1.25 && p.kd == 0.07 && p.w_max == 0.6);
    assert_true(p.d_lpf > 0.0 && p.d_lpf <= 1.0);
}

#define TESTS(X)                   \
    X(test_proportional_exact)     \
    X(test_derivative)             \
    X(test_derivative_pi_flip)     \
    X(test_closed_loop_converges)  \
    X(test_tool_down_yaw)          \
    X(test_q6_sign)                \
    X(test_grasp_yaw_symmetry)     \
    X(test_grasp_yaw_joint_limits) \
    X(test_grasp_yaw_clear)        \
    X(test_from_config)
DUET_TEST_MAIN(TESTS)
