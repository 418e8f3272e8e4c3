/* control: a cell that places nothing while it has parts to do says so
 * (control.no_progress_s, control_no_progress), on a scripted time line of ticks:
 *   - nothing pending (an empty table) is not stuck, however long;
 *   - a part pending that is never placed (the arms report but never move): stuck at
 *     no_progress_s to the tick, with "no progress for N s: K parts known, M placed";
 *   - held still by the operator (pause) the count starts again; resumed, it runs;
 *   - parts given up after max_retries still count (they lie there): ", A given up";
 * and in lockstep with the simulated cell (control_t + simloop), a healthy run that
 * places a part every few seconds but lasts longer than no_progress_s is never
 * stuck (each placement restarts the count), and ends with nothing pending. */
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
#include "harness/fixture.h"
#include "harness/test_main.h"

static duet_config_t g_cfg;
static control_t *g_c;
static int64_t g_t, g_seq;
static control_out_t g_out;

static void load(double no_progress_s)
{
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &g_cfg, err, sizeof err), 0);
    assert_true(g_cfg.control.no_progress_s == 60.0);   /* the shipped value */
    g_cfg.control.no_progress_s = no_progress_s;
}

/* One tick at 100 Hz: both arms report (still, at home), the detections every 30 ms
 * (n parts: nuts at pickable spots, or none). */
static void tick(int n_parts)
{
    g_t += 10000;
    for (int a = 0; a < 2; a++) {
        duet_arm_state_t s;
        harness_arm_state(&s, a, g_t, g_seq, harness_q_home);
        assert_int_equal(control_feed_arm_state(g_c, a, &s, g_t), CONTROL_OK);
    }
    g_seq++;
    if (g_seq % 3 == 0) {
        duet_detection_t d[4];
        memset(d, 0, sizeof d);
        for (int k = 0; k < n_parts && k < 4; k++) {
            d[k].cls = DUET_DETECTION_T_CLASS_NUT;
            d[k].score = 0.9f;
            d[k].xyz_base_left[0] = 0.28 + 0.06 * k;
            d[k].xyz_base_left[1] = 0.10;
            d[k].xyz_base_left[2] = 0.006;
            d[k].size = 0.013;
        }
        duet_detection_list_t dl = harness_detection_list(d, n_parts, g_t, g_t, g_seq);
        assert_int_equal(control_feed_detections(g_c, &dl, g_t), CONTROL_OK);
    }
    control_step(g_c, g_t, g_t, &g_out);
}

/* Ticks for `s` seconds; returns the first tick index (from 1) that was stuck, 0 none. */
static int64_t run_for(double s, int n_parts)
{
    int64_t first = 0, n = (int64_t)llround(s * 100.0);
    for (int64_t k = 1; k <= n; k++) {
        tick(n_parts);
        if (!first && control_stats(g_c)->stuck)
            first = k;
    }
    return first;
}

static void operator_cmd(int8_t cmd, int64_t seq)
{
    duet_operator_cmd_t m;
    memset(&m, 0, sizeof m);
    m.utime = g_t;
    m.seq = seq;
    m.sender = (char *)"test@host:1";
    m.command = cmd;
    assert_int_equal(control_feed_operator(g_c, &m, 0.0), OP_TAKEN);
}

static void test_scripted_time_line(void **st)
{
    (void)st;
    load(60.0);
    g_cfg.control.max_retries = 100;   /* the aborted picks (pick_timeout) never give up here */
    char err[256], msg[160];
    g_c = control_create(&g_cfg, err, sizeof err);
    assert_non_null(g_c);
    g_t = 1000000;
    g_seq = 0;
    /* 100 s of an empty table: nothing to do is not stuck. */
    assert_int_equal(run_for(100.0, 0), 0);
    assert_int_equal(control_no_progress(g_c, msg, sizeof msg), 0);
    assert_string_equal(msg, "");
    /* A nut appears; the arms never move (their states stand still), so it is never
     * placed: stuck 60 s after it was confirmed (3 sightings, 60-90 ms in), to the
     * tick, and not a tick before. */
    int64_t first = run_for(70.0, 1);
    assert_true(first > 0);
    double at = first * 0.01;
    assert_true(at >= 60.0 && at <= 60.0 + 0.10);
    assert_int_equal(control_no_progress(g_c, msg, sizeof msg), 1);
    assert_string_equal(msg, "no progress for 69 s: 1 part known, 0 placed");
    assert_true(fabs(control_stats(g_c)->no_progress_s - (70.0 - at + 60.0)) < 0.02);
    /* Paused by the operator: not the cell's fault, the count starts again. */
    operator_cmd(DUET_OPERATOR_CMD_T_PAUSE, 1);
    assert_int_equal(run_for(100.0, 1), 0);
    assert_true(control_stats(g_c)->no_progress_s == 0.0);
    operator_cmd(DUET_OPERATOR_CMD_T_RESUME, 2);
    first = run_for(61.0, 1);
    assert_true(first >= 5999 && first <= 6001);
    /* Two more parts: the message counts them; a message that does not fit is cut. */
    run_for(1.0, 3);
    assert_int_equal(control_no_progress(g_c, msg, sizeof msg), 1);
    assert_string_equal(msg, "no progress for 62 s: 3 parts known, 0 placed");
    char small[12];
    assert_int_equal(control_no_progress(g_c, small, sizeof small), 1);
    assert_string_equal(small, "no progress");
    /* The parts vanish (taken away by hand): nothing pending, not stuck at once. */
    run_for(10.0, 0);
    assert_int_equal(control_stats(g_c)->stuck, 0);
    control_destroy(g_c);
}

/* Parts the planner gave up on (max_retries spent) lie there still: counted. */
static void test_given_up_counts(void **st)
{
    (void)st;
    load(20.0);
    g_cfg.control.max_retries = 0;
    g_cfg.control.pick_timeout = 1.0;   /* the still arms never reach it: abort, give up */
    char err[256], msg[160];
    g_c = control_create(&g_cfg, err, sizeof err);
    assert_non_null(g_c);
    g_t = 1000000;
    g_seq = 0;
    run_for(25.0, 1);
    assert_true(control_stats(g_c)->aborts >= 1);
    assert_int_equal(control_no_progress(g_c, msg, sizeof msg), 1);
    assert_string_equal(msg, "no progress for 24 s: 1 part known, 1 given up, 0 placed");
    control_destroy(g_c);
}

/* Lockstep with the simulated cell: four parts sorted one after another in about 13.5 s
 * with no_progress_s = 6 s (the longest stretch without a placement 4.6 s; 21 s with
 * 12 s before the funnel descent, 38 s with 25 s under the paper's lock and force law):
 * parts are pending past 6 s, and each placement restarts the count: never stuck. */
static void test_placements_are_progress(void **st)
{
    (void)st;
    load(6.0);
    char err[256];
    const char *path = "build/test/test_control_progress.scenario";
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs("name = \"progress\";\n"
          "objects = ( { class = \"nut\"; size = 8; pose = [0.28, 0.10, 0.0]; },\n"
          "            { class = \"nut\"; size = 10; pose = [0.24, 0.25, 30.0]; },\n"
          "            { class = \"bolt\"; size = 8; length = 0.04; pose = [0.50, 0.12, 10.0]; },\n"
          "            { class = \"bolt\"; size = 10; length = 0.04; pose = [0.52, 0.28, -20.0]; } );\n", f);
    fclose(f);
    static scenario_t sc;
    assert_int_equal(scenario_load(path, &sc, err, sizeof err), 0);
    static simloop_t s;
    assert_int_equal(simloop_init(&s, &g_cfg, &sc, 0, err, sizeof err), 0);
    g_c = control_create(&g_cfg, err, sizeof err);
    assert_non_null(g_c);
    int64_t next = 0, seq = 0, stuck_ticks = 0;
    double longest = 0.0;
    while (!simloop_all_sorted(&s) && simloop_time(&s) < 120.0) {
        int64_t t_us = (int64_t)llround(simloop_time(&s) * 1e6);
        if (t_us >= next) {
            for (int a = 0; a < 2; a++) {
                const arm_fw_t *fw = &s.fw[a];
                duet_arm_state_t m;
                harness_arm_state(&m, a, t_us, seq, NULL);
                for (int j = 0; j < KIN_NJ; j++) {
                    m.q[j] = ang_wrap(fw->q[j]);
                    m.qd[j] = fw->qd[j];
                }
                m.gripper = world_gripper_position(s.world, a);
                control_feed_arm_state(g_c, a, &m, t_us);
            }
            if (seq % 3 == 0) {
                duet_detection_t d[WORLD_MAX_OBJECTS];
                int n = 0;
                for (int i = 0; i < world_object_count(s.world); i++) {
                    world_object_t o;
                    if (world_object(s.world, i, &o) != 0 || o.state != WORLD_ON_TABLE)
                        continue;
                    memset(&d[n], 0, sizeof d[n]);
                    d[n].cls = (int8_t)o.cls;
                    d[n].score = 0.95f;
                    v3_to_array(o.pose.t, d[n].xyz_base_left);
                    v3_t ax = m3_col(o.pose.R, 0);
                    d[n].yaw = atan2(ax.y, ax.x);
                    d[n].size = o.size;
                    n++;
                }
                duet_detection_list_t dl = harness_detection_list(d, n, t_us, t_us, seq);
                control_feed_detections(g_c, &dl, t_us);
            }
            seq++;
            control_step(g_c, t_us, t_us, &g_out);
            for (int a = 0; a < 2; a++) {
                arm_fw_twist(&s.fw[a], v3_from_array(g_out.twist[a].linear), v3_from_array(g_out.twist[a].angular));
                if (g_out.send_gripper[a])
                    arm_fw_gripper(&s.fw[a], g_out.gripper[a].position, 0.0);
            }
            const control_stats_t *cs = control_stats(g_c);
            stuck_ticks += cs->stuck;
            longest = fmax(longest, cs->no_progress_s);
            next += 10000;
        }
        simloop_step(&s);
    }
    double took = simloop_time(&s);
    fprintf(stderr, "4 parts sorted in %.1f s of sim time; longest stretch without a placement %.1f s\n", took,
            longest);
    assert_true(simloop_all_sorted(&s));
    assert_true(took > g_cfg.control.no_progress_s + 5.0);   /* long enough to matter */
    assert_int_equal(stuck_ticks, 0);
    assert_true(longest > 1.0 && longest < g_cfg.control.no_progress_s);
    control_destroy(g_c);
    simloop_free(&s);
}

#define TESTS(X)                    \
    X(test_scripted_time_line)      \
    X(test_given_up_counts)         \
    X(test_placements_are_progress)
DUET_TEST_MAIN(TESTS)
