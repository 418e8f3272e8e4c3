/* operator: the operator's gate on motion. Pure: no bus, no I/O, no allocation; time
 * in seconds on the caller's monotonic clock.
 *
 * The cell moves only while an operator has enabled it. Commands come from duet-ctl
 * (operator_cmd_t on OPERATOR) and are judged here: by their own stamp (an old command
 * in a socket's backlog must not enable anything) and by (sender, seq) (a repeat or a
 * replay acts once). The gate's answer per tick is how motion may go:
 *
 *   DISABLED  nothing moves (the real cell starts here, also after a planner restart)
 *   ENABLED   the planner works, at speed_scale of the configured limits
 *   PAUSED    holds still: no new motion, no gripper change; resume goes on
 *   STOPPED   both arms halted at once; latched until enable
 *   HOMING    the drivers run the arms' own Home action; the planner sends no twist
 *             (a twist would cancel the action) until stop or enable
 *
 * Ownership: op_gate_t is the caller's (a plain struct, no pointers inside). */
#ifndef DUET_CONTROL_OPERATOR_H
#define DUET_CONTROL_OPERATOR_H

#include <stdint.h>

typedef enum { OP_DISABLED = 0, OP_ENABLED = 1, OP_PAUSED = 2, OP_STOPPED = 3, OP_HOMING = 4 } op_mode_t;

/* Mirrors operator_cmd_t's command constants. */
typedef enum {
    OP_CMD_ENABLE = 1, OP_CMD_PAUSE = 2, OP_CMD_RESUME = 3, OP_CMD_STOP = 4,
    OP_CMD_HOME = 5, OP_CMD_CLEAR_FAULTS = 6, OP_CMD_SPEED = 7
} op_cmd_kind_t;

/* Why a command was not taken (OP_TAKEN = it was). */
typedef enum {
    OP_TAKEN = 0, OP_REJ_STALE, OP_REJ_REPEAT, OP_REJ_INVALID, OP_REJ_NOT_NOW, OP_REJ_NKINDS
} op_verdict_t;

#define OP_SENDER_MAX 64
#define OP_MAX_SENDERS 8   /* distinct senders remembered for repeat detection */

typedef struct {
    double max_age_s;      /* a command older than this by its own stamp is stale */
    double clock_skew_s;   /* tolerated stamp in the future */
    double speed_min;      /* lowest speed_scale (0.1 = 10 %) */
} op_params_t;

typedef struct {
    op_params_t p;
    op_mode_t mode;
    double speed_scale;                 /* 0.1 .. 1 of the configured limits */
    int64_t last_seq[OP_MAX_SENDERS];
    char sender[OP_MAX_SENDERS][OP_SENDER_MAX];
    int n_senders, evict;
    int64_t accepted, rejected[OP_REJ_NKINDS];
    /* The latest taken command, for PLANNER_STATUS and the log. */
    int64_t last_taken_seq;
    char last_taken_sender[OP_SENDER_MAX];
    int last_taken_cmd;
    int clear_faults_pending;           /* taken clear-faults not yet forwarded */
    int home_pending;                   /* taken home not yet forwarded */
    int stop_pending;                   /* taken stop not yet forwarded */
} op_gate_t;

/* start_enabled: the simulated cell may enable itself; the real cell never does. */
void op_init(op_gate_t *g, const op_params_t *p, int start_enabled);

/* Judges one command. age_s: now minus the command's own stamp (s, may be negative).
 * speed is used by OP_CMD_SPEED only (0..1]. */
op_verdict_t op_command(op_gate_t *g, const char *sender, int64_t seq, int cmd, double speed,
                        double age_s);

/* Planner motion allowed this tick, and its task logic may advance. */
int op_moves(const op_gate_t *g);
/* The arm action to forward to the drivers now (ARM_ACTION_*: arm_action_t's HOME,
 * STOP, CLEAR_FAULTS), 0 when none; each taken command is forwarded once. */
int op_take_action(op_gate_t *g);

const char *op_mode_name(op_mode_t m);
const char *op_verdict_name(op_verdict_t v);

#endif
