/* duet-ctl: the operator's commands to duet-control, over LCM.
 *
 *   duet-ctl [--config PATH] [--timeout S] status|enable|pause|resume|stop|estop|home|clear-faults
 *   duet-ctl [--config PATH] speed PERCENT          (10 .. 100)
 *
 * A command goes out on OPERATOR (operator_cmd_t) stamped with the wall clock, a
 * sequence number and the sender ("duet-ctl@<host>:<pid>"), and is sent again every
 * 100 ms until PLANNER_STATUS shows duet-control's verdict on it (a repeat acts once,
 * so resending is safe). It prints the resulting mode and exits 0 when taken, 1 when
 * refused or unanswered, 2 on a usage or config error. status prints the planner's
 * state and every process's heartbeat seen within 1.5 s. */
#include <inttypes.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include <lcm/lcm.h>

#include "common/args.h"
#include "common/auth.h"
#include "common/bus.h"
#include "common/clock.h"
#include "common/config.h"
#include "common/log.h"
#include "duet_arm_action_t.h"
#include "duet_heartbeat_t.h"
#include "duet_operator_cmd_t.h"
#include "duet_planner_status_t.h"

#define RESEND_US 100000   /* a lost datagram costs at most this much */

static const char *const k_cmds[] = { NULL, "enable", "pause", "resume", "stop", "home", "clear-faults", "speed",
                                      "estop" };
#define CMD_ESTOP 8   /* not a planner command: each arm's own emergency stop, then stop */
#define ESTOP_SENDS 3 /* ARM_ACTION is one datagram: sent three times, 10 ms apart */
static const char *const k_modes[] = { "disabled", "enabled", "paused", "stopped", "homing" };
static const char *const k_verdicts[] = { "taken", "refused: too old (check the clocks)", "refused: a repeat",
                                          "refused: invalid", "refused: not now" };
static const char *const k_states[] = { "IDLE", "PICK", "PICK_LOCK", "GRIP", "PLACE", "PLACE_LOCK", "UNGRIP", "DONE" };

typedef struct {
    duet_planner_status_t st;
    int have_status;
    char hb[16][160];
    int n_hb;
} seen_t;

static const char *name_of(const char *const *names, int n, int i) { return i >= 0 && i < n ? names[i] : "?"; }

static void on_status(const lcm_recv_buf_t *rb, const char *ch, const duet_planner_status_t *m, void *u)
{
    (void)rb;
    (void)ch;
    seen_t *s = u;
    if (s->have_status)
        duet_planner_status_t_decode_cleanup(&s->st);
    duet_planner_status_t *c = duet_planner_status_t_copy(m);
    s->st = *c;
    free(c);
    s->have_status = 1;
}

static void on_hb(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *u)
{
    (void)rb;
    (void)ch;
    seen_t *s = u;
    static const char *const states[] = { "starting", "ok", "degraded", "fault", "stopping" };
    char line[160];
    snprintf(line, sizeof line, "%-20s %-9s %s", m->process, name_of(states, 5, m->state), m->message);
    for (int i = 0; i < s->n_hb; i++)
        if (strncmp(s->hb[i], m->process, strlen(m->process)) == 0 && s->hb[i][strlen(m->process)] == ' ') {
            snprintf(s->hb[i], sizeof s->hb[i], "%s", line);
            return;
        }
    if (s->n_hb < 16)
        snprintf(s->hb[s->n_hb++], sizeof s->hb[0], "%s", line);
}

static void print_status(const seen_t *s)
{
    const duet_planner_status_t *st = &s->st;
    printf("cell: %s, speed %.0f %%, d_min %.3f m, sorted %d, known %d\n",
           name_of(k_modes, 5, st->operator_mode), 100.0 * st->speed_scale, st->d_min, st->objects_sorted,
           st->objects_known);
    for (int i = 0; i < 2; i++)
        printf("%-5s arm: %s%s, safety %s\n", i ? "right" : "left", name_of(k_states, 8, st->arms[i].state),
               st->arms[i].lock ? " (lock)" : "", st->arms[i].safety_reason[0] ? st->arms[i].safety_reason : "ok");
    for (int i = 0; i < s->n_hb; i++)
        printf("  %s\n", s->hb[i]);
}

/* Publishes the command sealed with the cell's key (common/auth.h); each resend is a
 * new seal of the same (sender, seq), so duet-control acts on it once. */
static void send_sealed(lcm_t *lcm, const duet_operator_cmd_t *cmd)
{
    static uint8_t buf[1024];
    int n = duet_operator_cmd_t_encode(buf, 0, (int)sizeof buf, cmd);
    if (n > 0)
        bus_publish_sealed(lcm, BUS_CH_OPERATOR, buf, n);
}

/* Waits up to timeout for a status that judged our (sender, seq); 1 when seen. */
static int wait_verdict(lcm_t *lcm, seen_t *s, const duet_operator_cmd_t *cmd, int64_t timeout_us)
{
    int64_t end = clock_mono_us() + timeout_us, next_send = 0;
    while (clock_mono_us() < end) {
        if (clock_mono_us() >= next_send) {
            send_sealed(lcm, cmd);
            next_send = clock_mono_us() + RESEND_US;
        }
        bus_handle_for(lcm, 10000);
        if (s->have_status && s->st.operator_seq == cmd->seq && s->st.operator_sender &&
            strcmp(s->st.operator_sender, cmd->sender) == 0)
            return 1;
    }
    return 0;
}

static const char k_usage[] =
    "usage: duet-ctl [--config PATH] [--timeout S] status|enable|pause|resume|stop|estop|home|clear-faults\n"
    "       duet-ctl [--config PATH] [--timeout S] speed PERCENT   (10 .. 100)\n";

static int command_of(const char *word)
{
    for (int i = 1; i <= CMD_ESTOP; i++)
        if (strcmp(word, k_cmds[i]) == 0)
            return i;
    return strcmp(word, "status") == 0 ? 0 : -1;
}

static int run(lcm_t *lcm, int cmd, double speed, double timeout_s)
{
    static seen_t seen;
    duet_planner_status_t_subscribe(lcm, BUS_CH_PLANNER_STATUS, on_status, &seen);
    duet_heartbeat_t_subscribe(lcm, BUS_CH_HEARTBEAT, on_hb, &seen);
    if (cmd == 0) {
        int64_t end = clock_mono_us() + (int64_t)(timeout_s * 1e6);
        while (clock_mono_us() < end)
            bus_handle_for(lcm, 10000);
        if (!seen.have_status) {
            printf("no PLANNER_STATUS within %.1f s: is duet-control running? (systemctl status duet-control)\n",
                   timeout_s);
            return 1;
        }
        print_status(&seen);
        return 0;
    }
    if (cmd == CMD_ESTOP) {
        /* The arms first (each driver sends the arm's own ApplyEmergencyStop), sealed as the
         * operator; then the planner's latched stop, so nothing resumes before enable. */
        for (int k = 0; k < ESTOP_SENDS; k++) {
            for (int a = 0; a < 2; a++) {
                duet_arm_action_t act = { .utime = clock_wall_us(), .arm = (int8_t)a,
                                          .action = DUET_ARM_ACTION_T_ESTOP };
                uint8_t buf[128];
                int n = duet_arm_action_t_encode(buf, 0, (int)sizeof buf, &act);
                if (n > 0)
                    bus_publish_sealed(lcm, bus_ch_arm_action(a), buf, n);
            }
            bus_handle_for(lcm, 10000);
        }
        printf("estop: sent to both drivers (clear it with 'duet-ctl clear-faults', then 'duet-ctl enable')\n");
        cmd = 4; /* stop */
    }
    char host[64] = "?", sender[128];
    gethostname(host, sizeof host - 1);
    snprintf(sender, sizeof sender, "duet-ctl@%s:%ld", host, (long)getpid());
    duet_operator_cmd_t m = { .utime = clock_wall_us(), .seq = clock_wall_us(), .sender = sender,
                              .command = (int8_t)cmd, .speed = speed };
    if (!wait_verdict(lcm, &seen, &m, (int64_t)(timeout_s * 1e6))) {
        printf("%s: no answer from duet-control within %.1f s (is it running? systemctl status duet-control)\n",
               k_cmds[cmd], timeout_s);
        return 1;
    }
    int v = seen.st.operator_verdict;
    printf("%s: %s; cell %s, speed %.0f %%\n", k_cmds[cmd], name_of(k_verdicts, 5, v),
           name_of(k_modes, 5, seen.st.operator_mode), 100.0 * seen.st.speed_scale);
    return v == 0 ? 0 : 1;
}

int main(int argc, char **argv)
{
    const char *cfg_path = config_default_path(), *pos[2] = { NULL, NULL };
    double timeout_s = 1.5, speed = 0.0;
    int npos = 0, status;
    const args_opt_t opts[] = {
        { "--config", ARGS_STRING, &cfg_path, "PATH", "configuration file", 0, 0, NULL, NULL },
        { "--timeout", ARGS_DOUBLE, &timeout_s, "S", "wait this long for duet-control's verdict (up to 60)", 0, 0,
          NULL, NULL },
        ARGS_END
    };
    const args_spec_t spec = { "duet-ctl", k_usage, opts, 2, pos, &npos, 1 };
    if (args_parse(&spec, argc, argv, &status))
        return status;
    int cmd = npos > 0 ? command_of(pos[0]) : -1;
    if (cmd < 0)
        return args_error(&spec, npos ? "unknown command '%s'" : "no command given%s", npos ? pos[0] : "");
    if (!(timeout_s > 0.0 && timeout_s <= 60.0))
        return args_error(&spec, "--timeout %g is out of range (more than 0, up to 60 s)", timeout_s);
    if (cmd == 7) {
        char *end = NULL;
        double pct = npos > 1 ? strtod(pos[1], &end) : -1.0;
        if (!end || *end || !(pct >= 10.0 && pct <= 100.0)) {
            fprintf(stderr, "duet-ctl: speed takes a percentage from 10 to 100 (e.g. 'duet-ctl speed 25')\n");
            return 2;
        }
        speed = pct / 100.0;
    } /* other commands ignore a word after them, as before: 'duet-ctl stop now' stops */
    log_init("duet-ctl", LOG_WARN);
    static duet_config_t cfg;
    config_load_or_exit(cfg_path, &cfg);
    char err[512];
    if (cmd != 0 && bus_auth_init(cfg.bus.key_file, AUTH_SENDER_OPERATOR, err, sizeof err) != 0) {
        fprintf(stderr, "duet-ctl: %s\n", err);
        return 2;
    }
    lcm_t *lcm = bus_open(cfg.lcm.url);
    if (!lcm)
        return 1;
    int rc = run(lcm, cmd, speed, timeout_s);
    lcm_destroy(lcm);
    return rc;
}
