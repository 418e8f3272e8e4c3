/* Kortex conformance of the simulated cell with the real driver: duet-sim serves both
 * arms, the production duet-kortex (left) logs in, and over LCM this test drives it
 * through a twist (the tool moves by the commanded amount), the gripper (closes),
 * Home (the tool returns to the configured home pose) and checks CAMERA and
 * SIM_TRUTH arrive. Real processes, private network namespace (test/run). */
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
#include "duet_image_t.h"
#include "duet_sim_truth_t.h"
#include "duet_twist_cmd_t.h"
#include "harness/harness.h"
#include "harness/test_main.h"

static lcm_t *g_lcm;
static duet_arm_state_t g_st;
static int g_nst, g_nimg, g_ntruth;
static int64_t g_img_bytes;
static int g_truth_objects;

static void on_state(const lcm_recv_buf_t *rb, const char *ch, const duet_arm_state_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    g_st = *m;
    g_st.fault_text = NULL;
    g_nst++;
}

static void on_image(const lcm_recv_buf_t *rb, const char *ch, const duet_image_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    if (m->width == 640 && m->color_encoding == DUET_IMAGE_T_COLOR_JPEG && m->depth_encoding == DUET_IMAGE_T_DEPTH_Z16_PNG) {
        g_nimg++;
        g_img_bytes += m->color_size + m->depth_size;
    }
}

static duet_sim_truth_t g_truth; /* scalars of the latest (objects dropped) */
static void on_truth(const lcm_recv_buf_t *rb, const char *ch, const duet_sim_truth_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    g_ntruth++;
    g_truth_objects = m->num_objects;
    g_truth = *m;
    g_truth.num_objects = 0;
    g_truth.objects = NULL;
}

static void write_text(const char *path, const char *text, int mode)
{
    assert_int_equal(harness_write_file(path, text, mode), 0);
}

/* The test's config (harness_write_config) and a sim section: real time, camera at
 * 10 Hz; a fresh credentials file for the simulated arms beside it. name tells two
 * tests' files apart. */
static void write_config(char conf[512], const char *name)
{
    char cred[512];
    snprintf(cred, sizeof cred, "%s/cred%s", harness_tmpdir(), name);
    write_text(cred, "admin:sim-password\n", 0600);
    snprintf(conf, 512, "%s/sim%s.conf", harness_tmpdir(), name);
    assert_int_equal(harness_write_config(conf, cred, 17201, 17202,
                                          "sim = { speed = 1.0; time_limit_s = 0.0; camera_hz = 10.0; };\n"), 0);
}

static int serve(int ms, int (*cond)(void))
{
    int64_t end = clock_mono_us() + (int64_t)ms * 1000;
    while (clock_mono_us() < end) {
        lcm_handle_timeout(g_lcm, 5);
        if (cond && cond())
            return 1;
    }
    return cond ? cond() : 1;
}

static int connected(void) { return g_nst > 0 && g_st.link == DUET_ARM_STATE_T_LINK_CONNECTED && g_st.fresh; }

static void publish_twist_stamped(int64_t offset_us, double vx, double vy, double vz)
{
    static int64_t seq;
    duet_twist_cmd_t t;
    memset(&t, 0, sizeof t);
    t.utime = clock_wall_us() + offset_us;
    t.seq = ++seq;
    t.arm = 0;
    t.linear[0] = vx;
    t.linear[1] = vy;
    t.linear[2] = vz;
    HARNESS_PUBLISH(twist_cmd_t, g_lcm, "ARM_TWIST_LEFT", &t);
}

static void publish_twist(double vx, double vy, double vz) { publish_twist_stamped(0, vx, vy, vz); }

static double g_grip_target;
static int gripper_there(void) { return fabs(g_st.gripper - g_grip_target) < 0.02; }
static double g_home[3];
static int at_home(void)
{
    return fabs(g_st.tool_xyz[0] - g_home[0]) < 0.003 && fabs(g_st.tool_xyz[1] - g_home[1]) < 0.003 &&
           fabs(g_st.tool_xyz[2] - g_home[2]) < 0.003 && fabs(g_st.tool_twist[0]) < 1e-3;
}

static void test_sim_with_driver(void **state)
{
    (void)state;
    char conf[512];
    write_config(conf, "");

    g_lcm = bus_open(NULL);
    assert_non_null(g_lcm);
    duet_arm_state_t_subscribe(g_lcm, "ARM_STATE_LEFT", on_state, NULL);
    duet_image_t_subscribe(g_lcm, "CAMERA", on_image, NULL);
    duet_sim_truth_t_subscribe(g_lcm, "SIM_TRUTH", on_truth, NULL);

    const char *sim_argv[] = { harness_bin("duet-sim"), "--config", conf, "--scenario",
                               "config/scenarios/mixed6.conf", "--headless", NULL };
    harness_proc_t *sim = harness_spawn(sim_argv, "ready duet-sim", 10000000);
    assert_non_null(sim);
    const char *drv_argv[] = { harness_bin("duet-kortex"), "--arm", "left", "--config", conf, NULL };
    harness_proc_t *drv = harness_spawn(drv_argv, "ready duet-kortex-left", 5000000);
    assert_non_null(drv);

    /* Login: the driver reports a live link. */
    assert_true(serve(5000, connected));
    assert_false(g_st.faulted);
    /* The camera and the truth are on the bus too. */
    serve(1000, NULL);
    printf("in 1 s: %d ARM_STATE, %d CAMERA (%.0f KB each), %d SIM_TRUTH with %d objects\n", g_nst, g_nimg,
           g_nimg ? (double)g_img_bytes / g_nimg / 1024 : 0.0, g_ntruth, g_truth_objects);
    assert_true(g_nimg >= 5);
    assert_true(g_ntruth >= 10);
    assert_int_equal(g_truth_objects, 6);

    /* Twist: +y 0.05 m/s for 1.5 s (sent at 50 Hz, the deadman is 0.1 s). */
    double y0 = g_st.tool_xyz[1], x0 = g_st.tool_xyz[0], z0 = g_st.tool_xyz[2];
    int64_t end = clock_mono_us() + 1500000;
    while (clock_mono_us() < end) {
        publish_twist(0, 0.05, 0);
        serve(20, NULL);
    }
    serve(600, NULL); /* deadman -> stop, braked */
    double dy = g_st.tool_xyz[1] - y0;
    printf("twist 0.05 m/s for 1.5 s: moved %.4f m in y (%.4f m off axis)\n", dy,
           hypot(g_st.tool_xyz[0] - x0, g_st.tool_xyz[2] - z0));
    /* 0.075 m minus the acceleration ramp, plus braking; transport jitter allowed. */
    assert_true(dy > 0.06 && dy < 0.085);
    assert_true(hypot(g_st.tool_xyz[0] - x0, g_st.tool_xyz[2] - z0) < 0.003);
    assert_true(fabs(g_st.tool_twist[1]) < 1e-3);

    /* Gripper: close, then open. */
    duet_gripper_cmd_t g;
    memset(&g, 0, sizeof g);
    g.utime = clock_wall_us();
    g.seq = 1;
    g.arm = 0;
    g.position = 0.8;
    g_grip_target = 0.8;
    HARNESS_PUBLISH(gripper_cmd_t, g_lcm, "ARM_GRIPPER_LEFT", &g);
    assert_true(serve(3000, gripper_there));

    /* Home: back to poses.left.home (common.conf), tool down. */
    g_home[0] = 0.165;
    g_home[1] = -0.07;
    g_home[2] = 0.20;
    duet_arm_action_t a = { .utime = clock_wall_us(), .arm = 0, .action = DUET_ARM_ACTION_T_HOME };
    HARNESS_PUBLISH(arm_action_t, g_lcm, "ARM_ACTION_LEFT", &a);
    assert_true(serve(15000, at_home));
    assert_false(g_st.faulted);

    /* Twists stamped 150 ms ago (older than the deadman by their own time) at 50 Hz
     * for 0.5 s: the simulated arm does not move. */
    {
        double p0[3] = { g_st.tool_xyz[0], g_st.tool_xyz[1], g_st.tool_xyz[2] };
        int64_t t_end = clock_mono_us() + 500000;
        while (clock_mono_us() < t_end) {
            publish_twist_stamped(-150000, 0, 0.05, 0);
            serve(20, NULL);
        }
        serve(200, NULL);
        printf("old twists for 0.5 s: tool moved %.5f m\n",
               hypot(hypot(g_st.tool_xyz[0] - p0[0], g_st.tool_xyz[1] - p0[1]), g_st.tool_xyz[2] - p0[2]));
        assert_true(hypot(hypot(g_st.tool_xyz[0] - p0[0], g_st.tool_xyz[1] - p0[1]), g_st.tool_xyz[2] - p0[2]) < 0.0005);
    }

    /* The driver freezes (SIGSTOP) with the arm moving: the simulated firmware stops
     * it after the session's connection_inactivity_timeout (0.15 s, common.conf). */
    {
        int64_t t_end = clock_mono_us() + 300000, t_frozen;
        while (clock_mono_us() < t_end) {
            publish_twist(0, -0.03, 0);
            serve(20, NULL);
        }
        assert_true(fabs(g_truth.tool_speed[0]) > 0.02);
        harness_signal(drv, SIGSTOP);
        t_frozen = clock_mono_us();
        serve(600, NULL);
        printf("frozen driver on duet-sim: halt %.0f ms after the last command, longest unattended run %.0f ms, "
               "tool speed now %.4f m/s\n", (double)(g_truth.halt_sim_us[0] - g_truth.last_cmd_sim_us[0]) / 1e3,
               (double)g_truth.max_cmd_gap_us[0] / 1e3, g_truth.tool_speed[0]);
        assert_true(g_truth.halt_sim_us[0] > g_truth.last_cmd_sim_us[0]);
        assert_true(g_truth.halt_sim_us[0] - g_truth.last_cmd_sim_us[0] <= 200000);
        assert_true(g_truth.max_cmd_gap_us[0] <= 200000);
        assert_true(fabs(g_truth.tool_speed[0]) < 1e-3);
        harness_signal(drv, SIGCONT);
        (void)t_frozen;
        assert_true(serve(3000, connected));
    }

    harness_signal(sim, 15);
    int rc = harness_wait_exit(sim, 5000000);
    assert_true(harness_saw_line(sim, "duet-sim: result=stopped"));
    assert_int_equal(rc, 1); /* not everything sorted */
    harness_kill_all();
    lcm_destroy(g_lcm);
}

/* The command line's contract: exit 0 with result=all_sorted when every part is in
 * its bin, 1 with result=time_limit otherwise, a one-line summary either way. */
static void test_exit_status(void **state)
{
    (void)state;
    char conf[512];
    write_config(conf, "2");
    const char *a1[] = { harness_bin("duet-sim"), "--config", conf, "--scenario", "config/scenarios/presorted.conf",
                         "--speed", "max", "--time-limit", "5", NULL };
    harness_proc_t *p = harness_spawn(a1, "ready duet-sim", 10000000);
    assert_non_null(p);
    assert_int_equal(harness_wait_exit(p, 10000000), 0);
    assert_true(harness_saw_line(p, "duet-sim: result=all_sorted sorted=2 remaining=0 contacts=0"));
    const char *a2[] = { harness_bin("duet-sim"), "--config", conf, "--random", "9", "--objects", "4", "--speed", "max",
                         "--time-limit", "1", "--no-camera", NULL };
    p = harness_spawn(a2, "ready duet-sim", 10000000);
    assert_non_null(p);
    assert_int_equal(harness_wait_exit(p, 20000000), 1);
    assert_true(harness_saw_line(p, "duet-sim: result=time_limit sorted=0 remaining=4 contacts=0"));
    /* Bad arguments and a bad scenario: status 2. */
    const char *a3[] = { harness_bin("duet-sim"), "--config", conf, "--speed", "fast", NULL };
    p = harness_spawn(a3, NULL, 0);
    assert_int_equal(harness_wait_exit(p, 5000000), 2);
    const char *a4[] = { harness_bin("duet-sim"), "--config", conf, "--scenario", "/nonexistent.conf", NULL };
    p = harness_spawn(a4, NULL, 0);
    assert_int_equal(harness_wait_exit(p, 5000000), 2);
    harness_kill_all();
}

#define TESTS(X)            \
    X(test_exit_status)     \
    X(test_sim_with_driver)
DUET_TEST_MAIN(TESTS)
