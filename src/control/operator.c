/* operator: see operator.h. */
#include "control/operator.h"

#include <math.h>
#include <string.h>

static const char *const k_modes[] = { "disabled", "enabled", "paused", "stopped", "homing" };
static const char *const k_verdicts[] = { "taken", "stale", "repeat", "invalid", "not now" };

const char *op_mode_name(op_mode_t m)
{
    return (m >= OP_DISABLED && m <= OP_HOMING) ? k_modes[m] : "?";
}

const char *op_verdict_name(op_verdict_t v)
{
    return (v >= OP_TAKEN && v < OP_REJ_NKINDS) ? k_verdicts[v] : "?";
}

void op_init(op_gate_t *g, const op_params_t *p, int start_enabled)
{
    memset(g, 0, sizeof *g);
    g->p = *p;
    g->mode = start_enabled ? OP_ENABLED : OP_DISABLED;
    g->speed_scale = 1.0;
    g->last_taken_seq = -1;
}

/* 1 if (sender, seq) was seen already: seq must grow per sender. A sender that starts
 * again from a lower seq is a new duet-ctl run only when its stamp is fresh, which the
 * caller checked first, so a lower seq is taken and restarts that sender's count. */
static int repeat_of(op_gate_t *g, const char *sender, int64_t seq)
{
    for (int i = 0; i < g->n_senders; i++) {
        if (strcmp(g->sender[i], sender) != 0)
            continue;
        if (seq == g->last_seq[i])
            return 1;
        g->last_seq[i] = seq;
        return 0;
    }
    int slot = g->n_senders < OP_MAX_SENDERS ? g->n_senders++ : g->evict++ % OP_MAX_SENDERS;
    strncpy(g->sender[slot], sender, OP_SENDER_MAX - 1);
    g->sender[slot][OP_SENDER_MAX - 1] = '\0';
    g->last_seq[slot] = seq;
    return 0;
}

/* The mode a command leads to from `from`, or -1 when it does not apply now. */
static int next_mode(op_mode_t from, int cmd)
{
    switch (cmd) {
    case OP_CMD_ENABLE: return OP_ENABLED;            /* also clears a latched stop */
    case OP_CMD_STOP:   return OP_STOPPED;            /* from anywhere, at once */
    case OP_CMD_PAUSE:  return from == OP_ENABLED ? OP_PAUSED : from == OP_PAUSED ? OP_PAUSED : -1;
    case OP_CMD_RESUME: return from == OP_PAUSED ? OP_ENABLED : from == OP_ENABLED ? OP_ENABLED : -1;
    case OP_CMD_HOME:   return from == OP_ENABLED ? -1 : OP_HOMING;  /* pause or stop first */
    case OP_CMD_CLEAR_FAULTS: case OP_CMD_SPEED: return from;
    default: return -1;
    }
}

op_verdict_t op_command(op_gate_t *g, const char *sender, int64_t seq, int cmd, double speed,
                        double age_s)
{
    op_verdict_t v = OP_TAKEN;
    int to = -1;
    if (!sender || !sender[0] || seq < 0 || cmd < OP_CMD_ENABLE || cmd > OP_CMD_SPEED ||
        (cmd == OP_CMD_SPEED && !(speed >= g->p.speed_min && speed <= 1.0)))
        v = OP_REJ_INVALID;
    else if (!isfinite(age_s) || age_s > g->p.max_age_s || age_s < -g->p.clock_skew_s)
        v = OP_REJ_STALE;
    else if (repeat_of(g, sender, seq))
        v = OP_REJ_REPEAT;
    else if ((to = next_mode(g->mode, cmd)) < 0)
        v = OP_REJ_NOT_NOW;
    if (v != OP_TAKEN) {
        g->rejected[v]++;
        return v;
    }
    g->mode = (op_mode_t)to;
    if (cmd == OP_CMD_SPEED)
        g->speed_scale = speed;
    if (cmd == OP_CMD_CLEAR_FAULTS)
        g->clear_faults_pending = 1;
    if (cmd == OP_CMD_HOME)
        g->home_pending = 1;
    if (cmd == OP_CMD_STOP)
        g->stop_pending = 1;
    g->accepted++;
    g->last_taken_seq = seq;
    g->last_taken_cmd = cmd;
    strncpy(g->last_taken_sender, sender, OP_SENDER_MAX - 1);
    g->last_taken_sender[OP_SENDER_MAX - 1] = '\0';
    return OP_TAKEN;
}

int op_moves(const op_gate_t *g) { return g->mode == OP_ENABLED; }

int op_take_action(op_gate_t *g)
{
    /* arm_action_t: HOME = 1, STOP = 2, CLEAR_FAULTS = 3. A stop goes first. */
    if (g->stop_pending) {
        g->stop_pending = 0;
        return 2;
    }
    if (g->clear_faults_pending) {
        g->clear_faults_pending = 0;
        return 3;
    }
    if (g->home_pending) {
        g->home_pending = 0;
        return 1;
    }
    return 0;
}
