/* duet-control as a process over LCM (inside test/netns): scripted arm states and
 * detections in, commands and PLANNER_STATUS checked: stop without arm states, a pick
 * started for each arm with its twist in its own base (the right arm's rotated,
 * Eq. 21), malformed input rejected and counted, stale feedback stopping both arms, a
 * clean exit on SIGTERM. */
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
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "duet_gripper_cmd_t.h"
#include "duet_heartbeat_t.h"
#include "duet_planner_status_t.h"
#include "duet_twist_cmd_t.h"
#include "harness/fixture.h"
#include "harness/harness.h"
#include "harness/test_main.h"
#include <lcm/eventlog.h>

typedef struct {
    duet_twist_cmd_t twist[2];
    int n_twist[2];
    double grip[2];
    int n_grip[2];
    duet_planner_status_t status;
    int n_status;
    int64_t hb_rejected, hb_messages;
    int8_t hb_state;
    int n_hb;
} rx_t;

static rx_t RX;

static void on_twist(const lcm_recv_buf_t *rb, const char *ch, const duet_twist_cmd_t *m, void *u)
{
    (void)rb;
    (void)u;
    int a = strcmp(ch, "ARM_TWIST_RIGHT") == 0;
    RX.twist[a] = *m;
    RX.n_twist[a]++;
}

static void on_grip(const lcm_recv_buf_t *rb, const char *ch, const duet_gripper_cmd_t *m, void *u)
{
    (void)rb;
    (void)u;
    int a = strcmp(ch, "ARM_GRIPPER_RIGHT") == 0;
    RX.grip[a] = m->position;
    RX.n_grip[a]++;
}

static void on_status(const lcm_recv_buf_t *rb, const char *ch, const duet_planner_status_t *m, void *u)
{
    (void)rb;
    (void)ch;
    (void)u;
    duet_planner_status_t_decode_cleanup(&RX.status);
    duet_planner_status_t *c = duet_planner_status_t_copy(m);
    RX.status = *c;
    free(c);   /* the struct only; its strings now belong to RX.status */
    RX.n_status++;
}

static void on_hb(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *u)
{
    (void)rb;
    (void)ch;
    (void)u;
    if (strcmp(m->process, "duet-control") != 0)
        return;
    RX.hb_rejected = m->rx_rejected;
    RX.hb_messages = m->rx_messages;
    RX.hb_state = m->state;
    RX.n_hb++;
}

static lcm_t *L;
static int64_t g_seq[2];
static int g_feed_states = 1;
static int64_t g_stamp_offset_us;   /* added to every message's own stamp */

static void publish_state(int arm, int8_t arm_field, double q0)
{
    duet_arm_state_t s;
    harness_arm_state(&s, arm_field, clock_wall_us() + g_stamp_offset_us, g_seq[arm]++, harness_q_home);
    s.q[0] = q0;
    HARNESS_PUBLISH(arm_state_t, L, bus_ch_arm_state(arm), &s);
}

static void publish_dets(const duet_detection_t *d, int n)
{
    /* frame_utime 1: the camera's own clock, not ours. */
    duet_detection_list_t dl = harness_detection_list(d, n, clock_wall_us() + 1000 * g_stamp_offset_us, 1, 0);
    HARNESS_PUBLISH(detection_list_t, L, BUS_CH_DETECTIONS, &dl);
}

static duet_detection_t det(double x, double y, int cls)
{
    duet_detection_t d = harness_detection(cls, x, y, 0.01, 0.02);
    d.yaw = 0.2;
    return d;
}

/* Feeds both arms at 50 Hz and the detections at 20 Hz for `ms`, pumping replies. */
static void feed_for(int ms, const duet_detection_t *d, int n)
{
    for (int t = 0; t < ms; t += 10) {
        if (g_feed_states && t % 20 == 0) {
            publish_state(0, 0, harness_q_home[0]);
            publish_state(1, 1, harness_q_home[0]);
        }
        if (d && t % 50 == 0)
            publish_dets(d, n);
        harness_pump(L, NULL, NULL, 10000);
    }
}

static harness_proc_t *start(void)
{
    const char *argv[] = { harness_bin("duet-control"), "--config", "config/sim.conf", NULL };
    harness_proc_t *p = harness_spawn(argv, "ready duet-control", 10000000);
    assert_non_null(p);
    return p;
}

/* Both arms stopped by the safety layer with zero twists, the right one (at least) for
 * a stale arm state. */
static void both_stopped_stale(void)
{
    for (int a = 0; a < 2; a++) {
        assert_int_equal(RX.status.arms[a].safety, DUET_ARM_PLAN_T_SAFETY_STOP);
        for (int k = 0; k < 3; k++)
            assert_true(RX.twist[a].linear[k] == 0.0 && RX.twist[a].angular[k] == 0.0);
    }
    assert_string_equal(RX.status.arms[1].safety_reason, "stale arm state");
}

static void test_process(void **st)
{
    (void)st;
    L = lcm_create(NULL);
    assert_non_null(L);
    duet_twist_cmd_t_subscribe(L, "ARM_TWIST_.*", on_twist, NULL);
    duet_gripper_cmd_t_subscribe(L, "ARM_GRIPPER_.*", on_grip, NULL);
    duet_planner_status_t_subscribe(L, BUS_CH_PLANNER_STATUS, on_status, NULL);
    duet_heartbeat_t_subscribe(L, BUS_CH_HEARTBEAT, on_hb, NULL);
    harness_proc_t *p = start();

    /* 1. No arm state yet: zero twists, both arms stopped. */
    harness_pump(L, NULL, NULL, 300000);
    assert_true(RX.n_twist[0] > 10 && RX.n_twist[1] > 10);
    assert_true(RX.n_status > 5);
    for (int a = 0; a < 2; a++) {
        for (int k = 0; k < 3; k++)
            assert_true(RX.twist[a].linear[k] == 0.0 && RX.twist[a].angular[k] == 0.0);
        assert_int_equal(RX.status.arms[a].safety, DUET_ARM_PLAN_T_SAFETY_STOP);
    }
    assert_true(RX.status.d_min < 0.0);   /* unknown without both arms */

    /* 2. Both arms at home, one bolt on the right arm's side of the table: the right
     * arm takes it (bolts right), the left stays idle. */
    duet_detection_t bolt = det(0.45, 0.10, 0);
    feed_for(1500, &bolt, 1);
    assert_int_equal(RX.status.arms[0].state, DUET_ARM_PLAN_T_STATE_IDLE);
    assert_int_equal(RX.status.arms[1].state, DUET_ARM_PLAN_T_STATE_PICK_LOCK);
    /* The scoped lock (default): with link sweeps and the d_stop clearance (issue 13) the
     * right arm's pick may go without the lock when its sweep clears the idle left arm's
     * (else it takes it); the left never holds it. */
    assert_true(!RX.status.arms[0].lock);
    assert_true(RX.status.arms[1].object_id >= 0);
    assert_true(RX.status.d_min > 0.2 && RX.status.d_min < 1.0);
    assert_true(RX.status.d_stop > 0.1 && RX.status.d_slow > RX.status.d_stop);
    assert_int_equal(RX.status.objects_known, 1);
    assert_true(RX.status.tick_us > 0.0f && RX.status.tick_us < 5000.0f);
    /* The goal is the approach point above the bolt; in the world (left base) frame the
     * right arm moves toward -x, in its own base toward +x (Eq. 21). */
    const duet_arm_plan_t *R = &RX.status.arms[1];
    assert_true(fabs(R->goal_xyz[0] - 0.45) < 0.01 && fabs(R->goal_xyz[2] - 0.105) < 0.01);
    assert_true(R->v_cmd[0] < -0.01);
    assert_true(RX.twist[1].linear[0] > 0.01);
    assert_true(fabs(RX.twist[1].linear[0] + R->v_cmd[0]) < 0.02);   /* same tick or next */
    assert_true(fabs(R->f_att[0]) > 0.0 && R->f_rep[0] == 0.0);      /* lock holder */
    /* Opened to the pre-grasp width: part size 0.02 + 0.015 m of an 0.085 m stroke. */
    assert_true(RX.n_grip[1] > 0 && fabs(RX.grip[1] - (1.0 - 0.035 / 0.085)) < 1e-9);
    /* Left at home, idle: (almost) still; its repulsion is on. */
    double vl = sqrt(RX.status.arms[0].v_cmd[0] * RX.status.arms[0].v_cmd[0] +
                     RX.status.arms[0].v_cmd[1] * RX.status.arms[0].v_cmd[1]);
    assert_true(vl < 0.1);
    assert_true(RX.status.arms[0].f_rep[0] != 0.0 || RX.status.arms[0].f_rep[1] != 0.0 ||
                RX.status.arms[0].f_rep[2] != 0.0);

    /* 3. Malformed input is rejected and counted (heartbeat rx_rejected). */
    int64_t rej0 = RX.hb_rejected;
    publish_state(0, 1, harness_q_home[0]);          /* wrong arm id on ARM_STATE_LEFT */
    publish_state(1, 1, NAN);                /* NaN joint */
    publish_state(1, 1, 50.0);               /* absurd joint */
    duet_detection_t badd = det(NAN, 0.0, 1);
    publish_dets(&badd, 1);                  /* accepted list, bad item skipped */
    int64_t t_end = clock_mono_us() + 2500000;
    while (clock_mono_us() < t_end && RX.hb_rejected < rej0 + 3)
        feed_for(100, &bolt, 1);
    assert_true(RX.hb_rejected >= rej0 + 3);
    assert_int_equal(RX.status.arms[1].state, DUET_ARM_PLAN_T_STATE_PICK_LOCK);

    /* 3b. Aged by their own stamp, not by their arrival: arm states stamped 2 s ago (a
     * stalled sender's backlog) and detections stamped 2000 s ago are dropped, and the
     * arms stop as if nothing had come. */
    int64_t rej1 = RX.hb_rejected;
    g_stamp_offset_us = -2000000;
    feed_for(400, &bolt, 1);
    both_stopped_stale();
    t_end = clock_mono_us() + 2500000;       /* the heartbeat comes once a second */
    while (clock_mono_us() < t_end && RX.hb_rejected < rej1 + 20)
        feed_for(100, &bolt, 1);
    assert_true(RX.hb_rejected >= rej1 + 20);
    assert_true(harness_saw_line(p, "dropped ARM_STATE_"));
    assert_true(harness_saw_line(p, "dropped DETECTIONS stamped 2000."));
    g_stamp_offset_us = 0;
    feed_for(300, &bolt, 1);
    assert_int_not_equal(RX.status.arms[1].safety, DUET_ARM_PLAN_T_SAFETY_STOP);

    /* 4. Arm states stop: within the 0.1 s age limit both arms get zero twists. */
    g_feed_states = 0;
    feed_for(400, &bolt, 1);
    both_stopped_stale();
    assert_true(RX.n_hb > 0 && RX.hb_state == DUET_HEARTBEAT_T_DEGRADED);

    /* 5. SIGTERM: a clean exit. */
    harness_signal(p, SIGTERM);
    assert_int_equal(harness_wait_exit(p, 3000000), 0);
    duet_planner_status_t_decode_cleanup(&RX.status);
    lcm_destroy(L);
}

/* A bad config path exits with status 2 and says why. */
static void test_bad_config(void **st)
{
    (void)st;
    const char *argv[] = { harness_bin("duet-control"), "--config", "/nonexistent.conf", NULL };
    harness_proc_t *p = harness_spawn(argv, NULL, 0);
    assert_non_null(p);
    assert_int_equal(harness_wait_exit(p, 3000000), 2);
}

/* --replay: an event log of arm states and detections gives the same commands (the
 * same hash line) every time. */
static void write_event(lcm_eventlog_t *log, int64_t ts, const char *ch, const void *buf, int len)
{
    lcm_eventlog_event_t ev;
    memset(&ev, 0, sizeof ev);
    ev.timestamp = ts;
    ev.channellen = (int32_t)strlen(ch);
    ev.datalen = len;
    ev.channel = (char *)ch;
    ev.data = (void *)buf;
    assert_int_equal(lcm_eventlog_write_event(log, &ev), 0);
}

static void test_replay_deterministic(void **st)
{
    (void)st;
    char path[512];
    snprintf(path, sizeof path, "%s/control.lcmlog", harness_tmpdir());
    lcm_eventlog_t *log = lcm_eventlog_create(path, "w");
    assert_non_null(log);
    static uint8_t buf[4096];
    duet_detection_t d[2] = { det(0.30, -0.10, 1), det(0.45, 0.10, 0) };
    for (int k = 0; k < 300; k++) {          /* 6 s at 50 Hz */
        int64_t ts = 1000000 + (int64_t)k * 20000;
        for (int a = 0; a < 2; a++) {
            duet_arm_state_t s;
            harness_arm_state(&s, a, ts, k, harness_q_home);
            s.q[0] += 0.001 * k;
            int n = duet_arm_state_t_encode(buf, 0, sizeof buf, &s);
            write_event(log, ts, bus_ch_arm_state(a), buf, n);
        }
        if (k % 2 == 0) {
            duet_detection_list_t dl = harness_detection_list(d, 2, ts, 0, 0);
            int n = duet_detection_list_t_encode(buf, 0, sizeof buf, &dl);
            write_event(log, ts + 5000, BUS_CH_DETECTIONS, buf, n);
        }
    }
    lcm_eventlog_destroy(log);
    char lines[2][256];
    for (int r = 0; r < 2; r++) {
        char cmd[1200];
        snprintf(cmd, sizeof cmd, "%s --config config/sim.conf --replay %s 2>/dev/null",
                 harness_bin("duet-control"), path);
        FILE *f = popen(cmd, "r");
        assert_non_null(f);
        lines[r][0] = '\0';
        assert_non_null(fgets(lines[r], sizeof lines[r], f));
        assert_int_equal(pclose(f), 0);
        fprintf(stderr, "replay %d: %s", r, lines[r]);
    }
    assert_true(strncmp(lines[0], "replay log ticks=599 ", 21) == 0);
    assert_string_equal(lines[0], lines[1]);
}

/* Copies config/<name> into dir, replacing `from` by `to` (once, if given). */
static void copy_conf(const char *name, const char *dir, const char *from, const char *to)
{
    char src[256], dst[512];
    snprintf(src, sizeof src, "config/%s", name);
    snprintf(dst, sizeof dst, "%s/%s", dir, name);
    FILE *in = fopen(src, "r");
    assert_non_null(in);
    static char text[65536];
    size_t n = fread(text, 1, sizeof text - 1, in);
    fclose(in);
    text[n] = '\0';
    FILE *out = fopen(dst, "w");
    assert_non_null(out);
    char *hit = from ? strstr(text, from) : NULL;
    if (from)
        assert_non_null(hit);
    if (hit) {
        fwrite(text, 1, (size_t)(hit - text), out);
        fputs(to, out);
        fputs(hit + strlen(from), out);
    } else {
        fputs(text, out);
    }
    fclose(out);
}

/* 1 kHz: the loop keeps the rate with both arms fed (tick counter vs wall time). */
static void test_rate_1khz(void **st)
{
    (void)st;
    char dir[512], conf[600];
    snprintf(dir, sizeof dir, "%s", harness_tmpdir());
    copy_conf("common.conf", dir, "rate_hz = 100.0;", "rate_hz = 1000.0;");
    copy_conf("sim.conf", dir, NULL, NULL);
    snprintf(conf, sizeof conf, "%s/sim.conf", dir);
    L = lcm_create(NULL);
    assert_non_null(L);
    memset(&RX, 0, sizeof RX);
    duet_planner_status_t_subscribe(L, BUS_CH_PLANNER_STATUS, on_status, NULL);
    duet_twist_cmd_t_subscribe(L, "ARM_TWIST_.*", on_twist, NULL);
    const char *argv[] = { harness_bin("duet-control"), "--config", conf, NULL };
    harness_proc_t *p = harness_spawn(argv, "ready duet-control", 10000000);
    assert_non_null(p);
    assert_true(harness_saw_line(p, "1000 Hz"));
    g_feed_states = 1;
    feed_for(300, NULL, 0);
    int64_t tick0 = RX.status.tick, t0 = clock_mono_us();
    int tw0 = RX.n_twist[0];
    feed_for(2000, NULL, 0);
    int64_t tick1 = RX.status.tick, t1 = clock_mono_us();
    double rate = (double)(tick1 - tick0) / ((double)(t1 - t0) * 1e-6);
    fprintf(stderr, "1 kHz run: %.0f ticks/s, %d twists received, last tick %.1f us\n", rate,
            RX.n_twist[0] - tw0, (double)RX.status.tick_us);
    /* The configured rate, not 100 Hz, and never faster (the loop skips ahead rather than
     * bursting, clock.h). ~990/s on an idle 2-core machine, 678/s with six builds beside
     * it: how fast it sustains is bench_control's figure, not a test's. */
    assert_true(rate > 500.0 && rate < 1100.0);
    assert_true(RX.n_twist[0] - tw0 > 1500);
    assert_true(RX.status.tick_us < 500.0f);
    harness_signal(p, SIGTERM);
    assert_int_equal(harness_wait_exit(p, 3000000), 0);
    duet_planner_status_t_decode_cleanup(&RX.status);
    lcm_destroy(L);
}

#define TESTS(X)                 \
    X(test_process)              \
    X(test_bad_config)           \
    X(test_replay_deterministic) \
    X(test_rate_1khz)
DUET_TEST_MAIN(TESTS) /* the harness stops what it started at exit */
