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
#include "plan/pd.h"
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
    for (int k = 0; k < 6; k++)
        a.tracks[k].cls = ALLOC_CLASS_NUT;
    double nb[GRASP_NB_MAX][2];
    int n = grasp_neighbours(&a, &a.tracks[0], nb);
    assert_int_equal(n, 2);
    assert_true(fabs(nb[0][0] - 0.05) < 1e-12 && fabs(nb[0][1] - 0.05) < 1e-12);
    assert_true(fabs(nb[1][0] - 0.099) < 1e-12 && nb[1][1] == 0.0);
    /* A bolt neighbour is its axis: 5 points to GRASP_BOLT_HALF_M either side along its
     * yaw, the middle one its centre. */
    a.tracks[1].cls = ALLOC_CLASS_BOLT;
    a.tracks[1].yaw = 0.5;
    n = grasp_neighbours(&a, &a.tracks[0], nb);
    assert_int_equal(n, GRASP_NB_PER_PART + 1);
    for (int j = 0; j < GRASP_NB_PER_PART; j++) {
        double s = GRASP_BOLT_HALF_M * (j - 2) / 2.0;
        assert_true(fabs(nb[j][0] - (0.05 + s * cos(0.5))) < 1e-12 && fabs(nb[j][1] - (0.05 + s * sin(0.5))) < 1e-12);
    }
    assert_true(fabs(nb[GRASP_NB_PER_PART][0] - 0.099) < 1e-12);
}

/* Top view: does a finger (a 10 x 20 mm box, sim/world.c FINGER_THICK x FINGER_WIDTH,
 * its inner face half_gap from the tool axis along d) touch a lying M10 x 40 bolt (the
 * shank, 20 mm either side of the centre along its axis u, radius 5 mm; the head, ISO
 * 4017 k = 6.4 mm, past the shank's -u end: a disc of its 9.2 mm corner radius)?
 * Returns the clearance (m, < 0: contact), by brute force over the box. */
static double finger_to_bolt(double nx, double ny, double dx, double dy, double half_gap, double bx, double by,
                             double ux, double uy)
{
    double best = INFINITY;
    for (int i = 0; i <= 10; i++)
        for (int j = -10; j <= 10; j++) {
            double a = half_gap + 0.001 * i, b = 0.001 * j;
            double px = nx + a * dx - b * dy - bx, py = ny + a * dy + b * dx - by;
            double along = fmax(-0.02, fmin(0.02, px * ux + py * uy));
            double shank = hypot(px - along * ux, py - along * uy) - 0.005;
            double head = hypot(px + 0.0232 * ux, py + 0.0232 * uy) - 0.0092;
            best = fmin(best, fmin(shank, head));
        }
    return best;
}

/* The scene where a nut's fingers came down on a bolt (bench-cell scene 123462,
 * config/scenarios/crowd6.conf: an M10 nut, the M10 x 40 bolt's centre 40 mm off, its
 * head towards the nut, axis at 171.7 deg): of the nut's six grasp yaws, the one chosen
 * keeps both fingers off the bolt (the oracle above), whatever yaw the wrist starts
 * from. With the bolt's centre alone standing for it, some start yaws put a finger on
 * its head (the test_control_descent run that stood 29 s on it). */
static void test_fingers_clear_a_bolt(void **st)
{
    (void)st;
    static alloc_t a;
    memset(&a, 0, sizeof a);
    const double nut[2] = { 0.426, 0.148 }, bolt[2] = { 0.391, 0.128 }, axis = 171.7 * M3D_PI / 180.0;
    for (int k = 0; k < 2; k++) {
        a.tracks[k].used = 1;
        a.tracks[k].id = k;
        a.tracks[k].cls = k ? ALLOC_CLASS_BOLT : ALLOC_CLASS_NUT;
        a.tracks[k].xyz = k ? v3(bolt[0], bolt[1], 0.005) : v3(nut[0], nut[1], 0.004);
        a.tracks[k].yaw = k ? axis : 0.3;
    }
    const double half_gap = 0.5 * (0.016 + 0.015), close_offset = M3D_PI / 2, period = M3D_PI / 3;
    double worst[2] = { INFINITY, INFINITY };
    for (int centre_only = 0; centre_only < 2; centre_only++) {
        double nb[GRASP_NB_MAX][2];
        int n = grasp_neighbours(&a, &a.tracks[0], nb);
        if (centre_only) {
            nb[0][0] = bolt[0] - nut[0];
            nb[0][1] = bolt[1] - nut[1];
            n = 1;
        }
        for (int s = 0; s < 72; s++) {
            double yaw_cur = -M3D_PI + s * M3D_PI / 36.0;
            double y = pd_grasp_yaw_clear(0.3, period, M3D_PI / 6, yaw_cur, 0.0, -2.6, 2.6, 0.2, -1.0,
                                          (const double(*)[2])nb, n, half_gap, close_offset, 0.03);
            for (int f = -1; f <= 1; f += 2) {
                double dx = f * cos(y + close_offset), dy = f * sin(y + close_offset);
                worst[centre_only] = fmin(worst[centre_only], finger_to_bolt(nut[0], nut[1], dx, dy, half_gap, bolt[0],
                                                                             bolt[1], cos(axis), sin(axis)));
            }
        }
    }
    print_message("finger to bolt: %.1f mm (its centre alone: %.1f mm)\n", 1e3 * worst[0], 1e3 * worst[1]);
    assert_true(worst[0] > 0.002);
    assert_true(worst[1] < 0.0);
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
    X(test_fingers_clear_a_bolt) \
    X(test_wrist_yaw)
DUET_TEST_MAIN(TESTS)
