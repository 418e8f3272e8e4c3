/* grasp: the grasp point's floor, the pre-grasp opening against the finger-gap formula
 * and its clamps, the neighbour set (radius, self, held and unused tracks left out), and
 * the wrist yaw held between grasps: kept inside the margin, turned near a limit so that
 * the predicted joint 6 ends exactly GRASP_WRIST_RECENTRE inside it, the turn capped. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "plan/grasp.h"
#include "harness/test_main.h"

static void test_grasp_point(void **st)
{
    (void)st;
    v3_t p = grasp_point(v3(0.3, -0.1, 0.012), 0.004, 0.010);
    assert_true(p.x == 0.3 && p.y == -0.1 && fabs(p.z - 0.016) < 1e-15);
    p = grasp_point(v3(0.3, -0.1, 0.002), 0.004, 0.010);   /* below the floor: the floor */
    assert_true(p.z == 0.010);
}

static void test_pregrasp(void **st)
{
    (void)st;
    /* 85 mm stroke: a 20 mm part + 15 mm margin opens to a 35 mm gap. */
    assert_true(fabs(grasp_pregrasp(0.020, 0.015, 0.085) - (1.0 - 0.035 / 0.085)) < 1e-15);
    /* A tiny part: never closed beyond GRASP_PREGRASP_MAX. */
    assert_true(grasp_pregrasp(0.0, 0.0, 0.085) == GRASP_PREGRASP_MAX);
    /* A part wider than the stroke: fully open. */
    assert_true(grasp_pregrasp(0.09, 0.015, 0.085) == 0.0);
}

static void test_neighbours(void **st)
{
    (void)st;
    static alloc_t a;
    memset(&a, 0, sizeof a);
    const double pos[6][2] = { { 0.30, 0.00 },     /* the part */
                               { 0.35, 0.05 },     /* 70.7 mm: a neighbour */
                               { 0.399, 0.00 },    /* 99 mm: a neighbour */
                               { 0.30, 0.101 },    /* 101 mm: too far */
                               { 0.31, 0.00 },     /* held by a grasp: left out */
                               { 0.29, 0.00 } };   /* an unused slot: left out */
    for (int k = 0; k < 6; k++) {
        a.tracks[k].used = k != 5;
        a.tracks[k].id = 10 + k;
        a.tracks[k].held = k == 4;
        a.tracks[k].xyz = v3(pos[k][0], pos[k][1], 0.01);
    }
    double nb[ALLOC_MAX_TRACKS][2];
    int n = grasp_neighbours(&a, &a.tracks[0], nb);
    assert_int_equal(n, 2);
    assert_true(fabs(nb[0][0] - 0.05) < 1e-12 && fabs(nb[0][1] - 0.05) < 1e-12);
    assert_true(fabs(nb[1][0] - 0.099) < 1e-12 && nb[1][1] == 0.0);
}

static void test_wrist_yaw(void **st)
{
    (void)st;
    const double q6_max = 2.60, lim = q6_max - GRASP_WRIST_MARGIN;
    /* Well inside: the held yaw stays, whatever it is. */
    assert_true(grasp_wrist_yaw(0.7, 0.2, 1.0, -1.0, q6_max) == 0.7);
    assert_true(grasp_wrist_yaw(-2.0, 0.0, lim - 0.3, 1.0, q6_max) == -2.0);
    /* Near the limit at the goal (tool down, q6 = 2.5 with the current yaw 0.1 held):
     * the new yaw puts joint 6 at lim - GRASP_WRIST_RECENTRE there. */
    for (int s = 0; s < 2; s++) {
        double per = s ? 1.0 : -1.0, q6_goal = s ? -2.5 : 2.5, yaw_cur = 0.1;
        double y = grasp_wrist_yaw(yaw_cur, yaw_cur, q6_goal, per, q6_max);
        double q6_new = q6_goal + per * ang_wrap(y - yaw_cur);
        double want = q6_goal > 0 ? lim - GRASP_WRIST_RECENTRE : -(lim - GRASP_WRIST_RECENTRE);
        assert_true(fabs(q6_new - want) < 1e-12);
    }
    /* Held yaw 3 rad away from the current one: predicted q6 beyond the limit, and the
     * turn back is capped at GRASP_WRIST_TURN_MAX. */
    double y = grasp_wrist_yaw(0.0, 0.0, 6.0, 1.0, q6_max);
    assert_true(fabs(ang_wrap(y - 0.0) - (-GRASP_WRIST_TURN_MAX)) < 1e-12);
    /* A NaN prediction leaves the held yaw alone. */
    assert_true(grasp_wrist_yaw(0.5, 0.0, NAN, 1.0, q6_max) == 0.5);
}

#define TESTS(X)        \
    X(test_grasp_point) \
    X(test_pregrasp)    \
    X(test_neighbours)  \
    X(test_wrist_yaw)
DUET_TEST_MAIN(TESTS)
