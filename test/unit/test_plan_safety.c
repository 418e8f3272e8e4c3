/* safety: every stop and slow-down condition of the safety layer, with exact numbers. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "common/config.h"
#include "core/kin.h"
#include "plan/safety.h"

#include "plan_fixture.h"
#include "harness/test_main.h"

static const double q_ok[6] = { 0.0, 0.2347, 2.1408, -1.5708, -1.2355, 0.3 };

static void make_in(safety_arm_in_t *in, const double q[6])
{
    memset(in, 0, sizeof *in);
    in->v = v3(0.1, 0.0, 0.0);
    in->w = v3(0.0, 0.0, 0.2);
    in->r = v3(0.2, 0.0, 0.2);
    in->away = v3(-1.0, 0.0, 0.0);     /* moving along -x separates */
    memcpy(in->q, q, sizeof in->q);
    double J[6][KIN_NJ];
    kin_jacobian(in->q, KIN_TOOL_GRIPPER, J);
    memcpy(in->J, J, sizeof J);
    in->R_base_from_world = m3_identity();
    in->state_age = 0.01;
    in->det_age = 0.05;
    in->uses_vision = 1;
    in->may_retreat = 0;
    in->arm_ok = 1;
}

static safety_params_t params(void)
{
    safety_params_t p;
    safety_from_config(sim_cfg(), &p);
    p.manip_slow = 1e-12;   /* isolate each condition; tested on its own below */
    return p;
}

static void near3(v3_t a, v3_t b, double tol)
{
    assert_true(fabs(a.x - b.x) <= tol && fabs(a.y - b.y) <= tol && fabs(a.z - b.z) <= tol);
}

static void test_protective_separation(void **st)
{
    (void)st;
    safety_params_t p;
    safety_from_config(sim_cfg(), &p);
    /* C + v (T_r + T_s) + S_s + Z = 0.10 + 0.5 * 0.18 + 0.02 + 0.01 */
    assert_true(fabs(safety_d_stop(&p, 0.5) - 0.22) < 1e-12);
    assert_true(fabs(safety_d_stop(&p, 0.0) - 0.13) < 1e-12);
    assert_true(fabs(safety_d_stop(&p, -1.0) - 0.13) < 1e-12);   /* separating: no credit */
    assert_true(safety_d_stop(&p, NAN) > 0.13);                  /* unknown: assume motion */
    /* Closing speed: left moving +x toward a right arm at larger x, away = -x. */
    assert_true(fabs(safety_closing_speed(v3(0.2, 0, 0), v3(-0.1, 0, 0), v3(-1, 0, 0)) - 0.3) < 1e-12);
    assert_true(safety_closing_speed(v3(-0.2, 0, 0), v3(0, 0, 0), v3(-1, 0, 0)) == 0.0);
}

static void test_stop_below_dstop(void **st)
{
    (void)st;
    safety_params_t p = params();
    safety_arm_in_t in;
    make_in(&in, q_ok);
    safety_out_t o;
    /* Lock holder: zero twist. */
    safety_apply(&p, 0.12, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_true(v3_norm(o.v) == 0.0 && v3_norm(o.w) == 0.0 && o.scale == 0.0);
    assert_string_equal(o.reason, "separation below d_stop");
    /* The other arm may only back away, at most retreat_speed, no rotation. */
    in.may_retreat = 1;
    in.v = v3(-0.2, 0.1, 0.0);
    safety_apply(&p, 0.12, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    near3(o.v, v3(-0.05, 0, 0), 1e-12);
    assert_true(v3_norm(o.w) == 0.0);
    in.v = v3(0.2, 0.1, 0.0);               /* toward the other arm: nothing allowed */
    safety_apply(&p, 0.12, 0.13, 0.23, &in, &o);
    assert_true(v3_norm(o.v) == 0.0);
    p.retreat_speed = 0.0;                   /* pure stop when retreat is disabled */
    in.v = v3(-0.2, 0, 0);
    safety_apply(&p, 0.12, 0.13, 0.23, &in, &o);
    assert_true(v3_norm(o.v) == 0.0);
    /* Unknown separation (no state of the other arm): stop. */
    safety_apply(&p, -1.0, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_true(v3_norm(o.v) == 0.0);
}

/* Unknown separation with retreat allowed (retreat_speed > 0, arm without the lock,
 * moving along "away"): unknown means no retreat either, only a stop. The same with
 * d_min NaN, and with a NaN "away" below d_stop. */
static void test_unknown_separation_no_retreat(void **st)
{
    (void)st;
    safety_params_t p = params();
    assert_true(p.retreat_speed > 0.0);
    safety_arm_in_t in;
    make_in(&in, q_ok);
    in.may_retreat = 1;
    in.v = v3(-0.2, 0.0, 0.0);                /* purely separating */
    safety_out_t o;
    /* Known and below d_stop: this arm backs away at retreat_speed (the case works). */
    safety_apply(&p, 0.12, 0.13, 0.23, &in, &o);
    near3(o.v, v3(-p.retreat_speed, 0, 0), 1e-12);
    const double unknown[2] = { -1.0, NAN };
    for (int i = 0; i < 2; i++) {
        safety_apply(&p, unknown[i], 0.13, 0.23, &in, &o);
        assert_int_equal(o.level, SAFETY_STOP);
        assert_string_equal(o.reason, "separation unknown");
        assert_true(v3_norm(o.v) == 0.0 && v3_norm(o.w) == 0.0 && o.scale == 0.0);
    }
    in.away = v3(NAN, 0.0, 0.0);
    safety_apply(&p, 0.12, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_true(v3_norm(o.v) == 0.0 && v3_isfinite(o.v));
}

/* NaN ages and positions are stale / unknown: a stop, never a pass. */
static void test_nan_ages(void **st)
{
    (void)st;
    safety_params_t p = params();
    safety_arm_in_t in;
    safety_out_t o;
    make_in(&in, q_ok);
    in.state_age = NAN;
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_string_equal(o.reason, "stale arm state");
    assert_true(v3_norm(o.v) == 0.0 && v3_norm(o.w) == 0.0);
    make_in(&in, q_ok);
    in.det_age = NAN;
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_string_equal(o.reason, "stale detections");
    assert_true(v3_norm(o.v) == 0.0 && v3_norm(o.w) == 0.0);
    make_in(&in, q_ok);
    in.r = v3(0.2, NAN, 0.2);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_string_equal(o.reason, "tool position unknown");
    assert_true(v3_norm(o.v) == 0.0);
    /* A NaN closing speed counts as motion (d_stop above the static part). */
    assert_true(isfinite(safety_d_stop(&p, NAN)) && safety_d_stop(&p, INFINITY) > 0.13);
}

static void test_slow_between(void **st)
{
    (void)st;
    safety_params_t p = params();
    safety_arm_in_t in;
    make_in(&in, q_ok);
    safety_out_t o;
    safety_apply(&p, 0.155, 0.13, 0.23, &in, &o);      /* a quarter of the way: 0.25 */
    assert_int_equal(o.level, SAFETY_SLOW);
    assert_true(fabs(o.scale - 0.25) < 1e-12);
    near3(o.v, v3(0.025, 0, 0), 1e-12);
    near3(o.w, v3(0, 0, 0.05), 1e-12);
    /* Non-holder: its separating part is not slowed, the rest is. */
    in.may_retreat = 1;
    in.v = v3(-0.1, 0.2, 0.0);
    safety_apply(&p, 0.155, 0.13, 0.23, &in, &o);
    near3(o.v, v3(-0.1, 0.05, 0), 1e-12);
    /* Beyond d_slow: untouched. */
    in.may_retreat = 0;
    in.v = v3(0.1, 0, 0);
    safety_apply(&p, 0.30, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_OK);
    near3(o.v, in.v, 0);
    near3(o.w, in.w, 0);
    assert_true(o.scale == 1.0);
}

static void test_stale_and_link(void **st)
{
    (void)st;
    safety_params_t p = params();
    safety_arm_in_t in;
    make_in(&in, q_ok);
    safety_out_t o;
    in.state_age = 0.11;
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_string_equal(o.reason, "stale arm state");
    assert_true(v3_norm(o.v) == 0.0);
    in.state_age = INFINITY;                  /* never received */
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    in.state_age = 0.01;
    in.det_age = 1.5;
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_string_equal(o.reason, "stale detections");
    in.uses_vision = 0;                       /* carrying or homing: vision not needed */
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_OK);
    in.arm_ok = 0;
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_string_equal(o.reason, "arm not ready");
    assert_true(v3_norm(o.v) == 0.0 && v3_norm(o.w) == 0.0);
    /* NaN command: zero, never NaN out. */
    make_in(&in, q_ok);
    in.v.x = NAN;
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_true(v3_isfinite(o.v) && v3_isfinite(o.w));
}

static void test_workspace(void **st)
{
    (void)st;
    safety_params_t p = params();
    safety_arm_in_t in;
    make_in(&in, q_ok);
    safety_out_t o;
    in.w = v3(0, 0, 0);
    /* The horizon is the stop's whole time, T_r + T_s: a stop begun at the allowed speed
     * ends before the face even with no braking until T_s is over. */
    const double h = p.ws_horizon;
    assert_true(fabs(h - (p.reaction_time + p.stopping_time)) < 1e-12);
    /* 1 cm below the top face moving up at 0.2 m/s: allowed 0.01 m / h. */
    in.r = v3(0.2, 0.0, p.ws_max.z - 0.01);
    in.v = v3(0.05, 0.0, 0.2);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    near3(o.v, v3(0.05, 0.0, 0.01 / h), 1e-12);
    assert_int_equal(o.level, SAFETY_SLOW);
    assert_string_equal(o.reason, "workspace boundary");
    /* Outside below the floor: no further down, moving back in is allowed. */
    in.r = v3(0.2, 0.0, p.ws_min.z - 0.01);
    in.v = v3(0.0, 0.0, -0.1);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    near3(o.v, v3(0, 0, 0), 1e-12);
    in.v = v3(0.0, 0.0, 0.1);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    near3(o.v, v3(0, 0, 0.1), 1e-12);
    /* Every axis on its own: 1 cm inside the +x face at 0.2 m/s leaves 0.01 / h in x (y
     * untouched); 5 mm inside the -y face at -0.1 m/s leaves -0.005 / h in y (z untouched). */
    in.r = v3(p.ws_max.x - 0.01, 0.0, 0.2);
    in.v = v3(0.2, 0.05, 0.0);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    near3(o.v, v3(0.01 / h, 0.05, 0.0), 1e-12);
    assert_string_equal(o.reason, "workspace boundary");
    in.r = v3(0.2, p.ws_min.y + 0.005, 0.2);
    in.v = v3(0.0, -0.1, 0.03);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    near3(o.v, v3(0.0, -0.005 / h, 0.03), 1e-12);
    assert_string_equal(o.reason, "workspace boundary");
}

static void test_joint_limit(void **st)
{
    (void)st;
    safety_params_t p = params();
    safety_arm_in_t in;
    double q[6];
    memcpy(q, q_ok, sizeof q);
    q[5] = 2.60 - 0.03;                        /* joint 6, 0.03 rad from its limit */
    make_in(&in, q);
    safety_out_t o;
    /* Tool down: +omega_z turns q6 by -omega_z. Turning toward the limit: -z. */
    in.v = v3(0, 0, 0);
    in.w = v3(0, 0, -0.5);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_SLOW);
    assert_string_equal(o.reason, "near joint limit");
    {
        double J0[6][KIN_NJ], qd0[6], qd1[6];
        kin_jacobian(q, KIN_TOOL_GRIPPER, J0);
        safety_joint_rates(J0, in.v, in.w, qd0);
        safety_joint_rates(J0, o.v, o.w, qd1);
        assert_true(qd0[5] > 0.1);                               /* it did push joint 6 up */
        /* scaled by 0.2 (2 % slack: the damped least squares round trip) */
        assert_true(qd1[5] <= qd0[5] * 0.03 / 0.15 * 1.02);
        assert_true(v3_norm(o.w) <= 0.5 + 1e-12);
    }
    /* Turning away: untouched. */
    in.w = v3(0, 0, 0.5);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_OK);
    near3(o.w, in.w, 1e-12);
    /* Exactly at the limit, pushing further: that joint does not move. */
    q[5] = 2.60;
    make_in(&in, q);
    in.v = v3(0, 0, 0);
    in.w = v3(0, 0, -0.5);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    double qd[6];
    double J[6][KIN_NJ];
    kin_jacobian(q, KIN_TOOL_GRIPPER, J);
    safety_joint_rates(J, o.v, o.w, qd);
    assert_true(qd[5] < 0.01);   /* was 0.5 rad/s; the rest is the DLS round trip */
}

static void test_singularity(void **st)
{
    (void)st;
    safety_params_t p;
    safety_from_config(sim_cfg(), &p);
    safety_arm_in_t in;
    /* Stretched straight up: q2 = q3 = 0 is a boundary singularity of the Gen3 Lite. */
    double q[6] = { 0.0, 0.0, 0.0, 0.0, 0.0, 0.0 };
    make_in(&in, q);
    safety_out_t o;
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_true(o.manip < p.manip_slow);
    double s = p.manip_min_scale + (1 - p.manip_min_scale) * o.manip / p.manip_slow;
    assert_true(fabs(o.scale - s) < 1e-9);
    assert_true(o.level == SAFETY_SLOW);
    /* A comfortable pose is not slowed. */
    make_in(&in, q_ok);
    safety_apply(&p, 0.5, 0.13, 0.23, &in, &o);
    assert_true(o.manip > p.manip_slow);
    assert_int_equal(o.level, SAFETY_OK);
}

/* Each parameter comes from its own key: every key set to a distinct value shows in
 * its own field. */
static void test_from_config(void **st)
{
    (void)st;
    duet_config_t cfg = *sim_cfg();
    double *keys[] = { &cfg.safety.link_clearance, &cfg.safety.reaction_time, &cfg.safety.stopping_time,
                       &cfg.safety.stopping_distance, &cfg.safety.position_uncertainty,
                       &cfg.safety.slow_margin, &cfg.safety.retreat_speed, &cfg.safety.state_max_age,
                       &cfg.safety.det_max_age, &cfg.safety.ws_horizon, &cfg.safety.joint_margin,
                       &cfg.safety.manip_slow, &cfg.safety.manip_min_scale };
    for (unsigned k = 0; k < sizeof keys / sizeof keys[0]; k++)
        *keys[k] = 0.05 + 0.01 * k;
    cfg.limits.workspace_min = v3(-0.1, -0.2, 0.003);
    cfg.limits.workspace_max = v3(0.9, 0.3, 0.5);
    safety_params_t p;
    safety_from_config(&cfg, &p);
    const double got[] = { p.link_clearance, p.reaction_time, p.stopping_time, p.stopping_distance,
                           p.position_uncertainty, p.slow_margin, p.retreat_speed, p.state_max_age,
                           p.det_max_age, p.ws_horizon, p.joint_margin, p.manip_slow, p.manip_min_scale };
    for (unsigned k = 0; k < sizeof got / sizeof got[0]; k++)
        assert_true(got[k] == 0.05 + 0.01 * k);
    assert_true(v3_dist(p.ws_min, v3(-0.1, -0.2, 0.003)) == 0.0);
    assert_true(v3_dist(p.ws_max, v3(0.9, 0.3, 0.5)) == 0.0);
}

/* The bench's separation_off (test/bench/bench_cell *_nosafety): never set from a
 * config, and when set it removes the separation stop and slow-down only. */
static void test_separation_off_bench_only(void **st)
{
    (void)st;
    safety_params_t p;
    memset(&p, 0xff, sizeof p);
    safety_from_config(sim_cfg(), &p);
    assert_int_equal(p.separation_off, 0);
    p.manip_slow = 1e-12;
    safety_arm_in_t in;
    make_in(&in, q_ok);
    safety_out_t o;
    safety_apply(&p, 0.05, 0.13, 0.23, &in, &o);       /* 5 cm, under d_stop: stop */
    assert_int_equal(o.level, SAFETY_STOP);
    p.separation_off = 1;
    safety_apply(&p, 0.05, 0.13, 0.23, &in, &o);       /* switched off: untouched */
    assert_int_equal(o.level, SAFETY_OK);
    near3(o.v, in.v, 0);
    near3(o.w, in.w, 0);
    safety_apply(&p, 0.155, 0.13, 0.23, &in, &o);      /* no slow-down either */
    assert_int_equal(o.level, SAFETY_OK);
    in.state_age = 1.0;                                 /* every other check still holds */
    safety_apply(&p, 0.05, 0.13, 0.23, &in, &o);
    assert_int_equal(o.level, SAFETY_STOP);
    assert_string_equal(o.reason, "stale arm state");
    assert_true(v3_norm(o.v) == 0.0);
}

#define TESTS(X)                          \
    X(test_protective_separation)         \
    X(test_stop_below_dstop)              \
    X(test_unknown_separation_no_retreat) \
    X(test_nan_ages)                      \
    X(test_slow_between)                  \
    X(test_stale_and_link)                \
    X(test_workspace)                     \
    X(test_joint_limit)                   \
    X(test_singularity)                   \
    X(test_from_config)                   \
    X(test_separation_off_bench_only)
DUET_TEST_MAIN(TESTS)
