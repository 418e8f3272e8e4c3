/* The operator's gate over LCM: duet-control with the real cell's config starts with
 * motion disabled; the real duet-ctl enables, pauses, resumes, slows, stops and homes
 * it; a stop is latched (resume refused) and forwarded to both drivers as ARM_ACTION
 * STOP; an old or repeated command acts never; a restarted duet-control comes back
 * disabled. The oracle is what goes out on the bus: twists, actions, PLANNER_STATUS. */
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
#include <unistd.h>

#include "common/auth.h"
#include "common/bus.h"
#include "common/clock.h"
#include "duet_arm_action_t.h"
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "duet_operator_cmd_t.h"
#include "duet_planner_status_t.h"
#include "duet_twist_cmd_t.h"
#include "harness/fixture.h"
#include "harness/harness.h"
#include "harness/test_main.h"

static char CONF[512];   /* the real cell's config, with the test's bus key */

/* tmp/cell.conf: config/cell.conf as shipped but for the key file (the harness's, as
 * an integrator's /etc/duet/bus.key), beside copies of common.conf and the
 * calibration.conf it includes. */
static void write_cell_conf(void)
{
    uint8_t key[32];
    assert_int_equal(harness_bus_key(key), 0);
    char cwd[256], path[600];
    assert_non_null(getcwd(cwd, sizeof cwd));
    static char text[1 << 16];
    const char *files[3] = { "common.conf", "cell.conf", "calibration.conf" };
    for (int f = 0; f < 3; f++) {
        snprintf(path, sizeof path, "config/%s", files[f]);
        FILE *in = fopen(path, "r");
        assert_non_null(in);
        size_t n = fread(text, 1, sizeof text - 1, in);
        fclose(in);
        text[n] = '\0';
        char *hit = strstr(text, "\"/etc/duet/bus.key\"");
        static char out[1 << 17];
        out[0] = '\0';
        if (hit) {
            *hit = '\0';
            strcat(out, text);
            strcat(out, "\"");
            strcat(out, cwd);
            strcat(out, "/build/run/bus.key\"");
            strcat(out, hit + strlen("\"/etc/duet/bus.key\""));
        } else {
            strcat(out, text);
        }
        snprintf(path, sizeof path, "%s/%s", harness_tmpdir(), files[f]);
        assert_int_equal(harness_write_file(path, out, 0644), 0);
    }
    snprintf(CONF, sizeof CONF, "%s/cell.conf", harness_tmpdir());
}

static struct {
    duet_twist_cmd_t twist[2];
    int n_twist[2];
    int actions[2][8];        /* count per arm_action_t action */
    int8_t mode, state[2];
    int64_t op_seq;
    int n_status;
} RX;
static lcm_t *L;
static int64_t g_seq;

static void on_twist(const lcm_recv_buf_t *rb, const char *ch, const duet_twist_cmd_t *m, void *u)
{
    (void)rb; (void)u;
    int a = strcmp(ch, "ARM_TWIST_RIGHT") == 0;
    RX.twist[a] = *m;
    RX.n_twist[a]++;
}

static void on_action(const lcm_recv_buf_t *rb, const char *ch, const duet_arm_action_t *m, void *u)
{
    (void)rb; (void)u;
    int a = strcmp(ch, "ARM_ACTION_RIGHT") == 0;
    if (m->action >= 0 && m->action < 8 && m->arm == a)
        RX.actions[a][m->action]++;
}

static void on_status(const lcm_recv_buf_t *rb, const char *ch, const duet_planner_status_t *m, void *u)
{
    (void)rb; (void)ch; (void)u;
    RX.mode = m->operator_mode;
    RX.state[0] = m->arms[0].state;
    RX.state[1] = m->arms[1].state;
    RX.op_seq = m->operator_seq;
    RX.n_status++;
}

/* Arm states at 50 Hz and one bolt in the right arm's half at 20 Hz, for ms. */
static void feed_for(int ms)
{
    duet_detection_t bolt = harness_detection(DUET_DETECTION_T_CLASS_BOLT, 0.45, 0.10, 0.01, 0.02);
    for (int t = 0; t < ms; t += 10) {
        if (t % 20 == 0) {
            for (int a = 0; a < 2; a++) {
                duet_arm_state_t s;
                harness_arm_state(&s, a, clock_wall_us(), g_seq++, harness_q_home);
                HARNESS_PUBLISH(arm_state_t, L, bus_ch_arm_state(a), &s);
            }
        }
        if (t % 50 == 0) {
            duet_detection_list_t dl = harness_detection_list(&bolt, 1, clock_wall_us(), 0, 0);
            HARNESS_PUBLISH(detection_list_t, L, BUS_CH_DETECTIONS, &dl);
        }
        harness_pump(L, NULL, NULL, 10000);
    }
}

static double speed(int a)
{
    const double *v = RX.twist[a].linear;
    return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

/* Runs the real duet-ctl; returns its exit status; `expect` must be in its output. */
static int ctl(const char *word, const char *arg, const char *expect)
{
    const char *argv[] = { harness_bin("duet-ctl"), "--config", CONF, word, arg, NULL };
    harness_proc_t *p = harness_spawn(argv, NULL, 0);
    assert_non_null(p);
    int rc = harness_wait_exit(p, 5000000);
    if (expect && !harness_saw_line(p, expect))
        fail_msg("duet-ctl %s: no '%s' in its output", word, expect);
    feed_for(100);   /* the backlog of the bus while duet-ctl ran, then a few ticks */
    return rc;
}

static harness_proc_t *start_control(void)
{
    const char *argv[] = { harness_bin("duet-control"), "--config", CONF, NULL };
    harness_proc_t *p = harness_spawn(argv, "ready duet-control", 10000000);
    assert_non_null(p);
    return p;
}

static void test_operator_gate(void **st)
{
    (void)st;
    L = lcm_create(NULL);
    assert_non_null(L);
    duet_twist_cmd_t_subscribe(L, "ARM_TWIST_.*", on_twist, NULL);
    duet_arm_action_t_subscribe(L, "ARM_ACTION_.*", on_action, NULL);
    duet_planner_status_t_subscribe(L, BUS_CH_PLANNER_STATUS, on_status, NULL);
    write_cell_conf();
    harness_proc_t *p = start_control();
    assert_true(harness_saw_line(p, "motion disabled until 'duet-ctl enable'"));

    /* 1. Disabled: the part is seen, nothing is claimed, nothing moves. */
    feed_for(1000);
    assert_int_equal(RX.mode, DUET_PLANNER_STATUS_T_OP_DISABLED);
    assert_int_equal(RX.state[1], 0 /* IDLE */);
    assert_true(RX.n_twist[1] > 10 && speed(1) == 0.0);
    assert_int_equal(ctl("resume", NULL, "refused: not now"), 1);   /* resume is not enable */

    /* 2. Enabled: the right arm takes the bolt and moves. */
    assert_int_equal(ctl("enable", NULL, "enable: taken; cell enabled"), 0);
    feed_for(600);
    assert_int_equal(RX.mode, DUET_PLANNER_STATUS_T_OP_ENABLED);
    assert_int_not_equal(RX.state[1], 0);
    assert_true(speed(1) > 0.01);
    assert_true(harness_saw_line(p, "operator: enable from duet-ctl@"));

    /* 3. Pause holds still in the same state; resume goes on. */
    int8_t state = RX.state[1];
    assert_int_equal(ctl("pause", NULL, "pause: taken; cell paused"), 0);
    feed_for(300);
    assert_true(speed(1) == 0.0 && speed(0) == 0.0);
    assert_int_equal(RX.state[1], state);
    assert_int_equal(ctl("resume", NULL, "resume: taken; cell enabled"), 0);
    feed_for(600);
    assert_true(speed(1) > 0.01);

    /* 4. Speed 10 %: within 10 % of the 0.3 m/s limit. */
    assert_int_equal(ctl("speed", "10", "speed: taken; cell enabled, speed 10 %"), 0);
    double vmax = 0.0;
    for (int k = 0; k < 20; k++) {
        feed_for(20);
        vmax = fmax(vmax, speed(1));
    }
    assert_true(vmax > 0.0 && vmax <= 0.1 * 0.30 + 1e-9);
    assert_int_equal(ctl("speed", "5", NULL), 2);                    /* out of range: usage */

    /* 5. Stop: both arms halted and both drivers told; latched until enable. */
    assert_int_equal(ctl("stop", NULL, "stop: taken; cell stopped"), 0);
    feed_for(100);
    assert_true(speed(0) == 0.0 && speed(1) == 0.0);
    assert_int_equal(RX.actions[0][DUET_ARM_ACTION_T_STOP], 1);
    assert_int_equal(RX.actions[1][DUET_ARM_ACTION_T_STOP], 1);
    assert_int_equal(ctl("resume", NULL, "refused: not now"), 1);
    assert_int_equal(RX.mode, DUET_PLANNER_STATUS_T_OP_STOPPED);

    /* 6. Enables that must not act: one from a backlog (5 s old, sealed), one without
     * the cell's seal, one sealed by a process that is no operator. */
    duet_operator_cmd_t m = { .utime = clock_wall_us() - 5000000, .seq = 7, .sender = (char *)"forger@x:1",
                              .command = DUET_OPERATOR_CMD_T_ENABLE, .speed = 0 };
    HARNESS_PUBLISH(operator_cmd_t, L, BUS_CH_OPERATOR, &m);
    m.utime = clock_wall_us();
    m.seq = 8;
    duet_operator_cmd_t_publish(L, BUS_CH_OPERATOR, &m);
    uint8_t key[32], buf[512];
    assert_int_equal(harness_bus_key(key), 0);
    auth_t planner = {0};
    auth_set_key(&planner, key);
    auth_set_self(&planner, AUTH_SENDER_CONTROL, clock_wall_us());
    int n = duet_operator_cmd_t_encode(buf, 0, 400, &m);
    n = auth_seal(&planner, BUS_CH_OPERATOR, buf, n, (int)sizeof buf);
    assert_true(n > 0);
    lcm_publish(L, BUS_CH_OPERATOR, buf, (unsigned)n);
    feed_for(200);
    assert_int_equal(RX.mode, DUET_PLANNER_STATUS_T_OP_STOPPED);
    assert_true(harness_saw_line(p, "refused (stale)"));
    assert_true(harness_saw_line(p, "refused OPERATOR: unsealed"));

    /* 7. Home: the drivers run the arms' own Home action; no twist meanwhile. */
    assert_int_equal(ctl("home", NULL, "home: taken; cell homing"), 0);
    assert_int_equal(RX.actions[0][DUET_ARM_ACTION_T_HOME], 1);
    assert_int_equal(RX.actions[1][DUET_ARM_ACTION_T_HOME], 1);
    int n_tw = RX.n_twist[0];
    feed_for(200);
    assert_int_equal(RX.n_twist[0], n_tw);
    assert_int_equal(ctl("clear-faults", NULL, "clear-faults: taken"), 0);
    assert_int_equal(RX.actions[1][DUET_ARM_ACTION_T_CLEAR_FAULTS], 1);

    /* 7b. E-stop: each arm's own emergency stop through both drivers, and the planner's
     * stop latched: nothing resumes before clear-faults and enable. */
    assert_int_equal(ctl("enable", NULL, "enable: taken"), 0);
    assert_int_equal(ctl("estop", NULL, "stop: taken; cell stopped"), 0);
    assert_true(RX.actions[0][DUET_ARM_ACTION_T_ESTOP] >= 1 && RX.actions[1][DUET_ARM_ACTION_T_ESTOP] >= 1);
    assert_int_equal(RX.mode, DUET_PLANNER_STATUS_T_OP_STOPPED);
    assert_int_equal(ctl("resume", NULL, "refused: not now"), 1);

    /* 8. A restarted duet-control comes back disabled, whatever it was. */
    assert_int_equal(ctl("enable", NULL, "enable: taken"), 0);
    harness_signal(p, SIGKILL);
    harness_wait_exit(p, 3000000);
    p = start_control();
    feed_for(500);
    assert_int_equal(RX.mode, DUET_PLANNER_STATUS_T_OP_DISABLED);
    assert_true(speed(1) == 0.0);
    const char *argv[] = { harness_bin("duet-ctl"), "--config", CONF, "status", NULL };
    harness_proc_t *s = harness_spawn(argv, NULL, 0);
    assert_int_equal(harness_wait_exit(s, 5000000), 0);
    assert_true(harness_saw_line(s, "cell: disabled"));
    harness_signal(p, SIGTERM);
    assert_int_equal(harness_wait_exit(p, 3000000), 0);
    lcm_destroy(L);
}

#define TESTS(X)          \
    X(test_operator_gate)
DUET_TEST_MAIN(TESTS)
