/* sim arm_fw: the firmware-like arm model without physics (joints integrate the
 * commanded speeds exactly): twist tracking error of the onboard IK within its stated
 * bound, speed and acceleration limits, joint limits, Stop, faults, e-stop, Home and
 * its events, joint wrapping. The same IK inside ODE is checked in test_sim_world. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "sim/arm_fw.h"
#include "harness/test_main.h"

/* The cell's left home pose (config/common.conf) found by IK. */
static void home_q(double q[KIN_NJ])
{
    static const double seed[KIN_NJ] = { 0.0, -0.28, 1.309, 0.0, -1.047, 0.0 };
    memcpy(q, seed, sizeof seed);
    tf_t g = tf_from_xyz_euler(v3(0.30, 0.0, 0.20), v3(0, M3D_PI, M3D_PI / 2));
    assert_int_equal(arm_fw_ik_pose(&g, q, 2000), 0);
}

/* The firmware model with the default parameters, started at q = home_q(). */
static void start_at_home(arm_fw_t *fw, double q[KIN_NJ])
{
    arm_fw_params_t p;
    arm_fw_default_params(&p);
    home_q(q);
    arm_fw_init(fw, &p, q);
}

/* Ticks with ideal joints: q += qd dt. */
static void run_ideal(arm_fw_t *fw, double q[KIN_NJ], double qd[KIN_NJ], double dt, int n)
{
    for (int i = 0; i < n; i++) {
        double out[KIN_NJ];
        arm_fw_tick(fw, q, qd, dt, out);
        for (int k = 0; k < KIN_NJ; k++) {
            qd[k] = out[k];
            q[k] += out[k] * dt;
        }
    }
}

/* A held twist: after the acceleration ramp the tool moves at the commanded twist
 * within 1 mm/s, stays within 0.5 mm of the straight line and does not turn by more
 * than 0.05 deg. These are the bounds stated in arm_fw.h's contract. */
static void test_twist_tracking(void **state)
{
    (void)state;
    arm_fw_t fw;
    double q[KIN_NJ], qd[KIN_NJ] = { 0 };
    start_at_home(&fw, q);
    const double dt = 0.001;
    v3_t v = v3(0.08, 0.05, -0.04);
    tf_t T0 = fw.tool;
    assert_int_equal(arm_fw_twist(&fw, v, v3(0, 0, 0)), 0);
    /* Ramp: |v| / 0.4 m/s^2 = 0.26 s. */
    run_ideal(&fw, q, qd, dt, 400);
    double worst_v = 0, worst_line = 0, worst_rot = 0;
    for (int i = 0; i < 1000; i++) {
        run_ideal(&fw, q, qd, dt, 1);
        worst_v = fmax(worst_v, v3_dist(fw.tool_v, v));
        v3_t d = v3_sub(fw.tool.t, T0.t);
        v3_t u = v3_unit_or(v, v3(1, 0, 0));
        v3_t perp = v3_sub(d, v3_scale(u, v3_dot(d, u)));
        worst_line = fmax(worst_line, v3_norm(perp));
        worst_rot = fmax(worst_rot, v3_norm(m3_to_rotvec(m3_mul(fw.tool.R, m3_transpose(T0.R)))));
    }
    fprintf(stderr, "ideal joints: twist error %.3g mm/s, off line %.3g mm, rotation %.3g deg\n",
            worst_v * 1e3, worst_line * 1e3, worst_rot * 180 / M3D_PI);
    assert_true(worst_v < 1e-3);
    assert_true(worst_line < 5e-4);
    assert_true(worst_rot < 0.05 * M3D_PI / 180);
}

static void test_limits(void **state)
{
    (void)state;
    arm_fw_t fw;
    double q[KIN_NJ], qd[KIN_NJ] = { 0 };
    start_at_home(&fw, q);
    /* Too fast: clamped to 0.3 m/s; acceleration at most 0.4 m/s^2. */
    assert_int_equal(arm_fw_twist(&fw, v3(1.0, 0, 0), v3(0, 0, 0)), 0);
    double prev = 0, worst_acc = 0;
    for (int i = 0; i < 200; i++) {
        run_ideal(&fw, q, qd, 0.001, 1);
        double s = v3_norm(fw.tool_v);
        worst_acc = fmax(worst_acc, (s - prev) / 0.001);
        prev = s;
    }
    assert_true(worst_acc < 0.4 * 1.05 + 0.05);
    run_ideal(&fw, q, qd, 0.001, 800);
    assert_true(v3_norm(fw.tool_v) <= 0.3 + 1e-3);
    /* Angular: 0.85 rad/s. */
    arm_fw_twist(&fw, v3(0, 0, 0), v3(0, 0, 3.0));
    run_ideal(&fw, q, qd, 0.001, 3000);
    assert_true(v3_norm(fw.tool_w) <= 0.85 + 1e-3);
    /* Joint speeds within their limits at all times. */
    for (int k = 0; k < KIN_NJ; k++)
        assert_true(fabs(fw.out_qd[k]) <= fw.p.qd_max[k] + 1e-9);
    /* Stop brakes to rest within a second. */
    arm_fw_stop(&fw);
    run_ideal(&fw, q, qd, 0.001, 1000);
    assert_true(v3_norm(fw.tool_v) < 1e-6 && v3_norm(fw.tool_w) < 1e-6);
    assert_int_equal(fw.mode, ARM_FW_IDLE);
}

/* A twist held toward the edge of the workspace: joints never pass their limits. */
static void test_joint_limits(void **state)
{
    (void)state;
    arm_fw_t fw;
    double q[KIN_NJ], qd[KIN_NJ] = { 0 };
    start_at_home(&fw, q);
    arm_fw_twist(&fw, v3(0, 0, 0), v3(0, 0, 0.85)); /* spin the wrist forever */
    double lo[KIN_NJ], hi[KIN_NJ];
    kin_joint_limits(lo, hi);
    for (int i = 0; i < 20000; i++) {
        run_ideal(&fw, q, qd, 0.001, 1);
        for (int k = 0; k < KIN_NJ; k++)
            assert_true(q[k] >= lo[k] - 0.01 && q[k] <= hi[k] + 0.01);
    }
    assert_true(fw.limit_stops > 0);
}

static void test_faults_and_estop(void **state)
{
    (void)state;
    arm_fw_t fw;
    double q[KIN_NJ], qd[KIN_NJ] = { 0 };
    start_at_home(&fw, q);
    arm_fw_twist(&fw, v3(0.1, 0, 0), v3(0, 0, 0));
    run_ideal(&fw, q, qd, 0.001, 500);
    arm_fw_fault(&fw, ARM_FW_FAULT_COLLISION);
    run_ideal(&fw, q, qd, 0.001, 1);
    for (int k = 0; k < KIN_NJ; k++)
        assert_true(fw.out_qd[k] == 0.0);
    assert_int_equal(arm_fw_twist(&fw, v3(0.1, 0, 0), v3(0, 0, 0)), ARM_FW_ERR_FAULT);
    assert_int_equal(arm_fw_gripper(&fw, 1.0, 1.0), ARM_FW_ERR_FAULT);
    assert_int_equal(arm_fw_home(&fw), ARM_FW_ERR_FAULT);
    assert_true(fw.fault_bank_a & ARM_FW_FAULT_COLLISION);
    assert_int_equal(arm_fw_clear_faults(&fw), 0);
    assert_int_equal(fw.fault_bank_a, 0);
    assert_int_equal(arm_fw_twist(&fw, v3(0.1, 0, 0), v3(0, 0, 0)), 0);
    arm_fw_estop(&fw);
    assert_int_equal(arm_fw_twist(&fw, v3(0.1, 0, 0), v3(0, 0, 0)), ARM_FW_ERR_ESTOP);
    /* A fault during e-stop keeps the e-stop. */
    arm_fw_fault(&fw, ARM_FW_FAULT_COLLISION);
    assert_int_equal(fw.mode, ARM_FW_ESTOP);
    arm_fw_clear_faults(&fw);
    assert_int_equal(fw.mode, ARM_FW_IDLE);
    /* Bad input is refused, not executed. */
    assert_int_equal(arm_fw_twist(&fw, v3(NAN, 0, 0), v3(0, 0, 0)), ARM_FW_ERR_ARG);
    assert_int_equal(fw.mode, ARM_FW_IDLE);
    /* One convention: 0 or a negative ARM_FW_ERR_*, each with its own text. */
    assert_string_equal(arm_fw_strerror(0), "ok");
    assert_non_null(strstr(arm_fw_strerror(ARM_FW_ERR_FAULT), "ClearFaults"));
    assert_non_null(strstr(arm_fw_strerror(ARM_FW_ERR_ESTOP), "emergency stop"));
    assert_string_not_equal(arm_fw_strerror(ARM_FW_ERR_ARG), arm_fw_strerror(ARM_FW_ERR_SOLVE));
    assert_string_equal(arm_fw_strerror(-999), "unknown arm_fw error");
    /* A singular system (zero Jacobian, no damping) is a solve error, qd zeroed. */
    {
        double J[6][KIN_NJ] = { { 0 } }, tw[6] = { 0.1, 0, 0, 0, 0, 0 }, qd[KIN_NJ] = { 1, 1, 1, 1, 1, 1 };
        assert_int_equal(arm_fw_dls(J, tw, 0.0, NULL, qd), ARM_FW_ERR_SOLVE);
        for (int i = 0; i < KIN_NJ; i++)
            assert_true(qd[i] == 0.0);
    }
}

static void test_home_action(void **state)
{
    (void)state;
    arm_fw_t fw;
    double q[KIN_NJ], qd[KIN_NJ] = { 0 };
    start_at_home(&fw, q);
    assert_int_equal(arm_fw_home(&fw), 0);
    assert_int_equal(arm_fw_pop_event(&fw), ARM_FW_EV_START);
    int ev = ARM_FW_EV_NONE;
    double t = 0;
    while (ev == ARM_FW_EV_NONE && t < 30) {
        run_ideal(&fw, q, qd, 0.001, 10);
        t += 0.01;
        ev = arm_fw_pop_event(&fw);
        for (int k = 0; k < KIN_NJ; k++)
            assert_true(fabs(fw.out_qd[k]) <= fw.p.qd_max[k] + 1e-9);
    }
    assert_int_equal(ev, ARM_FW_EV_END);
    for (int k = 0; k < KIN_NJ; k++)
        assert_true(fabs(q[k] - fw.p.home_q[k]) < fw.p.home_tol + 1e-3);
    fprintf(stderr, "home took %.2f s\n", t);
    /* A twist during Home aborts it. */
    arm_fw_twist(&fw, v3(0.05, 0, 0), v3(0, 0, 0));
    run_ideal(&fw, q, qd, 0.001, 500);
    arm_fw_home(&fw);
    assert_int_equal(arm_fw_pop_event(&fw), ARM_FW_EV_START);
    run_ideal(&fw, q, qd, 0.001, 100);
    arm_fw_twist(&fw, v3(0, 0, 0), v3(0, 0, 0));
    assert_int_equal(arm_fw_pop_event(&fw), ARM_FW_EV_ABORT);
    assert_int_equal(arm_fw_pop_event(&fw), ARM_FW_EV_NONE);
}

static void test_wrap(void **state)
{
    (void)state;
    assert_true(fabs(arm_fw_deg_wrapped(0.0)) < 1e-12);
    assert_true(fabs(arm_fw_deg_wrapped(-M3D_PI / 2) - 270.0) < 1e-9);
    assert_true(fabs(arm_fw_deg_wrapped(2 * M3D_PI + 0.1) - 0.1 * 180 / M3D_PI) < 1e-9);
    double d = arm_fw_deg_wrapped(-1e-17);
    assert_true(d >= 0 && d < 360.0);
    assert_true(arm_fw_deg_wrapped(NAN) == 0.0);
}

#define TESTS(X)             \
    X(test_twist_tracking)   \
    X(test_limits)           \
    X(test_joint_limits)     \
    X(test_faults_and_estop) \
    X(test_home_action)      \
    X(test_wrap)
DUET_TEST_MAIN(TESTS)
