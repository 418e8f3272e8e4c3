/* The whole cell: duet-sim, two duet-kortex, duet-detector and duet-control under the
 * launcher, over LCM in the private namespace. Mid-run each of duet-control,
 * duet-detector, one duet-kortex and duet-sim is killed with SIGKILL, one after the
 * other; then:
 * - the arms stay attended: no arm runs on a non-zero twist for more than 150 ms
 *   without a newer command or a halt (zero twist, Stop, or the arm's own stop when
 *   its session closes), measured by duet-sim in sim time (SIM_TRUTH max_cmd_gap_us);
 * - the launcher restarts the process (a new pid in its heartbeat);
 * - sorting completes (the launcher exits 0), every part in its right bin, none lost,
 *   none picked twice, no arm-arm contact.
 * Then malformed bus input is rejected and counted, with no motion outside the limits.
 * The speed limits are checked where each process's own clamp acts: every twist
 * duet-control sends (ARM_TWIST_*, its clamp to limits.*) and the simulated arm's
 * tool speed (SIM_TRUTH, the arm's own clamp). The driver's clamp never acts here
 * (the planner's twists are within it): test_cell_bad_input checks it on the wire. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/bus.h"
#include "common/clock.h"
#include "common/config.h"
#include "duet_sim_truth_t.h"
#include "duet_twist_cmd_t.h"
#include "harness/fixture.h"
#include "harness/harness.h"
#include "harness/test_main.h"

#define NPROC 6
static const char *const k_names[NPROC] = {"duet-sim", "duet-kortex-left", "duet-kortex-right", "duet-detector",
                                           "duet-control", "duet-probe"};

typedef struct {
    harness_truth_t t;          /* the latest SIM_TRUTH */
    int64_t last_motion[2], halt[2], max_gap[2];
    double  max_speed[2];
    int     pid[NPROC];
    int64_t rx_rejected[NPROC];
    int     hb_ok[NPROC];
    int     n_twist;
    double  max_cmd_linear, max_cmd_angular;   /* largest twist duet-control sent */
} cell_t;

static cell_t g;

static void on_truth(const lcm_recv_buf_t *rb, const char *ch, const duet_sim_truth_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    harness_truth_take(&g.t, m);
    for (int a = 0; a < 2; a++) {
        g.last_motion[a] = m->last_motion_sim_us[a];
        g.halt[a] = m->halt_sim_us[a];
        g.max_gap[a] = m->max_cmd_gap_us[a];
        if (m->tool_speed[a] > g.max_speed[a])
            g.max_speed[a] = m->tool_speed[a];
    }
}

static void on_heartbeat(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    for (int i = 0; i < NPROC; i++)
        if (strcmp(m->process, k_names[i]) == 0) {
            g.pid[i] = m->pid;
            g.rx_rejected[i] = m->rx_rejected;
            g.hb_ok[i] = m->state == DUET_HEARTBEAT_T_OK;
        }
}

static void on_twist(const lcm_recv_buf_t *rb, const char *ch, const duet_twist_cmd_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    double l = sqrt(m->linear[0] * m->linear[0] + m->linear[1] * m->linear[1] + m->linear[2] * m->linear[2]);
    double w = sqrt(m->angular[0] * m->angular[0] + m->angular[1] * m->angular[1] + m->angular[2] * m->angular[2]);
    g.n_twist++;
    if (!(l <= g.max_cmd_linear)) g.max_cmd_linear = l;   /* NaN counts as over */
    if (!(w <= g.max_cmd_angular)) g.max_cmd_angular = w;
}

static int index_of(const char *name)
{
    for (int i = 0; i < NPROC; i++)
        if (strcmp(name, k_names[i]) == 0)
            return i;
    return -1;
}

typedef struct { int sorted_at_least; } progress_t;
static int sorted_reached(void *ctx) { return g.t.have && g.t.sorted >= ((progress_t *)ctx)->sorted_at_least; }

typedef struct { int idx; int old_pid; } restart_t;
static int restarted(void *ctx)
{
    restart_t *r = ctx;
    return g.pid[r->idx] > 0 && g.pid[r->idx] != r->old_pid;
}

static int some_arm_moving(void *ctx)
{
    (void)ctx;
    for (int a = 0; a < 2; a++)
        if (g.last_motion[a] >= 0 && g.halt[a] < 0)
            return 1;
    return 0;
}

static int part_in_gripper(void *ctx)
{
    (void)ctx;
    for (int i = 0; i < g.t.nobj; i++)
        if (g.t.obj[i].state == DUET_SIM_OBJECT_T_STATE_GRASPED)
            return 1;
    return 0;
}

static lcm_t *g_lcm;
static harness_proc_t *g_launcher;

/* Kills `name` with SIGKILL while an arm is moving and waits for the restart. Then
 * checks the safety property the deadman exists for: no arm ran on a non-zero twist
 * for more than 150 ms without a newer command or a halt (zero twist, Stop, or the
 * arm's own stop when its session closed), as duet-sim measured it in sim time. */
static void kill_and_check(const char *name, int while_moving)
{
    int idx = index_of(name);
    assert_true(idx >= 0);
    if (while_moving)
        assert_int_equal(harness_pump(g_lcm, some_arm_moving, NULL, 60000000), 0);
    int pid = g.pid[idx];
    assert_true(pid > 0);
    fprintf(stderr, "  killing %s (pid %d) at sim t = %.2f s; left %s, right %s\n", name, pid, g.t.sim_us * 1e-6,
            g.halt[0] < 0 && g.last_motion[0] >= 0 ? "moving" : "still",
            g.halt[1] < 0 && g.last_motion[1] >= 0 ? "moving" : "still");
    assert_int_equal(kill(pid, SIGKILL), 0);
    restart_t r = {idx, pid};
    assert_int_equal(harness_pump(g_lcm, restarted, &r, 30000000), 0);
    fprintf(stderr, "  %s restarted as pid %d\n", name, g.pid[idx]);
    harness_pump(g_lcm, NULL, NULL, 1000000);
    for (int a = 0; a < 2; a++) {
        fprintf(stderr, "  %s arm: longest unattended motion so far %.1f ms\n", a ? "right" : "left",
                g.max_gap[a] * 1e-3);
        assert_true(g.max_gap[a] <= 150000);
    }
}

static void test_cell_survives_kills(void **state)
{
    (void)state;
    char run_dir[512];
    /* DUET_TEST_RUN_DIR keeps the run (logs, journal, plots input) for a post-mortem. */
    const char *keep = getenv("DUET_TEST_RUN_DIR");
    snprintf(run_dir, sizeof run_dir, "%s", keep && keep[0] ? keep : "");
    if (!run_dir[0])
        snprintf(run_dir, sizeof run_dir, "%s/run", harness_tmpdir());
    g_lcm = bus_open(NULL);
    assert_non_null(g_lcm);
    duet_sim_truth_t_subscribe(g_lcm, BUS_CH_SIM_TRUTH, on_truth, NULL);
    duet_heartbeat_t_subscribe(g_lcm, BUS_CH_HEARTBEAT, on_heartbeat, NULL);
    duet_twist_cmd_t_subscribe(g_lcm, "ARM_TWIST_.*", on_twist, NULL);
    const char *argv[] = {"tools/launcher", "--headless", "--no-plots", "--scenario", "config/scenarios/faults4.conf",
                          "--run-dir", run_dir, "--time-limit", "900", NULL};
    g_launcher = harness_spawn(argv, "launcher: duet-control ready", 120000000);
    assert_non_null(g_launcher);

    /* Each kill happens while the cell is busy, after it recovered from the last. */
    progress_t p1 = {1};
    assert_int_equal(harness_pump(g_lcm, sorted_reached, &p1, 240000000), 0);
    kill_and_check("duet-control", 1);
    assert_int_equal(harness_pump(g_lcm, some_arm_moving, NULL, 60000000), 0);
    kill_and_check("duet-detector", 0);
    progress_t p2 = {2};
    assert_int_equal(harness_pump(g_lcm, sorted_reached, &p2, 240000000), 0);
    kill_and_check("duet-kortex-left", 1);
    /* The simulator dies while an arm carries a part: it must come back in the gripper. */
    assert_int_equal(harness_pump(g_lcm, part_in_gripper, NULL, 240000000), 0);
    kill_and_check("duet-sim", 0);

    /* The run completes: the launcher ends with duet-sim's status. */
    int rc = -1;
    int64_t end = clock_mono_us() + 600000000;
    while (clock_mono_us() < end) {
        harness_pump(g_lcm, NULL, NULL, 200000);
        if (harness_saw_line(g_launcher, "launcher: done")) {
            rc = harness_wait_exit(g_launcher, 20000000);
            break;
        }
    }
    fprintf(stderr, "  launcher status %d; sorted %d remaining %d contacts %d at sim t = %.1f s\n", rc, g.t.sorted,
            g.t.remaining, g.t.contacts, g.t.sim_us * 1e-6);
    assert_int_equal(rc, 0);
    assert_int_equal(g.t.contacts, 0);
    assert_int_equal(g.t.remaining, 0);
    for (int i = 0; i < g.t.nobj; i++) {
        fprintf(stderr, "  part %d: state %d, grasped %d time(s)\n", g.t.obj[i].id, g.t.obj[i].state,
                g.t.obj[i].times_grasped);
        assert_int_equal(g.t.obj[i].state, DUET_SIM_OBJECT_T_STATE_IN_BIN);
        assert_int_equal(g.t.obj[i].times_grasped, 1);
    }
    for (int a = 0; a < 2; a++)
        assert_true(g.max_speed[a] <= 0.3 + 0.02); /* the arms' own Cartesian limit */
    static duet_config_t cfg;
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    fprintf(stderr, "  duet-control: %d twists, max %.4f m/s %.4f rad/s (limits %.2f, %.2f)\n", g.n_twist,
            g.max_cmd_linear, g.max_cmd_angular, cfg.limits.linear, cfg.limits.angular);
    assert_true(g.n_twist > 1000);
    assert_true(g.max_cmd_linear <= cfg.limits.linear * (1 + 1e-9));
    assert_true(g.max_cmd_angular <= cfg.limits.angular * (1 + 1e-9));
    assert_true(g.max_cmd_linear > 0.5 * cfg.limits.linear);   /* the arms did move fast */
}

#define TESTS(X)                \
    X(test_cell_survives_kills)
DUET_TEST_MAIN(TESTS) /* the harness stops what it started at exit */
