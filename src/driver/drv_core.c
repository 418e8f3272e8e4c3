/* drv_core: see drv_core.h. */
#include "driver/drv_core.h"

#include <math.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "kortex/kortex_client.h"

/* The same kind of arm error is logged once, then at most once per this many s. */
#define DRV_ERR_LOG_EVERY_S 5.0

enum { HOME_IDLE = 0, HOME_LISTING, HOME_RUNNING };

struct drv {
    drv_params_t p;
    double       period_s;           /* 1 / feedback_hz */

    /* link */
    int      link;                   /* KORTEX_LINK_* */
    uint16_t session;
    int      auth_failed;

    /* twist stream and deadman */
    int      twist_active;           /* a non-zero twist may be executing */
    double   twist_deadline;         /* s: stop when t reaches it */
    int      have_slot;              /* a twist waits for a free request */
    kortex_twist_command_t slot;
    int      twist_in_flight;

    /* feedback and ARM_STATE */
    int      have_fb;
    kortex_state_si_t fb;
    double   fb_t;                   /* s, when the newest good feedback arrived */
    int      fb_in_flight;
    double   next_tick;
    double   fb_req_t;               /* s, when the refresh in flight was asked for */
    int      stale_told;             /* a state saying "not fresh" went out since fb_t */
    int64_t  seq;
    char     fb_err[DRV_TEXT_LEN];   /* why the last refresh failed; "" when it worked */

    /* faults reported in error frames */
    kortex_error_t last_err;
    int      fault_latched;
    uint32_t last_logged_sub;
    double   last_err_log_t;
    char     fault_text[KORTEX_TEXT_LEN + 64];

    /* Home */
    int      home_state;             /* HOME_* */
    double   home_since;
    kortex_action_handle_t home_handle;
    uint32_t topic_handle;           /* ActionTopic's notification handle; 0 = none */
    uint16_t topic_session;          /* the session it belongs to */
    int      topic_pending;

    drv_stats_t st;
};

static const char *k_rej_names[DRV_REJ_NKINDS] = { "ok", "wrong arm", "non-finite", "stale",
                                                   "stamped in the future", "unknown action" };
static const char *k_cmd_names[DRV_CMD_NKINDS] = {
    "SendTwistCommand", "Stop", "SendGripperCommand", "SetServoingMode", "RefreshFeedback",
    "ActionTopic", "ReadAllActions", "ExecuteActionFromReference", "ClearFaults", "ApplyEmergencyStop"
};

const char *drv_reject_name(drv_reject_t r)
{
    return ((int)r >= 0 && r < DRV_REJ_NKINDS) ? k_rej_names[r] : "?";
}

const char *drv_cmd_name(drv_cmd_kind_t k)
{
    return ((int)k >= 0 && k < DRV_CMD_NKINDS) ? k_cmd_names[k] : "?";
}

const drv_stats_t *drv_stats(const drv_t *d) { return &d->st; }
int drv_twist_active(const drv_t *d) { return d->twist_active; }
int drv_homing(const drv_t *d) { return d->home_state != HOME_IDLE; }
int drv_fault_latched(const drv_t *d) { return d->fault_latched; }

void drv_params_from_config(const duet_config_t *cfg, int arm, drv_params_t *p)
{
    memset(p, 0, sizeof *p);
    p->arm = arm;
    p->deadman_s = cfg->kortex.deadman;
    p->max_clock_skew_s = DRV_MAX_CLOCK_SKEW_S;
    p->feedback_hz = cfg->kortex.feedback_hz;
    p->feedback_max_age_s = cfg->kortex.feedback_max_age;
    p->max_linear = cfg->limits.linear;
    p->max_angular = cfg->limits.angular;
    p->home_timeout_s = DRV_HOME_TIMEOUT_S;
    snprintf(p->where, sizeof p->where, "%s:%d", cfg->arm[arm].host, cfg->arm[arm].port);
}

static int positive(double v) { return isfinite(v) && v > 0; }

drv_t *drv_create(const drv_params_t *p, char *err, int err_len)
{
    drv_t *d;
    const char *why = NULL;
    if (p == NULL) why = "no parameters";
    else if (p->arm != 0 && p->arm != 1) why = "arm must be 0 (left) or 1 (right)";
    else if (!positive(p->deadman_s)) why = "deadman_s must be > 0";
    else if (!isfinite(p->max_clock_skew_s) || p->max_clock_skew_s < 0) why = "max_clock_skew_s must be >= 0";
    else if (!positive(p->feedback_hz)) why = "feedback_hz must be > 0";
    else if (!positive(p->feedback_max_age_s)) why = "feedback_max_age_s must be > 0";
    else if (!isfinite(p->max_linear) || !isfinite(p->max_angular) || p->max_linear < 0 || p->max_angular < 0)
        why = "speed limits must be finite and >= 0";
    else if (!positive(p->home_timeout_s)) why = "home_timeout_s must be > 0";
    if (why) {
        if (err && err_len > 0) snprintf(err, (size_t)err_len, "driver core: %s", why);
        return NULL;
    }
    d = calloc(1, sizeof *d);
    if (d == NULL) {
        if (err && err_len > 0) snprintf(err, (size_t)err_len, "driver core: out of memory");
        return NULL;
    }
    d->p = *p;
    d->p.where[sizeof d->p.where - 1] = '\0';
    d->period_s = 1.0 / p->feedback_hz;
    d->link = KORTEX_LINK_DISCONNECTED;
    d->last_err_log_t = -1e300;
    d->next_tick = -1e300; /* the first step ticks */

    return d;
}

void drv_destroy(drv_t *d) { free(d); }

/* ---- Output helpers ------------------------------------------------------------ */
static void out_begin(drv_out_t *out)
{
    out->n_cmd = 0;
    out->publish_state = 0;
    out->n_log = 0;
    out->feedback_age_s = -1;
    out->hb_state = DRV_HB_STARTING;
    out->hb_text[0] = '\0';
}

static drv_cmd_t *emit(drv_out_t *out, drv_cmd_kind_t kind)
{
    drv_cmd_t *c;
    if (out->n_cmd >= DRV_MAX_CMDS) return NULL; /* bounded by construction (header) */
    c = &out->cmd[out->n_cmd++];
    memset(c, 0, sizeof *c);
    c->kind = kind;
    return c;
}

#if defined(__GNUC__)
__attribute__((format(printf, 3, 4)))
#endif
static void say(drv_out_t *out, drv_log_level_t level, const char *fmt, ...)
{
    va_list ap;
    if (out->n_log >= DRV_MAX_LOG) return;
    out->log[out->n_log].level = level;
    va_start(ap, fmt);
    vsnprintf(out->log[out->n_log].text, DRV_TEXT_LEN, fmt, ap);
    va_end(ap);
    out->n_log++;
}

static int connected(const drv_t *d) { return d->link == KORTEX_LINK_CONNECTED; }

static int fresh(const drv_t *d, double t)
{
    return d->have_fb && connected(d) && t - d->fb_t <= d->p.feedback_max_age_s;
}

static int faulted(const drv_t *d) { return (d->have_fb && d->fb.faulted) || d->fault_latched; }

/* ---- Heartbeat and ARM_STATE ------------------------------------------------------ */
static void fill_fault_text(drv_t *d)
{
    d->fault_text[0] = '\0';
    if (d->last_err.code != 0)
        snprintf(d->fault_text, sizeof d->fault_text, "%s (%u): %s", kortex_sub_code_name(d->last_err.sub_code),
                 (unsigned)d->last_err.sub_code, d->last_err.text);
    else if (d->auth_failed)
        snprintf(d->fault_text, sizeof d->fault_text, "INVALID_PASSWORD: login refused");
}

/* The link is healthy only when connected, logged in, with fresh feedback and no fault. */
static void finish(drv_t *d, double t, drv_out_t *out)
{
    fill_fault_text(d);
    if (d->auth_failed) {
        out->hb_state = DRV_HB_FAULT;
        snprintf(out->hb_text, sizeof out->hb_text, "login refused: INVALID_PASSWORD");
    } else if (!connected(d)) {
        out->hb_state = DRV_HB_DEGRADED;
        snprintf(out->hb_text, sizeof out->hb_text, "arm link down (%s)", d->p.where);
    } else if (!fresh(d, t)) {
        out->hb_state = DRV_HB_DEGRADED;
        snprintf(out->hb_text, sizeof out->hb_text, "no fresh feedback: %.100s",
                 d->fb_err[0] ? d->fb_err : d->have_fb ? "late" : "none yet");
    } else if (faulted(d)) {
        out->hb_state = DRV_HB_DEGRADED;
        snprintf(out->hb_text, sizeof out->hb_text, "arm fault: %.160s",
                 d->fault_text[0] ? d->fault_text : "fault bits set");
    } else {
        out->hb_state = DRV_HB_OK;
        snprintf(out->hb_text, sizeof out->hb_text, "connected");
    }
}

static void publish(drv_t *d, double t, drv_out_t *out)
{
    duet_arm_state_t *s = &out->state;
    int i;
    memset(s, 0, sizeof *s);
    s->seq = d->seq++;
    s->arm = (int8_t)d->p.arm;
    s->link = (int8_t)d->link;
    s->fresh = fresh(d, t);
    if (d->have_fb) {
        for (i = 0; i < 6 && i < d->fb.n_joints; i++) {
            s->q[i] = d->fb.q[i];
            s->qd[i] = d->fb.qd[i];
        }
        for (i = 0; i < 3; i++) {
            s->tool_xyz[i] = d->fb.tool_xyz[i];
            s->tool_euler[i] = d->fb.tool_euler[i];
        }
        s->has_twist = 1;
        for (i = 0; i < 6; i++) s->tool_twist[i] = d->fb.tool_twist[i];
        s->gripper = d->fb.gripper;
        s->arm_mode = (int32_t)d->fb.active_state;
        s->fault_bank_a = d->fb.fault_bank_a;
        s->fault_bank_b = d->fb.fault_bank_b;
        out->feedback_age_s = t - d->fb_t;
    }
    s->faulted = faulted(d);
    fill_fault_text(d);
    s->fault_text = d->fault_text;
    out->publish_state = 1;
    d->st.states_published++;
    if (!s->fresh) {
        d->st.states_stale++;
        d->stale_told = 1;
    }
}

/* ---- Arm errors and the fault latch ------------------------------------------------- */
static void note_error(drv_t *d, double t, drv_cmd_kind_t kind, const kortex_error_t *e, drv_out_t *out)
{
    d->last_err = *e;
    if ((e->sub_code == KORTEX_SUB_ROBOT_IN_FAULT || e->sub_code == KORTEX_SUB_ROBOT_IN_EMERGENCY_STOP) &&
        !d->fault_latched) {
        d->fault_latched = 1;
        d->st.fault_latches++;
    }
    if (e->sub_code != d->last_logged_sub || t - d->last_err_log_t >= DRV_ERR_LOG_EVERY_S) {
        say(out, DRV_LOG_WARN, "arm: %s refused: %s/%s (%u) \"%s\"", drv_cmd_name(kind),
            kortex_error_code_name(e->code), kortex_sub_code_name(e->sub_code), (unsigned)e->sub_code, e->text);
        d->last_logged_sub = e->sub_code;
        d->last_err_log_t = t;
    }
}

/* Feedback decides: the arm no longer reports a fault, so the latch lets go. */
static void latch_follow_feedback(drv_t *d, drv_out_t *out)
{
    if (!d->fault_latched || d->fb.faulted) return;
    d->fault_latched = 0;
    d->st.fault_clears++;
    if (d->last_err.sub_code == KORTEX_SUB_ROBOT_IN_FAULT || d->last_err.sub_code == KORTEX_SUB_ROBOT_IN_EMERGENCY_STOP)
        memset(&d->last_err, 0, sizeof d->last_err);
    say(out, DRV_LOG_INFO, "arm: feedback shows no fault; fault cleared");
}

/* ---- Twist, deadman, stop ------------------------------------------------------------ */
static void send_twist(drv_t *d, const kortex_twist_command_t *tw, drv_out_t *out)
{
    drv_cmd_t *c = emit(out, DRV_CMD_TWIST);
    if (c == NULL) return;
    c->twist = *tw;
    d->twist_in_flight++;
    d->st.twist_sent++;
}

static void drain_slot(drv_t *d, drv_out_t *out)
{
    if (!d->have_slot || !connected(d) || d->twist_in_flight >= DRV_MAX_TWIST_IN_FLIGHT) return;
    d->have_slot = 0;
    send_twist(d, &d->slot, out);
}

static void stop_arm(drv_t *d, const char *why, drv_out_t *out)
{
    kortex_twist_command_t zero;
    d->have_slot = 0;
    d->twist_active = 0;
    if (!connected(d)) return; /* no session: the arm's inactivity stop covers it */
    memset(&zero, 0, sizeof zero);
    zero.reference_frame = KORTEX_REF_FRAME_BASE;
    send_twist(d, &zero, out); /* past the in-flight limit: stopping comes first */
    emit(out, DRV_CMD_STOP);
    say(out, DRV_LOG_INFO, "%s: stop sent", why);
}

static drv_reject_t reject(drv_t *d, drv_reject_t r)
{
    d->st.rejected[r]++;
    return r;
}

/* A refused bus message changes nothing but the counters. */
static drv_reject_t refuse(drv_t *d, double t, drv_reject_t r, drv_out_t *out)
{
    finish(d, t, out);
    return reject(d, r);
}

drv_reject_t drv_feed_twist(drv_t *d, double t, double wall, const duet_twist_cmd_t *m, drv_out_t *out)
{
    kortex_twist_command_t tw;
    double age = wall - (double)m->utime * 1e-6;
    int rc;
    out_begin(out);
    if (m->arm != d->p.arm) return refuse(d, t, DRV_REJ_WRONG_ARM, out);
    /* Aged by its own stamp: a twist that spent the deadman in a queue is not fresh. */
    if (!isfinite(age) || age > d->p.deadman_s) return refuse(d, t, DRV_REJ_STALE, out);
    if (age < -d->p.max_clock_skew_s) return refuse(d, t, DRV_REJ_FUTURE, out);
    rc = kortex_twist_from_si(m->linear, m->angular, d->p.max_linear, d->p.max_angular, &tw);
    if (rc == KORTEX_CONV_REJECTED) return refuse(d, t, DRV_REJ_NONFINITE, out);
    if (rc == KORTEX_CONV_CLAMPED) d->st.twist_clamped++;
    d->st.twist_rx++;
    if (!connected(d)) { /* nothing can execute it; the next one after the link is back will */
        finish(d, t, out);
        return DRV_OK;
    }
    d->twist_active = 1;
    /* The deadman runs from the command's own time, not from its arrival. */
    d->twist_deadline = t + d->p.deadman_s - (age > 0 ? age : 0);
    d->slot = tw;
    d->have_slot = 1;
    drain_slot(d, out);
    finish(d, t, out);
    return DRV_OK;
}

/* ---- Gripper and actions ----------------------------------------------------------- */
drv_reject_t drv_feed_gripper(drv_t *d, double t, const duet_gripper_cmd_t *m, drv_out_t *out)
{
    kortex_gripper_command_t gc;
    drv_cmd_t *c;
    out_begin(out);
    if (m->arm != d->p.arm) return refuse(d, t, DRV_REJ_WRONG_ARM, out);
    if (kortex_gripper_from_si(m->position, &gc) == KORTEX_CONV_REJECTED)
        return refuse(d, t, DRV_REJ_NONFINITE, out);
    if (connected(d) && (c = emit(out, DRV_CMD_GRIPPER)) != NULL) c->gripper = gc;
    finish(d, t, out);
    return DRV_OK;
}

static void home_end(drv_t *d, const char *how, drv_log_level_t level, drv_out_t *out)
{
    d->home_state = HOME_IDLE;
    say(out, level, "home: %s", how);
}

static void start_home(drv_t *d, double t, drv_out_t *out)
{
    if (d->home_state != HOME_IDLE && t - d->home_since > d->p.home_timeout_s)
        home_end(d, "no notification of its end; allowing a new Home", DRV_LOG_WARN, out);
    if (!connected(d)) {
        say(out, DRV_LOG_WARN, "home: not started: arm link down");
        return;
    }
    if (d->home_state != HOME_IDLE) {
        say(out, DRV_LOG_INFO, "home: already under way");
        return;
    }
    d->twist_active = 0; /* a twist would override the action */
    d->have_slot = 0;
    if ((d->topic_session != d->session || d->topic_handle == 0) && !d->topic_pending) {
        emit(out, DRV_CMD_ACTION_TOPIC);
        d->topic_pending = 1;
    }
    emit(out, DRV_CMD_READ_ACTIONS);
    d->home_state = HOME_LISTING;
    d->home_since = t;
    d->st.homes_started++;
}

drv_reject_t drv_feed_action(drv_t *d, double t, const duet_arm_action_t *m, drv_out_t *out)
{
    out_begin(out);
    if (m->arm != d->p.arm) return refuse(d, t, DRV_REJ_WRONG_ARM, out);
    switch (m->action) {
    case DUET_ARM_ACTION_T_HOME:
        say(out, DRV_LOG_INFO, "action: home");
        start_home(d, t, out);
        break;
    case DUET_ARM_ACTION_T_STOP: stop_arm(d, "action: stop", out); break;
    case DUET_ARM_ACTION_T_CLEAR_FAULTS:
        say(out, DRV_LOG_INFO, "action: clear faults");
        if (connected(d)) emit(out, DRV_CMD_CLEAR_FAULTS);
        break;
    case DUET_ARM_ACTION_T_ESTOP:
        say(out, DRV_LOG_WARN, "action: emergency stop");
        d->twist_active = 0;
        d->have_slot = 0;
        if (connected(d)) emit(out, DRV_CMD_ESTOP);
        break;
    default: return refuse(d, t, DRV_REJ_UNKNOWN, out);
    }
    finish(d, t, out);
    return DRV_OK;
}

void drv_feed_actions(drv_t *d, double t, const kortex_action_list_t *list, drv_out_t *out)
{
    int i;
    drv_cmd_t *c;
    out_begin(out);
    if (d->home_state == HOME_LISTING) {
        for (i = 0; i < list->n && strcmp(list->action[i].name, "Home") != 0; i++) {}
        if (i < list->n && (c = emit(out, DRV_CMD_EXECUTE)) != NULL) {
            c->handle = list->action[i].handle;
            d->home_handle = list->action[i].handle;
            d->home_state = HOME_RUNNING;
            say(out, DRV_LOG_INFO, "home: executing action %u", (unsigned)d->home_handle.identifier);
        } else {
            d->st.homes_aborted++;
            home_end(d, "not started: the arm lists no \"Home\" action", DRV_LOG_WARN, out);
        }
    }
    finish(d, t, out);
}

void drv_feed_topic(drv_t *d, double t, uint32_t notification_handle, drv_out_t *out)
{
    out_begin(out);
    d->topic_pending = 0;
    d->topic_handle = notification_handle;
    d->topic_session = d->session;
    finish(d, t, out);
}

void drv_feed_notification(drv_t *d, double t, uint32_t notification_handle,
                           const kortex_action_notification_t *n, drv_out_t *out)
{
    (void)notification_handle;
    out_begin(out);
    /* Only the end of the action this driver started ends Home: another action's end
     * (an operator's, or a previous one's) says nothing about ours. */
    if (d->home_state == HOME_RUNNING && n->handle.identifier == d->home_handle.identifier &&
        (n->action_event == KORTEX_ACTION_END || n->action_event == KORTEX_ACTION_ABORT)) {
        if (n->action_event == KORTEX_ACTION_END) d->st.homes_done++;
        else d->st.homes_aborted++;
        home_end(d, n->action_event == KORTEX_ACTION_END ? "done" : "aborted",
                 n->action_event == KORTEX_ACTION_END ? DRV_LOG_INFO : DRV_LOG_WARN, out);
    } else {
        d->st.notifications_ignored++;
    }
    finish(d, t, out);
}

/* ---- Link and completions -------------------------------------------------------------- */
void drv_feed_link(drv_t *d, double t, int link, uint16_t session, int auth_failed, drv_out_t *out)
{
    int was = d->link;
    uint16_t was_session = d->session;
    out_begin(out);
    d->link = link;
    d->session = session;
    d->auth_failed = auth_failed;
    if (link == KORTEX_LINK_CONNECTED && (was != KORTEX_LINK_CONNECTED || session != was_session)) {
        /* A new session: twists need single-level servoing (Kinova's twist examples
         * set it first), and the old session's subscriptions are gone. */
        emit(out, DRV_CMD_SERVOING);
        d->topic_handle = 0;
        d->topic_pending = 0;
        d->next_tick = t; /* feedback at once */
        publish(d, t, out);
    } else if (link != KORTEX_LINK_CONNECTED && was == KORTEX_LINK_CONNECTED) {
        d->twist_active = 0; /* the arm stops what a closed session commanded */
        d->have_slot = 0;
        if (d->home_state != HOME_IDLE) home_end(d, "abandoned: arm link down", DRV_LOG_WARN, out);
        d->topic_handle = 0;
        d->topic_pending = 0;
        publish(d, t, out);
    }
    finish(d, t, out);
}

static void feedback_failed(drv_t *d, double t, const char *why, drv_out_t *out)
{
    d->fb_in_flight = 0;
    d->st.feedback_failed++;
    snprintf(d->fb_err, sizeof d->fb_err, "RefreshFeedback %s", why);
    publish(d, t, out); /* the rate holds: a state that says it is stale */
}

static void done_failed(drv_t *d, double t, drv_cmd_kind_t kind, int status, const kortex_error_t *err,
                        drv_out_t *out)
{
    char why[KORTEX_TEXT_LEN + 48];
    if (status == KORTEX_E_REMOTE && err) {
        note_error(d, t, kind, err, out);
        snprintf(why, sizeof why, "refused: %s", kortex_sub_code_name(err->sub_code));
    } else {
        snprintf(why, sizeof why, "failed: %s", kortex_strerror(status));
        if (status == KORTEX_E_TIMEOUT && t - d->last_err_log_t >= DRV_ERR_LOG_EVERY_S) {
            say(out, DRV_LOG_WARN, "arm: %s timed out", drv_cmd_name(kind));
            d->last_err_log_t = t;
        }
    }
    switch (kind) {
    case DRV_CMD_FEEDBACK: feedback_failed(d, t, why, out); break;
    case DRV_CMD_READ_ACTIONS:
    case DRV_CMD_EXECUTE:
        if (d->home_state != HOME_IDLE) {
            d->st.homes_aborted++;
            home_end(d, "not started", DRV_LOG_WARN, out); /* a later Home may try again */
        }
        break;
    case DRV_CMD_ACTION_TOPIC: d->topic_pending = 0; break;
    default: break;
    }
}

void drv_feed_done(drv_t *d, double t, drv_cmd_kind_t kind, int status, const kortex_error_t *err,
                   drv_out_t *out)
{
    out_begin(out);
    if (kind == DRV_CMD_TWIST && d->twist_in_flight > 0) d->twist_in_flight--;
    if (status != 0) {
        done_failed(d, t, kind, status, err, out);
    } else if (kind == DRV_CMD_CLEAR_FAULTS) {
        d->fault_latched = 0;
        memset(&d->last_err, 0, sizeof d->last_err);
        say(out, DRV_LOG_INFO, "arm: faults cleared");
    } else if (kind == DRV_CMD_FEEDBACK) {
        feedback_failed(d, t, "answered without feedback", out); /* callers decode first */
    }
    if (kind == DRV_CMD_TWIST) drain_slot(d, out);
    finish(d, t, out);
}

drv_reject_t drv_feed_feedback(drv_t *d, double t, const kortex_feedback_t *fb, drv_out_t *out)
{
    kortex_state_si_t si;
    out_begin(out);
    kortex_feedback_to_si(fb, &si);
    if (!si.finite) { /* never publish NaN as a measurement */
        d->st.feedback_rejected++;
        feedback_failed(d, t, "answered non-finite values", out);
        finish(d, t, out);
        return reject(d, DRV_REJ_NONFINITE);
    }
    /* Aged from the request: the arm measured it after that, and an answer that sat
     * in a socket buffer (a driver frozen, then resumed) is as old as the request. */
    d->fb_t = d->fb_in_flight && d->fb_req_t <= t ? d->fb_req_t : t;
    d->fb_in_flight = 0;
    d->fb = si;
    d->have_fb = 1;
    d->stale_told = 0;
    d->fb_err[0] = '\0';
    d->st.feedback_ok++;
    latch_follow_feedback(d, out);
    publish(d, t, out);
    finish(d, t, out);
    return DRV_OK;
}

/* ---- Timers ------------------------------------------------------------------------------ */
static void tick(drv_t *d, double t, drv_out_t *out)
{
    d->next_tick += d->period_s;
    if (d->next_tick <= t) d->next_tick = t + d->period_s; /* after a stall: no burst */
    /* The answer publishes; when none can come in time (link down, or the previous
     * refresh still unanswered) publish now so that ARM_STATE keeps its rate. An
     * answer that is merely late (asked for less than 1.5 periods ago) is waited for:
     * one state per period, not two. */
    if (connected(d) && !d->fb_in_flight && emit(out, DRV_CMD_FEEDBACK) != NULL) {
        d->fb_in_flight = 1;
        d->fb_req_t = t;
        return;
    }
    if (connected(d) && t - d->fb_req_t < 1.5 * d->period_s) return;
    publish(d, t, out);
}

void drv_step(drv_t *d, double t, drv_out_t *out)
{
    out_begin(out);
    if (d->twist_active && t >= d->twist_deadline) {
        d->st.deadman_stops++;
        stop_arm(d, "deadman: no fresh twist", out);
    }
    drain_slot(d, out);
    if (d->home_state != HOME_IDLE && t - d->home_since > d->p.home_timeout_s) {
        d->st.homes_aborted++;
        home_end(d, "no notification of its end; allowing a new Home", DRV_LOG_WARN, out);
    }
    if (t >= d->next_tick) tick(d, t, out);
    else if (!out->publish_state && d->have_fb && connected(d) && !d->stale_told && !fresh(d, t))
        publish(d, t, out); /* the feedback just aged out: say so now, not at the next tick */
    finish(d, t, out);
}

double drv_next_due_s(const drv_t *d, double t)
{
    double due = d->next_tick - t;
    /* 1 us after the newest feedback ages out, unless that was told already. */
    if (d->have_fb && d->link == KORTEX_LINK_CONNECTED && !d->stale_told &&
        d->fb_t + d->p.feedback_max_age_s + 1e-6 - t < due)
        due = d->fb_t + d->p.feedback_max_age_s + 1e-6 - t;
    if (d->twist_active && d->twist_deadline - t < due) due = d->twist_deadline - t;
    if (d->home_state != HOME_IDLE && d->home_since + d->p.home_timeout_s - t < due)
        due = d->home_since + d->p.home_timeout_s - t;
    return due > 0 ? due : 0;
}

void drv_shutdown(drv_t *d, double t, drv_out_t *out)
{
    out_begin(out);
    if (d->twist_active) stop_arm(d, "shutdown", out);
    finish(d, t, out);
}
