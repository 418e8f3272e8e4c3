/* control on a late cell, in lockstep with the simulated cell (control_t + simloop):
 * arm states reach the planner late and its commands reach the arms late
 * (lockstep's delay lines), as on a loaded machine (two busy loops on a 2-core box:
 * ARM_STATE 30 ms after its feedback, duet-sim behind real time) or a distant arm.
 * The planner moves the tool on by its velocity for the feedback's age (control.c,
 * stage_sense), and a tool that overshoots the grasp point and rebounds does not close
 * its fingers on the way back up (fsm.c, at_grasp_point): in the default scene and the
 * fault drills' scene, with states 0-60 ms and commands 0-30 ms late, all is sorted, no
 * grasp fails, no part is lifted off the table twice, and the latest case takes at most
 * LATE_SLOWDOWN_MAX times as long as the punctual one; six crowded parts are all sorted
 * with one failed grasp at most, as fast. The parts lifted are the simulator's
 * (times_grasped); the grasp failures are the planner's count (control_stats). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common/config.h"
#include "control/control.h"
#include "sim/simloop.h"
#include "harness/lockstep/lockstep.h"
#include "harness/test_main.h"

static duet_config_t g_cfg;
static simloop_t g_sim;
static lockstep_t g_ls;

typedef struct {
    int parts, sorted, lifted_twice, grasp_failures;
    double t_done;
} late_seen_t;

static void run(const char *scenario, int state_delay, int cmd_delay, late_seen_t *seen)
{
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &g_cfg, err, sizeof err), 0);
    assert_int_equal(lockstep_start(&g_ls, &g_sim, &g_cfg, scenario, err, sizeof err), 0);
    g_ls.state_delay_ticks = state_delay;
    g_ls.cmd_delay_ticks = cmd_delay;
    control_t *c = control_create(&g_cfg, err, sizeof err);
    assert_non_null(c);
    memset(seen, 0, sizeof *seen);
    while (simloop_time(&g_sim) < 120.0 && !simloop_all_sorted(&g_sim)) {
        lockstep_tick(&g_ls, c);
        simloop_step(&g_sim);
    }
    seen->t_done = simloop_time(&g_sim);
    int n = world_object_count(g_sim.world);
    for (int i = 0; i < n; i++) {
        world_object_t o;
        assert_int_equal(world_object(g_sim.world, i, &o), 0);
        seen->lifted_twice += o.times_grasped > 1;
    }
    int remaining;
    world_sort_counts(g_sim.world, &seen->sorted, &remaining);
    seen->parts = seen->sorted + remaining;
    seen->grasp_failures = (int)control_stats(c)->grasp_failures;
    control_destroy(c);
    simloop_free(&g_sim);
    print_message("%s, states %d ms late, commands %d ms late: sorted %d/%d in %.2f s, %d grasp failures, "
                  "%d parts lifted twice\n", scenario, 10 * state_delay, 10 * cmd_delay, seen->sorted, seen->parts,
                  seen->t_done, seen->grasp_failures, seen->lifted_twice);
}

/* The most the latest case may take over the scene on time: the planner puts the tool
 * where its late feedback says it is now (control.c, stage_sense): 1.13, 1.21 and 1.06
 * for the three scenes; braking from where the tool was, 1.58, 2.04 and 1.53. */
#define LATE_SLOWDOWN_MAX 1.3
/* States up to 60 ms late and commands up to 30 ms late (a bus at 2x CPU load was seen
 * at 30 ms; the arms' own inactivity stop is at 100 ms, config/common.conf). */
#define N_LATE 4
static const int STATE_DELAY[N_LATE] = { 0, 2, 4, 6 }, CMD_DELAY[N_LATE] = { 0, 1, 2, 3 };   /* ticks, 10 ms */

/* The default scene and the fault drills' scene: every grasp holds at each lateness. */
static void test_late_cell_grasps_hold(void **st)
{
    (void)st;
    static const char *const scen[] = { "config/scenarios/default.conf", "config/scenarios/faults4.conf" };
    for (int k = 0; k < 2; k++) {
        double t_done[N_LATE];
        for (int d = 0; d < N_LATE; d++) {
            late_seen_t s;
            run(scen[k], STATE_DELAY[d], CMD_DELAY[d], &s);
            assert_true(s.parts > 0 && s.sorted == s.parts);
            assert_int_equal(s.grasp_failures, 0);
            assert_int_equal(s.lifted_twice, 0);
            t_done[d] = s.t_done;
        }
        assert_true(t_done[N_LATE - 1] <= LATE_SLOWDOWN_MAX * t_done[0]);
    }
}

/* Six parts within centimetres of each other: everything sorted at each lateness, a
 * grasp lost to a neighbour at most once in the four runs' 24 grasps, and not much
 * slower when late. */
static void test_late_crowd_sorts(void **st)
{
    (void)st;
    int failures = 0;
    double t_done[N_LATE];
    for (int d = 0; d < N_LATE; d++) {
        late_seen_t s;
        run("config/scenarios/crowd6.conf", STATE_DELAY[d], CMD_DELAY[d], &s);
        assert_true(s.parts == 6 && s.sorted == s.parts);
        failures += s.grasp_failures;
        t_done[d] = s.t_done;
    }
    assert_true(failures <= 1);
    assert_true(t_done[N_LATE - 1] <= LATE_SLOWDOWN_MAX * t_done[0]);
}

#define TESTS(X)                      \
    X(test_late_cell_grasps_hold)     \
    X(test_late_crowd_sorts)
DUET_TEST_MAIN(TESTS)
