/* Untrusted bus input against the real processes (duet-sim without a camera, two
 * duet-kortex, duet-control) in the namespace: NaN fields, undecodable and truncated
 * messages, absurd values and a 10 kHz flood on a command channel are rejected and
 * counted (heartbeat rx_rejected), nothing crashes, and no arm moves faster than its
 * limit (SIM_TRUTH). The simulated arm clamps a twist to its own limit, so SIM_TRUTH
 * alone cannot show the driver's clamp: the left driver talks to duet-sim through a
 * tap in this test (a TCP relay that decodes every SendTwistCommand on the Kortex
 * wire), and the twists the driver itself sent must be within limits.linear_mps and
 * limits.angular_rps. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <arpa/inet.h>
#include <math.h>
#include <netinet/in.h>
#include <poll.h>
#include <pthread.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/bus.h"
#include "common/clock.h"
#include "common/config.h"
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "duet_sim_truth_t.h"
#include "duet_twist_cmd_t.h"
#include "harness/harness.h"
#include "kortex/kortex_codec.h"
#include "harness/test_main.h"

/* ------------------------------------------------------------------- Kortex wire tap */

#define TAP_MAXC 4
typedef struct {
    int lfd, port, upstream_port;
    volatile int stop;
    pthread_t th;
    pthread_mutex_t mu;
    int n_conn, n_twist;
    double max_linear;        /* m/s, largest |linear| of a SendTwistCommand seen */
    double max_angular;       /* rad/s */
    struct { int cfd, sfd; kortex_stream_t *st; } c[TAP_MAXC];
} tap_t;

static int write_all(int fd, const uint8_t *b, size_t n)
{
    while (n > 0) {
        ssize_t k = write(fd, b, n);
        if (k <= 0) return -1;
        b += k;
        n -= (size_t)k;
    }
    return 0;
}

static void tap_close(tap_t *t, int i)
{
    close(t->c[i].cfd);
    close(t->c[i].sfd);
    kortex_stream_destroy(t->c[i].st);
    t->c[i].cfd = t->c[i].sfd = -1;
    t->c[i].st = NULL;
}

/* Client -> arm bytes: every complete frame that is a SendTwistCommand request is
 * decoded and measured. */
static void tap_inspect(tap_t *t, kortex_stream_t *st, const uint8_t *b, size_t n)
{
    kortex_frame_t f;
    int rc;
    if (kortex_stream_feed(st, b, n) < 0) { kortex_stream_reset(st); return; }
    while ((rc = kortex_stream_next(st, &f)) != 0) {
        if (rc == KORTEX_E_MAGIC || rc == KORTEX_E_TOOLONG) { kortex_stream_reset(st); return; }
        if (rc < 0) continue;
        if (f.h.frame_type != KORTEX_FRAME_REQUEST || kortex_header_uid(&f.h) != KORTEX_UID_SEND_TWIST_COMMAND)
            continue;
        kortex_twist_command_t tw;
        if (kortex_dec_twist_command(f.payload, f.payload_len, &tw) != 0) continue;
        double l = sqrt((double)tw.linear[0] * tw.linear[0] + (double)tw.linear[1] * tw.linear[1] +
                        (double)tw.linear[2] * tw.linear[2]);
        double a = sqrt((double)tw.angular[0] * tw.angular[0] + (double)tw.angular[1] * tw.angular[1] +
                        (double)tw.angular[2] * tw.angular[2]) * (3.14159265358979323846 / 180.0); /* deg/s on the wire */
        pthread_mutex_lock(&t->mu);
        t->n_twist++;
        if (!(l <= t->max_linear)) t->max_linear = l;        /* NaN counts as over */
        if (!(a <= t->max_angular)) t->max_angular = a;
        pthread_mutex_unlock(&t->mu);
    }
}

static void *tap_main(void *u)
{
    tap_t *t = u;
    static uint8_t buf[65536];
    while (!t->stop) {
        struct pollfd pf[1 + 2 * TAP_MAXC];
        int map[1 + 2 * TAP_MAXC], np = 0;
        pf[np].fd = t->lfd; pf[np].events = POLLIN; map[np++] = -1;
        for (int i = 0; i < TAP_MAXC; i++)
            if (t->c[i].cfd >= 0) {
                pf[np].fd = t->c[i].cfd; pf[np].events = POLLIN; map[np++] = 2 * i;
                pf[np].fd = t->c[i].sfd; pf[np].events = POLLIN; map[np++] = 2 * i + 1;
            }
        if (poll(pf, (nfds_t)np, 20) <= 0) continue;
        for (int k = 0; k < np; k++) {
            if (!(pf[k].revents & (POLLIN | POLLHUP | POLLERR))) continue;
            if (map[k] < 0) {
                int cfd = accept(t->lfd, NULL, NULL), slot = -1;
                if (cfd < 0) continue;
                for (int i = 0; i < TAP_MAXC; i++) if (t->c[i].cfd < 0) { slot = i; break; }
                int sfd = slot < 0 ? -1 : harness_tcp_connect(t->upstream_port, 0);
                if (sfd < 0) {
                    close(cfd);
                    continue;
                }
                t->c[slot].cfd = cfd;
                t->c[slot].sfd = sfd;
                t->c[slot].st = kortex_stream_create();
                pthread_mutex_lock(&t->mu);
                t->n_conn++;
                pthread_mutex_unlock(&t->mu);
                continue;
            }
            int i = map[k] / 2, from_client = (map[k] % 2) == 0;
            if (t->c[i].cfd < 0) continue;
            ssize_t n = read(from_client ? t->c[i].cfd : t->c[i].sfd, buf, sizeof buf);
            if (n <= 0 || write_all(from_client ? t->c[i].sfd : t->c[i].cfd, buf, (size_t)n) != 0) {
                tap_close(t, i);
                continue;
            }
            if (from_client && t->c[i].st) tap_inspect(t, t->c[i].st, buf, (size_t)n);
        }
    }
    for (int i = 0; i < TAP_MAXC; i++)
        if (t->c[i].cfd >= 0) tap_close(t, i);
    close(t->lfd);
    return NULL;
}

/* Listens on an ephemeral loopback port and relays each connection to upstream_port. */
static void tap_start(tap_t *t, int upstream_port)
{
    memset(t, 0, sizeof *t);
    for (int i = 0; i < TAP_MAXC; i++) t->c[i].cfd = t->c[i].sfd = -1;
    t->upstream_port = upstream_port;
    pthread_mutex_init(&t->mu, NULL);
    t->lfd = socket(AF_INET, SOCK_STREAM, 0);
    assert_true(t->lfd >= 0);
    struct sockaddr_in sa;
    socklen_t sl = sizeof sa;
    memset(&sa, 0, sizeof sa);
    sa.sin_family = AF_INET;
    sa.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    assert_int_equal(bind(t->lfd, (struct sockaddr *)&sa, sizeof sa), 0);
    assert_int_equal(listen(t->lfd, 4), 0);
    assert_int_equal(getsockname(t->lfd, (struct sockaddr *)&sa, &sl), 0);
    t->port = ntohs(sa.sin_port);
    assert_int_equal(pthread_create(&t->th, NULL, tap_main, t), 0);
}

static void tap_stop(tap_t *t)
{
    t->stop = 1;
    pthread_join(t->th, NULL);
    pthread_mutex_destroy(&t->mu);
}

/* config/sim.conf (and the common.conf it includes) copied to dir, with the left
 * arm's port replaced by `port`: the left driver's config. */
static void write_tapped_config(const char *dir, int port, char *out, size_t cap)
{
    char path[1024], line[1024];
    const char *names[2] = { "common.conf", "sim.conf" };
    for (int f = 0; f < 2; f++) {
        snprintf(path, sizeof path, "config/%s", names[f]);
        FILE *in = fopen(path, "r");
        assert_non_null(in);
        snprintf(path, sizeof path, "%s/%s", dir, names[f]);
        FILE *o = fopen(path, "w");
        assert_non_null(o);
        int replaced = 0;
        while (fgets(line, sizeof line, in)) {
            char *p = f == 1 ? strstr(line, "left  = { host = \"127.0.0.1\"; port = 17001; };") : NULL;
            if (p) {
                fprintf(o, "  left  = { host = \"127.0.0.1\"; port = %d; };\n", port);
                replaced = 1;
            } else {
                fputs(line, o);
            }
        }
        fclose(in);
        fclose(o);
        if (f == 1) assert_true(replaced);
    }
    snprintf(out, cap, "%s/sim.conf", dir);
}

static struct {
    double max_speed[2];
    int64_t rejected_control, rejected_left;
    int have_control, have_left;
    int truth;
} g;

static void on_truth(const lcm_recv_buf_t *rb, const char *ch, const duet_sim_truth_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    g.truth++;
    for (int a = 0; a < 2; a++)
        if (m->tool_speed[a] > g.max_speed[a])
            g.max_speed[a] = m->tool_speed[a];
}

static void on_hb(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    if (!strcmp(m->process, "duet-control")) { g.rejected_control = m->rx_rejected; g.have_control = 1; }
    if (!strcmp(m->process, "duet-kortex-left")) { g.rejected_left = m->rx_rejected; g.have_left = 1; }
}

typedef struct { int64_t control, left; } want_t;
static int counted(void *ctx)
{
    want_t *w = ctx;
    return g.have_control && g.have_left && g.rejected_control >= w->control && g.rejected_left >= w->left;
}

static void test_bad_input(void **state)
{
    (void)state;
    char cred[512], run[512];
    snprintf(cred, sizeof cred, "%s/cred", harness_tmpdir());
    snprintf(run, sizeof run, "%s/ck.conf", harness_tmpdir());
    assert_int_equal(harness_write_file(cred, "admin:admin\n", 0600), 0);
    setenv("DUET_LOG_LEVEL", "info", 1);
    const char *sim[] = {harness_bin("duet-sim"), "--config", "config/sim.conf", "--credentials", cred, "--scenario",
                         "config/scenarios/faults4.conf", "--no-camera", "--time-limit", "120", NULL};
    assert_non_null(harness_spawn(sim, "ready duet-sim", 20000000));
    static duet_config_t cfg;
    char cerr[256];
    assert_int_equal(config_load("config/sim.conf", &cfg, cerr, sizeof cerr), 0);
    static tap_t tap;
    tap_start(&tap, cfg.arm[0].port);
    char tapdir[512], tapconf[1024];
    snprintf(tapdir, sizeof tapdir, "%s/tap", harness_tmpdir());
    assert_int_equal(mkdir(tapdir, 0755), 0);
    write_tapped_config(tapdir, tap.port, tapconf, sizeof tapconf);
    const char *kl[] = {harness_bin("duet-kortex"), "--arm", "left", "--config", tapconf, "--credentials", cred, NULL};
    const char *kr[] = {harness_bin("duet-kortex"), "--arm", "right", "--config", "config/sim.conf", "--credentials", cred, NULL};
    harness_proc_t *pl = harness_spawn(kl, "ready duet-kortex-left", 20000000);
    assert_non_null(pl);
    assert_non_null(harness_spawn(kr, "ready duet-kortex-right", 20000000));
    const char *ctl[] = {harness_bin("duet-control"), "--config", "config/sim.conf", NULL};
    harness_proc_t *pc = harness_spawn(ctl, "ready duet-control", 20000000);
    assert_non_null(pc);

    lcm_t *lcm = bus_open(NULL);
    assert_non_null(lcm);
    duet_sim_truth_t_subscribe(lcm, BUS_CH_SIM_TRUTH, on_truth, NULL);
    duet_heartbeat_t_subscribe(lcm, BUS_CH_HEARTBEAT, on_hb, NULL);
    assert_int_equal(harness_pump(lcm, counted, &(want_t){0, 0}, 10000000), 0);
    int64_t c0 = g.rejected_control, l0 = g.rejected_left;

    /* 1. NaN and absurd arm states on the planner's inputs, sealed as the left driver
     * seals them (unsealed, authentication alone would refuse them and the content
     * checks would never run). */
    duet_arm_state_t st;
    memset(&st, 0, sizeof st);
    st.arm = 0; st.link = DUET_ARM_STATE_T_LINK_CONNECTED; st.fresh = 1; st.fault_text = "";
    st.seq = 1 << 30; st.utime = st.feedback_utime = clock_wall_us();
    st.q[2] = NAN;
    HARNESS_PUBLISH(arm_state_t, lcm, "ARM_STATE_LEFT", &st);
    st.q[2] = 0; st.qd[1] = 1e6;                 /* absurd joint speed */
    HARNESS_PUBLISH(arm_state_t, lcm, "ARM_STATE_LEFT", &st);
    st.qd[1] = 0; st.arm = 1;                    /* wrong arm for the channel */
    HARNESS_PUBLISH(arm_state_t, lcm, "ARM_STATE_LEFT", &st);
    /* 2. Undecodable and truncated bytes on every input channel. */
    lcm_publish(lcm, "DETECTIONS", "not an lcm message", 18);
    uint8_t buf[4096];
    duet_detection_list_t dl;
    memset(&dl, 0, sizeof dl);
    duet_detection_t d[3];
    memset(d, 0, sizeof d);
    dl.num = 3; dl.detections = d;
    int n = duet_detection_list_t_encode(buf, 0, sizeof buf, &dl);
    lcm_publish(lcm, "DETECTIONS", buf, (unsigned)(n - 20)); /* array shorter than its count */
    lcm_publish(lcm, "ARM_TWIST_LEFT", "junk", 4);
    /* 3. An absurd twist (NaN) on the driver's channel, sealed as duet-control's. */
    duet_twist_cmd_t tw;
    memset(&tw, 0, sizeof tw);
    tw.arm = 0; tw.utime = clock_wall_us(); tw.linear[0] = NAN;
    HARNESS_PUBLISH(twist_cmd_t, lcm, "ARM_TWIST_LEFT", &tw);
    want_t w = {c0 + 5, l0 + 2};
    assert_int_equal(harness_pump(lcm, counted, &w, 10000000), 0);
    fprintf(stderr, "  rejected: duet-control %lld, duet-kortex-left %lld\n", (long long)(g.rejected_control - c0),
            (long long)(g.rejected_left - l0));

    /* 4. A 10 kHz flood of 100 m/s twists for 1 s on the left command channel: the
     * driver clamps each to the limit, the arm never exceeds it, nothing dies. */
    pthread_mutex_lock(&tap.mu);
    int tw0 = tap.n_twist;
    pthread_mutex_unlock(&tap.mu);
    /* Paced at 10 kHz for 1 s; on a loaded machine (each message is sealed, an HMAC)
     * it runs on until 5000 have gone, for at most 5 s. */
    int64_t t0 = clock_mono_us(), t_end = t0 + 1000000, t_max = t0 + 5000000, next = t0;
    int sent = 0;
    while (clock_mono_us() < t_end || (sent < 5000 && clock_mono_us() < t_max)) {
        tw.linear[0] = 100.0; tw.linear[1] = 0; tw.linear[2] = 0;
        tw.angular[0] = 0; tw.angular[1] = 0; tw.angular[2] = 50.0;
        tw.utime = clock_wall_us(); tw.seq = sent;
        HARNESS_PUBLISH(twist_cmd_t, lcm, "ARM_TWIST_LEFT", &tw);
        sent++;
        next += 100;
        while (clock_mono_us() < next)
            ;
        if ((sent & 63) == 0)
            lcm_handle_timeout(lcm, 0);
    }
    double flood_s = (double)(clock_mono_us() - t0) * 1e-6;
    harness_pump(lcm, NULL, NULL, 1500000);
    fprintf(stderr, "  flood: %d twists in %.1f s; max tool speed left %.3f right %.3f m/s (%d truth messages)\n", sent, flood_s,
            g.max_speed[0], g.max_speed[1], g.truth);
    assert_true(sent >= 5000);
    assert_true(g.truth > 10);
    assert_true(g.max_speed[0] <= 0.3 + 0.01);
    assert_true(g.max_speed[1] <= 0.3 + 0.01);
    /* What the driver itself put on the Kortex wire: within its limits (float on the
     * wire: a relative 1e-6). */
    pthread_mutex_lock(&tap.mu);
    int tw_flood = tap.n_twist - tw0, nconn = tap.n_conn;
    double wl = tap.max_linear, wa = tap.max_angular;
    pthread_mutex_unlock(&tap.mu);
    fprintf(stderr, "  wire (left driver -> arm): %d connection(s), %d SendTwistCommand in the flood, max %.4f m/s, "
            "%.4f rad/s (limits %.2f, %.2f)\n", nconn, tw_flood, wl, wa, cfg.limits.linear, cfg.limits.angular);
    assert_true(nconn >= 1);
    assert_true(tw_flood >= 20);
    assert_true(wl <= cfg.limits.linear * (1 + 1e-6));
    assert_true(wa <= cfg.limits.angular * (1 + 1e-6));
    assert_true(wl >= cfg.limits.linear * (1 - 1e-6));   /* the flood's twist, clamped */
    /* Both still alive and serving. */
    assert_int_equal(harness_wait_exit(pl, 1000), -1);
    harness_kill_all();
    tap_stop(&tap);
    lcm_destroy(lcm);
}

#define TESTS(X)      \
    X(test_bad_input)
DUET_TEST_MAIN(TESTS)
