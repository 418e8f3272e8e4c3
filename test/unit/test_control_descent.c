/* control: the descent to a part (control.descent, src/plan/iapf.h "Funnel descent") in
 * lockstep with the simulated cell (control_t + simloop, the loop bench-cell runs) on
 * config/scenarios/mixed6.conf (three nuts, three bolts, a nut and a bolt 3.6 cm apart in
 * the middle) and crowd6.conf (three nut-bolt pairs 3.5-4 cm apart), against the paper's
 * ("vertical": stop at the approach point, then straight down):
 *   - "funnel" sorts everything, and sooner;
 *   - it never knocks a part it does not hold (the simulated world's parts: none moves
 *     more than 3 mm across the table before it is first grasped), nor does "vertical";
 *   - while it descends, its fingertips keep funnel_clear_m above the grasp point
 *     (3 mm for the arm's tracking) until they are within funnel_core_m of it;
 *   - descending and closing, they never go more than 1 mm below the grasp point (the
 *     arm follows its command with a lag: with the horizontal braking served first
 *     when only the vertical brakes, the command stayed at 0.19 m/s down to 4 cm over a
 *     bolt and the fingertips went 8.7 mm under its grasp point, onto the table).
 * crowd6 is bench-cell's scene 123462, where a nut's fingers came down on the head of a
 * bolt beside it (29 s until the pick timed out, the bolt pushed aside) before the bolt
 * stood for its axis in the fingers' clearance (grasp.h, test_plan_grasp); the funnel's
 * core itself is checked against its geometry in test_plan_iapf. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "common/config.h"
#include "control/control.h"
#include "plan/fsm.h"
#include "sim/simloop.h"
#include "harness/lockstep/lockstep.h"
#include "harness/test_main.h"

static duet_config_t g_cfg;
static simloop_t g_sim;
static lockstep_t g_ls;

#define RUN_S 60.0
#define MAX_PARTS 16

typedef struct {
    double t_done;        /* s of simulated time to sort all, or RUN_S */
    int sorted, parts;
    int knocked;          /* parts that moved > 3 mm across the table before their grasp */
    double low;           /* m, the deepest the fingertips went under funnel_clear outside the core
                             (-1: never outside it while descending) */
    double dig;           /* m, the deepest they went under the grasp point (DESCEND, CLOSE) */
} descent_seen_t;

static void run(const char *scenario, int descent, descent_seen_t *seen)
{
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &g_cfg, err, sizeof err), 0);
    g_cfg.control.descent = descent;
    const double clear = g_cfg.control.funnel_clear;
    assert_int_equal(lockstep_start(&g_ls, &g_sim, &g_cfg, scenario, err, sizeof err), 0);
    control_t *c = control_create(&g_cfg, err, sizeof err);
    assert_non_null(c);
    memset(seen, 0, sizeof *seen);
    seen->low = -1.0;
    seen->dig = -1.0;
    v3_t grasp_at[2] = { { 0, 0, 0 }, { 0, 0, 0 } };
    int n = world_object_count(g_sim.world);
    assert_true(n > 0 && n <= MAX_PARTS);
    v3_t rest[MAX_PARTS];
    for (int i = 0; i < n; i++) {
        world_object_t o;
        assert_int_equal(world_object(g_sim.world, i, &o), 0);
        rest[i] = o.pose.t;
    }
    int moved[MAX_PARTS] = { 0 };
    const double core = g_cfg.control.funnel_core;
    while (simloop_time(&g_sim) < RUN_S && !simloop_all_sorted(&g_sim)) {
        int ticked = lockstep_tick(&g_ls, c);
        simloop_step(&g_sim);
        if (!ticked)
            continue;
        for (int i = 0; i < n; i++) {
            world_object_t o;
            assert_int_equal(world_object(g_sim.world, i, &o), 0);
            if (o.times_grasped > 0 || o.state != WORLD_ON_TABLE)
                rest[i] = o.pose.t;   /* held (then dropped into a bin) or in it: not knocked */
            else if (!moved[i] && hypot(o.pose.t.x - rest[i].x, o.pose.t.y - rest[i].y) > 0.003)
                moved[i] = 1;   /* across the table: pushed (settling is vertical) */
        }
        for (int a = 0; a < 2; a++) {
            const duet_arm_plan_t *P = &g_ls.out.status.arms[a];
            int phase = control_grip_phase(c, a);
            if (P->state != DUET_ARM_PLAN_T_STATE_GRIP || (phase != FSM_GRIP_DESCEND && phase != FSM_GRIP_CLOSE))
                continue;
            if (phase == FSM_GRIP_DESCEND)
                grasp_at[a] = v3_from_array(P->goal_xyz);   /* the grasp point, also while closing */
            seen->dig = fmax(seen->dig, grasp_at[a].z - P->tool_xyz[2]);
            if (phase != FSM_GRIP_DESCEND)
                continue;
            /* goal_xyz: the grasp point while descending */
            double eh = hypot(P->tool_xyz[0] - P->goal_xyz[0], P->tool_xyz[1] - P->goal_xyz[1]);
            double under = clear - (P->tool_xyz[2] - P->goal_xyz[2]);
            if (eh > core + 0.002 && under > seen->low)
                seen->low = under;
        }
    }
    seen->t_done = simloop_time(&g_sim);
    for (int i = 0; i < n; i++)
        seen->knocked += moved[i];
    int remaining;
    world_sort_counts(g_sim.world, &seen->sorted, &remaining);
    seen->parts = seen->sorted + remaining;
    control_destroy(c);
    simloop_free(&g_sim);
}

static void report(const char *what, const descent_seen_t *s)
{
    print_message("%s: sorted %d/%d in %.2f s, knocked %d, fingers %.1f mm under the clearance outside the core, "
                  "%.1f mm under the grasp point\n", what, s->sorted, s->parts, s->t_done, s->knocked, 1e3 * s->low,
                  1e3 * s->dig);
}

/* Both descents on `scenario`; the funnel sorts all at least min_gain_s sooner. */
static void compare(const char *scenario, double min_gain_s)
{
    descent_seen_t funnel, vertical;
    run(scenario, CONFIG_DESCENT_FUNNEL, &funnel);
    run(scenario, CONFIG_DESCENT_VERTICAL, &vertical);
    report("funnel", &funnel);
    report("vertical", &vertical);
    assert_true(funnel.parts >= 6 && funnel.sorted == funnel.parts && vertical.sorted == vertical.parts);
    assert_true(funnel.t_done < vertical.t_done - min_gain_s);
    assert_int_equal(funnel.knocked, 0);
    assert_int_equal(vertical.knocked, 0);
    assert_true(funnel.low < 0.003);
    assert_true(funnel.dig < 0.001 && vertical.dig < 0.001);
}

static void test_funnel_mixed6(void **state)
{
    (void)state;
    compare("config/scenarios/mixed6.conf", 1.0);   /* 22.17 against 24.45 s */
}

static void test_funnel_crowd6(void **state)
{
    (void)state;
    compare("config/scenarios/crowd6.conf", 1.0);    /* 22.43 against 24.84 s */
}

#define TESTS(X)              \
    X(test_funnel_mixed6)     \
    X(test_funnel_crowd6)
DUET_TEST_MAIN(TESTS)
