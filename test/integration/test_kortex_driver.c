/* duet-kortex as a real process over LCM (private netns), against a Kortex server
 * in this test (kortex_server + the minimal kinematic arm of test_kortex_arm.h):
 * ARM_STATE rate, link and normalised joints; twist conversion and clamping; the
 * deadman stopping the arm within 150 ms of the last command; gripper; Home;
 * ROBOT_IN_FAULT reported in ARM_STATE; server restart -> reconnect and resume;
 * a frozen driver's arm stopping itself within 200 ms; a wrong password and a
 * world-readable credentials file refused clearly. Recovery (test_recovery): the
 * CreateSession timeouts, old and future-stamped twists moving nothing, RefreshFeedback
 * errors (ARM_STATE keeps its rate, stale, heartbeat degraded), a session the arm
 * drops while keeping the connection (a new login, with backoff), the fault latch
 * following feedback, Home ending only on its own action's notification, and a
 * driver frozen past the session timeout logging in again. */
#define _DEFAULT_SOURCE
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <limits.h>
#include <signal.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "common/bus.h"
#include "common/clock.h"
#include "duet_arm_action_t.h"
#include "duet_arm_state_t.h"
#include "duet_gripper_cmd_t.h"
#include "duet_heartbeat_t.h"
#include "duet_twist_cmd_t.h"
#include "harness/harness.h"
#include "unit/test_kortex_arm.h"
#include "harness/test_main.h"

#define DEG (M_PI / 180.0)

typedef struct {
    int n;
    duet_arm_state_t last;     /* scalars only are kept (fault_text copied) */
    char fault_text[256];
    int64_t first_us, last_us;
    int backwards;             /* seq or feedback_utime went back (receivers reject those) */
} states_t;

static states_t g_st[2];
static karm_t g_arm;
static lcm_t *g_lcm;

static void on_state(const lcm_recv_buf_t *rb, const char *ch, const duet_arm_state_t *m, void *u)
{
    states_t *s = u;
    (void)rb;
    (void)ch;
    if (s->n > 0 && (m->seq <= s->last.seq || m->feedback_utime < s->last.feedback_utime)) s->backwards++;
    s->last = *m;
    snprintf(s->fault_text, sizeof s->fault_text, "%s", m->fault_text);
    s->last.fault_text = s->fault_text;
    if (s->n == 0) s->first_us = clock_mono_us();
    s->last_us = clock_mono_us();
    s->n++;
}

/* Serves the arm and the bus for up to ms, or until cond() holds. */
static int serve(int ms, int (*cond)(void))
{
    int64_t end = clock_mono_us() + (int64_t)ms * 1000;
    while (clock_mono_us() < end) {
        karm_step(&g_arm, 1);
        lcm_handle_timeout(g_lcm, 1);
        if (cond && cond()) return 1;
    }
    return cond ? cond() : 1;
}

static int left_connected_fresh(void)
{
    return g_st[0].n > 0 && g_st[0].last.link == DUET_ARM_STATE_T_LINK_CONNECTED && g_st[0].last.fresh;
}
static int left_not_connected(void)
{
    return g_st[0].n > 0 && g_st[0].last.link != DUET_ARM_STATE_T_LINK_CONNECTED && !g_st[0].last.fresh;
}
static int g_twist_target;
static int twist_arrived(void) { return g_arm.n_twist >= g_twist_target; }
/* Serves until the next SendTwistCommand arrives (before the deadman's zero twist). */
static void wait_twist(void)
{
    g_twist_target = g_arm.n_twist + 1;
    assert_true(serve(300, twist_arrived));
}

/* Faulted, and the arm's error frame named in fault_text (feedback alone can
 * report the fault bits before the error frame's answer arrives). */
static int left_faulted(void)
{
    return g_st[0].n > 0 && g_st[0].last.faulted && strstr(g_st[0].fault_text, "ROBOT_IN_FAULT");
}
static int left_not_faulted(void) { return g_st[0].n > 0 && !g_st[0].last.faulted; }

static void publish_twist(double vx, double vy, double vz, double wx, double wy, double wz)
{
    static int64_t seq;
    duet_twist_cmd_t t;
    memset(&t, 0, sizeof t);
    t.utime = clock_wall_us();
    t.seq = ++seq;
    t.arm = 0;
    t.linear[0] = vx; t.linear[1] = vy; t.linear[2] = vz;
    t.angular[0] = wx; t.angular[1] = wy; t.angular[2] = wz;
    HARNESS_PUBLISH(twist_cmd_t, g_lcm, "ARM_TWIST_LEFT", &t);
}

static void write_text(const char *path, const char *text, int mode)
{
    assert_int_equal(harness_write_file(path, text, mode), 0);
}

/* The test's config in conf (tmp/<name>.conf: both arms on port) and its credentials
 * file (tmp/<name>.cred, holding user_pass "user:password"). */
static void write_config(char conf[512], const char *name, const char *user_pass, int port)
{
    char cred[512], text[256];
    snprintf(cred, sizeof cred, "%s/%s.cred", harness_tmpdir(), name);
    snprintf(text, sizeof text, "%s\n", user_pass);
    write_text(cred, text, 0600);
    snprintf(conf, 512, "%s/%s.conf", harness_tmpdir(), name);
    assert_int_equal(harness_write_config(conf, cred, port, port, ""), 0);
}

/* An ARM_ACTION for the left arm, stamped now. */
static void publish_action(int8_t what)
{
    duet_arm_action_t act;
    memset(&act, 0, sizeof act);
    act.utime = clock_wall_us();
    act.arm = 0;
    act.action = what;
    HARNESS_PUBLISH(arm_action_t, g_lcm, "ARM_ACTION_LEFT", &act);
}

static void test_driver(void **state)
{
    char conf[512];
    harness_proc_t *drv;
    int port, i;
    (void)state;

    karm_init(&g_arm);
    g_arm.servoing_mode = KORTEX_SERVOING_LOW_LEVEL; /* the driver must switch it */
    port = karm_start(&g_arm, 0, "admin", "test-password");
    assert_true(port > 0);
    write_config(conf, "test", "admin:test-password", port);

    g_lcm = bus_open(NULL);
    assert_non_null(g_lcm);
    duet_arm_state_t_subscribe(g_lcm, "ARM_STATE_LEFT", on_state, &g_st[0]);
    {
        const char *argv[] = { harness_bin("duet-kortex"), "--arm", "left", "--config", conf, NULL };
        drv = harness_spawn(argv, "ready duet-kortex-left", 5000000);
    }
    assert_non_null(drv);

    /* Connected, fresh, at >= 40 Hz, joints normalised to (-pi, pi]. */
    assert_true(serve(3000, left_connected_fresh));
    {
        int n0 = g_st[0].n;
        serve(1000, NULL);
        printf("ARM_STATE rate: %d Hz\n", g_st[0].n - n0);
        assert_true(g_st[0].n - n0 >= 40);
    }
    for (i = 0; i < 6; i++) assert_true(g_st[0].last.q[i] > -M_PI && g_st[0].last.q[i] <= M_PI);
    assert_true(fabs(g_st[0].last.q[0] - (-10.0 * DEG)) < 1e-4);   /* 350 deg on the wire */
    assert_true(fabs(g_st[0].last.q[4] - (-60.0 * DEG)) < 1e-4);   /* 300 deg */
    assert_true(fabs(g_st[0].last.tool_euler[0] - M_PI) < 1e-4);   /* 180 deg */
    assert_false(g_st[0].last.faulted);
    assert_string_equal(g_st[0].last.fault_text, "");
    assert_int_equal(g_arm.servoing_mode, KORTEX_SERVOING_SINGLE_LEVEL);
    assert_false(harness_saw_line(drv, "test-password"));

    /* Twist: m/s stays, rad/s becomes deg/s, BASE frame. */
    {
        publish_twist(0.05, -0.02, 0.01, 0.0, 0.1, 0.5);
        wait_twist();
        assert_int_equal(g_arm.last_twist.reference_frame, KORTEX_REF_FRAME_BASE);
        assert_true(fabs(g_arm.last_twist.linear[0] - 0.05) < 1e-6);
        assert_true(fabs(g_arm.last_twist.linear[1] + 0.02) < 1e-6);
        assert_true(fabs(g_arm.last_twist.linear[2] - 0.01) < 1e-6);
        assert_true(fabs(g_arm.last_twist.angular[1] - 0.1 / DEG) < 1e-3);
        assert_true(fabs(g_arm.last_twist.angular[2] - 0.5 / DEG) < 1e-3);
    }
    /* Over the limits (0.3 m/s, 0.85 rad/s in common.conf): scaled, direction kept. */
    {
        double nl;
        serve(200, NULL); /* deadman of the previous one */
        publish_twist(0.9, 1.2, 0.0, 0.0, 0.0, 3.0);
        wait_twist();
        nl = hypot(g_arm.last_twist.linear[0], g_arm.last_twist.linear[1]);
        assert_true(fabs(nl - 0.3) < 1e-5);
        assert_true(fabs(g_arm.last_twist.linear[1] / g_arm.last_twist.linear[0] - 1.2 / 0.9) < 1e-4);
        assert_true(fabs(g_arm.last_twist.angular[2] - 0.85 / DEG) < 1e-3);
    }

    /* Deadman: a 100 Hz stream, then silence -> zero twist and Stop within 150 ms. */
    {
        int n_stop0, k;
        serve(200, NULL); /* the previous twist's deadman */
        n_stop0 = g_arm.n_stop;
        int64_t last_pub = 0, stop_at;
        for (k = 0; k < 30; k++) {
            publish_twist(0.02, 0.0, 0.0, 0.0, 0.0, 0.0);
            last_pub = clock_mono_us();
            serve(10, NULL);
        }
        assert_true(g_arm.twist[0] > 0.0);
        while (g_arm.n_stop == n_stop0 && clock_mono_us() - last_pub < 1000000) karm_step(&g_arm, 1);
        assert_true(g_arm.n_stop > n_stop0);
        stop_at = g_arm.last_stop_us;
        printf("deadman: Stop %.1f ms after the last twist was published\n", (double)(stop_at - last_pub) / 1e3);
        assert_true(stop_at - last_pub <= 150000);
        assert_true(stop_at - last_pub >= 90000); /* and not before the deadman time */
        assert_true(g_arm.twist[0] == 0.0 && g_arm.last_twist.linear[0] == 0.0f);
        serve(300, NULL);
        assert_int_equal(g_arm.n_stop, n_stop0 + 1); /* once, not repeatedly */
    }

    /* Gripper: position mode, finger 1, and back in ARM_STATE. */
    {
        duet_gripper_cmd_t gcmd;
        memset(&gcmd, 0, sizeof gcmd);
        gcmd.utime = clock_wall_us();
        gcmd.arm = 0;
        gcmd.position = 0.7;
        HARNESS_PUBLISH(gripper_cmd_t, g_lcm, "ARM_GRIPPER_LEFT", &gcmd);
        serve(300, NULL);
        assert_int_equal(g_arm.last_gripper.mode, KORTEX_GRIPPER_POSITION);
        assert_int_equal(g_arm.last_gripper.gripper.finger[0].finger_identifier, 1);
        assert_true(fabs(g_arm.gripper - 0.7) < 1e-6);
        assert_true(fabs(g_st[0].last.gripper - 0.7) < 1e-4);
    }

    /* Home: ReadAllActions -> "Home" -> ExecuteActionFromReference -> ACTION_END. */
    {
        publish_action(DUET_ARM_ACTION_T_HOME);
        serve(500, NULL);
        assert_int_equal(g_arm.n_home, 1);
        assert_int_equal(harness_wait_line(drv, "home: done", 1000000), 0);
    }

    /* ROBOT_IN_FAULT error frame: reported in ARM_STATE, then cleared. */
    {
        g_arm.fault = 1;
        publish_twist(0.01, 0.0, 0.0, 0.0, 0.0, 0.0);
        assert_true(serve(1000, left_faulted));
        assert_non_null(strstr(g_st[0].last.fault_text, "ROBOT_IN_FAULT"));
        assert_int_equal(harness_wait_line(drv, "ROBOT_IN_FAULT", 1000000), 0);
        /* Home while faulted is refused by the arm, and does not wedge later Homes. */
        publish_action(DUET_ARM_ACTION_T_HOME);
        serve(300, NULL);
        assert_int_equal(harness_wait_line(drv, "home: not started", 1000000), 0);
        publish_action(DUET_ARM_ACTION_T_CLEAR_FAULTS);
        assert_true(serve(1000, left_not_faulted));
        assert_int_equal(g_arm.fault, 0);
        publish_action(DUET_ARM_ACTION_T_HOME);
        serve(300, NULL);
        assert_int_equal(g_arm.n_home, 2);
        assert_int_equal(harness_wait_line(drv, "home: done", 1000000), 0);
        serve(200, NULL); /* let the deadman settle the short twist */
    }

    /* Server restart: link down and stale at once, then reconnect and resume. */
    {
        int64_t t0;
        int n0;
        karm_stop_server(&g_arm);
        t0 = clock_mono_us();
        assert_true(serve(1000, left_not_connected));
        printf("link down reported after %.1f ms\n", (double)(clock_mono_us() - t0) / 1e3);
        serve(500, NULL); /* a few failed attempts */
        assert_true(g_st[0].last.link != DUET_ARM_STATE_T_LINK_CONNECTED && !g_st[0].last.fresh);
        assert_int_equal(karm_start(&g_arm, port, "admin", "test-password"), port);
        t0 = clock_mono_us();
        assert_true(serve(3000, left_connected_fresh));
        printf("reconnected after %.1f ms\n", (double)(clock_mono_us() - t0) / 1e3);
        (void)n0;
        publish_twist(0.03, 0.0, 0.0, 0.0, 0.0, 0.0);
        wait_twist();
        assert_true(fabs(g_arm.last_twist.linear[0] - 0.03) < 1e-6);
        serve(300, NULL);
    }

    /* The driver freezes (SIGSTOP) with a twist executing: the arm stops itself
     * after connection_inactivity_timeout (0.15 s in common.conf: within 200 ms),
     * then the driver resumes on the same session. */
    {
        int n_inact0 = g_arm.n_inactivity, k;
        int64_t t_stop;
        for (k = 0; k < 10; k++) {
            publish_twist(0.02, 0.0, 0.0, 0.0, 0.0, 0.0);
            serve(10, NULL);
        }
        assert_true(g_arm.twist[0] > 0.0);
        harness_signal(drv, SIGSTOP);
        t_stop = clock_mono_us();
        while (g_arm.n_inactivity == n_inact0 && clock_mono_us() - t_stop < 2000000) karm_step(&g_arm, 5);
        assert_int_equal(g_arm.n_inactivity, n_inact0 + 1);
        printf("frozen driver: the arm stopped itself %.0f ms after the freeze\n",
               (double)(g_arm.inactivity_us - t_stop) / 1e3);
        assert_true(g_arm.inactivity_us - t_stop <= 200000);
        assert_true(g_arm.twist[0] == 0.0);
        harness_signal(drv, SIGCONT);
        assert_true(serve(3000, left_connected_fresh));
        serve(300, NULL);
    }

    /* The arm hangs (its server is not polled): the bus side is not stalled.
     * ARM_STATE keeps its rate, goes stale within feedback_max_age, and the link is
     * declared down after the client's silence limit; then it recovers. */
    {
        int64_t t0 = clock_mono_us(), t_stale = 0, t_down = 0;
        int n0 = g_st[0].n;
        while (clock_mono_us() - t0 < 1600000) {
            lcm_handle_timeout(g_lcm, 5);
            if (!t_stale && !g_st[0].last.fresh) t_stale = clock_mono_us();
            if (!t_down && g_st[0].last.link != DUET_ARM_STATE_T_LINK_CONNECTED) t_down = clock_mono_us();
        }
        printf("hung arm: ARM_STATE %d msgs in 1.6 s, stale after %.0f ms, link down after %.0f ms\n",
               g_st[0].n - n0, (double)(t_stale - t0) / 1e3, (double)(t_down - t0) / 1e3);
        assert_true(g_st[0].n - n0 >= 64); /* >= 40 Hz */
        assert_true(t_stale > 0 && t_stale - t0 <= 150000);
        assert_true(t_down > 0 && t_down - t0 <= 1500000);
        assert_true(serve(3000, left_connected_fresh));
    }

    harness_signal(drv, 15);
    assert_int_equal(harness_wait_exit(drv, 3000000), 0);
    karm_stop_server(&g_arm);
    lcm_destroy(g_lcm);
}

static void test_bad_credentials(void **state)
{
    char conf[512];
    harness_proc_t *drv;
    int port;
    (void)state;

    memset(&g_st[1], 0, sizeof g_st[1]);
    karm_init(&g_arm);
    port = karm_start(&g_arm, 0, "admin", "right-password");
    write_config(conf, "wrong", "admin:not-the-password", port);
    g_lcm = bus_open(NULL);
    duet_arm_state_t_subscribe(g_lcm, "ARM_STATE_RIGHT", on_state, &g_st[1]);
    {
        const char *argv[] = { harness_bin("duet-kortex"), "--arm", "right", "--config", conf, NULL };
        drv = harness_spawn(argv, "ready duet-kortex-right", 5000000);
    }
    assert_non_null(drv);
    serve(800, NULL);
    assert_true(harness_saw_line(drv, "INVALID_PASSWORD"));
    assert_false(harness_saw_line(drv, "not-the-password"));
    assert_true(g_st[1].n > 10);
    assert_true(g_st[1].last.link != DUET_ARM_STATE_T_LINK_CONNECTED);
    assert_false(g_st[1].last.fresh);
    assert_non_null(strstr(g_st[1].last.fault_text, "INVALID_PASSWORD"));
    /* Then it gives up with status 2 (a configuration error: systemd and the launcher
     * do not restart it), saying what to fix. */
    serve(1200, NULL);
    assert_int_equal(harness_wait_exit(drv, 3000000), 2);
    assert_true(harness_saw_line(drv, "fix the user:password in the credentials file"));

    /* A credentials file others can read: refused at start, with the fix named. */
    char cred[512];
    snprintf(cred, sizeof cred, "%s/wrong.cred", harness_tmpdir());
    chmod(cred, 0644);
    {
        const char *argv[] = { harness_bin("duet-kortex"), "--arm", "right", "--config", conf, NULL };
        drv = harness_spawn(argv, NULL, 0);
    }
    assert_non_null(drv);
    assert_int_equal(harness_wait_exit(drv, 3000000), 2);
    assert_true(harness_saw_line(drv, "chmod 600"));
    karm_stop_server(&g_arm);
    lcm_destroy(g_lcm);
}

/* ---- Recovery ----------------------------------------------------------------- */
static duet_heartbeat_t g_hb;
static char g_hb_msg[256];
static int g_nhb;

static void on_heartbeat(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *u)
{
    (void)rb;
    (void)ch;
    (void)u;
    if (strcmp(m->process, "duet-kortex-left") != 0) return;
    g_hb = *m;
    snprintf(g_hb_msg, sizeof g_hb_msg, "%s", m->message);
    g_hb.message = g_hb_msg;
    g_hb.process = NULL;
    g_nhb++;
}

static int hb_degraded(void) { return g_nhb > 0 && g_hb.state == DUET_HEARTBEAT_T_DEGRADED; }
static int hb_ok(void) { return g_nhb > 0 && g_hb.state == DUET_HEARTBEAT_T_OK; }
static int left_ok(void) { return left_connected_fresh() && !g_st[0].last.faulted && hb_ok(); }

/* A twist stamped offset_us from now (negative: old). */
static void publish_twist_stamped(int64_t offset_us, double vx)
{
    duet_twist_cmd_t t;
    memset(&t, 0, sizeof t);
    t.utime = clock_wall_us() + offset_us;
    t.arm = 0;
    t.linear[0] = vx;
    HARNESS_PUBLISH(twist_cmd_t, g_lcm, "ARM_TWIST_LEFT", &t);
}

/* ARM_STATE messages in ms, and when the first not-fresh one came (us after start, or -1). */
static int count_states(int ms, int64_t *stale_after_us)
{
    int64_t t0 = clock_mono_us();
    int n0 = g_st[0].n, seen = g_st[0].n;
    *stale_after_us = -1;
    while (clock_mono_us() - t0 < (int64_t)ms * 1000) {
        karm_step(&g_arm, 1);
        lcm_handle_timeout(g_lcm, 1);
        if (g_st[0].n != seen) {
            seen = g_st[0].n;
            if (*stale_after_us < 0 && !g_st[0].last.fresh) *stale_after_us = clock_mono_us() - t0;
        }
    }
    return g_st[0].n - n0;
}

static void recovery_old_twists(void)
{
    int n0 = g_arm.n_twist;
    /* Older than the deadman (0.1 s) by its own stamp, and far in the future: refused. */
    publish_twist_stamped(-150000, 0.05);
    publish_twist_stamped(+500000, 0.05);
    serve(300, NULL);
    assert_int_equal(g_arm.n_twist, n0);
    assert_true(g_arm.twist[0] == 0.0);
    /* A fresh one moves the arm, for at most the deadman after its stamp. */
    {
        int64_t t_moving;
        publish_twist_stamped(-60000, 0.05);
        wait_twist();
        t_moving = g_arm.last_twist_us;
        assert_true(g_arm.twist[0] > 0.0);
        serve(200, NULL);
        assert_true(g_arm.twist[0] == 0.0);
        printf("old twist: 0 SendTwistCommand for one 150 ms old; one 60 ms old ran %.0f ms\n",
               (double)(g_arm.last_stop_us - t_moving) / 1e3);
        assert_true(g_arm.last_stop_us - t_moving <= 90000); /* 40 ms left + loop latency; a fresh one runs 100 */
    }
}

static void recovery_feedback_errors(void)
{
    int64_t stale_us;
    int n;
    g_arm.feedback_error = 1;
    n = count_states(1000, &stale_us);
    printf("RefreshFeedback failing: %d ARM_STATE in 1 s, stale after %.0f ms, heartbeat \"%s\"\n", n,
           (double)stale_us / 1e3, g_hb_msg);
    assert_true(n >= 45);
    assert_true(stale_us >= 0 && stale_us <= 150000);
    assert_false(g_st[0].last.fresh);
    assert_true(g_arm.n_feedback_errors >= 40);
    assert_true(hb_degraded());
    assert_non_null(strstr(g_hb_msg, "RefreshFeedback"));
    g_arm.feedback_error = 0;
    assert_true(serve(1500, left_ok));
}

static void recovery_session_lost(harness_proc_t *drv)
{
    int64_t stale_us, t0;
    int logins0 = g_arm.n_logins, n;
    g_arm.session_lost = 1;
    n = count_states(1500, &stale_us);
    printf("session refused for 1.5 s: %d logins, %d ARM_STATE, heartbeat \"%s\"\n", g_arm.n_logins - logins0,
           n, g_hb_msg);
    assert_true(harness_saw_line(drv, "session lost: INVALID_SESSION"));
    assert_true(g_arm.n_logins - logins0 >= 3);      /* it logs in again */
    assert_true(g_arm.n_logins - logins0 <= 12);     /* with a growing backoff */
    assert_true(n >= 60);                            /* ARM_STATE keeps its rate */
    assert_true(stale_us >= 0 && stale_us <= 150000);
    assert_true(hb_degraded());
    g_arm.session_lost = 0;
    t0 = clock_mono_us();
    assert_true(serve(2500, left_ok));
    printf("session accepted again: OK after %.0f ms\n", (double)(clock_mono_us() - t0) / 1e3);
}

static void recovery_fault_latch(void)
{
    int64_t t0;
    g_arm.fault = 1;
    publish_twist(0.01, 0.0, 0.0, 0.0, 0.0, 0.0);
    assert_true(serve(1000, left_faulted));
    assert_true(serve(1000, hb_degraded));
    /* The fault goes away on the arm (no ClearFaults from the driver): feedback says
     * ready, and the driver's latch follows it. */
    g_arm.fault = 0;
    t0 = clock_mono_us();
    assert_true(serve(500, left_not_faulted));
    printf("fault gone on the arm: ARM_STATE unfaulted after %.0f ms\n", (double)(clock_mono_us() - t0) / 1e3);
    assert_true(clock_mono_us() - t0 <= 200000);
    assert_true(serve(1000, left_ok));
}

static int g_home_target;
static harness_proc_t *g_drv;
static int home_done_seen(void) { return harness_saw_line(g_drv, "home: done"); }
static int home_arrived(void) { return g_arm.n_home >= g_home_target; }

static void recovery_home_own_notification(harness_proc_t *drv)
{
    int64_t t0;
    g_arm.home_delay_ms = 400; /* Retract's end at once, Home's 400 ms later */
    g_home_target = g_arm.n_home + 1;
    publish_action(DUET_ARM_ACTION_T_HOME);
    assert_true(serve(1000, home_arrived));
    t0 = clock_mono_us();
    serve(250, NULL);
    assert_false(harness_saw_line(drv, "home: done"));
    publish_action(DUET_ARM_ACTION_T_HOME); /* still under way: not executed twice */
    g_drv = drv;
    assert_true(serve(1500, home_done_seen));
    printf("home: done %.0f ms after Execute (another action's end came first)\n",
           (double)(clock_mono_us() - t0) / 1e3);
    assert_true(clock_mono_us() - t0 >= 350000 - 250000);
    assert_true(harness_saw_line(drv, "home: already under way"));
    assert_int_equal(g_arm.n_home, g_home_target);
    g_arm.home_delay_ms = 0;
}

static int g_logins0;
static int relogged_ok(void) { return g_arm.n_logins > g_logins0 && left_ok(); }

static void recovery_frozen_past_session(harness_proc_t *drv)
{
    int n_inact0 = g_arm.n_inactivity, logins0 = g_arm.n_logins, k;
    int64_t t_stop;
    for (k = 0; k < 10; k++) {
        publish_twist(0.02, 0.0, 0.0, 0.0, 0.0, 0.0);
        serve(10, NULL);
    }
    assert_true(g_arm.twist[0] > 0.0);
    int64_t t_first = 0, sessions_closed0 = 0;
    harness_signal(drv, SIGSTOP);
    t_stop = clock_mono_us();
    {
        kortex_server_stats_t st;
        kortex_server_stats(g_arm.srv, &st);
        sessions_closed0 = st.sessions;
    }
    while (clock_mono_us() - t_stop < 1300000) { /* past the 1 s session timeout */
        karm_step(&g_arm, 5);
        if (!t_first && g_arm.n_inactivity > n_inact0) {
            t_first = g_arm.inactivity_us;
            assert_true(g_arm.twist[0] == 0.0);
        }
    }
    assert_true(t_first > 0);
    printf("frozen 1.3 s: the arm stopped itself %.0f ms after the freeze\n", (double)(t_first - t_stop) / 1e3);
    assert_true(t_first - t_stop <= 200000);
    {
        kortex_server_stats_t st;
        kortex_server_stats(g_arm.srv, &st);
        assert_true(st.sessions < sessions_closed0); /* the arm closed the quiet session */
    }
    harness_signal(drv, SIGCONT);
    g_logins0 = logins0;
    assert_true(serve(3000, relogged_ok)); /* the expired session was replaced */
}

static void test_recovery(void **state)
{
    char conf[512];
    harness_proc_t *drv;
    int port;
    (void)state;
    memset(&g_st[0], 0, sizeof g_st[0]);
    karm_init(&g_arm);
    port = karm_start(&g_arm, 0, "admin", "test-password");
    assert_true(port > 0);
    write_config(conf, "recovery", "admin:test-password", port);
    g_lcm = bus_open(NULL);
    assert_non_null(g_lcm);
    duet_arm_state_t_subscribe(g_lcm, "ARM_STATE_LEFT", on_state, &g_st[0]);
    duet_heartbeat_t_subscribe(g_lcm, "HEARTBEAT", on_heartbeat, NULL);
    {
        const char *argv[] = { harness_bin("duet-kortex"), "--arm", "left", "--config", conf, NULL };
        drv = harness_spawn(argv, "ready duet-kortex-left", 5000000);
    }
    assert_non_null(drv);
    assert_true(serve(3000, left_ok));
    /* common.conf: the arm stops 100 ms after silence, the session ends after 1 s. */
    assert_int_equal(g_arm.login_conn_timeout_ms, 100);
    assert_int_equal(g_arm.login_session_timeout_ms, 1000);

    recovery_old_twists();
    recovery_feedback_errors();
    recovery_session_lost(drv);
    recovery_fault_latch();
    recovery_home_own_notification(drv);
    recovery_frozen_past_session(drv);
    assert_int_equal(g_st[0].backwards, 0); /* seq and feedback time only go forward */

    harness_signal(drv, 15);
    assert_int_equal(harness_wait_exit(drv, 3000000), 0);
    karm_stop_server(&g_arm);
    lcm_destroy(g_lcm);
}

#define TESTS(X)            \
    X(test_driver)          \
    X(test_bad_credentials) \
    X(test_recovery)
DUET_TEST_MAIN(TESTS)
