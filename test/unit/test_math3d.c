/* math3d: identities, round trips, the small-angle and 180-degree axis-angle cases. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>

#include "core/math3d.h"
#include "harness/test_main.h"

static double frand(double lo, double hi) { return lo + (hi - lo) * (rand() / (double)RAND_MAX); }

static v3_t rand_unit(void)
{
    for (;;) {
        v3_t v = v3(frand(-1, 1), frand(-1, 1), frand(-1, 1));
        double n = v3_norm(v);
        if (n > 0.1 && n <= 1.0)
            return v3_scale(v, 1.0 / n);
    }
}

static double m3_maxdiff(m3_t a, m3_t b)
{
    double d = 0;
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            d = fmax(d, fabs(a.m[i][j] - b.m[i][j]));
    return d;
}

static void test_orthonormal_rotations(void **state)
{
    (void)state;
    srand(1);
    for (int k = 0; k < 1000; k++) {
        m3_t R = m3_from_euler(v3(frand(-M3D_PI, M3D_PI), frand(-M3D_PI, M3D_PI), frand(-M3D_PI, M3D_PI)));
        assert_true(m3_maxdiff(m3_mul(R, m3_transpose(R)), m3_identity()) < 1e-14);
        assert_true(fabs(m3_det(R) - 1.0) < 1e-14);
    }
}

/* m3_z_along: a proper rotation whose z column is the direction given, for every
 * direction (near world x too, where it picks y as the reference), and +z for none. */
static void test_z_along(void **state)
{
    (void)state;
    srand(5);
    const v3_t fixed[] = { v3(1, 0, 0), v3(-1, 0, 0), v3(0.95, 0.05, 0.1), v3(0, 0, -2), v3(0, 3, 0) };
    for (int k = 0; k < 1005; k++) {
        v3_t d = k < 5 ? fixed[k] : v3_scale(rand_unit(), frand(0.01, 5.0));
        m3_t R = m3_z_along(d);
        assert_true(m3_maxdiff(m3_mul(R, m3_transpose(R)), m3_identity()) < 1e-14);
        assert_true(fabs(m3_det(R) - 1.0) < 1e-14);
        assert_true(v3_dist(m3_col(R, 2), v3_scale(d, 1.0 / v3_norm(d))) < 1e-14);
    }
    m3_t R0 = m3_z_along(v3(0, 0, 0));
    assert_true(v3_dist(m3_col(R0, 2), v3(0, 0, 1)) < 1e-15 && fabs(m3_det(R0) - 1.0) < 1e-15);
}

static void test_euler_round_trip(void **state)
{
    (void)state;
    srand(2);
    for (int k = 0; k < 1000; k++) {
        v3_t e = v3(frand(-M3D_PI, M3D_PI), frand(-1.5, 1.5), frand(-M3D_PI, M3D_PI));
        v3_t e2 = m3_to_euler(m3_from_euler(e));
        assert_true(fabs(ang_wrap(e.x - e2.x)) < 1e-9);
        assert_true(fabs(e.y - e2.y) < 1e-9);
        assert_true(fabs(ang_wrap(e.z - e2.z)) < 1e-9);
    }
    /* Gimbal lock: the matrix must still round-trip. */
    m3_t R = m3_from_euler(v3(0.3, M3D_PI / 2, -0.4));
    assert_true(m3_maxdiff(m3_from_euler(m3_to_euler(R)), R) < 1e-12);
    /* Kortex convention: tool pointing down, Euler (0, -180, yaw) degrees. */
    R = m3_from_euler(v3(M3D_PI, 0, 0));
    assert_true(fabs(R.m[2][2] + 1.0) < 1e-15);
}

static void test_rotvec_round_trip(void **state)
{
    (void)state;
    srand(3);
    for (int k = 0; k < 1000; k++) {
        v3_t axis = rand_unit();
        double a = frand(0, M3D_PI - 1e-6);
        m3_t R = m3_from_axis_angle(axis, a);
        v3_t rv = m3_to_rotvec(R);
        assert_true(v3_dist(rv, v3_scale(axis, a)) < 1e-9);
        assert_true(m3_maxdiff(m3_from_rotvec(rv), R) < 1e-12);
    }
}

static void test_rotvec_small_and_pi(void **state)
{
    (void)state;
    /* Identity and tiny angles: no NaN, linear in the angle. */
    v3_t rv = m3_to_rotvec(m3_identity());
    assert_true(v3_norm(rv) == 0.0);
    for (double a = 1e-12; a < 1e-3; a *= 10) {
        rv = m3_to_rotvec(m3_rotz(a));
        assert_true(fabs(rv.z - a) < 1e-15 + a * 1e-9);
        assert_true(fabs(rv.x) < 1e-18 && fabs(rv.y) < 1e-18);
    }
    /* 180 degrees about several axes: angle pi, the axis up to sign. */
    v3_t axes[] = {v3(1, 0, 0), v3(0, 1, 0), v3(0, 0, 1), v3(0.6, 0.8, 0), v3(-0.48, 0.6, 0.64)};
    for (size_t i = 0; i < sizeof axes / sizeof axes[0]; i++) {
        v3_t ax = v3_unit_or(axes[i], v3(1, 0, 0));
        rv = m3_to_rotvec(m3_from_axis_angle(ax, M3D_PI));
        assert_true(fabs(v3_norm(rv) - M3D_PI) < 1e-9);
        assert_true(fabs(fabs(v3_dot(v3_scale(rv, 1.0 / M3D_PI), ax)) - 1.0) < 1e-9);
        assert_true(m3_maxdiff(m3_from_rotvec(rv), m3_from_axis_angle(ax, M3D_PI)) < 1e-9);
    }
}

static void test_quaternion_round_trip(void **state)
{
    (void)state;
    srand(4);
    for (int k = 0; k < 1000; k++) {
        m3_t A = m3_from_axis_angle(rand_unit(), frand(0, M3D_PI));
        m3_t B = m3_from_axis_angle(rand_unit(), frand(0, M3D_PI));
        assert_true(m3_maxdiff(quat_to_m3(quat_from_m3(A)), A) < 1e-12);
        m3_t AB = quat_to_m3(quat_mul(quat_from_m3(A), quat_from_m3(B)));
        assert_true(m3_maxdiff(AB, m3_mul(A, B)) < 1e-12);
    }
}

static void test_transforms(void **state)
{
    (void)state;
    srand(5);
    for (int k = 0; k < 200; k++) {
        tf_t a = tf_from_xyz_euler(v3(frand(-1, 1), frand(-1, 1), frand(-1, 1)),
                                   v3(frand(-3, 3), frand(-1.5, 1.5), frand(-3, 3)));
        v3_t p = v3(frand(-1, 1), frand(-1, 1), frand(-1, 1));
        v3_t back = tf_apply(tf_inverse(a), tf_apply(a, p));
        assert_true(v3_dist(back, p) < 1e-14);
        double m[16];
        tf_to_m44(a, m);
        tf_t b = tf_from_m44(m);
        assert_true(m3_maxdiff(a.R, b.R) == 0.0 && v3_dist(a.t, b.t) == 0.0);
        tf_t i = tf_mul(a, tf_inverse(a));
        assert_true(m3_maxdiff(i.R, m3_identity()) < 1e-14 && v3_norm(i.t) < 1e-14);
    }
    /* The paper's right base in left base: (0.761, 0, 0), rotated 180 deg about z. */
    tf_t lr = tf_make(m3_rotz(M3D_PI), v3(0.761, 0, 0));
    v3_t p = tf_apply(lr, v3(0.1, 0.2, 0.3));
    assert_true(v3_dist(p, v3(0.661, -0.2, 0.3)) < 1e-15);
}

static void test_angles(void **state)
{
    (void)state;
    assert_true(ang_wrap(M3D_PI) == M3D_PI);
    assert_true(fabs(ang_wrap(-M3D_PI) - M3D_PI) < 1e-15);
    assert_true(fabs(ang_wrap(7.0) - (7.0 - 2 * M3D_PI)) < 1e-15);
    assert_true(ang_wrap(NAN) == 0.0);
    /* Nearest equivalent of 170 deg modulo 180 to 0 is -10 deg. */
    double d = ang_nearest_equivalent(170 * M3D_PI / 180, M3D_PI, 0.0);
    assert_true(fabs(d + 10 * M3D_PI / 180) < 1e-12);
    /* Hexagon (60 deg): 50 deg nearest to 0 is -10 deg. */
    d = ang_nearest_equivalent(50 * M3D_PI / 180, M3D_PI / 3, 0.0);
    assert_true(fabs(d + 10 * M3D_PI / 180) < 1e-12);
}

static void test_vector_helpers(void **state)
{
    (void)state;
    v3_t f = v3(9, 9, 9);
    assert_true(v3_dist(v3_unit_or(v3(0, 0, 0), f), f) == 0.0);
    assert_true(v3_dist(v3_unit_or(v3(NAN, 0, 0), f), f) == 0.0);
    assert_true(fabs(v3_norm(v3_clamp_norm(v3(3, 4, 0), 1.0)) - 1.0) < 1e-15);
    assert_true(v3_dist(v3_clamp_norm(v3(0.3, 0.4, 0), 1.0), v3(0.3, 0.4, 0)) == 0.0);
    assert_true(!v3_isfinite(v3(INFINITY, 0, 0)));
}

#define TESTS(X)                  \
    X(test_orthonormal_rotations) \
    X(test_z_along)               \
    X(test_euler_round_trip)      \
    X(test_rotvec_round_trip)     \
    X(test_rotvec_small_and_pi)   \
    X(test_quaternion_round_trip) \
    X(test_transforms)            \
    X(test_angles)                \
    X(test_vector_helpers)
DUET_TEST_MAIN(TESTS)
