/* duet-kortex: one process per arm, between the bus and the arm's Kortex API.
 *
 *   duet-kortex --arm left|right [--config PATH]
 *
 * ARM_TWIST_<ARM>   -> SendTwistCommand (BASE frame; clamped to limits; rad/s -> deg/s)
 * ARM_GRIPPER_<ARM> -> SendGripperCommand (position mode, finger 1)
 * ARM_ACTION_<ARM>  -> Home (ReadAllActions + ActionTopic + ExecuteActionFromReference),
 *                      Stop, ClearFaults, ApplyEmergencyStop
 * RefreshFeedback at kortex.feedback_hz -> ARM_STATE_<ARM> (joints (-pi, pi], link
 *                      state and faults in every message; fresh only when young).
 * Deadman: no fresh twist for kortex.deadman_s -> zero twist, then Stop.
 * Each new session starts with SetServoingMode(SINGLE_LEVEL_SERVOING).
 *
 * One thread, one poll() over the LCM socket and the Kortex socket: a slow arm
 * never blocks the bus side, and nothing is allocated after start-up.
 */
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/auth.h"
#include "common/bus.h"
#include "common/clock.h"
#include "common/config.h"
#include "common/log.h"
#include "common/proc.h"
#include "duet_arm_action_t.h"
#include "duet_arm_state_t.h"
#include "duet_gripper_cmd_t.h"
#include "duet_heartbeat_t.h"
#include "duet_twist_cmd_t.h"
#include "kortex/kortex_client.h"
#include "kortex/kortex_convert.h"

/* At most this many SendTwistCommand calls in flight; newer twists wait in one
 * slot (latest wins) so a slow arm gets the newest command, not a backlog. */
#define MAX_TWIST_IN_FLIGHT 2

typedef struct {
    duet_config_t    cfg;
    int              arm;
    char             name[32];        /* "duet-kortex-left" */
    lcm_t           *lcm;
    kortex_client_t *kc;
    bus_heartbeat_t  hb;

    /* twist stream and deadman */
    int64_t          last_twist_mono;  /* when the last accepted twist arrived */
    int              twist_active;     /* a nonzero twist may be executing */
    int              have_queued;      /* a twist waits for a free slot */
    kortex_twist_command_t queued;
    int64_t          twist_rx, twist_rejected, twist_clamped, deadman_stops;

    /* feedback */
    int              have_fb;
    kortex_state_si_t fb;
    int64_t          fb_mono, fb_wall;
    clock_rate_t     rate;
    int64_t          seq;

    /* faults reported by the arm in error frames */
    kortex_error_t   last_err;
    int              err_faulted;      /* last error says fault / e-stop */
    log_limit_t      err_log;
    uint32_t         last_logged_sub;

    /* Home action */
    int              homing;
    int64_t          homing_since;     /* mono us; a Home with no END/ABORT is forgotten */
    uint32_t         topic_handle;
    uint16_t         topic_session;
} drv_t;

static drv_t g;

/* ---- RPC completions ------------------------------------------------------------ */
static void note_error(const char *what, uint32_t uid, const kortex_error_t *e)
{
    const char *sub = kortex_sub_code_name(e->sub_code);
    g.last_err = *e;
    if (e->sub_code == KORTEX_SUB_ROBOT_IN_FAULT || e->sub_code == KORTEX_SUB_ROBOT_IN_EMERGENCY_STOP)
        g.err_faulted = 1;
    /* One line per kind of error, then at most one per 5 s while it repeats. */
    if (e->sub_code != g.last_logged_sub || log_every(&g.err_log, 5000000)) {
        log_warn("%s: %s refused: %s/%s (%u) \"%s\"", what, kortex_uid_name(uid) ? kortex_uid_name(uid) : "call",
                 kortex_error_code_name(e->code), sub, (unsigned)e->sub_code, e->text);
        g.last_logged_sub = e->sub_code;
    }
}

static void on_call_done(void *user, uint32_t uid, int status, const kortex_frame_t *resp,
                         const kortex_error_t *err)
{
    (void)user;
    (void)resp;
    if (status == KORTEX_E_REMOTE) note_error("arm", uid, err);
    else if (status == KORTEX_E_TIMEOUT && log_every(&g.err_log, 5000000))
        log_warn("arm: %s timed out", kortex_uid_name(uid) ? kortex_uid_name(uid) : "call");
    else if (status == 0 && g.err_faulted &&
             (uid == KORTEX_UID_SEND_TWIST_COMMAND || uid == KORTEX_UID_SEND_GRIPPER_COMMAND)) {
        /* The arm accepts motion again (faults cleared elsewhere): no longer faulted.
         * The error text stays as the last error until ClearFaults. */
        g.err_faulted = 0;
        log_info("arm: accepting commands again");
    } else if (status == 0 && uid == KORTEX_UID_CLEAR_FAULTS) {
        g.err_faulted = 0;
        memset(&g.last_err, 0, sizeof g.last_err);
        log_info("arm: faults cleared");
    }
}

static void publish_state(void);

static void on_feedback(void *user, uint32_t uid, int status, const kortex_frame_t *resp,
                        const kortex_error_t *err)
{
    kortex_feedback_t fb;
    (void)user;
    if (status != 0) {
        on_call_done(NULL, uid, status, resp, err);
        return;
    }
    if (kortex_dec_feedback(resp->payload, resp->payload_len, &fb) < 0) {
        g.hb.rx_rejected++;
        return;
    }
    kortex_feedback_to_si(&fb, &g.fb);
    if (!g.fb.finite) {
        g.hb.rx_rejected++; /* never publish NaN as a measurement */
        return;
    }
    g.have_fb = 1;
    g.fb_mono = clock_mono_us();
    g.fb_wall = clock_wall_us();
    publish_state();
}

static int call(uint32_t uid, const uint8_t *p, size_t n, kortex_client_done_fn done)
{
    int rc = kortex_client_call(g.kc, uid, p, n, 0, done ? done : on_call_done, NULL);
    if (rc < 0 && rc != KORTEX_E_CLOSED)
        log_warn("arm: %s not sent: %s", kortex_uid_name(uid), kortex_strerror(rc));
    return rc;
}

/* ---- Twist and deadman -------------------------------------------------------- */
static void send_twist_now(const kortex_twist_command_t *tw)
{
    uint8_t buf[KORTEX_MSG_MAX];
    int n = kortex_enc_twist_command(tw, buf, sizeof buf);
    if (n >= 0) call(KORTEX_UID_SEND_TWIST_COMMAND, buf, (size_t)n, NULL);
}

static void submit_twist(const kortex_twist_command_t *tw)
{
    if (kortex_client_link(g.kc) != KORTEX_LINK_CONNECTED) return;
    if (kortex_client_pending_uid(g.kc, KORTEX_UID_SEND_TWIST_COMMAND) >= MAX_TWIST_IN_FLIGHT) {
        g.queued = *tw;
        g.have_queued = 1;
        return;
    }
    g.have_queued = 0;
    send_twist_now(tw);
}

static void stop_arm(const char *why)
{
    kortex_twist_command_t zero;
    memset(&zero, 0, sizeof zero);
    zero.reference_frame = KORTEX_REF_FRAME_BASE;
    g.have_queued = 0;
    g.twist_active = 0;
    if (kortex_client_link(g.kc) != KORTEX_LINK_CONNECTED) return; /* the arm's inactivity stop covers it */
    send_twist_now(&zero);
    call(KORTEX_UID_STOP, NULL, 0, NULL);
    log_info("%s: stop sent", why);
}

static void on_twist(const char *ch, const void *msg, void *u)
{
    const duet_twist_cmd_t *m = msg;
    kortex_twist_command_t tw;
    int rc;
    int64_t age_us = clock_wall_us() - m->utime;
    (void)ch;
    (void)u;
    /* A command from another arm's channel, or one older than the deadman, is not fresh. */
    if (m->arm != g.arm || age_us > (int64_t)(g.cfg.kortex.deadman * 1e6) || age_us < -1000000) {
        g.twist_rejected++;
        g.hb.rx_rejected++;
        return;
    }
    rc = kortex_twist_from_si(m->linear, m->angular, g.cfg.limits.linear, g.cfg.limits.angular, &tw);
    if (rc == KORTEX_CONV_REJECTED) {
        g.twist_rejected++;
        g.hb.rx_rejected++;
        return;
    }
    if (rc == KORTEX_CONV_CLAMPED) g.twist_clamped++;
    g.hb.rx_messages++;
    g.twist_rx++;
    g.last_twist_mono = clock_mono_us();
    g.twist_active = 1;
    submit_twist(&tw);
}

static void check_deadman(int64_t now)
{
    if (g.twist_active && now - g.last_twist_mono > (int64_t)(g.cfg.kortex.deadman * 1e6)) {
        g.deadman_stops++;
        stop_arm("deadman: no fresh twist");
    }
    if (g.have_queued &&
        kortex_client_pending_uid(g.kc, KORTEX_UID_SEND_TWIST_COMMAND) < MAX_TWIST_IN_FLIGHT) {
        g.have_queued = 0;
        send_twist_now(&g.queued);
    }
}

/* ---- Gripper and actions -------------------------------------------------------- */
static void on_gripper(const char *ch, const void *msg, void *u)
{
    const duet_gripper_cmd_t *m = msg;
    kortex_gripper_command_t gc;
    uint8_t buf[KORTEX_MSG_MAX];
    int n;
    (void)ch;
    (void)u;
    if (m->arm != g.arm || kortex_gripper_from_si(m->position, &gc) == KORTEX_CONV_REJECTED) {
        g.hb.rx_rejected++;
        return;
    }
    g.hb.rx_messages++;
    n = kortex_enc_gripper_command(&gc, buf, sizeof buf);
    if (n >= 0 && kortex_client_link(g.kc) == KORTEX_LINK_CONNECTED)
        call(KORTEX_UID_SEND_GRIPPER_COMMAND, buf, (size_t)n, NULL);
}

static void on_execute(void *user, uint32_t uid, int status, const kortex_frame_t *resp,
                       const kortex_error_t *err)
{
    if (status != 0) {
        g.homing = 0; /* refused (fault, e-stop) or lost: a later HOME may try again */
        log_warn("home: not started");
    }
    on_call_done(user, uid, status, resp, err);
}

static void on_actions(void *user, uint32_t uid, int status, const kortex_frame_t *resp,
                       const kortex_error_t *err)
{
    static kortex_action_list_t list; /* large; one call at a time (g.homing) */
    uint8_t buf[64];
    int i, n;
    (void)user;
    if (status != 0) {
        g.homing = 0;
        on_call_done(NULL, uid, status, resp, err);
        return;
    }
    if (kortex_dec_action_list(resp->payload, resp->payload_len, &list) < 0) {
        g.homing = 0;
        log_warn("home: ReadAllActions answer did not parse");
        return;
    }
    for (i = 0; i < list.n; i++) {
        if (strcmp(list.action[i].name, "Home") == 0) {
            n = kortex_enc_action_handle(&list.action[i].handle, buf, sizeof buf);
            if (n >= 0 && call(KORTEX_UID_EXECUTE_ACTION_FROM_REFERENCE, buf, (size_t)n, on_execute) >= 0) {
                log_info("home: executing action %u", (unsigned)list.action[i].handle.identifier);
                return;
            }
            break;
        }
    }
    g.homing = 0;
    log_warn("home: the arm lists no \"Home\" action (%d actions)", list.n);
}

static void on_topic(void *user, uint32_t uid, int status, const kortex_frame_t *resp,
                     const kortex_error_t *err)
{
    uint32_t h = 0;
    (void)user;
    if (status == 0 && kortex_dec_u32_msg(KORTEX_MSG_NOTIFICATION_HANDLE, resp->payload, resp->payload_len, &h) == 0) {
        g.topic_handle = h;
        g.topic_session = kortex_client_session(g.kc);
    } else if (status != 0) {
        on_call_done(NULL, uid, status, resp, err);
    }
}

static void start_home(void)
{
    uint8_t buf[32];
    int n;
    if (g.homing && clock_mono_us() - g.homing_since > 60000000) {
        log_warn("home: no ACTION_END/ACTION_ABORT for 60 s; allowing a new Home");
        g.homing = 0;
    }
    if (kortex_client_link(g.kc) != KORTEX_LINK_CONNECTED || g.homing) return;
    g.twist_active = 0; /* a twist would override the action */
    g.have_queued = 0;
    if (g.topic_session != kortex_client_session(g.kc) || g.topic_handle == 0) {
        /* NotificationOptions left empty, as Kinova's examples send it. */
        call(KORTEX_UID_ACTION_TOPIC, NULL, 0, on_topic);
    }
    n = kortex_enc_u32_msg(KORTEX_MSG_REQUESTED_ACTION_TYPE, KORTEX_ACTION_REACH_JOINT_ANGLES, buf, sizeof buf);
    if (n >= 0 && call(KORTEX_UID_READ_ALL_ACTIONS, buf, (size_t)n, on_actions) >= 0) {
        g.homing = 1;
        g.homing_since = clock_mono_us();
    }
}

static void on_notification(void *user, const kortex_frame_t *f)
{
    kortex_action_notification_t an;
    (void)user;
    if (f->h.service_id != KORTEX_SVC_BASE) return; /* ActionTopic is a Base topic */
    if (kortex_dec_action_notification(f->payload, f->payload_len, &an) < 0) return;
    if (an.action_event == KORTEX_ACTION_END || an.action_event == KORTEX_ACTION_ABORT) {
        if (g.homing)
            log_info("home: %s", an.action_event == KORTEX_ACTION_END ? "done" : "aborted");
        g.homing = 0;
    }
}

static void on_action(const char *ch, const void *msg, void *u)
{
    const duet_arm_action_t *m = msg;
    (void)ch;
    (void)u;
    if (m->arm != g.arm) {
        g.hb.rx_rejected++;
        return;
    }
    g.hb.rx_messages++;
    switch (m->action) {
    case DUET_ARM_ACTION_T_HOME: log_info("action: home"); start_home(); break;
    case DUET_ARM_ACTION_T_STOP: stop_arm("action: stop"); break;
    case DUET_ARM_ACTION_T_CLEAR_FAULTS: log_info("action: clear faults"); call(KORTEX_UID_CLEAR_FAULTS, NULL, 0, NULL); break;
    case DUET_ARM_ACTION_T_ESTOP:
        log_warn("action: emergency stop");
        g.twist_active = 0;
        g.have_queued = 0;
        call(KORTEX_UID_APPLY_EMERGENCY_STOP, NULL, 0, NULL);
        break;
    default: g.hb.rx_rejected++; break;
    }
}

/* ---- State out ---------------------------------------------------------------- */
static void publish_state(void)
{
    duet_arm_state_t s;
    char text[KORTEX_TEXT_LEN + 64];
    int64_t now = clock_mono_us();
    int link = kortex_client_link(g.kc), i;
    memset(&s, 0, sizeof s);
    s.utime = clock_wall_us();
    s.seq = g.seq++;
    s.arm = (int8_t)g.arm;
    s.link = (int8_t)link;
    s.fresh = g.have_fb && link == KORTEX_LINK_CONNECTED &&
              now - g.fb_mono <= (int64_t)(g.cfg.kortex.feedback_max_age * 1e6);
    if (g.have_fb) {
        s.feedback_utime = g.fb_wall;
        for (i = 0; i < 6 && i < g.fb.n_joints; i++) {
            s.q[i] = g.fb.q[i];
            s.qd[i] = g.fb.qd[i];
        }
        for (i = 0; i < 3; i++) {
            s.tool_xyz[i] = g.fb.tool_xyz[i];
            s.tool_euler[i] = g.fb.tool_euler[i];
        }
        s.has_twist = 1;
        for (i = 0; i < 6; i++) s.tool_twist[i] = g.fb.tool_twist[i];
        s.gripper = g.fb.gripper;
        s.arm_mode = (int32_t)g.fb.active_state;
        s.fault_bank_a = g.fb.fault_bank_a;
        s.fault_bank_b = g.fb.fault_bank_b;
    }
    s.faulted = (g.have_fb && g.fb.faulted) || g.err_faulted;
    text[0] = '\0';
    if (g.last_err.code != 0)
        snprintf(text, sizeof text, "%s (%u): %s", kortex_sub_code_name(g.last_err.sub_code),
                 (unsigned)g.last_err.sub_code, g.last_err.text);
    else if (kortex_client_auth_failed(g.kc))
        snprintf(text, sizeof text, "INVALID_PASSWORD: login refused");
    s.fault_text = text;
    static uint8_t buf[2048];
    int n = duet_arm_state_t_encode(buf, 0, (int)sizeof buf, &s);
    if (n > 0)
        bus_publish_sealed(g.lcm, bus_ch_arm_state(g.arm), buf, n);

    if (kortex_client_auth_failed(g.kc))
        bus_heartbeat_set(&g.hb, DUET_HEARTBEAT_T_FAULT, "login refused: INVALID_PASSWORD");
    else if (link != KORTEX_LINK_CONNECTED)
        bus_heartbeat_set(&g.hb, DUET_HEARTBEAT_T_DEGRADED, "arm link down (%s:%d)",
                          g.cfg.arm[g.arm].host, g.cfg.arm[g.arm].port);
    else if (s.faulted)
        bus_heartbeat_set(&g.hb, DUET_HEARTBEAT_T_DEGRADED, "arm fault: %s", text[0] ? text : "fault bits set");
    else
        bus_heartbeat_set(&g.hb, DUET_HEARTBEAT_T_OK, "connected");
}

static void on_link(void *user, int link, const char *reason)
{
    (void)user;
    (void)reason;
    if (link != KORTEX_LINK_CONNECTED) {
        g.homing = 0;
        g.topic_handle = 0;
    } else {
        /* Twist commands need single-level servoing (Kinova's twist examples set it
         * first); a new session may find the arm in another mode. */
        uint8_t buf[16];
        int n = kortex_enc_u32_msg(KORTEX_MSG_SERVOING_MODE, KORTEX_SERVOING_SINGLE_LEVEL, buf, sizeof buf);
        if (n >= 0) call(KORTEX_UID_SET_SERVOING_MODE, buf, (size_t)n, NULL);
    }
    publish_state(); /* the change goes out at once */
}

static void tick(int64_t now)
{
    if (clock_rate_remaining_us(&g.rate) > 0) return;
    clock_rate_advance(&g.rate);
    /* Ask for fresh feedback; publish now only if none can arrive (the answer
     * publishes otherwise), so ARM_STATE keeps its rate with the link down. */
    if (kortex_client_link(g.kc) == KORTEX_LINK_CONNECTED &&
        kortex_client_pending_uid(g.kc, KORTEX_UID_REFRESH_FEEDBACK) == 0 &&
        call(KORTEX_UID_REFRESH_FEEDBACK, NULL, 0, on_feedback) >= 0)
        return;
    (void)now;
    publish_state();
}

static int usage(void)
{
    fprintf(stderr, "usage: duet-kortex --arm left|right [--config PATH] [--credentials FILE]\n");
    return 2;
}

int main(int argc, char **argv)
{
    const char *cfg_path = NULL, *arm_name = NULL, *cred_path = NULL;
    kortex_client_params_t kp;
    kortex_client_callbacks_t kcb;
    char err[320];
    int i;
    bus_sub_t *sub_twist, *sub_gripper, *sub_action;

    for (i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--arm") == 0 && i + 1 < argc) arm_name = argv[++i];
        else if (strcmp(argv[i], "--config") == 0 && i + 1 < argc) cfg_path = argv[++i];
        else if (strcmp(argv[i], "--credentials") == 0 && i + 1 < argc) cred_path = argv[++i];
        else return usage();
    }
    g.arm = arm_name ? bus_arm_parse(arm_name) : -1;
    if (g.arm < 0) return usage();
    snprintf(g.name, sizeof g.name, "duet-kortex-%s", bus_arm_name(g.arm));
    log_init(g.name, LOG_INFO);
    config_load_or_exit(cfg_path ? cfg_path : config_default_path(), &g.cfg);
    log_set_level((log_level_t)g.cfg.log.level);
    proc_install_signals();
    /* Before bus_open: LCM's receive thread inherits the policy. */
    if (g.cfg.kortex.rt_priority > 0) {
        struct sched_param sp;
        memset(&sp, 0, sizeof sp);
        sp.sched_priority = g.cfg.kortex.rt_priority;
        if (sched_setscheduler(0, SCHED_FIFO, &sp) < 0)
            log_warn("kortex.rt_priority %d: %s; running with normal scheduling",
                     g.cfg.kortex.rt_priority, strerror(errno));
    }

    kortex_client_params_default(&kp);
    snprintf(kp.name, sizeof kp.name, "%s", bus_arm_name(g.arm));
    snprintf(kp.host, sizeof kp.host, "%s", g.cfg.arm[g.arm].host);
    kp.port = g.cfg.arm[g.arm].port;
    if (cred_path) /* overrides arms.credentials_file, as duet-sim's --credentials does */
        snprintf(g.cfg.kortex.credentials_file, sizeof g.cfg.kortex.credentials_file, "%s", cred_path);
    if (kortex_credentials_load(g.cfg.kortex.credentials_file, kp.username, sizeof kp.username,
                                kp.password, sizeof kp.password, err, sizeof err) < 0) {
        log_error("%s", err);
        return 2;
    }
    kp.connect_timeout_s = g.cfg.kortex.connect_timeout;
    kp.rpc_timeout_s = g.cfg.kortex.rpc_timeout;
    kp.keepalive_s = g.cfg.kortex.keepalive;
    kp.inactivity_timeout_s = g.cfg.kortex.inactivity_timeout;
    kp.session_timeout_s = g.cfg.kortex.session_timeout;
    kp.reconnect_min_s = g.cfg.kortex.reconnect_min;
    kp.reconnect_max_s = g.cfg.kortex.reconnect_max;
    memset(&kcb, 0, sizeof kcb);
    kcb.on_link = on_link;
    kcb.on_notification = on_notification;

    /* ARM_STATE goes out sealed; twists, gripper and actions come in sealed (auth.h). */
    char auth_err[512];
    if (bus_auth_init(g.cfg.bus.key_file, g.arm ? AUTH_SENDER_KORTEX_RIGHT : AUTH_SENDER_KORTEX_LEFT, auth_err,
                      sizeof auth_err) != 0) {
        log_error("%s", auth_err);
        return 2;
    }
    g.lcm = bus_open(g.cfg.lcm.url);
    if (g.lcm == NULL) return 1;
    bus_heartbeat_init(&g.hb, g.lcm, g.name);
    g.kc = kortex_client_create(&kp, &kcb);
    memset(kp.password, 0, sizeof kp.password);
    if (g.kc == NULL) {
        log_error("bad arm address %s:%d", kp.host, kp.port);
        lcm_destroy(g.lcm);
        return 2;
    }
    /* Bus input is untrusted: undecodable messages are counted (bus_subscribe_typed).
     * Only the newest twists matter; a short queue bounds the staleness. */
    sub_twist = bus_subscribe_typed(g.lcm, bus_ch_arm_twist(g.arm), duet_twist_cmd_t_get_type_info(), on_twist,
                                    NULL, &g.hb, 8);
    sub_gripper = bus_subscribe_typed(g.lcm, bus_ch_arm_gripper(g.arm), duet_gripper_cmd_t_get_type_info(),
                                      on_gripper, NULL, &g.hb, 0);
    sub_action = bus_subscribe_typed(g.lcm, bus_ch_arm_action(g.arm), duet_arm_action_t_get_type_info(),
                                     on_action, NULL, &g.hb, 0);
    clock_rate_init(&g.rate, g.cfg.kortex.feedback_hz);
    bus_heartbeat_set(&g.hb, DUET_HEARTBEAT_T_STARTING, "connecting to %s:%d", kp.host, kp.port);
    log_info("arm %s at %s:%d; deadman %.0f ms; limits %.2f m/s %.2f rad/s", bus_arm_name(g.arm),
             kp.host, kp.port, g.cfg.kortex.deadman * 1e3, g.cfg.limits.linear, g.cfg.limits.angular);
    proc_ready(g.name);

    while (!proc_should_stop()) {
        struct pollfd pfd[2];
        int n = 0, lcm_i = -1, t, r;
        int64_t now = clock_mono_us(), left;
        int lfd = lcm_get_fileno(g.lcm);
        if (lfd >= 0) {
            pfd[n].fd = lfd;
            pfd[n].events = POLLIN;
            pfd[n].revents = 0;
            lcm_i = n++;
        }
        n += kortex_client_pollfd(g.kc, &pfd[n]);
        /* Sleep until the next due thing: client timer, publish tick, deadman. */
        t = kortex_client_timeout_ms(g.kc);
        left = clock_rate_remaining_us(&g.rate);
        if (left / 1000 < t) t = left <= 0 ? 0 : (int)(left / 1000);
        if (g.twist_active) {
            left = g.last_twist_mono + (int64_t)(g.cfg.kortex.deadman * 1e6) - now;
            if (left / 1000 + 1 < t) t = left <= 0 ? 0 : (int)(left / 1000 + 1);
        }
        if (t > 100) t = 100;
        r = poll(pfd, (nfds_t)n, t);
        if (r < 0 && errno != EINTR) {
            log_error("poll: %s", strerror(errno));
            break;
        }
        if (lcm_i >= 0 && (pfd[lcm_i].revents & POLLIN)) {
            int k;
            /* Drain what is there (bounded), without blocking. */
            for (k = 0; k < 64 && lcm_handle_timeout(g.lcm, 0) > 0; k++) {}
        }
        kortex_client_poll(g.kc, 0);
        now = clock_mono_us();
        check_deadman(now);
        tick(now);
        bus_heartbeat_poll(&g.hb);
        proc_watchdog();
    }
    proc_stopping();
    if (g.twist_active) stop_arm("shutdown");
    kortex_client_poll(g.kc, 0);
    kortex_client_destroy(g.kc);
    bus_heartbeat_set(&g.hb, DUET_HEARTBEAT_T_STOPPING, "stopping");
    bus_unsubscribe(g.lcm, sub_twist);
    bus_unsubscribe(g.lcm, sub_gripper);
    bus_unsubscribe(g.lcm, sub_action);
    lcm_destroy(g.lcm);
    return 0;
}
