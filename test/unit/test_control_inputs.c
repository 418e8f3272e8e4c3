/* control inputs: what the planner accepts from the bus. A restarted driver (seq back
 * to 0) is taken at once; one forged message with a huge seq or feedback time cannot
 * lock the real driver out; an exact repeat is dropped; an operator command resent acts
 * once and its answer in PLANNER_STATUS stays the first one. The oracle is the planner's own
 * verdict per message and the safety reason of the next tick (stale = locked out). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "common/config.h"
#include "control/control.h"
#include "control/operator.h"
#include "core/kin.h"
#include "harness/fixture.h"
#include "harness/test_main.h"

typedef struct {
    control_t *ctl;
    int64_t t_us;             /* monotonic receive time */
} fix_t;

static int setup(void **st)
{
    static fix_t f;
    duet_config_t cfg;
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    f.ctl = control_create(&cfg, err, sizeof err);
    assert_non_null(f.ctl);
    f.t_us = 1000000;
    *st = &f;
    return 0;
}

static int teardown(void **st)
{
    control_destroy(((fix_t *)*st)->ctl);
    return 0;
}

static control_reject_t feed(fix_t *f, int arm, int64_t seq, int64_t feedback_utime)
{
    duet_arm_state_t s;
    harness_arm_state(&s, arm, feedback_utime, seq, harness_q_home);
    return control_feed_arm_state(f->ctl, arm, &s, f->t_us);
}

/* Both arms report for `ms` at 50 Hz from seq0 / time0 (us); then one tick. Returns
 * the left arm's safety reason on that tick. */
static const char *run(fix_t *f, int64_t seq0, int64_t time0, int ms, int *n_ok)
{
    *n_ok = 0;
    for (int k = 0; k < ms / 20; k++) {
        f->t_us += 20000;
        for (int a = 0; a < 2; a++)
            *n_ok += feed(f, a, seq0 + k, time0 + (int64_t)k * 20000) == CONTROL_OK;
    }
    static control_out_t out;
    control_step(f->ctl, f->t_us, f->t_us, &out);
    return out.status.arms[0].safety_reason;
}

static void test_driver_restart_taken_at_once(void **st)
{
    fix_t *f = *st;
    int ok;
    run(f, 0, 5000000, 2000, &ok);                  /* 100 states per arm */
    assert_int_equal(ok, 200);
    /* The driver restarts: its seq counts from 0 again, its feedback clock goes on. */
    f->t_us += 1000000;                             /* past state_max_age: stale now */
    const char *why = run(f, 0, 8000000, 100, &ok);
    assert_int_equal(ok, 10);
    assert_string_not_equal(why, "stale arm state");
    assert_int_equal(control_stats(f->ctl)->sender_restarts[0], 1);
    assert_int_equal(control_stats(f->ctl)->sender_restarts[1], 1);
}

static void test_forged_huge_seq_cannot_lock_out(void **st)
{
    fix_t *f = *st;
    int ok;
    run(f, 0, 5000000, 400, &ok);
    f->t_us += 20000;
    assert_int_equal(feed(f, 0, INT64_C(1) << 62, 5400000), CONTROL_OK);
    assert_int_equal(feed(f, 0, 21, INT64_C(1) << 62), CONTROL_OK);  /* and a huge time */
    f->t_us += 1000000;
    const char *why = run(f, 22, 5440000, 200, &ok);
    assert_int_equal(ok, 20);
    assert_string_not_equal(why, "stale arm state");
}

static void test_exact_repeat_dropped(void **st)
{
    fix_t *f = *st;
    int ok;
    run(f, 0, 5000000, 100, &ok);
    int64_t before = control_stats(f->ctl)->rx_state[0];
    f->t_us += 20000;
    assert_int_equal(feed(f, 0, 4, 5080000), CONTROL_REJ_DUPLICATE);
    assert_int_equal(feed(f, 0, 5, 5100000), CONTROL_OK);
    assert_int_equal(control_stats(f->ctl)->rx_state[0], before + 1);
    assert_int_equal(control_stats(f->ctl)->rejected[CONTROL_REJ_DUPLICATE], 1);
    assert_int_equal(control_stats(f->ctl)->sender_restarts[0], 0);
}

static duet_detection_t det_at(double x, double y, int cls, double size)
{
    return harness_detection(cls, x, y, 0.005, size);
}

/* A phantom nut 7 cm from the left base (it drove the arm into its joint limits), a
 * part wider than the gripper opens, one outside the pick region: rejected and counted;
 * the real part beside them is tracked. */
static void test_implausible_detections_rejected(void **st)
{
    fix_t *f = *st;
    duet_detection_t d[4] = { det_at(0.07, 0.0, DUET_DETECTION_T_CLASS_NUT, 0.016),
                              det_at(0.40, 0.10, DUET_DETECTION_T_CLASS_BOLT, 0.20),
                              det_at(0.40, 0.70, DUET_DETECTION_T_CLASS_NUT, 0.016),
                              det_at(0.30, 0.12, DUET_DETECTION_T_CLASS_NUT, 0.016) };
    duet_detection_list_t dl = harness_detection_list(d, 4, 0, 0, 0);
    static control_out_t out;
    for (int k = 0; k < 6; k++) {
        f->t_us += 50000;
        assert_int_equal(control_feed_detections(f->ctl, &dl, f->t_us), CONTROL_OK);
        control_step(f->ctl, f->t_us, f->t_us, &out);
    }
    assert_int_equal(control_stats(f->ctl)->implausible_detections, 18);
    assert_int_equal(control_stats(f->ctl)->rejected_detections, 18);
    assert_int_equal(out.status.objects_known, 1);
}

/* Every field the planner uses is checked on its own: NaN in any joint angle, speed,
 * twist or the gripper is NONFINITE; a joint speed over 10 rad/s, an angle outside
 * (-pi, pi], a twist over 5, a gripper far outside 0..1, a link code out of range are
 * ABSURD (control.c); just inside each bound is accepted. */
static void test_each_field_checked(void **st)
{
    fix_t *f = *st;
    int64_t seq = 100;
    for (int field = 0; field < 12; field++) {
        for (int bad = 0; bad < 2; bad++) {
            duet_arm_state_t s;
            harness_arm_state(&s, 0, 7000000 + seq * 20000, seq, harness_q_home);
            seq++;
            control_reject_t want = bad ? CONTROL_REJ_ABSURD : CONTROL_OK;
            switch (field) {
            case 0: s.qd[field % 6] = bad ? 10.5 : 9.5; break;
            case 1: s.qd[5] = bad ? -10.5 : -9.5; break;
            case 2: s.q[1] = bad ? 3.2 : 3.14; break;
            case 3: s.gripper = bad ? 1.3 : 1.1; break;
            case 4: s.gripper = bad ? -0.3 : -0.1; break;
            case 5: s.has_twist = 1; s.tool_twist[2] = bad ? 5.5 : 4.5; break;
            case 6: s.link = bad ? 3 : 2; break;
            case 7: s.q[4] = bad ? NAN : 0.0; want = bad ? CONTROL_REJ_NONFINITE : CONTROL_OK; break;
            case 8: s.qd[2] = bad ? NAN : 0.0; want = bad ? CONTROL_REJ_NONFINITE : CONTROL_OK; break;
            case 9: s.gripper = bad ? NAN : 0.5; want = bad ? CONTROL_REJ_NONFINITE : CONTROL_OK; break;
            case 10: s.has_twist = 1; s.tool_twist[4] = bad ? INFINITY : 0.1;
                     want = bad ? CONTROL_REJ_NONFINITE : CONTROL_OK; break;
            default: s.arm = bad ? 1 : 0; want = bad ? CONTROL_REJ_WRONG_ARM : CONTROL_OK; break;
            }
            f->t_us += 20000;
            assert_int_equal(control_feed_arm_state(f->ctl, 0, &s, f->t_us), want);
        }
    }
}

/* One arm's state goes stale (its driver stopped) while the other's stays fresh: d_min
 * is unknown, so BOTH arms stop with "stale arm state" (the older of the two ages
 * counts, safety.h). */
static void test_one_stale_arm_stops_both(void **st)
{
    fix_t *f = *st;
    int ok;
    run(f, 0, 5000000, 200, &ok);
    static control_out_t out;
    control_step(f->ctl, f->t_us, f->t_us, &out);
    assert_string_equal(out.status.arms[0].safety_reason, "");
    for (int k = 1; k <= 10; k++) {                 /* 200 ms: only the left arm reports */
        f->t_us += 20000;
        assert_int_equal(feed(f, 0, 100 + k, 5200000 + (int64_t)k * 20000), CONTROL_OK);
    }
    control_step(f->ctl, f->t_us, f->t_us, &out);
    for (int a = 0; a < 2; a++) {
        assert_int_equal(out.status.arms[a].safety, 2);
        assert_string_equal(out.status.arms[a].safety_reason, "stale arm state");
        for (int j = 0; j < 3; j++)
            assert_true(out.twist[a].linear[j] == 0.0 && out.twist[a].angular[j] == 0.0);
    }
}

/* An arm whose driver says it is not connected, not fresh, or faulted gets a zero twist
 * with "arm not ready"; the other arm is not held by it for that reason. */
static void test_arm_not_ready(void **st)
{
    fix_t *f = *st;
    int ok;
    run(f, 0, 5000000, 200, &ok);
    static control_out_t out;
    for (int kind = 0; kind < 3; kind++) {
        duet_arm_state_t s;
        for (int k = 0; k < 3; k++) {
            f->t_us += 20000;
            memset(&s, 0, sizeof s);
            s.utime = s.feedback_utime = 6000000 + kind * 100000 + k * 20000;
            s.seq = 1000 + kind * 10 + k;
            s.arm = 1;
            s.link = kind == 0 ? DUET_ARM_STATE_T_LINK_CONNECTING : DUET_ARM_STATE_T_LINK_CONNECTED;
            s.fresh = kind != 1;
            s.faulted = kind == 2;
            memcpy(s.q, harness_q_home, sizeof s.q);
            s.fault_text = (char *)"";
            assert_int_equal(control_feed_arm_state(f->ctl, 1, &s, f->t_us), CONTROL_OK);
            assert_int_equal(feed(f, 0, 1000 + kind * 10 + k, s.feedback_utime), CONTROL_OK);
        }
        control_step(f->ctl, f->t_us, f->t_us, &out);
        assert_int_equal(out.status.arms[1].safety, 2);
        assert_string_equal(out.status.arms[1].safety_reason, "arm not ready");
        for (int j = 0; j < 3; j++)
            assert_true(out.twist[1].linear[j] == 0.0 && out.twist[1].angular[j] == 0.0);
        assert_string_not_equal(out.status.arms[0].safety_reason, "arm not ready");
    }
}

/* duet-ctl resends a command every 100 ms until PLANNER_STATUS answers it (src/ctl): on
 * a loaded bus the answer comes after a resend. The resend acts never (the gate counts
 * a repeat) and the status goes on saying "taken" for that (sender, seq); a new command
 * gets its own answer, and a resend of a refused one keeps its refusal. */
static void test_operator_resend_keeps_answer(void **st)
{
    fix_t *f = *st;
    duet_operator_cmd_t m;
    memset(&m, 0, sizeof m);
    m.sender = (char *)"duet-ctl@cell:42";
    m.seq = 7;
    m.command = DUET_OPERATOR_CMD_T_PAUSE;
    const op_gate_t *g = control_operator(f->ctl);
    assert_int_equal(g->mode, OP_ENABLED);   /* the simulated cell enables itself */
    control_out_t out;
    assert_int_equal(control_feed_operator(f->ctl, &m, 0.01), OP_TAKEN);
    for (int k = 0; k < 3; k++) {
        assert_int_equal(control_feed_operator(f->ctl, &m, 0.01), OP_REJ_REPEAT);
        control_step(f->ctl, f->t_us, f->t_us, &out);
        assert_int_equal(out.status.operator_seq, 7);
        assert_string_equal(out.status.operator_sender, m.sender);
        assert_int_equal(out.status.operator_verdict, DUET_PLANNER_STATUS_T_VERDICT_TAKEN);
    }
    assert_int_equal(g->mode, OP_PAUSED);
    assert_int_equal(g->accepted, 1);
    assert_int_equal(g->rejected[OP_REJ_REPEAT], 3);
    /* Another sender's command with the same seq is answered for itself. */
    m.sender = (char *)"duet-ctl@cell:43";
    m.command = DUET_OPERATOR_CMD_T_HOME + 100;   /* no such command */
    assert_int_equal(control_feed_operator(f->ctl, &m, 0.01), OP_REJ_INVALID);
    control_step(f->ctl, f->t_us, f->t_us, &out);
    assert_int_equal(out.status.operator_verdict, DUET_PLANNER_STATUS_T_VERDICT_INVALID);
    /* Home from pause is taken; resume while homing is not now, and its resend stays
     * "not now", not "repeat". */
    m.seq = 8;
    m.command = DUET_OPERATOR_CMD_T_HOME;
    assert_int_equal(control_feed_operator(f->ctl, &m, 0.01), OP_TAKEN);
    m.seq = 9;
    m.command = DUET_OPERATOR_CMD_T_RESUME;   /* homing: resume is not now */
    assert_int_equal(control_feed_operator(f->ctl, &m, 0.01), OP_REJ_NOT_NOW);
    assert_int_equal(control_feed_operator(f->ctl, &m, 0.01), OP_REJ_REPEAT);
    control_step(f->ctl, f->t_us, f->t_us, &out);
    assert_int_equal(out.status.operator_seq, 9);
    assert_int_equal(out.status.operator_verdict, DUET_PLANNER_STATUS_T_VERDICT_NOT_NOW);
    assert_int_equal(g->mode, OP_HOMING);
}

#define TESTS(X)                            \
    X(test_driver_restart_taken_at_once)    \
    X(test_forged_huge_seq_cannot_lock_out) \
    X(test_exact_repeat_dropped)            \
    X(test_implausible_detections_rejected) \
    X(test_each_field_checked)              \
    X(test_one_stale_arm_stops_both)        \
    X(test_arm_not_ready)                   \
    X(test_operator_resend_keeps_answer)
DUET_TEST_MAIN_FIXTURES(TESTS, NULL, NULL, setup, teardown)
