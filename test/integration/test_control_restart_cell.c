/* The whole simulated cell under the launcher (duet-sim, two duet-kortex, duet-detector,
 * duet-control) over LCM in the private namespace, one M10 nut. duet-control is killed
 * with SIGKILL while the left arm carries the nut half way to its bin (high in the air,
 * 0.08-0.20 m short of the bin centre: dropped there it would land outside the bin),
 * and the launcher restarts it. The restarted planner adopts the arm it finds:
 * - the nut stays in the gripper (SIM_TRUTH: GRASPED) until it is over its bin (let go
 *   inside the bin's walls), lands in it, and is grasped once in all;
 * - duet-control's log says it found the arm holding a part;
 * - the run completes (the launcher exits 0) with no arm-arm contact. */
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
#include "duet_heartbeat_t.h"
#include "duet_sim_truth_t.h"
#include "harness/fixture.h"
#include "harness/harness.h"
#include "harness/test_main.h"

typedef struct {
    harness_truth_t t;          /* the latest SIM_TRUTH */
    int     control_pid;
    /* after the kill */
    int     watching;      /* the part index followed, -1 none */
    int     left_gripper;  /* it left the gripper (any state but GRASPED) */
    double  released_xy;   /* m, its horizontal distance from the bin centre then */
    int     in_bin;
} cell_t;

static cell_t g = { .watching = -1 };
static v3_t g_bin;         /* world, the left bin's centre (under the left drop pose) */

static void on_truth(const lcm_recv_buf_t *rb, const char *ch, const duet_sim_truth_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    harness_truth_take(&g.t, m);
    if (g.watching >= 0 && g.watching < g.t.nobj && !g.in_bin) {
        int s = g.t.obj[g.watching].state;
        const duet_sim_object_t *o = &g.t.obj[g.watching];
        if (s != DUET_SIM_OBJECT_T_STATE_GRASPED && !g.left_gripper) {
            g.left_gripper = 1;
            g.released_xy = fmax(fabs(o->xyz[0] - g_bin.x), fabs(o->xyz[1] - g_bin.y));
        }
        if (s == DUET_SIM_OBJECT_T_STATE_IN_BIN || s == DUET_SIM_OBJECT_T_STATE_LOST ||
            s == DUET_SIM_OBJECT_T_STATE_WRONG_BIN)
            g.in_bin = s == DUET_SIM_OBJECT_T_STATE_IN_BIN ? 1 : -1;
    }
}

static void on_heartbeat(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    if (strcmp(m->process, "duet-control") == 0)
        g.control_pid = m->pid;
}

/* The nut carried half way: returns 1 and sets *which. */
static int carried_half_way(void *ctx)
{
    int *which = ctx;
    for (int i = 0; i < g.t.nobj; i++) {
        const duet_sim_object_t *o = &g.t.obj[i];
        double d = hypot(o->xyz[0] - g_bin.x, o->xyz[1] - g_bin.y);
        if (o->state == DUET_SIM_OBJECT_T_STATE_GRASPED && o->xyz[2] > 0.10 && d > 0.08 && d < 0.20) {
            *which = i;
            return 1;
        }
    }
    return 0;
}

static int restarted(void *ctx) { return g.control_pid > 0 && g.control_pid != *(int *)ctx; }
/* Released, and landed (in its bin or not), or left on the table for 3 s of sim time. */
static int part_settled(void *ctx)
{
    int64_t *released_at = ctx;
    if (g.left_gripper && *released_at < 0)
        *released_at = g.t.sim_us;
    return g.in_bin != 0 || (*released_at >= 0 && g.t.sim_us - *released_at > 3000000);
}

/* duet-control's log, for a post-mortem of a failed run. */
static void print_control_log(const char *run_dir)
{
    char path[600], line[512];
    snprintf(path, sizeof path, "%s/duet-control.log", run_dir);
    FILE *f = fopen(path, "r");
    if (!f)
        return;
    while (fgets(line, sizeof line, f))
        fprintf(stderr, "  [duet-control.log] %s", line);
    fclose(f);
}

static void test_restart_while_carrying(void **state)
{
    (void)state;
    duet_config_t cfg;
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    g_bin = tf_apply(config_world_from_base(&cfg, 0), cfg.arm[0].drop);
    char run_dir[512];
    snprintf(run_dir, sizeof run_dir, "%s/run", harness_tmpdir());
    lcm_t *lcm = bus_open(NULL);
    assert_non_null(lcm);
    duet_sim_truth_t_subscribe(lcm, BUS_CH_SIM_TRUTH, on_truth, NULL);
    duet_heartbeat_t_subscribe(lcm, BUS_CH_HEARTBEAT, on_heartbeat, NULL);
    const char *argv[] = {"tools/launcher", "--headless", "--no-plots", "--scenario", "config/scenarios/single_nut.conf",
                          "--run-dir", run_dir, "--time-limit", "300", NULL};
    harness_proc_t *launcher = harness_spawn(argv, "launcher: duet-control ready", 120000000);
    assert_non_null(launcher);

    int which = -1;
    assert_int_equal(harness_pump(lcm, carried_half_way, &which, 240000000), 0);
    int pid = g.control_pid;
    assert_true(pid > 0);
    const duet_sim_object_t at = g.t.obj[which];
    fprintf(stderr, "  killing duet-control (pid %d) at sim t = %.2f s: part %d at (%.3f %.3f %.3f), %.3f m from the bin centre\n",
            pid, g.t.sim_us * 1e-6, at.id, at.xyz[0], at.xyz[1], at.xyz[2], hypot(at.xyz[0] - g_bin.x, at.xyz[1] - g_bin.y));
    g.watching = which;
    assert_int_equal(kill(pid, SIGKILL), 0);
    assert_int_equal(harness_pump(lcm, restarted, &pid, 30000000), 0);
    fprintf(stderr, "  duet-control restarted as pid %d\n", g.control_pid);
    int64_t released_at = -1;
    assert_int_equal(harness_pump(lcm, part_settled, &released_at, 120000000), 0);
    fprintf(stderr, "  part %d: released %.3f m (along x or y) from the bin centre at sim t = %.2f s, %s\n", at.id,
            g.released_xy, released_at * 1e-6, g.in_bin == 1 ? "in its bin" : "NOT IN ITS BIN");
    /* Let go over the bin (inside its 0.14 m walls), never on the way. */
    if (g.in_bin != 1 || !(g.released_xy < 0.5 * cfg.cell.bin_size))
        print_control_log(run_dir);
    assert_true(g.released_xy < 0.5 * cfg.cell.bin_size);
    assert_int_equal(g.in_bin, 1);

    int rc = -1;
    int64_t end = clock_mono_us() + 120000000;
    while (clock_mono_us() < end) {
        harness_pump(lcm, NULL, NULL, 200000);
        if (harness_saw_line(launcher, "launcher: done")) {
            rc = harness_wait_exit(launcher, 20000000);
            break;
        }
    }
    assert_int_equal(rc, 0);
    assert_int_equal(g.t.contacts, 0);
    assert_int_equal(g.t.remaining, 0);
    for (int i = 0; i < g.t.nobj; i++) {
        assert_int_equal(g.t.obj[i].state, DUET_SIM_OBJECT_T_STATE_IN_BIN);
        assert_int_equal(g.t.obj[i].times_grasped, 1);
    }
    /* The restarted planner said what it found. */
    char path[600], line[512];
    snprintf(path, sizeof path, "%s/duet-control.log", run_dir);
    FILE *f = fopen(path, "r");
    assert_non_null(f);
    int found = 0;
    while (fgets(line, sizeof line, f))
        found |= strstr(line, "left arm: found holding a part at start") != NULL;
    fclose(f);
    assert_true(found);
    lcm_destroy(lcm);
}

#define TESTS(X)                   \
    X(test_restart_while_carrying)
DUET_TEST_MAIN(TESTS) /* the harness stops what it started at exit */
