/* bench_kortex: latency from an ARM_TWIST_LEFT message published on LCM to its
 * SendTwistCommand frame arriving at a Kortex server (kortex_server + the minimal
 * arm of test/unit/test_kortex_arm.h), through a real duet-kortex process. It lives
 * under test/ because it is built on test code (that fake arm and test/harness).
 *
 * Baselines measured in the same run, same machine:
 *   tcp: kortex_client -> kortex_server in this process (codec + loopback TCP only)
 *   lcm: publish -> this process's own subscriber (the bus hop only)
 * Each sample is tagged by its linear_z (k * 1e-4 m/s, under the 0.3 m/s limit).
 * Runs itself inside test/netns (private namespace, LCM on lo) unless already there.
 * This process and the driver run SCHED_FIFO 20 when permitted (config
 * kortex.rt_priority); BENCH_KORTEX_NO_RT=1 measures with normal scheduling.
 * Last line: BENCH kortex p50_us=... p99_us=... lcm_p99_us=... duet_p99_us=... (goals: p99 <= 1000 us,
 * p99 - lcm_p99 <= 300 us).
 */
#define _DEFAULT_SOURCE
#include <limits.h>
#include <errno.h>
#include <math.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#include "common/bus.h"
#include "common/clock.h"
#include "common/log.h"
#include "duet_twist_cmd_t.h"
#include "harness/harness.h"
#include "kortex/kortex_client.h"
#include "unit/test_kortex_arm.h"

#define N_SAMPLES 2000
#define PERIOD_US 5000  /* 200 Hz, twice duet-control's default rate */

static karm_t g_arm;
static int64_t g_sent_us[N_SAMPLES];
static int64_t g_lat_us[N_SAMPLES];
static int g_got;
static int g_mark_seen = -1;
static int g_fifo;

/* Server side: the frame's arrival time, tagged by linear_z. */
static void on_req(void *u, const kortex_server_req_t *r, const uint8_t *p, size_t n)
{
    kortex_twist_command_t tw;
    long k;
    (void)u;
    if (r->uid != KORTEX_UID_SEND_TWIST_COMMAND || kortex_dec_twist_command(p, n, &tw) < 0) return;
    k = lround(tw.linear[2] / 1e-4) - 1;
    if (k < 0 || k >= N_SAMPLES || g_sent_us[k] == 0 || g_lat_us[k] != 0) return;
    g_lat_us[k] = r->rx_mono_us - g_sent_us[k];
    g_mark_seen = (int)k;
    g_got++;
}

static int cmp64(const void *a, const void *b)
{
    int64_t x = *(const int64_t *)a, y = *(const int64_t *)b;
    return x < y ? -1 : x > y;
}

static double g_p90, g_over_1ms;

static void pct(int64_t *v, int n, double *p50, double *p99, double *max)
{
    int i;
    qsort(v, (size_t)n, sizeof v[0], cmp64);
    g_p90 = n ? (double)v[(int)((n - 1) * 0.90)] : 0;
    for (g_over_1ms = 0, i = 0; i < n; i++) g_over_1ms += v[i] > 1000;
    *p50 = n ? (double)v[n / 2] : 0;
    *p99 = n ? (double)v[(int)((n - 1) * 0.99)] : 0;
    *max = n ? (double)v[n - 1] : 0;
}

static void start_arm(void)
{
    kortex_server_params_t p;
    kortex_server_callbacks_t cb;
    char err[160];
    karm_init(&g_arm);
    if (karm_start(&g_arm, 0, "admin", "bench") < 0) { fprintf(stderr, "server failed\n"); exit(1); }
    /* Re-create with the latency hook (karm_start's table plus on_request). */
    kortex_server_destroy(g_arm.srv);
    kortex_server_params_default(&p);
    p.port = 0;
    strcpy(p.username, "admin");
    strcpy(p.password, "bench");
    memset(&cb, 0, sizeof cb);
    cb.user = &g_arm;
    cb.on_inactivity = karm_inactivity;
    cb.on_request = on_req;
    cb.send_twist = karm_twist;
    cb.stop = karm_stop;
    cb.send_gripper = karm_gripper;
    cb.refresh_feedback = karm_feedback;
    cb.set_servoing_mode = karm_set_servo;
    g_arm.srv = kortex_server_create(&p, &cb, err, sizeof err);
    if (!g_arm.srv) { fprintf(stderr, "%s\n", err); exit(1); }
}

/* Baseline 1: in-process client -> server over loopback TCP. */
static void baseline_tcp(double *p50, double *p99, double *max)
{
    static int64_t lat[N_SAMPLES];
    kortex_client_params_t kp;
    kortex_client_t *c;
    int k, n = 0;
    int64_t end;
    kortex_client_params_default(&kp);
    strcpy(kp.host, "127.0.0.1");
    kp.port = kortex_server_port(g_arm.srv);
    strcpy(kp.username, "admin");
    strcpy(kp.password, "bench");
    c = kortex_client_create(&kp, NULL);
    end = clock_mono_us() + 2000000;
    while (kortex_client_link(c) != KORTEX_LINK_CONNECTED && clock_mono_us() < end) {
        karm_step(&g_arm, 1);
        kortex_client_poll(c, 1);
    }
    memset(g_sent_us, 0, sizeof g_sent_us);
    memset(g_lat_us, 0, sizeof g_lat_us);
    for (k = 0; k < N_SAMPLES / 2; k++) {
        kortex_twist_command_t tw;
        uint8_t buf[128];
        int m;
        memset(&tw, 0, sizeof tw);
        tw.linear[2] = (float)((k + 1) * 1e-4);
        m = kortex_enc_twist_command(&tw, buf, sizeof buf);
        g_sent_us[k] = clock_mono_us();
        kortex_client_call(c, KORTEX_UID_SEND_TWIST_COMMAND, buf, (size_t)m, 0, NULL, NULL);
        end = g_sent_us[k] + 50000;
        while (g_lat_us[k] == 0 && clock_mono_us() < end) karm_step(&g_arm, 1);
        kortex_client_poll(c, 0);
        if (g_lat_us[k] > 0) lat[n++] = g_lat_us[k];
    }
    kortex_client_destroy(c);
    pct(lat, n, p50, p99, max);
    for (k = 0; k < 50; k++) karm_step(&g_arm, 1);
}

/* Baseline 2: LCM publish -> own subscriber. */
static int64_t g_lcm_rx;
static void on_self(const lcm_recv_buf_t *rb, const char *ch, const duet_twist_cmd_t *m, void *u)
{
    (void)rb; (void)ch; (void)m; (void)u;
    g_lcm_rx = clock_mono_us();
}

static void baseline_lcm(lcm_t *lcm, double *p50, double *p99, double *max)
{
    static int64_t lat[N_SAMPLES];
    int k, n = 0;
    duet_twist_cmd_t_subscription_t *s = duet_twist_cmd_t_subscribe(lcm, "BENCH_SELF", on_self, NULL);
    for (k = 0; k < N_SAMPLES / 2; k++) {
        duet_twist_cmd_t t;
        int64_t t0;
        memset(&t, 0, sizeof t);
        g_lcm_rx = 0;
        t0 = clock_mono_us();
        duet_twist_cmd_t_publish(lcm, "BENCH_SELF", &t);
        while (g_lcm_rx == 0 && clock_mono_us() - t0 < 50000) lcm_handle_timeout(lcm, 10);
        if (g_lcm_rx) lat[n++] = g_lcm_rx - t0;
    }
    duet_twist_cmd_t_unsubscribe(lcm, s);
    pct(lat, n, p50, p99, max);
}

static void write_text(const char *path, const char *text, mode_t mode)
{
    FILE *fp = fopen(path, "w");
    if (!fp) { perror(path); exit(1); }
    fputs(text, fp);
    fclose(fp);
    chmod(path, mode);
}

int main(int argc, char **argv)
{
    char conf[512], cred[512], copy[512], text[1024], line[1024];
    const char *dir;
    harness_proc_t *drv;
    lcm_t *lcm;
    FILE *in, *out;
    double t50, t99, tmax, l50, l99, lmax, p50, p99, pmax;
    int k, n = 0, port;
    (void)argc;

    if (!getenv("DUET_NETNS") && access("test/netns", X_OK) == 0) {
        execv("test/netns", (char *[]){ "test/netns", argv[0], NULL });
        perror("test/netns (running without a private namespace)");
    }
    log_init("bench_kortex", LOG_WARN);
    /* This process stands in for the arm (its own CPU on the cell) and for the
     * publisher: give it the driver's priority (config kortex.rt_priority = 20) so
     * that what is measured is the driver's path, not this process waiting for a
     * core. Without permission it runs normally and says so. */
    {
        struct sched_param sp;
        memset(&sp, 0, sizeof sp);
        sp.sched_priority = 20;
        const char *no_rt = getenv("BENCH_KORTEX_NO_RT");
        g_fifo = !(no_rt && *no_rt == '1') && sched_setscheduler(0, SCHED_FIFO, &sp) == 0;
        if (!g_fifo && !(no_rt && *no_rt == '1')) fprintf(stderr, "bench_kortex: SCHED_FIFO: %s (normal scheduling)\n", strerror(errno));
    }
    start_arm();
    port = kortex_server_port(g_arm.srv);
    dir = harness_tmpdir();
    snprintf(cred, sizeof cred, "%s/cred", dir);
    write_text(cred, "admin:bench\n", 0600);
    snprintf(copy, sizeof copy, "%s/common.conf", dir);
    in = fopen("config/common.conf", "r");
    out = fopen(copy, "w");
    if (!in || !out) { fprintf(stderr, "config/common.conf: cannot copy\n"); return 1; }
    while (fgets(line, sizeof line, in)) {
        /* BENCH_KORTEX_NO_RT=1: measure with normal scheduling everywhere. */
        if (!g_fifo && strstr(line, "rt_priority") && strchr(line, '=') && line[strspn(line, " ")] != '#')
            snprintf(line, sizeof line, "  rt_priority = 0;\n");
        fputs(line, out);
    }
    fclose(in);
    fclose(out);
    snprintf(conf, sizeof conf, "%s/bench.conf", dir);
    snprintf(text, sizeof text,
             "@include \"common.conf\"\nbus = { key_file = \"%s\"; };\narms = { credentials_file = \"%s\";\n"
             "  left = { host = \"127.0.0.1\"; port = %d; };\n"
             "  right = { host = \"127.0.0.1\"; port = %d; }; };\n", harness_bus_key_path(), cred, port, port);
    write_text(conf, text, 0644);

    lcm = bus_open(NULL);
    if (!lcm) return 1;
    baseline_tcp(&t50, &t99, &tmax);
    baseline_lcm(lcm, &l50, &l99, &lmax);

    {
        const char *av[] = { harness_bin("duet-kortex"), "--arm", "left", "--config", conf, NULL };
        drv = harness_spawn(av, "ready duet-kortex-left", 5000000);
    }
    if (!drv) return 1;
    {
        int64_t end = clock_mono_us() + 3000000;
        kortex_server_stats_t st;
        do {
            karm_step(&g_arm, 1);
            kortex_server_stats(g_arm.srv, &st);
        } while (st.sessions == 0 && clock_mono_us() < end);
        for (k = 0; k < 100; k++) karm_step(&g_arm, 1);
    }
    memset(g_sent_us, 0, sizeof g_sent_us);
    memset(g_lat_us, 0, sizeof g_lat_us);
    g_got = 0;
    {
        int64_t next = clock_mono_us();
        for (k = 0; k < N_SAMPLES; k++) {
            duet_twist_cmd_t t;
            memset(&t, 0, sizeof t);
            t.utime = clock_wall_us();
            t.seq = k + 1;
            t.arm = 0;
            t.linear[2] = (k + 1) * 1e-4;
            g_sent_us[k] = clock_mono_us();
            HARNESS_PUBLISH(twist_cmd_t, lcm, "ARM_TWIST_LEFT", &t);
            /* Serve until it arrives (or the slot ends), then until the next slot. */
            next += PERIOD_US;
            /* poll() wakes at the frame's arrival, so waiting costs no accuracy. */
            while (clock_mono_us() < next) {
                int64_t left = (next - clock_mono_us()) / 1000;
                karm_step(&g_arm, (int)(left > 0 ? left : 0));
            }
        }
    }
    for (k = 0; k < 100; k++) karm_step(&g_arm, 1);
    {
        static int64_t lat[N_SAMPLES];
        for (k = 0; k < N_SAMPLES; k++)
            if (g_lat_us[k] > 0) lat[n++] = g_lat_us[k];
        pct(lat, n, &p50, &p99, &pmax);
    }
    harness_signal(drv, 15);
    harness_wait_exit(drv, 3000000);
    karm_stop_server(&g_arm);
    lcm_destroy(lcm);

    printf("samples: %d of %d twists arrived (%.0f Hz stream)\n", n, N_SAMPLES, 1e6 / PERIOD_US);
    printf("baseline tcp (client -> server in-process): p50 %.1f us  p99 %.1f us  max %.1f us\n", t50, t99, tmax);
    printf("baseline lcm (publish -> own subscriber):   p50 %.1f us  p99 %.1f us  max %.1f us\n", l50, l99, lmax);
    printf("ARM_TWIST -> Kortex frame via duet-kortex:  p50 %.1f us  p90 %.1f us  p99 %.1f us  max %.1f us; "
           "%.0f samples over 1 ms\n", p50, g_p90, p99, pmax, g_over_1ms);
    {
        double la[3] = { 0, 0, 0 };
        FILE *fp = fopen("/proc/loadavg", "r");
        if (fp) { if (fscanf(fp, "%lf %lf %lf", &la[0], &la[1], &la[2]) != 3) la[0] = -1; fclose(fp); }
        printf("machine load average during the run: %.2f (%ld cores online); bench process %s\n", la[0],
               sysconf(_SC_NPROCESSORS_ONLN), g_fifo ? "SCHED_FIFO 20" : "normal scheduling");
    }
    printf("ratio vs tcp+lcm baselines: p50 %.2f  p99 %.2f; goal p99 <= 1000 us: %s\n",
           p50 / (t50 + l50 > 0 ? t50 + l50 : 1), p99 / (t99 + l99 > 0 ? t99 + l99 : 1),
           p99 <= 1000 ? "met" : "NOT met");
    /* duet's own share (#12: p99 - lcm_p99 <= 300 us): LCM alone, measured in this run. */
    printf("duet's share of p99 (p99 - lcm p99): %.1f us; goal <= 300 us: %s\n", p99 - l99,
           p99 - l99 <= 300 ? "met" : "NOT met");
    printf("BENCH kortex p50_us=%.1f p99_us=%.1f max_us=%.1f tcp_p50_us=%.1f lcm_p50_us=%.1f lcm_p99_us=%.1f "
           "duet_p99_us=%.1f samples=%d\n", p50, p99, pmax, t50, l50, l99, p99 - l99, n);
    return n > N_SAMPLES * 9 / 10 ? 0 : 1;
}
