/* drv_core, the driver's decisions without sockets or a bus: the deadman (zero twist
 * and Stop once the configured time passes without a fresh twist, counted from the
 * twist's own stamp; old and future-stamped twists refused), the twist slot, the fault
 * latch following feedback, Home ending only on its own action's notification,
 * ARM_STATE keeping its rate when RefreshFeedback fails, the heartbeat's view of link
 * health, and the config schema's bound on kortex.deadman_s. Time is simulated. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/config.h"
#include "driver/drv_core.h"
#include "harness/harness.h"
#include "kortex/kortex_client.h"
#include "harness/test_main.h"

#define WALL0 1.7e9 /* s: the wall clock at t = 0 */

static drv_params_t params(void)
{
    drv_params_t p;
    memset(&p, 0, sizeof p);
    p.arm = 0;
    p.deadman_s = 0.1;
    p.max_clock_skew_s = DRV_MAX_CLOCK_SKEW_S;
    p.feedback_hz = 50.0;
    p.feedback_max_age_s = 0.1;
    p.max_linear = 0.3;
    p.max_angular = 0.85;
    p.home_timeout_s = 60.0;
    strcpy(p.where, "127.0.0.1:10000");
    return p;
}

static drv_t *make(void)
{
    drv_params_t p = params();
    char err[128];
    drv_t *d = drv_create(&p, err, sizeof err);
    assert_non_null(d);
    return d;
}

/* A core whose link is up (SetServoingMode and the first state already taken). */
static drv_t *make_up(void)
{
    drv_out_t o;
    drv_t *d = make();
    drv_feed_link(d, 0.0, KORTEX_LINK_CONNECTED, 1, 0, &o);
    assert_int_equal(o.n_cmd, 1);
    assert_int_equal(o.cmd[0].kind, DRV_CMD_SERVOING);
    return d;
}

static int n_kind(const drv_out_t *o, drv_cmd_kind_t k)
{
    int i, n = 0;
    for (i = 0; i < o->n_cmd; i++) n += o->cmd[i].kind == k;
    return n;
}

static const drv_cmd_t *first(const drv_out_t *o, drv_cmd_kind_t k)
{
    int i;
    for (i = 0; i < o->n_cmd; i++)
        if (o->cmd[i].kind == k) return &o->cmd[i];
    return NULL;
}

static int logged(const drv_out_t *o, const char *text)
{
    int i;
    for (i = 0; i < o->n_log; i++)
        if (strstr(o->log[i].text, text)) return 1;
    return 0;
}

static duet_twist_cmd_t twist_at(double stamp_wall, double vx)
{
    duet_twist_cmd_t m;
    memset(&m, 0, sizeof m);
    m.utime = (int64_t)llround(stamp_wall * 1e6);
    m.arm = 0;
    m.linear[0] = vx;
    return m;
}

static kortex_feedback_t feedback(uint32_t active_state, uint32_t fault_bank_a)
{
    kortex_feedback_t fb;
    int i;
    memset(&fb, 0, sizeof fb);
    fb.base.active_state = active_state;
    fb.base.fault_bank_a = fault_bank_a;
    fb.base.tool_pose[0] = 0.3f;
    fb.n_actuators = 6;
    for (i = 0; i < 6; i++) fb.actuator[i].position = 10.0f * (float)i;
    return fb;
}

/* Answers the RefreshFeedback the out asked for with fb (or an INTERNAL error). */
static void answer_feedback(drv_t *d, double t, const drv_out_t *asked, int ok, drv_out_t *o)
{
    kortex_error_t e;
    kortex_feedback_t fb = feedback(KORTEX_ARMSTATE_SERVOING_READY, 0);
    assert_int_equal(n_kind(asked, DRV_CMD_FEEDBACK), 1);
    if (ok) {
        assert_int_equal(drv_feed_feedback(d, t, &fb, o), DRV_OK);
        return;
    }
    memset(&e, 0, sizeof e);
    e.code = KORTEX_ERR_INTERNAL;
    e.sub_code = KORTEX_SUB_METHOD_FAILED;
    strcpy(e.text, "feedback unavailable");
    drv_feed_done(d, t, DRV_CMD_FEEDBACK, KORTEX_E_REMOTE, &e, o);
}

static void test_create_checks(void **state)
{
    drv_params_t p = params();
    char err[128];
    (void)state;
    p.deadman_s = 0;
    assert_null(drv_create(&p, err, sizeof err));
    assert_non_null(strstr(err, "deadman_s"));
    p = params();
    p.max_linear = NAN;
    assert_null(drv_create(&p, err, sizeof err));
    p = params();
    p.arm = 2;
    assert_null(drv_create(&p, err, sizeof err));
    drv_destroy(NULL);
}

/* Zero twist and Stop once deadman_s passes with no fresh twist; once; not earlier. */
static void test_deadman(void **state)
{
    drv_t *d = make_up();
    drv_out_t o;
    duet_twist_cmd_t m = twist_at(WALL0 + 0.0, 0.05);
    const drv_cmd_t *c;
    double t;
    (void)state;
    assert_int_equal(drv_feed_twist(d, 0.0, WALL0, &m, &o), DRV_OK);
    c = first(&o, DRV_CMD_TWIST);
    assert_non_null(c);
    assert_int_equal(c->twist.reference_frame, KORTEX_REF_FRAME_BASE);
    assert_true(fabs(c->twist.linear[0] - 0.05f) < 1e-7);
    drv_feed_done(d, 0.001, DRV_CMD_TWIST, 0, NULL, &o);
    assert_true(drv_twist_active(d));
    /* A fresh twist at 0.05 s moves the deadline to 0.15 s. */
    m = twist_at(WALL0 + 0.05, 0.05);
    assert_int_equal(drv_feed_twist(d, 0.05, WALL0 + 0.05, &m, &o), DRV_OK);
    drv_feed_done(d, 0.051, DRV_CMD_TWIST, 0, NULL, &o);
    for (t = 0.06; t < 0.1495; t += 0.01) {
        drv_step(d, t, &o);
        assert_int_equal(n_kind(&o, DRV_CMD_STOP), 0);
    }
    assert_true(drv_next_due_s(d, 0.14) <= 0.01 + 1e-9);
    drv_step(d, 0.1501, &o); /* 0.15 s, rounding aside */
    assert_int_equal(n_kind(&o, DRV_CMD_STOP), 1);
    c = first(&o, DRV_CMD_TWIST);
    assert_non_null(c); /* the zero twist goes first */
    assert_true(c->twist.linear[0] == 0.0f && c->twist.angular[2] == 0.0f);
    assert_true(c < first(&o, DRV_CMD_STOP));
    assert_true(logged(&o, "deadman"));
    assert_false(drv_twist_active(d));
    assert_int_equal(drv_stats(d)->deadman_stops, 1);
    for (t = 0.16; t < 0.5; t += 0.01) {
        drv_step(d, t, &o);
        assert_int_equal(n_kind(&o, DRV_CMD_STOP), 0);
    }
    drv_destroy(d);
}

/* The twist's own stamp: one that waited 60 ms in a queue has 40 ms left; one older
 * than the deadman moves nothing; one stamped ahead by more than the skew is refused. */
static void test_twist_age(void **state)
{
    drv_t *d = make_up();
    drv_out_t o;
    duet_twist_cmd_t m;
    (void)state;
    m = twist_at(WALL0 + 0.94, 0.05);
    assert_int_equal(drv_feed_twist(d, 1.0, WALL0 + 1.0, &m, &o), DRV_OK);
    drv_feed_done(d, 1.001, DRV_CMD_TWIST, 0, NULL, &o);
    drv_step(d, 1.035, &o);
    assert_int_equal(n_kind(&o, DRV_CMD_STOP), 0);
    drv_step(d, 1.041, &o);
    assert_int_equal(n_kind(&o, DRV_CMD_STOP), 1);

    m = twist_at(WALL0 + 2.0 - 0.101, 0.05);
    assert_int_equal(drv_feed_twist(d, 2.0, WALL0 + 2.0, &m, &o), DRV_REJ_STALE);
    assert_int_equal(o.n_cmd, 0);
    assert_false(drv_twist_active(d));
    m = twist_at(WALL0 + 2.0 + 0.05, 0.05);
    assert_int_equal(drv_feed_twist(d, 2.0, WALL0 + 2.0, &m, &o), DRV_REJ_FUTURE);
    assert_int_equal(o.n_cmd, 0);
    m = twist_at(WALL0 + 2.0 + 0.01, 0.05); /* within the skew */
    assert_int_equal(drv_feed_twist(d, 2.0, WALL0 + 2.0, &m, &o), DRV_OK);
    assert_int_equal(n_kind(&o, DRV_CMD_TWIST), 1);
    m = twist_at(WALL0 + 2.0, NAN);
    assert_int_equal(drv_feed_twist(d, 2.0, WALL0 + 2.0, &m, &o), DRV_REJ_NONFINITE);
    m = twist_at(WALL0 + 2.0, 0.01);
    m.arm = 1;
    assert_int_equal(drv_feed_twist(d, 2.0, WALL0 + 2.0, &m, &o), DRV_REJ_WRONG_ARM);
    assert_int_equal(o.n_cmd, 0);
    assert_int_equal(drv_stats(d)->rejected[DRV_REJ_STALE], 1);
    assert_int_equal(drv_stats(d)->rejected[DRV_REJ_FUTURE], 1);
    drv_destroy(d);
}

/* Two twists in flight at most; the newest waits in the slot and goes when one is
 * answered; over the limits it is scaled. */
static void test_twist_slot_and_clamp(void **state)
{
    drv_t *d = make_up();
    drv_out_t o;
    duet_twist_cmd_t m;
    const drv_cmd_t *c;
    int i;
    (void)state;
    for (i = 0; i < 4; i++) {
        m = twist_at(WALL0, 0.01 * (i + 1));
        assert_int_equal(drv_feed_twist(d, 0.0, WALL0, &m, &o), DRV_OK);
        assert_int_equal(n_kind(&o, DRV_CMD_TWIST), i < DRV_MAX_TWIST_IN_FLIGHT ? 1 : 0);
    }
    drv_feed_done(d, 0.002, DRV_CMD_TWIST, 0, NULL, &o);
    c = first(&o, DRV_CMD_TWIST);
    assert_non_null(c);
    assert_true(fabs(c->twist.linear[0] - 0.04f) < 1e-7); /* latest wins */
    drv_feed_done(d, 0.003, DRV_CMD_TWIST, 0, NULL, &o);
    assert_int_equal(o.n_cmd, 0);
    m = twist_at(WALL0, 0.9);
    m.angular[2] = 3.0;
    drv_feed_twist(d, 0.004, WALL0, &m, &o);
    c = first(&o, DRV_CMD_TWIST);
    assert_non_null(c);
    assert_true(fabs(c->twist.linear[0] - 0.3f) < 1e-6);
    assert_true(fabs(c->twist.angular[2] - 0.85 * 180.0 / 3.14159265358979323846) < 1e-3);
    assert_int_equal(drv_stats(d)->twist_clamped, 1);
    drv_destroy(d);
}

/* Link down: nothing is sent, nothing is stopped (the arm's inactivity stop covers a
 * closed session); the link going down ends a twist. */
static void test_link_down(void **state)
{
    drv_t *d = make_up();
    drv_out_t o;
    duet_twist_cmd_t m = twist_at(WALL0, 0.05);
    (void)state;
    drv_feed_twist(d, 0.0, WALL0, &m, &o);
    assert_true(drv_twist_active(d));
    drv_feed_link(d, 0.01, KORTEX_LINK_DISCONNECTED, 0, 0, &o);
    assert_false(drv_twist_active(d));
    assert_true(o.publish_state); /* the change goes out at once */
    assert_int_equal(o.state.link, KORTEX_LINK_DISCONNECTED);
    assert_false(o.state.fresh);
    assert_int_equal(o.hb_state, DRV_HB_DEGRADED);
    assert_non_null(strstr(o.hb_text, "link down"));
    drv_feed_twist(d, 0.02, WALL0 + 0.02, &m, &o);
    assert_int_equal(o.n_cmd, 0);
    drv_step(d, 0.5, &o);
    assert_int_equal(n_kind(&o, DRV_CMD_STOP), 0);
    assert_int_equal(n_kind(&o, DRV_CMD_FEEDBACK), 0);
    assert_true(o.publish_state); /* ARM_STATE keeps its rate with the link down */
    drv_feed_link(d, 0.6, KORTEX_LINK_DISCONNECTED, 0, 1, &o);
    assert_int_equal(o.hb_state, DRV_HB_FAULT);
    assert_non_null(strstr(o.hb_text, "INVALID_PASSWORD"));
    /* A new session: servoing mode again. */
    drv_feed_link(d, 0.7, KORTEX_LINK_CONNECTED, 2, 0, &o);
    assert_int_equal(n_kind(&o, DRV_CMD_SERVOING), 1);
    drv_destroy(d);
}

/* ROBOT_IN_FAULT in an error frame latches; feedback that still shows the fault keeps
 * it; feedback showing the arm ready clears it. */
static void test_fault_latch_follows_feedback(void **state)
{
    drv_t *d = make_up();
    drv_out_t o, ask;
    kortex_error_t e;
    kortex_feedback_t fb;
    (void)state;
    drv_step(d, 0.0, &ask);
    answer_feedback(d, 0.001, &ask, 1, &o);
    assert_int_equal(o.hb_state, DRV_HB_OK);
    memset(&e, 0, sizeof e);
    e.code = KORTEX_ERR_DEVICE;
    e.sub_code = KORTEX_SUB_ROBOT_IN_FAULT;
    strcpy(e.text, "robot in fault");
    drv_feed_done(d, 0.002, DRV_CMD_TWIST, KORTEX_E_REMOTE, &e, &o);
    assert_true(drv_fault_latched(d));
    assert_true(logged(&o, "ROBOT_IN_FAULT"));
    assert_int_equal(o.hb_state, DRV_HB_DEGRADED);
    assert_non_null(strstr(o.hb_text, "ROBOT_IN_FAULT"));
    drv_step(d, 0.02, &ask);
    fb = feedback(KORTEX_ARMSTATE_IN_FAULT, 1);
    drv_feed_feedback(d, 0.021, &fb, &o);
    assert_true(drv_fault_latched(d));
    assert_true(o.state.faulted);
    assert_non_null(strstr(o.state.fault_text, "ROBOT_IN_FAULT"));
    drv_step(d, 0.04, &ask);
    fb = feedback(KORTEX_ARMSTATE_SERVOING_READY, 0);
    drv_feed_feedback(d, 0.041, &fb, &o);
    assert_false(drv_fault_latched(d));
    assert_false(o.state.faulted);
    assert_string_equal(o.state.fault_text, "");
    assert_int_equal(o.hb_state, DRV_HB_OK);
    assert_int_equal(drv_stats(d)->fault_clears, 1);
    /* ClearFaults answered OK clears it too (and the error text). */
    drv_feed_done(d, 0.05, DRV_CMD_GRIPPER, KORTEX_E_REMOTE, &e, &o);
    assert_true(drv_fault_latched(d));
    drv_feed_done(d, 0.06, DRV_CMD_CLEAR_FAULTS, 0, NULL, &o);
    assert_false(drv_fault_latched(d));
    assert_true(logged(&o, "faults cleared"));
    drv_destroy(d);
}

static duet_arm_action_t action(int8_t what)
{
    duet_arm_action_t a;
    memset(&a, 0, sizeof a);
    a.arm = 0;
    a.action = what;
    return a;
}

static kortex_action_list_t home_list(void)
{
    kortex_action_list_t l;
    memset(&l, 0, sizeof l);
    l.n = 2;
    strcpy(l.action[0].name, "Retract");
    l.action[0].handle.identifier = 1;
    l.action[0].handle.action_type = KORTEX_ACTION_REACH_JOINT_ANGLES;
    strcpy(l.action[1].name, "Home");
    l.action[1].handle.identifier = 2;
    l.action[1].handle.action_type = KORTEX_ACTION_REACH_JOINT_ANGLES;
    return l;
}

static kortex_action_notification_t notif(uint32_t event, uint32_t id)
{
    kortex_action_notification_t n;
    memset(&n, 0, sizeof n);
    n.action_event = event;
    n.handle.identifier = id;
    n.handle.action_type = KORTEX_ACTION_REACH_JOINT_ANGLES;
    return n;
}

/* Home: ActionTopic + ReadAllActions, then ExecuteActionFromReference of "Home"; only
 * that action's END/ABORT ends it (another action's end does not). */
static void test_home_own_notification(void **state)
{
    drv_t *d = make_up();
    drv_out_t o;
    duet_arm_action_t a = action(DUET_ARM_ACTION_T_HOME);
    kortex_action_list_t l = home_list();
    kortex_action_notification_t n;
    const drv_cmd_t *c;
    duet_twist_cmd_t m = twist_at(WALL0, 0.05);
    (void)state;
    drv_feed_twist(d, 0.0, WALL0, &m, &o);
    assert_int_equal(drv_feed_action(d, 0.01, &a, &o), DRV_OK);
    assert_false(drv_twist_active(d)); /* a twist would override the action */
    assert_int_equal(n_kind(&o, DRV_CMD_ACTION_TOPIC), 1);
    assert_int_equal(n_kind(&o, DRV_CMD_READ_ACTIONS), 1);
    assert_true(drv_homing(d));
    drv_feed_topic(d, 0.011, 7, &o);
    drv_feed_actions(d, 0.012, &l, &o);
    c = first(&o, DRV_CMD_EXECUTE);
    assert_non_null(c);
    assert_int_equal(c->handle.identifier, 2);
    drv_feed_done(d, 0.013, DRV_CMD_EXECUTE, 0, NULL, &o);
    /* A second Home while this one runs: nothing new is sent. */
    drv_feed_action(d, 0.02, &a, &o);
    assert_int_equal(o.n_cmd, 0);
    assert_true(logged(&o, "already under way"));
    /* Another action's end, an event that is no end, then ours. */
    n = notif(KORTEX_ACTION_END, 1);
    drv_feed_notification(d, 0.5, 7, &n, &o);
    assert_true(drv_homing(d));
    n = notif(0, 2);
    drv_feed_notification(d, 0.6, 7, &n, &o);
    assert_true(drv_homing(d));
    n = notif(KORTEX_ACTION_END, 2);
    drv_feed_notification(d, 1.0, 7, &n, &o);
    assert_false(drv_homing(d));
    assert_true(logged(&o, "home: done"));
    assert_int_equal(drv_stats(d)->notifications_ignored, 2);
    assert_int_equal(drv_stats(d)->homes_done, 1);
    /* The next Home in the same session does not subscribe again. */
    drv_feed_action(d, 2.0, &a, &o);
    assert_int_equal(n_kind(&o, DRV_CMD_ACTION_TOPIC), 0);
    assert_int_equal(n_kind(&o, DRV_CMD_READ_ACTIONS), 1);
    drv_feed_actions(d, 2.01, &l, &o);
    n = notif(KORTEX_ACTION_ABORT, 2);
    drv_feed_notification(d, 2.5, 7, &n, &o);
    assert_false(drv_homing(d));
    assert_true(logged(&o, "home: aborted"));
    drv_destroy(d);
}

/* A refused Execute, a list without "Home", a lost link and a Home that never hears
 * of its end each leave Home free for a later try. */
static void test_home_failures(void **state)
{
    drv_t *d = make_up();
    drv_out_t o;
    duet_arm_action_t a = action(DUET_ARM_ACTION_T_HOME);
    kortex_action_list_t l = home_list();
    kortex_error_t e;
    (void)state;
    memset(&e, 0, sizeof e);
    e.code = KORTEX_ERR_DEVICE;
    e.sub_code = KORTEX_SUB_ROBOT_IN_FAULT;
    drv_feed_action(d, 0.0, &a, &o);
    drv_feed_actions(d, 0.01, &l, &o);
    drv_feed_done(d, 0.02, DRV_CMD_EXECUTE, KORTEX_E_REMOTE, &e, &o);
    assert_false(drv_homing(d));
    assert_true(logged(&o, "home: not started"));

    drv_feed_action(d, 1.0, &a, &o);
    l.n = 1; /* only "Retract" */
    drv_feed_actions(d, 1.01, &l, &o);
    assert_int_equal(o.n_cmd, 0);
    assert_false(drv_homing(d));

    l = home_list();
    drv_feed_action(d, 2.0, &a, &o);
    drv_feed_actions(d, 2.01, &l, &o);
    assert_true(drv_homing(d));
    drv_step(d, 2.0 + 59.0, &o);
    assert_true(drv_homing(d));
    drv_step(d, 2.0 + 60.5, &o);
    assert_false(drv_homing(d));
    assert_true(logged(&o, "no notification"));

    drv_feed_action(d, 70.0, &a, &o);
    assert_true(drv_homing(d));
    drv_feed_link(d, 70.1, KORTEX_LINK_DISCONNECTED, 0, 0, &o);
    assert_false(drv_homing(d));
    drv_feed_action(d, 70.2, &a, &o);
    assert_false(drv_homing(d)); /* no link: not started */
    assert_int_equal(o.n_cmd, 0);
    drv_destroy(d);
}

/* ARM_STATE at feedback_hz whatever RefreshFeedback does: answered (fresh), failing
 * (stale after feedback_max_age_s, heartbeat degraded, the reason named), unanswered
 * (the tick publishes and sends no second request). */
static void test_state_rate_when_feedback_fails(void **state)
{
    drv_t *d = make_up();
    drv_out_t o, ask;
    int k, published = 0, fresh = 0, asked = 0;
    double t = 0, t_stale = -1;
    (void)state;
    for (k = 0; k < 50; k++, t += 0.02) { /* 1 s, all answered */
        drv_step(d, t, &ask);
        if (n_kind(&ask, DRV_CMD_FEEDBACK)) {
            answer_feedback(d, t + 0.002, &ask, 1, &o);
            published += o.publish_state;
            fresh += o.publish_state && o.state.fresh;
        }
        published += ask.publish_state;
    }
    assert_int_equal(published, 50);
    assert_int_equal(fresh, 50);
    assert_int_equal(o.hb_state, DRV_HB_OK);
    published = 0;
    for (k = 0; k < 50; k++, t += 0.02) { /* 1 s, every refresh refused */
        drv_step(d, t, &ask);
        published += ask.publish_state;
        if (n_kind(&ask, DRV_CMD_FEEDBACK)) {
            answer_feedback(d, t + 0.002, &ask, 0, &o);
            assert_true(o.publish_state);
            published++;
            if (t_stale < 0 && !o.state.fresh) t_stale = t;
        }
    }
    assert_int_equal(published, 50);
    assert_true(t_stale > 0 && t_stale - 1.0 <= 0.1 + 0.021);
    assert_false(o.state.fresh);
    assert_int_equal(o.hb_state, DRV_HB_DEGRADED);
    assert_non_null(strstr(o.hb_text, "RefreshFeedback refused"));
    /* Unanswered: one request in flight; after one period of waiting for it, the
     * ticks publish by themselves. */
    published = 0;
    for (k = 0; k < 25; k++, t += 0.02) {
        drv_step(d, t, &ask);
        published += ask.publish_state;
        asked += n_kind(&ask, DRV_CMD_FEEDBACK);
    }
    assert_int_equal(asked, 1);
    assert_true(published >= 22 && published <= 24);
    /* A late answer (5 ms after the next tick) gives one state for that period, not
     * two: the tick waits for it. */
    drv_feed_done(d, t, DRV_CMD_FEEDBACK, KORTEX_E_TIMEOUT, NULL, &o);
    drv_step(d, t + 0.02, &ask);
    assert_int_equal(n_kind(&ask, DRV_CMD_FEEDBACK), 1);
    drv_step(d, t + 0.04, &o);
    assert_false(o.publish_state);
    assert_int_equal(n_kind(&o, DRV_CMD_FEEDBACK), 0);
    answer_feedback(d, t + 0.045, &ask, 1, &o);
    assert_true(o.publish_state);
    drv_step(d, t + 0.06, &ask);
    assert_int_equal(n_kind(&ask, DRV_CMD_FEEDBACK), 1);
    t += 0.06;
    drv_feed_done(d, t, DRV_CMD_FEEDBACK, KORTEX_E_TIMEOUT, NULL, &o);
    assert_true(o.publish_state);
    drv_step(d, t + 0.02, &ask);
    assert_int_equal(n_kind(&ask, DRV_CMD_FEEDBACK), 1);
    /* NaN in feedback is not a measurement. */
    {
        kortex_feedback_t fb = feedback(KORTEX_ARMSTATE_SERVOING_READY, 0);
        fb.actuator[2].position = NAN;
        assert_int_equal(drv_feed_feedback(d, t + 0.021, &fb, &o), DRV_REJ_NONFINITE);
        assert_true(o.publish_state);
        assert_true(isfinite(o.state.q[2]) && fabs(o.state.q[2] - 20.0 * 3.14159265358979 / 180.0) < 1e-6);
        assert_int_equal(drv_stats(d)->feedback_rejected, 1);
        assert_true(o.feedback_age_s > 0.03); /* the last good one, aged */
    }
    drv_destroy(d);
}

/* Feedback that ages out between ticks is reported stale at once, once. */
static void test_stale_told_promptly(void **state)
{
    drv_t *d = make_up();
    drv_out_t o, ask;
    (void)state;
    drv_step(d, 0.0, &ask);
    answer_feedback(d, 0.001, &ask, 1, &o);
    assert_true(o.state.fresh);
    drv_step(d, 0.02, &ask); /* asked again; no answer comes */
    drv_step(d, 0.04, &o);   /* late answer: waited for */
    assert_false(o.publish_state);
    drv_step(d, 0.06, &o);
    assert_true(o.publish_state && o.state.fresh);
    drv_step(d, 0.08, &o);
    assert_true(o.publish_state && o.state.fresh);
    assert_true(drv_next_due_s(d, 0.095) <= 0.0061 + 1e-9);
    drv_step(d, 0.1012, &o);
    assert_true(o.publish_state);
    assert_false(o.state.fresh);
    assert_int_equal(o.hb_state, DRV_HB_DEGRADED);
    drv_step(d, 0.1015, &o);
    assert_false(o.publish_state);
    drv_destroy(d);
}

/* Feedback is aged from its request: an answer read 0.5 s after it was asked for
 * (the driver was frozen) is stale, not fresh. */
static void test_feedback_aged_from_request(void **state)
{
    drv_t *d = make_up();
    drv_out_t o, ask;
    (void)state;
    drv_step(d, 0.0, &ask);
    answer_feedback(d, 0.5, &ask, 1, &o);
    assert_true(o.publish_state);
    assert_false(o.state.fresh);
    assert_true(fabs(o.feedback_age_s - 0.5) < 1e-9);
    assert_int_equal(o.hb_state, DRV_HB_DEGRADED);
    drv_step(d, 0.52, &ask);
    answer_feedback(d, 0.521, &ask, 1, &o);
    assert_true(o.state.fresh);
    assert_true(fabs(o.feedback_age_s - 0.001) < 1e-9);
    drv_destroy(d);
}

static void test_stop_and_estop(void **state)
{
    drv_t *d = make_up();
    drv_out_t o;
    duet_arm_action_t a = action(DUET_ARM_ACTION_T_STOP);
    duet_twist_cmd_t m = twist_at(WALL0, 0.05);
    (void)state;
    drv_feed_twist(d, 0.0, WALL0, &m, &o);
    drv_feed_action(d, 0.01, &a, &o);
    assert_int_equal(n_kind(&o, DRV_CMD_STOP), 1);
    assert_int_equal(n_kind(&o, DRV_CMD_TWIST), 1);
    assert_false(drv_twist_active(d));
    drv_feed_twist(d, 0.02, WALL0 + 0.02, &m, &o);
    a = action(DUET_ARM_ACTION_T_ESTOP);
    drv_feed_action(d, 0.03, &a, &o);
    assert_int_equal(n_kind(&o, DRV_CMD_ESTOP), 1);
    assert_false(drv_twist_active(d));
    a = action(DUET_ARM_ACTION_T_CLEAR_FAULTS);
    drv_feed_action(d, 0.04, &a, &o);
    assert_int_equal(n_kind(&o, DRV_CMD_CLEAR_FAULTS), 1);
    a = action(99);
    assert_int_equal(drv_feed_action(d, 0.05, &a, &o), DRV_REJ_UNKNOWN);
    /* Shutting down with a twist executing stops it. */
    drv_feed_twist(d, 0.06, WALL0 + 0.06, &m, &o);
    drv_shutdown(d, 0.07, &o);
    assert_int_equal(n_kind(&o, DRV_CMD_STOP), 1);
    drv_destroy(d);
}

/* The schema bounds kortex.deadman_s at 0.2 s (safety-critical) and the arm's
 * inactivity stop at 0.2 s too; the KeepAlive must come well inside it. */
static const char *conf_with(const char *from, const char *to)
{
    static char path[600];
    char line[1024], common[600];
    const char *dir = harness_tmpdir();
    FILE *in = fopen("config/common.conf", "r"), *out;
    int hit = 0;
    assert_non_null(in);
    snprintf(common, sizeof common, "%s/common.conf", dir);
    out = fopen(common, "w");
    assert_non_null(out);
    while (fgets(line, sizeof line, in)) {
        char *p = strstr(line, from);
        if (p) {
            fprintf(out, "%.*s%s%s", (int)(p - line), line, to, p + strlen(from));
            hit = 1;
        } else {
            fputs(line, out);
        }
    }
    fclose(in);
    fclose(out);
    assert_true(hit);
    snprintf(path, sizeof path, "%s/drv.conf", dir);
    assert_int_equal(harness_write_file(path,
                                        "@include \"common.conf\"\n"
                                        "bus = { key_file = \"/nonexistent\"; };\n"
                                        "arms = { credentials_file = \"/nonexistent\";\n"
                                        "  left = { host = \"127.0.0.1\"; port = 1; };\n"
                                        "  right = { host = \"127.0.0.1\"; port = 2; }; };\n",
                                        0644),
                     0);
    return path;
}

static void test_config_bounds(void **state)
{
    static duet_config_t cfg;
    drv_params_t p;
    char err[512];
    (void)state;
    assert_int_equal(config_load(conf_with("deadman_s = 0.1;", "deadman_s = 0.2;"), &cfg, err, sizeof err), 0);
    drv_params_from_config(&cfg, 1, &p);
    assert_true(p.deadman_s == 0.2 && p.arm == 1);
    assert_string_equal(p.where, "127.0.0.1:2");
    assert_int_equal(config_load(conf_with("deadman_s = 0.1;", "deadman_s = 0.25;"), &cfg, err, sizeof err), -1);
    assert_non_null(strstr(err, "kortex.deadman_s: 0.25 is out of range"));
    assert_non_null(strstr(err, "0.2"));
    assert_int_equal(config_load(conf_with("inactivity_timeout_s = 0.1;", "inactivity_timeout_s = 0.5;"), &cfg, err,
                                 sizeof err), -1);
    assert_non_null(strstr(err, "kortex.inactivity_timeout_s"));
    assert_int_equal(config_load(conf_with("keepalive_s = 0.05;", "keepalive_s = 0.1;"), &cfg, err, sizeof err), -1);
    assert_non_null(strstr(err, "kortex.keepalive_s"));
}

#define TESTS(X)                           \
    X(test_create_checks)                  \
    X(test_deadman)                        \
    X(test_twist_age)                      \
    X(test_twist_slot_and_clamp)           \
    X(test_link_down)                      \
    X(test_fault_latch_follows_feedback)   \
    X(test_home_own_notification)          \
    X(test_home_failures)                  \
    X(test_state_rate_when_feedback_fails) \
    X(test_stale_told_promptly)            \
    X(test_feedback_aged_from_request)     \
    X(test_stop_and_estop)                 \
    X(test_config_bounds)
DUET_TEST_MAIN(TESTS)
