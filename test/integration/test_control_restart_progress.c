/* duet-control as a process (inside test/netns) with control.no_progress_s = 5 s, fed
 * over LCM with both arms standing still at home and one bolt on the table: the right
 * arm claims it but never gets there (the arm states do not move), so nothing is
 * placed. The process says so: one log line ("no progress for 5 s: 1 part known, 0
 * placed"), and its heartbeat turns DEGRADED with that message, not before 5 s; a
 * supervisor (the launcher) can print the heartbeat's message as it is. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <limits.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/bus.h"
#include "common/clock.h"
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "duet_heartbeat_t.h"
#include "harness/fixture.h"
#include "harness/harness.h"
#include "harness/test_main.h"

static lcm_t *L;
static int64_t g_seq[2];
static int8_t g_hb_state = -1;
static char g_hb_msg[256];
static int g_n_hb;

static void on_hb(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    if (strcmp(m->process, "duet-control") != 0)
        return;
    g_hb_state = m->state;
    snprintf(g_hb_msg, sizeof g_hb_msg, "%s", m->message);
    g_n_hb++;
}

static void publish_state(int arm)
{
    duet_arm_state_t s;
    harness_arm_state(&s, arm, clock_wall_us(), g_seq[arm]++, harness_q_home);
    HARNESS_PUBLISH(arm_state_t, L, bus_ch_arm_state(arm), &s);
}

static void publish_bolt(void)
{
    duet_detection_t d = harness_detection(DUET_DETECTION_T_CLASS_BOLT, 0.45, 0.10, 0.01, 0.02);
    d.yaw = 0.2;
    duet_detection_list_t dl = harness_detection_list(&d, 1, clock_wall_us(), 1, 0);
    HARNESS_PUBLISH(detection_list_t, L, BUS_CH_DETECTIONS, &dl);
}

/* The 10 ms at time t (ms) of a run: both arms' states every 20 ms, the bolt every
 * 50 ms, replies pumped. */
static void feed_10ms(int t)
{
    if (t % 20 == 0) {
        publish_state(0);
        publish_state(1);
    }
    if (t % 50 == 0)
        publish_bolt();
    harness_pump(L, NULL, NULL, 10000);
}

/* Copies config/<name> into dir, with the no_progress_s row set to 5 s. */
static void copy_config(const char *dir, const char *name)
{
    char src[PATH_MAX], dst[PATH_MAX], line[1024];
    snprintf(src, sizeof src, "config/%s", name);
    snprintf(dst, sizeof dst, "%s/%s", dir, name);
    FILE *in = fopen(src, "r"), *out = fopen(dst, "w");
    assert_non_null(in);
    assert_non_null(out);
    int replaced = 0;
    while (fgets(line, sizeof line, in)) {
        if (strstr(line, "no_progress_s =")) {
            fputs("  no_progress_s = 5.0;\n", out);
            replaced = 1;
        } else {
            fputs(line, out);
        }
    }
    fclose(in);
    fclose(out);
    if (strcmp(name, "common.conf") == 0)
        assert_true(replaced);
}

static void test_no_progress_reported(void **st)
{
    (void)st;
    const char *dir = harness_tmpdir();
    copy_config(dir, "common.conf");
    copy_config(dir, "sim.conf");
    char conf[PATH_MAX];
    snprintf(conf, sizeof conf, "%s/sim.conf", dir);
    harness_bus_key_path();   /* the key exists before the process reads it */
    L = lcm_create(NULL);
    assert_non_null(L);
    duet_heartbeat_t_subscribe(L, BUS_CH_HEARTBEAT, on_hb, NULL);
    const char *argv[] = { harness_bin("duet-control"), "--config", conf, NULL };
    harness_proc_t *p = harness_spawn(argv, "ready duet-control", 10000000);
    assert_non_null(p);

    int64_t t0 = clock_mono_us(), degraded_at = -1;
    for (int t = 0; clock_mono_us() - t0 < 9000000; t += 10) {
        feed_10ms(t);
        if (g_hb_state == DUET_HEARTBEAT_T_DEGRADED && strstr(g_hb_msg, "no progress")) {
            degraded_at = clock_mono_us() - t0;
            break;
        }
        /* Before 5 s of pending work, never. */
        if (clock_mono_us() - t0 < 4500000)
            assert_null(strstr(g_hb_msg, "no progress"));
    }
    fprintf(stderr, "  heartbeat after %.2f s: \"%s\"\n", degraded_at * 1e-6, g_hb_msg);
    assert_true(degraded_at >= 5000000);
    assert_string_equal(g_hb_msg, "no progress for 5 s: 1 part known, 0 placed");
    assert_int_equal(harness_wait_line(p, "no progress for 5 s: 1 part known, 0 placed (control.no_progress_s = 5 s)",
                                       1000000), 0);
    /* One line, not one per tick. */
    for (int t = 0; t < 1500; t += 10) {
        feed_10ms(t);
    }
    assert_int_equal(harness_wait_line(p, "no progress for", 200000), -1);
    harness_signal(p, SIGTERM);
    assert_int_equal(harness_wait_exit(p, 3000000), 0);
    lcm_destroy(L);
}

#define TESTS(X)                 \
    X(test_no_progress_reported)
DUET_TEST_MAIN(TESTS) /* the harness stops what it started at exit */
