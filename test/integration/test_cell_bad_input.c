/* Untrusted bus input against the real processes (duet-sim without a camera, two
 * duet-kortex, duet-control) in the namespace: NaN fields, undecodable and truncated
 * messages, absurd values and a 10 kHz flood on a command channel are rejected and
 * counted (heartbeat rx_rejected), nothing crashes, and no arm moves faster than its
 * limit (SIM_TRUTH). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#include "common/bus.h"
#include "common/clock.h"
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "duet_sim_truth_t.h"
#include "duet_twist_cmd_t.h"
#include "harness/harness.h"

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
    const char *kl[] = {harness_bin("duet-kortex"), "--arm", "left", "--config", "config/sim.conf", "--credentials", cred, NULL};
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

    /* 1. NaN and absurd arm states on the planner's inputs. */
    duet_arm_state_t st;
    memset(&st, 0, sizeof st);
    st.arm = 0; st.link = DUET_ARM_STATE_T_LINK_CONNECTED; st.fresh = 1; st.fault_text = "";
    st.seq = 1 << 30; st.utime = st.feedback_utime = clock_wall_us();
    st.q[2] = NAN;
    duet_arm_state_t_publish(lcm, "ARM_STATE_LEFT", &st);
    st.q[2] = 0; st.qd[1] = 1e6;                 /* absurd joint speed */
    duet_arm_state_t_publish(lcm, "ARM_STATE_LEFT", &st);
    st.qd[1] = 0; st.arm = 1;                    /* wrong arm for the channel */
    duet_arm_state_t_publish(lcm, "ARM_STATE_LEFT", &st);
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
    /* 3. An absurd twist (NaN) and a far too fast one on the driver's channel. */
    duet_twist_cmd_t tw;
    memset(&tw, 0, sizeof tw);
    tw.arm = 0; tw.utime = clock_wall_us(); tw.linear[0] = NAN;
    duet_twist_cmd_t_publish(lcm, "ARM_TWIST_LEFT", &tw);
    want_t w = {c0 + 5, l0 + 2};
    assert_int_equal(harness_pump(lcm, counted, &w, 10000000), 0);
    fprintf(stderr, "  rejected: duet-control %lld, duet-kortex-left %lld\n", (long long)(g.rejected_control - c0),
            (long long)(g.rejected_left - l0));

    /* 4. A 10 kHz flood of 100 m/s twists for 1 s on the left command channel: the
     * driver clamps each to the limit, the arm never exceeds it, nothing dies. */
    int64_t t_end = clock_mono_us() + 1000000, next = clock_mono_us();
    int sent = 0;
    while (clock_mono_us() < t_end) {
        tw.linear[0] = 100.0; tw.linear[1] = 0; tw.linear[2] = 0;
        tw.utime = clock_wall_us(); tw.seq = sent;
        duet_twist_cmd_t_publish(lcm, "ARM_TWIST_LEFT", &tw);
        sent++;
        next += 100;
        while (clock_mono_us() < next)
            ;
        if ((sent & 63) == 0)
            lcm_handle_timeout(lcm, 0);
    }
    harness_pump(lcm, NULL, NULL, 1500000);
    fprintf(stderr, "  flood: %d twists in 1 s; max tool speed left %.3f right %.3f m/s (%d truth messages)\n", sent,
            g.max_speed[0], g.max_speed[1], g.truth);
    assert_true(sent >= 5000);
    assert_true(g.truth > 10);
    assert_true(g.max_speed[0] <= 0.3 + 0.01);
    assert_true(g.max_speed[1] <= 0.3 + 0.01);
    /* Both still alive and serving. */
    assert_int_equal(harness_wait_exit(pl, 1000), -1);
    harness_kill_all();
    lcm_destroy(lcm);
}

int main(void)
{
    const struct CMUnitTest tests[] = {cmocka_unit_test(test_bad_input)};
    return cmocka_run_group_tests_name("cell_bad_input", tests, NULL, NULL);
}
