#define _DEFAULT_SOURCE
/* Two real processes exchange every duet message type over udpm inside a private
 * network namespace, and an lcm-logger log of the exchange replays through file://. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <ifaddrs.h>
#include <net/if.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>

#include "common/bus.h"
#include "harness/harness.h"
#include "lcm_fill.h"
#include "harness/test_main.h"

#define NTYPES 13
static const char *const k_types[NTYPES] = {
    "heartbeat_t", "arm_state_t", "twist_cmd_t", "gripper_cmd_t", "arm_action_t", "image_t",
    "detection_t", "detection_list_t", "arm_plan_t", "planner_status_t", "sim_object_t", "sim_truth_t",
    "operator_cmd_t"};

typedef struct {
    uint8_t *sent[NTYPES];
    int sent_len[NTYPES];
    int echoed[NTYPES];   /* echo received with identical bytes */
    int mismatched[NTYPES];
} exchange_t;

static int type_index(const char *channel, const char *prefix)
{
    size_t n = strlen(prefix);
    if (strncmp(channel, prefix, n) != 0)
        return -1;
    for (int i = 0; i < NTYPES; i++)
        if (strcmp(channel + n, k_types[i]) == 0)
            return i;
    return -1;
}

static void on_echo(const lcm_recv_buf_t *rb, const char *channel, void *user)
{
    exchange_t *x = user;
    int i = type_index(channel, "ECHO_");
    if (i < 0)
        return;
    if (rb->data_size == (uint32_t)x->sent_len[i] && memcmp(rb->data, x->sent[i], rb->data_size) == 0)
        x->echoed[i]++;
    else
        x->mismatched[i]++;
}

static int all_echoed(void *ctx)
{
    exchange_t *x = ctx;
    for (int i = 0; i < NTYPES; i++)
        if (!x->echoed[i])
            return 0;
    return 1;
}

/* Encodes one filled message of type i into a malloc'd buffer. */
static int encode_type(int i, uint8_t **out)
{
#define ENC(T, FILL)                                                \
    {                                                               \
        duet_##T m;                                                 \
        memset(&m, 0, sizeof m);                                    \
        FILL(&m);                                                   \
        int n = duet_##T##_encoded_size(&m);                        \
        *out = malloc((size_t)n);                                   \
        return duet_##T##_encode(*out, 0, n, &m);                   \
    }
    switch (i) {
    case 0: ENC(heartbeat_t, fill_heartbeat)
    case 1: ENC(arm_state_t, fill_arm_state)
    case 2: ENC(twist_cmd_t, fill_twist)
    case 3: ENC(gripper_cmd_t, fill_gripper)
    case 4: ENC(arm_action_t, fill_action)
    case 5: ENC(image_t, fill_image)
    case 6: ENC(detection_t, fill_detection)
    case 7: ENC(detection_list_t, fill_detection_list)
    case 8: { duet_arm_plan_t m; memset(&m, 0, sizeof m); fill_arm_plan(&m, 0);
              int n = duet_arm_plan_t_encoded_size(&m); *out = malloc((size_t)n);
              return duet_arm_plan_t_encode(*out, 0, n, &m); }
    case 9: ENC(planner_status_t, fill_planner_status)
    case 10: ENC(sim_object_t, fill_sim_object)
    case 11: ENC(sim_truth_t, fill_sim_truth)
    case 12: ENC(operator_cmd_t, fill_operator)
    }
    return -1;
#undef ENC
}

static long file_size(const char *path)
{
    struct stat st;
    return stat(path, &st) == 0 ? (long)st.st_size : -1;
}

typedef struct { lcm_t *lcm; const char *path; } logger_wait_t;
static int logger_has_data(void *ctx)
{
    logger_wait_t *w = ctx;
    duet_heartbeat_t hb;
    memset(&hb, 0, sizeof hb);
    hb.process = "sync"; hb.message = "";
    duet_heartbeat_t_publish(w->lcm, "SYNC", &hb);
    return file_size(w->path) > 0;
}

static void on_replay(const lcm_recv_buf_t *rb, const char *channel, void *user)
{
    exchange_t *x = user;
    int i = type_index(channel, "PROBE_");
    int j = type_index(channel, "ECHO_");
    int k = i >= 0 ? i : j;
    if (k < 0)
        return;
    int same = rb->data_size == (uint32_t)x->sent_len[k] && memcmp(rb->data, x->sent[k], rb->data_size) == 0;
    if (same)
        x->echoed[k] += i >= 0 ? 1 : 100; /* 101 = both the probe and its echo were logged */
    else
        x->mismatched[k]++;
}

typedef struct { const char *path; const exchange_t *x; } log_wait_t;
/* 1 once the log holds every PROBE_ and ECHO_ message (read with the eventlog API). */
static int log_complete(void *ctx)
{
    log_wait_t *w = ctx;
    lcm_eventlog_t *log = lcm_eventlog_create(w->path, "r");
    if (!log)
        return 0;
    int seen = 0;
    lcm_eventlog_event_t *ev;
    while ((ev = lcm_eventlog_read_next_event(log))) {
        if (type_index(ev->channel, "PROBE_") >= 0 || type_index(ev->channel, "ECHO_") >= 0)
            seen++;
        lcm_eventlog_free_event(ev);
    }
    lcm_eventlog_destroy(log);
    return seen >= 2 * NTYPES;
}

static void test_only_loopback(void **state)
{
    (void)state;
    /* In the private namespace only lo is up, so nothing can leave it. (The kernel
     * may add placeholder devices such as ifb0, which stay down.) getifaddrs asks
     * netlink of this namespace; /sys/class/net would show the host's. */
    assert_non_null(getenv("DUET_NETNS"));
    struct ifaddrs *ifs = NULL, *i;
    assert_int_equal(getifaddrs(&ifs), 0);
    int n = 0;
    for (i = ifs; i; i = i->ifa_next, n++)
        if (i->ifa_flags & IFF_UP)
            assert_true(i->ifa_flags & IFF_LOOPBACK);
    freeifaddrs(ifs);
    assert_true(n > 0);
}

static void test_exchange_and_replay(void **state)
{
    (void)state;
    char log_path[512];
    snprintf(log_path, sizeof log_path, "%s/exchange.lcmlog", harness_tmpdir());
    const char *logger_argv[] = {"/usr/bin/lcm-logger", "-f", "--flush-interval=10", log_path, NULL};
    harness_proc_t *logger = harness_spawn(logger_argv, "Opening log file", 5000000);
    assert_non_null(logger);
    const char *probe_argv[] = {harness_bin("duet-probe"), "--echo", "--config", "config/sim.conf", NULL};
    harness_proc_t *probe = harness_spawn(probe_argv, "ready duet-probe", 10000000);
    assert_non_null(probe);

    lcm_t *lcm = bus_open(NULL);
    assert_non_null(lcm);
    logger_wait_t w = {lcm, log_path};
    assert_int_equal(harness_pump(lcm, logger_has_data, &w, 5000000), 0);

    static exchange_t x;
    memset(&x, 0, sizeof x);
    for (int i = 0; i < NTYPES; i++) {
        x.sent_len[i] = encode_type(i, &x.sent[i]);
        assert_true(x.sent_len[i] > 0);
    }
    lcm_subscription_t *sub = lcm_subscribe(lcm, "ECHO_.*", on_echo, &x);
    for (int i = 0; i < NTYPES; i++) {
        char ch[64];
        snprintf(ch, sizeof ch, "PROBE_%s", k_types[i]);
        assert_int_equal(lcm_publish(lcm, ch, x.sent[i], (unsigned)x.sent_len[i]), 0);
    }
    assert_int_equal(harness_pump(lcm, all_echoed, &x, 5000000), 0);
    for (int i = 0; i < NTYPES; i++)
        assert_int_equal(x.mismatched[i], 0);
    lcm_unsubscribe(lcm, sub);

    /* Wait until the logger has written all 24 messages, stop it, replay its file. */
    log_wait_t lw = {log_path, &x};
    assert_int_equal(harness_pump(lcm, log_complete, &lw, 5000000), 0);
    harness_signal(logger, SIGINT);
    assert_int_equal(harness_wait_exit(logger, 5000000), 0);
    char url[600];
    snprintf(url, sizeof url, "file://%s?speed=0", log_path);
    lcm_t *replay = lcm_create(url);
    assert_non_null(replay);
    static exchange_t r;
    memcpy(&r, &x, sizeof r);
    memset(r.echoed, 0, sizeof r.echoed);
    lcm_subscribe(replay, ".*", on_replay, &r);
    while (lcm_handle(replay) == 0) {
    }
    for (int i = 0; i < NTYPES; i++) {
        fprintf(stderr, "  replay %-18s %d\n", k_types[i], r.echoed[i]);
        assert_int_equal(r.echoed[i], 101);
        assert_int_equal(r.mismatched[i], 0);
    }
    lcm_destroy(replay);
    lcm_destroy(lcm);
    for (int i = 0; i < NTYPES; i++)
        free(x.sent[i]);
    harness_kill_all();
}

#define TESTS(X)                \
    X(test_only_loopback)       \
    X(test_exchange_and_replay)
DUET_TEST_MAIN(TESTS)
