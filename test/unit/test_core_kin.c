/* kin: DH forward kinematics against the independent URDF chain of gen3-lite.md, the
 * Jacobian against finite differences, manipulability against Cauchy-Binet, limits. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>

#include "core/kin.h"
#include "harness/test_main.h"

/* Small deterministic generator (xorshift64*) so the test does not depend on rand(). */
static uint64_t rng_state = 0x9E3779B97F4A7C15ull;
static double urand(double lo, double hi)
{
    rng_state ^= rng_state >> 12;
    rng_state ^= rng_state << 25;
    rng_state ^= rng_state >> 27;
    uint64_t r = rng_state * 0x2545F4914F6CDD1Dull;
    return lo + (hi - lo) * ((double)(r >> 11) * (1.0 / 9007199254740992.0));
}

static void rand_q(double q[KIN_NJ])
{
    double lo[KIN_NJ], hi[KIN_NJ];
    kin_joint_limits(lo, hi);
    for (int i = 0; i < KIN_NJ; i++)
        q[i] = urand(lo[i], hi[i]);
}

/* ---- The oracle: the Gen3 Lite URDF chain (gen3-lite.md), written independently of the DH
 * table. Each joint: Trans(xyz) * RPY(r, p, y) * Rz(q), URDF RPY = Rz(y) Ry(p) Rx(r). */
typedef struct { double xyz[3], rpy[3]; } urdf_joint_t;
static const urdf_joint_t urdf[7] = {
    { { 0, 0, 0.12825 }, { 0, 0, 0 } },
    { { 0, -0.03, 0.115 }, { M3D_PI / 2, 0, 0 } },
    { { 0, 0.28, 0 }, { -M3D_PI, 0, 0 } },
    { { 0, -0.14, 0.02 }, { M3D_PI / 2, 0, 0 } },
    { { 0.0285, 0, 0.105 }, { 0, M3D_PI / 2, 0 } },
    { { -0.105, 0, 0.0285 }, { 0, -M3D_PI / 2, 0 } },
    { { 0, 0, 0.130 }, { 0, 0, M3D_PI / 2 } }, /* tool (gripper), fixed */
};

/* joint_frames[i] = frame of joint i+1 after its rotation (child link), base frame;
 * joint_frames[6] = tool. axis_frames[i] = frame of joint i+1 before its rotation. */
static tf_t urdf_fk(const double q[KIN_NJ], tf_t joint_frames[7], tf_t axis_frames[6])
{
    tf_t T = tf_identity();
    for (int i = 0; i < 7; i++) {
        const urdf_joint_t *j = &urdf[i];
        m3_t R = m3_mul(m3_rotz(j->rpy[2]), m3_mul(m3_roty(j->rpy[1]), m3_rotx(j->rpy[0])));
        T = tf_mul(T, tf_make(R, v3(j->xyz[0], j->xyz[1], j->xyz[2])));
        if (i < 6) {
            if (axis_frames)
                axis_frames[i] = T;
            T = tf_mul(T, tf_make(m3_rotz(q[i]), v3(0, 0, 0)));
        }
        if (joint_frames)
            joint_frames[i] = T;
    }
    return T;
}

static double rot_angle_between(m3_t a, m3_t b)
{
    return v3_norm(m3_to_rotvec(m3_mul(a, m3_transpose(b))));
}

static double point_line_dist(v3_t p, v3_t o, v3_t unit_dir)
{
    v3_t d = v3_sub(p, o);
    return v3_norm(v3_sub(d, v3_scale(unit_dir, v3_dot(d, unit_dir))));
}

static void test_fk_matches_urdf(void **state)
{
    (void)state;
    double max_pos = 0, max_rot = 0, max_axis = 0, max_flange = 0;
    for (int k = 0; k < 1000; k++) {
        double q[KIN_NJ];
        rand_q(q);
        tf_t jf[7], af[6];
        tf_t T_urdf = urdf_fk(q, jf, af);
        tf_t frames[KIN_NJ];
        tf_t T_dh = kin_fk(q, KIN_TOOL_GRIPPER, frames);
        max_pos = fmax(max_pos, v3_dist(T_dh.t, T_urdf.t));
        max_rot = fmax(max_rot, rot_angle_between(T_dh.R, T_urdf.R));
        /* DH frame i (i = 1..5) has its z axis on joint i+1's axis: its origin lies on that
         * line and the directions agree (same sign). */
        for (int i = 1; i < KIN_NJ; i++) {
            v3_t z_urdf = m3_col(af[i].R, 2);
            v3_t z_dh = m3_col(frames[i - 1].R, 2);
            max_axis = fmax(max_axis, point_line_dist(frames[i - 1].t, af[i].t, z_urdf));
            max_axis = fmax(max_axis, v3_dist(z_dh, z_urdf));
        }
        /* The chain's flange point is the URDF's joint-6 child frame origin. */
        v3_t pts[KIN_NPTS];
        kin_chain_points(q, KIN_TOOL_GRIPPER, tf_identity(), pts);
        max_flange = fmax(max_flange, v3_dist(pts[6], jf[5].t));
        assert_true(v3_dist(pts[7], T_dh.t) < 1e-15);
    }
    print_message("DH vs URDF over 1000 configs: tool pos %.3g m, rot %.3g rad, axes %.3g, flange %.3g m\n",
                  max_pos, max_rot, max_axis, max_flange);
    /* The table's d1 = 0.2433 vs the URDF's 0.12825 + 0.115 = 0.24325: a constant 50 um. */
    assert_true(max_pos < 1e-4);
    assert_true(max_rot < 1e-9);
    assert_true(max_axis < 1e-4);
    assert_true(max_flange < 1e-4);
}

static void test_fk_flange_and_home(void **state)
{
    (void)state;
    /* MoveIt home -> tool at about (0.439, 0.194, 0.449) m, Euler (90.5, -0.9, 150.0) deg. */
    double home[KIN_NJ] = { 0, -0.28, 1.309, 0, -1.047, 0 };
    tf_t T = kin_fk(home, KIN_TOOL_GRIPPER, NULL);
    assert_true(fabs(T.t.x - 0.439) < 1e-3 && fabs(T.t.y - 0.194) < 1e-3 && fabs(T.t.z - 0.449) < 1e-3);
    v3_t e = m3_to_euler(T.R);
    assert_true(fabs(e.x * 180 / M3D_PI - 90.5) < 0.1);
    assert_true(fabs(e.y * 180 / M3D_PI + 0.9) < 0.1);
    assert_true(fabs(e.z * 180 / M3D_PI - 150.0) < 0.1);
    /* Without the gripper the tool point is 0.130 m back along the tool z axis. */
    for (int k = 0; k < 100; k++) {
        double q[KIN_NJ];
        rand_q(q);
        tf_t G = kin_fk(q, KIN_TOOL_GRIPPER, NULL);
        tf_t F = kin_fk(q, KIN_TOOL_FLANGE, NULL);
        v3_t back = v3_axpy(-0.130, m3_col(G.R, 2), G.t);
        assert_true(v3_dist(back, F.t) < 1e-12);
        assert_true(rot_angle_between(G.R, F.R) < 1e-12);
        v3_t pts[KIN_NPTS];
        kin_chain_points(q, KIN_TOOL_FLANGE, tf_identity(), pts);
        assert_true(v3_dist(pts[6], pts[7]) < 1e-15);
        assert_true(v3_dist(pts[7], F.t) < 1e-15);
    }
}

static void test_chain_points_base_transform(void **state)
{
    (void)state;
    /* Right base in left base (paper.md section 5). */
    tf_t left_from_right = tf_make(m3_rotz(M3D_PI), v3(0.761, 0, 0));
    for (int k = 0; k < 100; k++) {
        double q[KIN_NJ];
        rand_q(q);
        v3_t a[KIN_NPTS], b[KIN_NPTS];
        kin_chain_points(q, KIN_TOOL_GRIPPER, tf_identity(), a);
        kin_chain_points(q, KIN_TOOL_GRIPPER, left_from_right, b);
        for (int i = 0; i < KIN_NPTS; i++)
            assert_true(v3_dist(tf_apply(left_from_right, a[i]), b[i]) < 1e-15);
        assert_true(v3_norm(a[0]) == 0.0);
        assert_true(fabs(a[1].z - 0.2433) < 1e-15);
        /* Link lengths are configuration independent. */
        assert_true(fabs(v3_dist(a[0], a[1]) - 0.2433) < 1e-12);
        assert_true(fabs(v3_dist(a[1], a[2]) - hypot(0.280, 0.030)) < 1e-12);
        assert_true(fabs(v3_dist(a[5], a[6]) - 0.105) < 1e-12);
        assert_true(fabs(v3_dist(a[6], a[7]) - 0.130) < 1e-12);
    }
}

static void test_jacobian_finite_differences(void **state)
{
    (void)state;
    const double h = 1e-6;
    double max_err = 0;
    for (int k = 0; k < 200; k++) {
        double q[KIN_NJ], J[6][KIN_NJ];
        rand_q(q);
        kin_tool_t tool = (k & 1) ? KIN_TOOL_FLANGE : KIN_TOOL_GRIPPER;
        kin_jacobian(q, tool, J);
        for (int c = 0; c < KIN_NJ; c++) {
            double qp[KIN_NJ], qm[KIN_NJ];
            for (int i = 0; i < KIN_NJ; i++)
                qp[i] = qm[i] = q[i];
            qp[c] += h;
            qm[c] -= h;
            tf_t Tp = kin_fk(qp, tool, NULL), Tm = kin_fk(qm, tool, NULL);
            v3_t v = v3_scale(v3_sub(Tp.t, Tm.t), 1.0 / (2 * h));
            v3_t w = v3_scale(m3_to_rotvec(m3_mul(Tp.R, m3_transpose(Tm.R))), 1.0 / (2 * h));
            double col[6] = { v.x, v.y, v.z, w.x, w.y, w.z };
            for (int r = 0; r < 6; r++)
                max_err = fmax(max_err, fabs(col[r] - J[r][c]));
        }
    }
    print_message("Jacobian vs central differences: max abs error %.3g\n", max_err);
    assert_true(max_err < 1e-7);
}

static double det3_cols(double J[6][KIN_NJ], int a, int b, int c)
{
    m3_t M;
    for (int r = 0; r < 3; r++) {
        M.m[r][0] = J[r][a];
        M.m[r][1] = J[r][b];
        M.m[r][2] = J[r][c];
    }
    return m3_det(M);
}

static void test_manipulability(void **state)
{
    (void)state;
    double J[6][KIN_NJ];
    for (int k = 0; k < 200; k++) {
        double q[KIN_NJ];
        rand_q(q);
        kin_jacobian(q, KIN_TOOL_GRIPPER, J);
        /* Cauchy-Binet: det(Jv Jv^T) = sum over column triples of det^2. */
        double s = 0;
        for (int a = 0; a < KIN_NJ; a++)
            for (int b = a + 1; b < KIN_NJ; b++)
                for (int c = b + 1; c < KIN_NJ; c++) {
                    double d = det3_cols(J, a, b, c);
                    s += d * d;
                }
        double m = kin_manipulability(J);
        assert_true(fabs(m - sqrt(s)) < 1e-12 + 1e-9 * sqrt(s));
        assert_true(m >= 0);
    }
    /* A rank-2 translational block (every column in the x-y plane) gives exactly 0. */
    double Js[6][KIN_NJ] = { { 1, 2, 3, 4, 5, 6 }, { 6, 5, 4, 3, 2, 1 }, { 0 } };
    assert_true(kin_manipulability(Js) == 0.0);
    double home[KIN_NJ] = { 0, -0.28, 1.309, 0, -1.047, 0 };
    kin_jacobian(home, KIN_TOOL_GRIPPER, J);
    double mh = kin_manipulability(J);
    print_message("manipulability at home %.3g m^3\n", mh);
    assert_true(mh > 1e-3);
}

static void test_dls(void **state)
{
    (void)state;
    double J[6][KIN_NJ];
    for (int k = 0; k < 200; k++) {
        double q[KIN_NJ], e[6], dq[KIN_NJ];
        rand_q(q);
        kin_jacobian(q, KIN_TOOL_GRIPPER, J);
        if (kin_manipulability(J) < 1e-3)
            continue; /* near a singularity the damping decides, not the oracle */
        for (int r = 0; r < 6; r++)
            e[r] = urand(-0.1, 0.1);
        /* Oracle: with damping ~0 the square Jacobian is inverted, so J dq = e. */
        assert_int_equal(kin_dls((const double(*)[KIN_NJ])J, e, 1e-14, dq), 0);
        for (int r = 0; r < 6; r++) {
            double s = 0;
            for (int c = 0; c < KIN_NJ; c++)
                s += J[r][c] * dq[c];
            assert_true(fabs(s - e[r]) < 1e-5); /* 1e-4 of |e|: a wrist near-singularity */
        }
        /* Damping shortens the step, never lengthens it. */
        double dd[KIN_NJ], n0 = 0, n1 = 0;
        assert_int_equal(kin_dls((const double(*)[KIN_NJ])J, e, 1e-2, dd), 0);
        for (int c = 0; c < KIN_NJ; c++) {
            n0 += dq[c] * dq[c];
            n1 += dd[c] * dd[c];
        }
        assert_true(n1 <= n0 * (1 + 1e-12));
    }
    /* A zero Jacobian without damping is singular: -1 and a zero step. */
    double Z[6][KIN_NJ] = { { 0 } }, e1[6] = { 1, 0, 0, 0, 0, 0 }, dz[KIN_NJ] = { 1, 1, 1, 1, 1, 1 };
    assert_int_equal(kin_dls((const double(*)[KIN_NJ])Z, e1, 0.0, dz), -1);
    for (int c = 0; c < KIN_NJ; c++)
        assert_true(dz[c] == 0.0);
}

static void test_limits(void **state)
{
    (void)state;
    double lo[KIN_NJ], hi[KIN_NJ], qd[KIN_NJ];
    kin_joint_limits(lo, hi);
    kin_joint_speed_limits(qd);
    const double expect_hi[KIN_NJ] = { 2.68, 2.61, 2.61, 2.60, 2.53, 2.60 };
    for (int i = 0; i < KIN_NJ; i++) {
        assert_true(hi[i] == expect_hi[i] && lo[i] == -expect_hi[i]);
        assert_true(qd[i] == (i == 5 ? 3.2 : 1.6));
    }
    double q[KIN_NJ] = { 3.0, -3.0, 0.1, NAN, 2.53, -2.6 };
    assert_int_equal(kin_within_limits(q), 0);
    kin_clamp_to_limits(q);
    assert_true(q[0] == 2.68 && q[1] == -2.61 && q[2] == 0.1 && q[3] == 0.0 && q[4] == 2.53 && q[5] == -2.6);
    assert_int_equal(kin_within_limits(q), 1);
    assert_true(kin_d6(KIN_TOOL_GRIPPER) == 0.235 && kin_d6(KIN_TOOL_FLANGE) == 0.105);
}

#define TESTS(X)                        \
    X(test_fk_matches_urdf)             \
    X(test_fk_flange_and_home)          \
    X(test_chain_points_base_transform) \
    X(test_jacobian_finite_differences) \
    X(test_manipulability)              \
    X(test_dls)                         \
    X(test_limits)
DUET_TEST_MAIN(TESTS)
