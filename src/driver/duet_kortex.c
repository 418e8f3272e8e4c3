/* duet-kortex: one process per arm, between the bus and the arm's Kortex API.
 *
 *   duet-kortex --arm left|right [--config PATH] [--credentials FILE]
 *
 * ARM_TWIST_<ARM>   -> SendTwistCommand (BASE frame; clamped to limits; rad/s -> deg/s)
 * ARM_GRIPPER_<ARM> -> SendGripperCommand (position mode, finger 1)
 * ARM_ACTION_<ARM>  -> Home (ReadAllActions + ActionTopic + ExecuteActionFromReference),
 *                      Stop, ClearFaults, ApplyEmergencyStop
 * RefreshFeedback at kortex.feedback_hz -> ARM_STATE_<ARM> (joints (-pi, pi], link
 *                      state and faults in every message; fresh only when young).
 *
 * Every decision (deadman, twist slot, fault latch, Home, link health) is in the pure
 * core, drv_core.h; this file is only the I/O around it: LCM, the Kortex client's
 * socket, signals, the clock. One thread, one poll() over the LCM socket and the
 * Kortex socket: a slow arm never blocks the bus side, and nothing is allocated after
 * start-up. The client sends KeepAlive from this same loop only, so a frozen process
 * goes quiet on the wire and the arm's connection_inactivity_timeout stops the arm.
 */
#include <errno.h>
#include <math.h>
#include <poll.h>
#include <sched.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/auth.h"
#include "common/args.h"
#include "common/bus.h"
#include "common/clock.h"
#include "common/config.h"
#include "common/log.h"
#include "common/proc.h"
#include "driver/drv_core.h"
#include "duet_arm_action_t.h"
#include "duet_arm_state_t.h"
#include "duet_gripper_cmd_t.h"
#include "duet_heartbeat_t.h"
#include "duet_twist_cmd_t.h"
#include "kortex/kortex_client.h"

typedef struct {
    duet_config_t        cfg;
    int                  arm;
    char                 name[32];     /* "duet-kortex-left" */
    lcm_t               *lcm;
    kortex_client_t     *kc;
    bus_heartbeat_t      hb;
    drv_t               *core;
    kortex_action_list_t actions;      /* decode buffer for ReadAllActions (large) */
    int                  closing;      /* destroying the client: completions are ignored */
    int64_t              last_fb_utime; /* feedback_utime last published, wall us */
} shell_t;

static double now_s(void) { return (double)clock_mono_us() * 1e-6; }

static const uint32_t k_uid[DRV_CMD_NKINDS] = {
    KORTEX_UID_SEND_TWIST_COMMAND, KORTEX_UID_STOP, KORTEX_UID_SEND_GRIPPER_COMMAND,
    KORTEX_UID_SET_SERVOING_MODE, KORTEX_UID_REFRESH_FEEDBACK, KORTEX_UID_ACTION_TOPIC,
    KORTEX_UID_READ_ALL_ACTIONS, KORTEX_UID_EXECUTE_ACTION_FROM_REFERENCE,
    KORTEX_UID_CLEAR_FAULTS, KORTEX_UID_APPLY_EMERGENCY_STOP
};

static drv_cmd_kind_t kind_of(uint32_t uid)
{
    int k;
    for (k = 0; k < DRV_CMD_NKINDS && k_uid[k] != uid; k++) {}
    return (drv_cmd_kind_t)k; /* DRV_CMD_NKINDS: not one of ours */
}

static void carry_out(shell_t *sh, const drv_out_t *out);

/* ---- Kortex completions, notifications, link ------------------------------------- */
static void on_done(void *user, uint32_t uid, int status, const kortex_frame_t *resp,
                    const kortex_error_t *err)
{
    shell_t *sh = user;
    drv_cmd_kind_t kind = kind_of(uid);
    double t = now_s();
    drv_out_t out;
    kortex_feedback_t fb;
    uint32_t h = 0;
    if (kind == DRV_CMD_NKINDS || sh->closing) return;
    if (status == 0 && kind == DRV_CMD_FEEDBACK) {
        if (kortex_dec_feedback(resp->payload, resp->payload_len, &fb) < 0)
            drv_feed_done(sh->core, t, kind, KORTEX_E_MALFORMED, NULL, &out);
        else if (drv_feed_feedback(sh->core, t, &fb, &out) != DRV_OK)
            sh->hb.rx_rejected++;
    } else if (status == 0 && kind == DRV_CMD_READ_ACTIONS) {
        if (kortex_dec_action_list(resp->payload, resp->payload_len, &sh->actions) < 0)
            drv_feed_done(sh->core, t, kind, KORTEX_E_MALFORMED, NULL, &out);
        else
            drv_feed_actions(sh->core, t, &sh->actions, &out);
    } else if (status == 0 && kind == DRV_CMD_ACTION_TOPIC) {
        if (kortex_dec_u32_msg(KORTEX_MSG_NOTIFICATION_HANDLE, resp->payload, resp->payload_len, &h) < 0)
            drv_feed_done(sh->core, t, kind, KORTEX_E_MALFORMED, NULL, &out);
        else
            drv_feed_topic(sh->core, t, h, &out);
    } else {
        drv_feed_done(sh->core, t, kind, status, err, &out);
    }
    carry_out(sh, &out);
}

static void on_notification(void *user, const kortex_frame_t *f)
{
    shell_t *sh = user;
    kortex_action_notification_t an;
    drv_out_t out;
    if (f->h.service_id != KORTEX_SVC_BASE) return; /* ActionTopic is a Base topic */
    if (kortex_dec_action_notification(f->payload, f->payload_len, &an) < 0) return;
    drv_feed_notification(sh->core, now_s(), f->h.message_id, &an, &out);
    carry_out(sh, &out);
}

static void on_link(void *user, int link, const char *reason)
{
    shell_t *sh = user;
    drv_out_t out;
    (void)reason; /* the client logs it */
    if (sh->kc == NULL || sh->closing) return;
    drv_feed_link(sh->core, now_s(), link, kortex_client_session(sh->kc), kortex_client_auth_failed(sh->kc), &out);
    carry_out(sh, &out);
}

/* ---- Carrying out what the core decided ------------------------------------------- */
static int encode(const drv_cmd_t *c, uint8_t *buf, size_t cap)
{
    switch (c->kind) {
    case DRV_CMD_TWIST: return kortex_enc_twist_command(&c->twist, buf, cap);
    case DRV_CMD_GRIPPER: return kortex_enc_gripper_command(&c->gripper, buf, cap);
    case DRV_CMD_SERVOING:
        return kortex_enc_u32_msg(KORTEX_MSG_SERVOING_MODE, KORTEX_SERVOING_SINGLE_LEVEL, buf, cap);
    case DRV_CMD_READ_ACTIONS:
        return kortex_enc_u32_msg(KORTEX_MSG_REQUESTED_ACTION_TYPE, KORTEX_ACTION_REACH_JOINT_ANGLES, buf, cap);
    case DRV_CMD_EXECUTE: return kortex_enc_action_handle(&c->handle, buf, cap);
    default: return 0; /* Empty request (ActionTopic: NotificationOptions left empty, as
                        * Kinova's examples send it) */
    }
}

static void issue(shell_t *sh, const drv_cmd_t *c)
{
    uint8_t buf[KORTEX_MSG_MAX];
    drv_out_t out;
    int n = encode(c, buf, sizeof buf), rc;
    rc = n < 0 ? n : kortex_client_call(sh->kc, k_uid[c->kind], buf, (size_t)n, 0, on_done, sh);
    if (rc >= 0) return;
    if (rc != KORTEX_E_CLOSED) log_warn("arm: %s not sent: %s", drv_cmd_name(c->kind), kortex_strerror(rc));
    drv_feed_done(sh->core, now_s(), c->kind, rc, NULL, &out);
    carry_out(sh, &out);
}

static void carry_out(shell_t *sh, const drv_out_t *out)
{
    int i;
    for (i = 0; i < out->n_log; i++) {
        if (out->log[i].level == DRV_LOG_ERROR) log_error("%s", out->log[i].text);
        else if (out->log[i].level == DRV_LOG_WARN) log_warn("%s", out->log[i].text);
        else log_info("%s", out->log[i].text);
    }
    /* State and heartbeat before the requests: a completion that fires inside a call
     * publishes a newer state, and seq must not go backwards. */
    if (out->publish_state) {
        duet_arm_state_t s = out->state;
        s.utime = clock_wall_us();
        s.feedback_utime = out->feedback_age_s < 0 ? 0 : s.utime - (int64_t)(out->feedback_age_s * 1e6);
        /* The same feedback published twice must not read a microsecond older the second
         * time (wall and monotonic clocks read apart): receivers reject time going back. */
        if (s.feedback_utime != 0 && s.feedback_utime < sh->last_fb_utime) s.feedback_utime = sh->last_fb_utime;
        sh->last_fb_utime = s.feedback_utime;
        static uint8_t buf[2048];
        int n = duet_arm_state_t_encode(buf, 0, (int)sizeof buf, &s);
        if (n > 0) bus_publish_sealed(sh->lcm, bus_ch_arm_state(sh->arm), buf, n);
    }
    bus_heartbeat_set(&sh->hb, out->hb_state, "%s", out->hb_text);
    for (i = 0; i < out->n_cmd; i++) issue(sh, &out->cmd[i]);
}

/* ---- Bus inputs -------------------------------------------------------------------- */
static void count(shell_t *sh, drv_reject_t r)
{
    if (r == DRV_OK) sh->hb.rx_messages++;
    else sh->hb.rx_rejected++;
}

static void on_twist(const char *ch, const void *msg, void *user)
{
    shell_t *sh = user;
    drv_out_t out;
    (void)ch;
    count(sh, drv_feed_twist(sh->core, now_s(), (double)clock_wall_us() * 1e-6, msg, &out));
    carry_out(sh, &out);
}

static void on_gripper(const char *ch, const void *msg, void *user)
{
    shell_t *sh = user;
    drv_out_t out;
    (void)ch;
    count(sh, drv_feed_gripper(sh->core, now_s(), msg, &out));
    carry_out(sh, &out);
}

static void on_action(const char *ch, const void *msg, void *user)
{
    shell_t *sh = user;
    drv_out_t out;
    (void)ch;
    count(sh, drv_feed_action(sh->core, now_s(), msg, &out));
    carry_out(sh, &out);
}

/* ---- Start-up ----------------------------------------------------------------------- */
static void set_rt_priority(int prio)
{
    struct sched_param sp;
    if (prio <= 0) return;
    memset(&sp, 0, sizeof sp);
    sp.sched_priority = prio;
    if (sched_setscheduler(0, SCHED_FIFO, &sp) < 0)
        log_warn("kortex.rt_priority %d: %s; running with normal scheduling", prio, strerror(errno));
}

/* The Kortex client from the config; 0, or 2 with the reason logged. */
static int open_client(shell_t *sh, const char *cred_path)
{
    kortex_client_params_t kp;
    kortex_client_callbacks_t kcb;
    char err[320];
    kortex_client_params_default(&kp);
    snprintf(kp.name, sizeof kp.name, "%s", bus_arm_name(sh->arm));
    snprintf(kp.host, sizeof kp.host, "%s", sh->cfg.arm[sh->arm].host);
    kp.port = sh->cfg.arm[sh->arm].port;
    if (cred_path) /* overrides arms.credentials_file, as duet-sim's --credentials does */
        snprintf(sh->cfg.kortex.credentials_file, sizeof sh->cfg.kortex.credentials_file, "%s", cred_path);
    if (kortex_credentials_load(sh->cfg.kortex.credentials_file, kp.username, sizeof kp.username, kp.password,
                                sizeof kp.password, err, sizeof err) < 0) {
        log_error("%s", err);
        return 2;
    }
    kp.connect_timeout_s = sh->cfg.kortex.connect_timeout;
    kp.rpc_timeout_s = sh->cfg.kortex.rpc_timeout;
    kp.keepalive_s = sh->cfg.kortex.keepalive;
    kp.inactivity_timeout_s = sh->cfg.kortex.inactivity_timeout;
    kp.session_timeout_s = sh->cfg.kortex.session_timeout;
    kp.reconnect_min_s = sh->cfg.kortex.reconnect_min;
    kp.reconnect_max_s = sh->cfg.kortex.reconnect_max;
    memset(&kcb, 0, sizeof kcb);
    kcb.user = sh;
    kcb.on_link = on_link;
    kcb.on_notification = on_notification;
    sh->kc = kortex_client_create(&kp, &kcb);
    memset(kp.password, 0, sizeof kp.password);
    if (sh->kc == NULL) {
        log_error("bad arm address %s:%d (arms.%s.host must be a numeric IPv4 address)", kp.host, kp.port,
                  bus_arm_name(sh->arm));
        return 2;
    }
    return 0;
}

/* ---- The loop ---------------------------------------------------------------------- */
static int poll_timeout_ms(const shell_t *sh)
{
    int t = kortex_client_timeout_ms(sh->kc);
    double due_ms = ceil(drv_next_due_s(sh->core, now_s()) * 1000.0);
    if (due_ms < t) t = (int)due_ms;
    return t > 100 ? 100 : t < 0 ? 0 : t;
}

/* s the arm may go on refusing the password before the driver gives up (exit 2): long
 * enough that ARM_STATE and the heartbeat carry the FAULT out first. */
#define AUTH_FAILED_EXIT_S 1.0

static int run(shell_t *sh)
{
    double auth_failed_since = -1.0;
    while (!proc_should_stop()) {
        struct pollfd pfd[2];
        int n = 0, lcm_i = -1, k;
        int lfd = lcm_get_fileno(sh->lcm);
        drv_out_t out;
        if (lfd >= 0) {
            pfd[n].fd = lfd;
            pfd[n].events = POLLIN;
            pfd[n].revents = 0;
            lcm_i = n++;
        }
        n += kortex_client_pollfd(sh->kc, &pfd[n]);
        if (poll(pfd, (nfds_t)n, poll_timeout_ms(sh)) < 0 && errno != EINTR) {
            log_error("poll: %s", strerror(errno));
            return 1;
        }
        /* Drain what is there (bounded), without blocking. */
        if (lcm_i >= 0 && (pfd[lcm_i].revents & POLLIN))
            for (k = 0; k < 64 && lcm_handle_timeout(sh->lcm, 0) > 0; k++) {}
        kortex_client_poll(sh->kc, 0);
        drv_step(sh->core, now_s(), &out);
        carry_out(sh, &out);
        bus_heartbeat_poll(&sh->hb);
        proc_watchdog();
        /* A refused password is a configuration error, not a fault to wait out: after
         * the FAULT has gone out for a while (ARM_STATE and heartbeat say why), exit 2,
         * which systemd does not restart (RestartPreventExitStatus=2) nor the launcher. */
        if (!kortex_client_auth_failed(sh->kc))
            auth_failed_since = -1.0;
        else if (auth_failed_since < 0.0)
            auth_failed_since = now_s();
        else if (now_s() - auth_failed_since >= AUTH_FAILED_EXIT_S) {
            log_error("the arm refuses the login (INVALID_PASSWORD): fix the user:password in the credentials "
                      "file (arms.credentials_file), then restart duet-kortex");
            return 2;
        }
    }
    return 0;
}

/* The command line (common/args.h). Returns 1 with *status set when main should exit. */
static int parse_args(int argc, char **argv, shell_t *sh, const char **cfg_path, const char **cred_path,
                      int *status)
{
    const char *arm_name = NULL;
    const args_opt_t opts[] = {
        { "--arm", ARGS_CHOICE, &arm_name, "left|right", "which arm this driver drives", 0, 0, "left|right", NULL },
        { "--config", ARGS_STRING, cfg_path, "PATH", "configuration file", 0, 0, NULL, NULL },
        { "--credentials", ARGS_STRING, cred_path, "FILE", "the arm's credentials (overrides arms.credentials_file)",
          0, 0, NULL, NULL },
        ARGS_END
    };
    const args_spec_t spec = { "duet-kortex",
                               "usage: duet-kortex --arm left|right [--config PATH] [--credentials FILE]\n", opts,
                               0, NULL, NULL, 0 };
    if (args_parse(&spec, argc, argv, status))
        return 1;
    sh->arm = arm_name ? bus_arm_parse(arm_name) : -1;
    if (sh->arm < 0) {
        *status = args_error(&spec, "--arm left|right is required");
        return 1;
    }
    return 0;
}

int main(int argc, char **argv)
{
    static shell_t sh; /* large (config, decode buffer): not on the stack */
    const char *cfg_path = NULL, *cred_path = NULL;
    drv_params_t dp;
    drv_out_t out;
    char err[256];
    bus_sub_t *sub[3];
    int rc, i;

    if (parse_args(argc, argv, &sh, &cfg_path, &cred_path, &rc)) return rc;
    snprintf(sh.name, sizeof sh.name, "duet-kortex-%s", bus_arm_name(sh.arm));
    log_init(sh.name, LOG_INFO);
    config_load_or_exit(cfg_path ? cfg_path : config_default_path(), &sh.cfg);
    log_set_level((log_level_t)sh.cfg.log.level);
    proc_install_signals();
    set_rt_priority(sh.cfg.kortex.rt_priority); /* before bus_open: LCM's thread inherits it */
    drv_params_from_config(&sh.cfg, sh.arm, &dp);
    sh.core = drv_create(&dp, err, sizeof err);
    if (sh.core == NULL) {
        log_error("%s", err);
        return 2;
    }
    if ((rc = open_client(&sh, cred_path)) != 0) return rc;
    /* ARM_STATE goes out sealed; twists, gripper and actions come in sealed (auth.h):
     * bus_subscribe_typed refuses the rest. */
    if (bus_auth_init(sh.cfg.bus.key_file, sh.arm ? AUTH_SENDER_KORTEX_RIGHT : AUTH_SENDER_KORTEX_LEFT, err,
                      sizeof err) != 0) {
        log_error("%s", err);
        return 2;
    }
    sh.lcm = bus_open(sh.cfg.lcm.url);
    if (sh.lcm == NULL) return 1;
    bus_heartbeat_init(&sh.hb, sh.lcm, sh.name);
    /* Bus input is untrusted: undecodable messages are counted (bus_subscribe_typed).
     * Only the newest twists matter; a short queue bounds the staleness. */
    sub[0] = bus_subscribe_typed(sh.lcm, bus_ch_arm_twist(sh.arm), duet_twist_cmd_t_get_type_info(), on_twist,
                                 &sh, &sh.hb, 8);
    sub[1] = bus_subscribe_typed(sh.lcm, bus_ch_arm_gripper(sh.arm), duet_gripper_cmd_t_get_type_info(),
                                 on_gripper, &sh, &sh.hb, 0);
    sub[2] = bus_subscribe_typed(sh.lcm, bus_ch_arm_action(sh.arm), duet_arm_action_t_get_type_info(), on_action,
                                 &sh, &sh.hb, 0);
    bus_heartbeat_set(&sh.hb, DUET_HEARTBEAT_T_STARTING, "connecting to %s", dp.where);
    log_info("arm %s at %s; deadman %.0f ms; arm stops itself after %.0f ms of silence; limits %.2f m/s %.2f rad/s",
             bus_arm_name(sh.arm), dp.where, dp.deadman_s * 1e3, sh.cfg.kortex.inactivity_timeout * 1e3,
             dp.max_linear, dp.max_angular);
    proc_ready(sh.name);
    rc = run(&sh);
    proc_stopping();
    drv_shutdown(sh.core, now_s(), &out);
    carry_out(&sh, &out);
    kortex_client_poll(sh.kc, 0);
    sh.closing = 1;
    kortex_client_destroy(sh.kc);
    sh.kc = NULL;
    bus_heartbeat_set(&sh.hb, DUET_HEARTBEAT_T_STOPPING, "stopping");
    for (i = 0; i < 3; i++) bus_unsubscribe(sh.lcm, sub[i]);
    lcm_destroy(sh.lcm);
    drv_destroy(sh.core);
    return rc;
}
