/* armdist: the 7x7 inter-arm matrix on the paper's two-arm cell, against sampled points,
 * known geometry, the first_seg option and the touch fallback. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>

#include "core/armdist.h"
#include "harness/test_main.h"

static uint64_t rng = 0x13198A2E03707344ull;
static double urand(double lo, double hi)
{
    rng ^= rng >> 12;
    rng ^= rng << 25;
    rng ^= rng >> 27;
    return lo + (hi - lo) * ((double)((rng * 0x2545F4914F6CDD1Dull) >> 11) * 0x1p-53);
}

static void rand_q(double q[KIN_NJ])
{
    double lo[KIN_NJ], hi[KIN_NJ];
    kin_joint_limits(lo, hi);
    for (int i = 0; i < KIN_NJ; i++)
        q[i] = urand(lo[i], hi[i]);
}

/* Distance between two segments by dense sampling of both (an upper bound within
 * the sampling step of the true minimum). */
static double sampled(v3_t p0, v3_t p1, v3_t q0, v3_t q1, int n)
{
    double best = INFINITY;
    for (int i = 0; i <= n; i++) {
        v3_t p = v3_axpy((double)i / n, v3_sub(p1, p0), p0);
        for (int j = 0; j <= n; j++) {
            v3_t q = v3_axpy((double)j / n, v3_sub(q1, q0), q0);
            best = fmin(best, v3_dist(p, q));
        }
    }
    return best;
}

static void test_cell_configurations(void **state)
{
    (void)state;
    /* Right base in the left base frame (paper.md section 5). */
    tf_t left_from_right = tf_make(m3_rotz(M3D_PI), v3(0.761, 0, 0));
    for (int k = 0; k < 300; k++) {
        double ql[KIN_NJ], qr[KIN_NJ];
        rand_q(ql);
        rand_q(qr);
        v3_t L[KIN_NPTS], R[KIN_NPTS];
        kin_chain_points(ql, KIN_TOOL_GRIPPER, tf_identity(), L);
        kin_chain_points(qr, KIN_TOOL_GRIPPER, left_from_right, R);
        armdist_t a;
        armdist_compute(L, R, 0, &a);
        double m = INFINITY;
        for (int i = 0; i < KIN_NSEG; i++)
            for (int j = 0; j < KIN_NSEG; j++) {
                assert_true(a.dist[i][j] >= 0);
                assert_true(fabs(a.dist[i][j] - segdist(L[i], L[i + 1], R[j], R[j + 1]).dist) <= 1e-14);
                m = fmin(m, a.dist[i][j]);
                if (k < 20) { /* sampled check, coarse: step <= 0.3 m / 64 */
                    double sm = sampled(L[i], L[i + 1], R[j], R[j + 1], 64);
                    assert_true(sm >= a.dist[i][j] - 1e-12);
                    assert_true(sm <= a.dist[i][j] + 0.3 / 64);
                }
            }
        assert_true(a.d_min == m);
        assert_true(a.dist[a.seg_left][a.seg_right] == m);
        assert_true(fabs(v3_dist(a.cp_left, a.cp_right) - a.d_min) < 1e-14);
        /* The closest points lie on the named segments. */
        segdist_t r = segdist(L[a.seg_left], L[a.seg_left + 1], R[a.seg_right], R[a.seg_right + 1]);
        assert_true(v3_dist(r.cp, a.cp_left) == 0 && v3_dist(r.cq, a.cp_right) == 0);
        assert_true(fabs(v3_norm(a.away_from_right) - 1) < 1e-14);
        if (a.d_min > 1e-9)
            assert_true(v3_dist(v3_scale(a.away_from_right, a.d_min), v3_sub(a.cp_left, a.cp_right)) < 1e-12);

        /* first_seg = 3: only links from frame 3 to the tool, the rest marked -1. */
        armdist_t b;
        armdist_compute(L, R, 3, &b);
        double m3 = INFINITY;
        for (int i = 0; i < KIN_NSEG; i++)
            for (int j = 0; j < KIN_NSEG; j++) {
                if (i < 3 || j < 3)
                    assert_true(b.dist[i][j] == -1.0);
                else {
                    assert_true(b.dist[i][j] == a.dist[i][j]);
                    m3 = fmin(m3, b.dist[i][j]);
                }
            }
        assert_true(b.d_min == m3 && b.d_min >= a.d_min);
        assert_true(b.seg_left >= 3 && b.seg_right >= 3);
    }
}

static void straight_chain(double x, double y, v3_t pts[KIN_NPTS])
{
    for (int i = 0; i < KIN_NPTS; i++)
        pts[i] = v3(x, y, 0.1 * i);
}

static void test_known_geometry_and_fallbacks(void **state)
{
    (void)state;
    v3_t L[KIN_NPTS], R[KIN_NPTS];
    armdist_t a;
    /* Two vertical chains 1 m apart along x: d_min 1, direction right -> left = -x. */
    straight_chain(0, 0, L);
    straight_chain(1, 0, R);
    armdist_compute(L, R, 0, &a);
    assert_true(fabs(a.d_min - 1) < 1e-15);
    assert_true(v3_dist(a.away_from_right, v3(-1, 0, 0)) < 1e-15);
    assert_true(a.seg_left == 0 && a.seg_right == 0); /* ties: first pair */

    /* Touching: the left tool segment crosses the right arm's segment 3. Fallback: the
     * direction between the tool points. */
    straight_chain(0, 0, R);
    straight_chain(0.5, 0.5, L);
    L[6] = v3(-0.2, 0, 0.35);
    L[7] = v3(0.2, 0, 0.35);
    armdist_compute(L, R, 0, &a);
    assert_true(a.d_min >= 0 && a.d_min < 1e-15);
    assert_true(a.seg_left == 6 && a.seg_right == 3);
    assert_true(v3_dist(a.away_from_right, v3_unit_or(v3_sub(L[7], R[7]), v3(0, 0, 0))) < 1e-15);

    /* Everything coincident: +x, still finite. */
    straight_chain(0, 0, L);
    straight_chain(0, 0, R);
    armdist_compute(L, R, 0, &a);
    assert_true(a.d_min >= 0 && a.d_min < 1e-15);
    assert_true(v3_dist(a.away_from_right, v3(1, 0, 0)) == 0);

    /* Out-of-range first_seg is clamped. */
    straight_chain(0, 0, L);
    straight_chain(1, 0, R);
    armdist_compute(L, R, 99, &a);
    assert_true(a.seg_left == 6 && a.seg_right == 6 && fabs(a.d_min - 1) < 1e-15);
    assert_true(a.dist[5][6] == -1.0 && a.dist[6][6] >= 0);
    armdist_compute(L, R, -4, &a);
    assert_true(a.dist[0][0] >= 0);
}

#define TESTS(X)                         \
    X(test_cell_configurations)          \
    X(test_known_geometry_and_fallbacks)
DUET_TEST_MAIN(TESTS)
