/* log, clock and bus helpers: line format, rate limiting, URL choice, failure
 * messages, heartbeats over memq://, channel names. */
#define _DEFAULT_SOURCE /* timegm, the test's oracle for the UTC stamp */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

#include "common/bus.h"
#include "common/clock.h"
#include "common/log.h"
#include "duet_gripper_cmd_t.h"
#include "harness/test_main.h"

/* Captures what the code under test writes to stderr. */
static char g_cap[8192];
static int g_saved = -1, g_pipe[2];
static void cap_begin(void)
{
    fflush(stderr);
    assert_int_equal(pipe(g_pipe), 0);
    g_saved = dup(STDERR_FILENO);
    dup2(g_pipe[1], STDERR_FILENO);
}
static const char *cap_end(void)
{
    fflush(stderr);
    dup2(g_saved, STDERR_FILENO);
    close(g_saved);
    close(g_pipe[1]);
    ssize_t n = read(g_pipe[0], g_cap, sizeof g_cap - 1);
    g_cap[n > 0 ? n : 0] = '\0';
    close(g_pipe[0]);
    return g_cap;
}

static void test_log_lines(void **state)
{
    (void)state;
    unsetenv("DUET_LOG_LEVEL");
    /* Under journald (JOURNAL_STREAM set) the journal stamps each line itself. */
    setenv("JOURNAL_STREAM", "8:1234", 1);
    log_init("duet-test", LOG_INFO);
    cap_begin();
    log_debug("hidden %d", 1);
    log_info("shown %d", 2);
    log_warn("two\nlines");
    log_error("e");
    const char *out = cap_end();
    assert_string_equal(out, "info duet-test: shown 2\nwarn duet-test: two lines\nerror duet-test: e\n");
    /* Elsewhere every line starts with the UTC time to the millisecond. */
    unsetenv("JOURNAL_STREAM");
    log_init("duet-test", LOG_INFO);
    int64_t before = clock_wall_us();
    cap_begin();
    log_info("stamped");
    out = cap_end();
    int64_t after = clock_wall_us();
    int Y, M, D, h, m, sec, ms;
    char rest[64];
    assert_int_equal(sscanf(out, "%4d-%2d-%2dT%2d:%2d:%2d.%3dZ %63[^\n]", &Y, &M, &D, &h, &m, &sec, &ms, rest), 8);
    assert_string_equal(rest, "info duet-test: stamped");
    struct tm tm = { .tm_year = Y - 1900, .tm_mon = M - 1, .tm_mday = D, .tm_hour = h, .tm_min = m, .tm_sec = sec };
    int64_t t_ms = (int64_t)timegm(&tm) * 1000 + ms;
    assert_true(t_ms >= before / 1000 && t_ms <= after / 1000);
    setenv("DUET_LOG_LEVEL", "error", 1);
    log_init("x", LOG_DEBUG);
    cap_begin();
    log_info("no");
    log_error("yes");
    assert_non_null(strstr(cap_end(), "Z error x: yes\n"));
    unsetenv("DUET_LOG_LEVEL");
    assert_int_equal(log_level_parse("warn"), LOG_WARN);
    assert_int_equal(log_level_parse("loud"), -1);
    assert_int_equal(log_level_parse(NULL), -1);
}

static void test_log_every(void **state)
{
    (void)state;
    log_limit_t lim = {0, 0};
    assert_int_equal(log_every(&lim, 1000000), 1);
    assert_int_equal(log_every(&lim, 1000000), 0);
    assert_int_equal(log_every(&lim, 1000000), 0);
    assert_int_equal(lim.suppressed, 2);
    assert_int_equal(log_every(&lim, 0), 1);
}

static void test_clock(void **state)
{
    (void)state;
    int64_t a = clock_mono_us();
    clock_sleep_until_us(a + 2000);
    assert_true(clock_mono_us() - a >= 2000);
    assert_true(clock_wall_us() > 1600000000LL * 1000000LL);
    clock_rate_t r;
    clock_rate_init(&r, 1000.0);
    assert_int_equal(r.period_us, 1000);
    /* Falling far behind skips ahead and counts an overrun, instead of bursting. */
    r.next_us = clock_mono_us() - 10000;
    clock_rate_advance(&r);
    assert_int_equal(r.overruns, 1);
    assert_true(clock_rate_remaining_us(&r) > 0);
}

static void test_urls(void **state)
{
    (void)state;
    unsetenv("LCM_DEFAULT_URL");
    assert_string_equal(bus_effective_url("memq://"), "memq://");
    assert_string_equal(bus_effective_url(""), "udpm://239.255.76.67:7667?ttl=0");
    setenv("LCM_DEFAULT_URL", "file:///tmp/x.log?mode=w", 1);
    assert_string_equal(bus_effective_url("memq://"), "file:///tmp/x.log?mode=w");
    unsetenv("LCM_DEFAULT_URL");
}

static void test_open_failure_names_fix(void **state)
{
    (void)state;
    unsetenv("LCM_DEFAULT_URL");
    cap_begin();
    lcm_t *l = bus_open("bogus://nowhere");
    const char *out = cap_end();
    assert_null(l);
    assert_non_null(strstr(out, "cannot open LCM at bogus://nowhere"));
    assert_non_null(strstr(out, "fix:"));
}

static int g_hb_seen;
static duet_heartbeat_t g_hb_last;
static void on_hb(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    g_hb_seen++;
    g_hb_last.state = m->state;
    g_hb_last.rx_rejected = m->rx_rejected;
}

static void test_heartbeat_memq(void **state)
{
    (void)state;
    unsetenv("LCM_DEFAULT_URL");
    lcm_t *l = bus_open("memq://");
    assert_non_null(l);
    duet_heartbeat_t_subscribe(l, BUS_CH_HEARTBEAT, on_hb, NULL);
    bus_heartbeat_t hb;
    bus_heartbeat_init(&hb, l, "duet-test");
    bus_heartbeat_poll(&hb);                     /* first poll publishes */
    bus_heartbeat_poll(&hb);                     /* within a second: nothing */
    hb.rx_rejected = 3;
    bus_heartbeat_set(&hb, DUET_HEARTBEAT_T_OK, "running %d", 1); /* state change: at once */
    bus_heartbeat_set(&hb, DUET_HEARTBEAT_T_OK, "running %d", 2); /* same state: waits */
    while (bus_handle_for(l, 1000) > 0) {
    }
    assert_int_equal(g_hb_seen, 2);
    assert_int_equal(g_hb_last.state, DUET_HEARTBEAT_T_OK);
    assert_int_equal(g_hb_last.rx_rejected, 3);
    lcm_destroy(l);
}

static int g_typed_seen;
static double g_typed_pos;
static void on_typed_gripper(const char *ch, const void *msg, void *u)
{
    (void)ch; (void)u;
    g_typed_seen++;
    g_typed_pos = ((const duet_gripper_cmd_t *)msg)->position;
}

static void test_typed_subscribe_counts_malformed(void **state)
{
    (void)state;
    unsetenv("LCM_DEFAULT_URL");
    lcm_t *l = bus_open("memq://");
    assert_non_null(l);
    bus_heartbeat_t hb;
    bus_heartbeat_init(&hb, NULL, "duet-test");
    log_init("duet-test", LOG_INFO);
    bus_sub_t *sub = bus_subscribe_typed(l, "G", duet_gripper_cmd_t_get_type_info(), on_typed_gripper, NULL, &hb, 4);
    assert_non_null(sub);
    duet_gripper_cmd_t m = {1, 2, 0, 0.75};
    duet_gripper_cmd_t_publish(l, "G", &m);
    lcm_publish(l, "G", "garbage", 7);           /* wrong fingerprint */
    uint8_t buf[64];
    int n = duet_gripper_cmd_t_encode(buf, 0, sizeof buf, &m);
    lcm_publish(l, "G", buf, (unsigned)(n - 3)); /* truncated */
    cap_begin();
    while (bus_handle_for(l, 1000) > 0) {
    }
    const char *out = cap_end();
    assert_int_equal(g_typed_seen, 1);
    assert_true(g_typed_pos == 0.75);
    assert_int_equal(hb.rx_rejected, 2);
    assert_non_null(strstr(out, "rejected an undecodable message on G"));
    bus_unsubscribe(l, sub);
    bus_unsubscribe(l, NULL);
    lcm_destroy(l);
}

static void test_channels(void **state)
{
    (void)state;
    assert_string_equal(bus_ch_arm_state(0), "ARM_STATE_LEFT");
    assert_string_equal(bus_ch_arm_twist(1), "ARM_TWIST_RIGHT");
    assert_string_equal(bus_ch_arm_gripper(1), "ARM_GRIPPER_RIGHT");
    assert_string_equal(bus_ch_arm_action(0), "ARM_ACTION_LEFT");
    assert_int_equal(bus_arm_parse("right"), 1);
    assert_int_equal(bus_arm_parse("middle"), -1);
    assert_string_equal(bus_arm_name(0), "left");
}

#define TESTS(X)                             \
    X(test_log_lines)                        \
    X(test_log_every)                        \
    X(test_clock)                            \
    X(test_urls)                             \
    X(test_open_failure_names_fix)           \
    X(test_heartbeat_memq)                   \
    X(test_channels)                         \
    X(test_typed_subscribe_counts_malformed)
DUET_TEST_MAIN(TESTS)
