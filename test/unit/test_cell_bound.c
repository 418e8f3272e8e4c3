/* cell_bound (tools/bench): the lower bound on a scene's sorting time that bench_cell's
 * efficiency divides by, against numbers worked out by hand and a brute-force search
 * over every order and every split. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "tools/bench/cell_bound.h"
#include "harness/test_main.h"

/* The shipped values: limits 0.3 m/s and 0.4 m/s^2, approach 0.095 m, lift 0.15 m, the
 * simulator's 0.1 m/s finger gap speed, a 15 mm pre-grasp margin, an 85 mm stroke. */
static bound_params_t params(void)
{
    bound_params_t p;
    memset(&p, 0, sizeof p);
    p.v_max = 0.3;
    p.a_max = 0.4;
    p.approach_height = 0.095;
    p.lift_height = 0.15;
    p.gap_speed = 0.1;
    p.pregrasp_margin = 0.015;
    p.stroke = 0.085;
    p.by_class = 1;
    p.arm_class[0] = 1;
    p.arm_class[1] = 0;
    p.reach_min = 0.15;
    p.reach_max = 0.48;
    return p;
}

static void test_move_time(void **st)
{
    (void)st;
    bound_params_t p = params();
    assert_true(bound_move_time(&p, 0.0) == 0.0);
    assert_true(bound_move_time(&p, -1.0) == 0.0);
    /* 0.1 m never reaches 0.3 m/s (needs 0.225 m): 2 sqrt(0.1 / 0.4) = 1 s. */
    assert_true(fabs(bound_move_time(&p, 0.1) - 1.0) < 1e-12);
    /* 0.5 m: 0.5 / 0.3 + 0.3 / 0.4. */
    assert_true(fabs(bound_move_time(&p, 0.5) - (0.5 / 0.3 + 0.75)) < 1e-12);
    /* Continuous where the cruise begins (L = v^2 / a = 0.225 m): 1.5 s both ways. */
    assert_true(fabs(bound_move_time(&p, 0.225) - 1.5) < 1e-12);
    assert_true(fabs(bound_move_time(&p, 0.225 - 1e-9) - 1.5) < 1e-6);
}

static void test_one_part(void **st)
{
    (void)st;
    bound_params_t p = params();
    bound_part_t q = { .grasp = { 0.3, 0.0, 0.01 }, .size = 0.02, .cls = 1 };
    int idx = 0;
    /* start 0.2 m above the approach point: 0.2 + 0.095 m down; fingers 15 mm at
     * 0.1 m/s; up 0.15 m and on 0.1 m to the drop; open 15 mm. */
    v3_t start = v3(0.3, 0.0, 0.01 + 0.095 + 0.2), drop = v3(0.3, 0.0, 0.01 + 0.15 + 0.1);
    double want = (0.295 / 0.3 + 0.75) + 0.15 + (0.25 / 0.3 + 0.75) + 0.15;
    assert_true(fabs(bound_arm_time(&p, start, drop, &q, &idx, 1) - want) < 1e-12);
    /* A part wider than the stroke less the margin: the gap is capped at the stroke. */
    q.size = 0.08;
    want = (0.295 / 0.3 + 0.75) + 0.05 + (0.25 / 0.3 + 0.75) + 0.05;
    assert_true(fabs(bound_arm_time(&p, start, drop, &q, &idx, 1) - want) < 1e-12);
    assert_true(bound_arm_time(&p, start, drop, &q, &idx, 0) == 0.0);
}

/* Brute force: every order of parts[idx], each leg from where the last one ended. */
static double leg_pick(const bound_params_t *p, v3_t from, const bound_part_t *q)
{
    v3_t a = v3(q->grasp.x, q->grasp.y, q->grasp.z + p->approach_height);
    return bound_move_time(p, v3_dist(from, a) + p->approach_height);
}

static double leg_place(const bound_params_t *p, v3_t drop, const bound_part_t *q)
{
    v3_t l = v3(q->grasp.x, q->grasp.y, q->grasp.z + p->lift_height);
    double gap = fmin(q->size + p->pregrasp_margin, p->stroke);
    return 2.0 * (gap - q->size) / p->gap_speed + bound_move_time(p, p->lift_height + v3_dist(l, drop));
}

static double brute(const bound_params_t *p, v3_t start, v3_t drop, const bound_part_t *parts, int *idx, int n,
                    int k)
{
    if (k == n) {
        double t = 0.0;
        v3_t at = start;
        for (int i = 0; i < n; i++) {
            t += leg_pick(p, at, &parts[idx[i]]) + leg_place(p, drop, &parts[idx[i]]);
            at = drop;
        }
        return t;
    }
    double best = INFINITY;
    for (int i = k; i < n; i++) {
        int s = idx[k]; idx[k] = idx[i]; idx[i] = s;
        double t = brute(p, start, drop, parts, idx, n, k + 1);
        if (t < best)
            best = t;
        s = idx[k]; idx[k] = idx[i]; idx[i] = s;
    }
    return best;
}

static bound_part_t g_parts[6];
static void make_parts(void)
{
    const double xy[6][2] = { { 0.45, -0.20 }, { 0.30, 0.25 }, { 0.55, 0.05 },
                              { 0.20, -0.05 }, { 0.45, 0.30 }, { 0.30, -0.25 } };
    for (int i = 0; i < 6; i++) {
        g_parts[i].grasp = v3(xy[i][0], xy[i][1], 0.005 + 0.001 * i);
        g_parts[i].size = 0.01 + 0.004 * i;
        g_parts[i].cls = i % 2;
    }
}

static void test_best_order_is_every_permutation(void **st)
{
    (void)st;
    bound_params_t p = params();
    make_parts();
    v3_t starts[3] = { v3(0.165, -0.07, 0.2), v3(0.6, -0.25, 0.12), v3(0.3, 0.25, 0.3) };
    v3_t drop = v3(0.218, -0.15, 0.2);
    for (int s = 0; s < 3; s++)
        for (int n = 1; n <= 6; n++) {
            int idx[6] = { 0, 1, 2, 3, 4, 5 };
            double want = brute(&p, starts[s], drop, g_parts, idx, n, 0);
            int idx2[6] = { 0, 1, 2, 3, 4, 5 };
            assert_true(fabs(bound_arm_time(&p, starts[s], drop, g_parts, idx2, n) - want) < 1e-9);
        }
}

static bound_arms_t arms(void)
{
    bound_arms_t a;
    a.base[0] = v3(0.0, 0.0, 0.0);
    a.base[1] = v3(0.8, 0.0, 0.0);
    a.start[0] = v3(0.165, -0.07, 0.2);
    a.start[1] = v3(0.8 - 0.165, 0.07, 0.2);
    a.drop[0] = v3(0.218, -0.15, 0.2);
    a.drop[1] = v3(0.8 - 0.218, 0.15, 0.2);
    return a;
}

static void test_scene(void **st)
{
    (void)st;
    bound_params_t p = params();
    bound_arms_t A = arms();
    make_parts();
    /* By class: nuts (1) left, bolts (0) right; the longer arm. */
    int left[3] = { 1, 3, 5 }, right[3] = { 0, 2, 4 };
    int ex = -1;
    double tl = bound_arm_time(&p, A.start[0], A.drop[0], g_parts, left, 3);
    double tr = bound_arm_time(&p, A.start[1], A.drop[1], g_parts, right, 3);
    assert_true(fabs(bound_scene(&p, &A, g_parts, 6, &ex) - fmax(tl, tr)) < 1e-12);
    assert_int_equal(ex, 0);
    /* Nearest: the best of every split the reach allows, by brute force here. */
    p.by_class = 0;
    double best = INFINITY;
    for (unsigned s = 0; s < 64; s++) {
        int ia[2][6], c[2] = { 0, 0 }, ok = 1;
        for (int i = 0; i < 6; i++) {
            int a = (int)((s >> i) & 1u);
            double r = hypot(g_parts[i].grasp.x - A.base[a].x, g_parts[i].grasp.y - A.base[a].y);
            if (r < p.reach_min || r > p.reach_max)
                ok = 0;
            ia[a][c[a]++] = i;
        }
        if (!ok)
            continue;
        double t = fmax(bound_arm_time(&p, A.start[0], A.drop[0], g_parts, ia[0], c[0]),
                        bound_arm_time(&p, A.start[1], A.drop[1], g_parts, ia[1], c[1]));
        best = fmin(best, t);
    }
    double got = bound_scene(&p, &A, g_parts, 6, &ex);
    assert_true(fabs(got - best) < 1e-12);
    assert_true(got <= fmax(tl, tr) + 1e-12);   /* a free split is never slower */
    /* A part out of every arm's reach is left out and counted. */
    g_parts[5].grasp = v3(0.4, 0.9, 0.005);
    got = bound_scene(&p, &A, g_parts, 6, &ex);
    assert_int_equal(ex, 1);
    assert_true(fabs(got - bound_scene(&p, &A, g_parts, 5, NULL)) < 1e-12);
    /* No parts: nothing to do. */
    assert_true(bound_scene(&p, &A, g_parts, 0, &ex) == 0.0 && ex == 0);
}

#define TESTS(X)                            \
    X(test_move_time)                       \
    X(test_one_part)                        \
    X(test_best_order_is_every_permutation) \
    X(test_scene)
DUET_TEST_MAIN(TESTS)
