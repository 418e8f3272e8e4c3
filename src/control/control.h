/* control: every decision of duet-control in one deterministic object, fed by
 * timestamped inputs. No LCM calls, no I/O, no clock reads, no allocation after
 * control_create: the process shell (main.c) validates nothing itself, it hands each
 * decoded message and its monotonic receive time to control_feed_*(), calls
 * control_step() at the loop rate and publishes what it returns. Replaying the same
 * sequence of (time, message) events therefore reproduces every command exactly.
 *
 * Frames (docs/paper.md section 5): "world" is the left base frame. Detections carry
 * xyz_base_left (mapped to world by cell.world_from_left). Arm states are in each arm's
 * own base; commands go out in each arm's own base (the right arm's twist rotated by
 * R_rl, Eq. 21). PLANNER_STATUS vectors are world frame.
 *
 * Threading: one thread owns a control_t.
 */
#ifndef DUET_CONTROL_H
#define DUET_CONTROL_H

#include <stdint.h>

#include "common/config.h"
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "duet_gripper_cmd_t.h"
#include "duet_planner_status_t.h"
#include "duet_twist_cmd_t.h"
#include "duet_operator_cmd_t.h"
#include "duet_arm_action_t.h"
#include "control/operator.h"

typedef struct control control_t;

/* Why an input was rejected (CONTROL_OK = accepted). */
typedef enum {
    CONTROL_OK = 0,
    CONTROL_REJ_WRONG_ARM = 1,   /* arm field does not match the channel */
    CONTROL_REJ_NONFINITE = 2,   /* NaN or inf in a field used */
    CONTROL_REJ_ABSURD = 3,      /* finite but outside any physical range */
    CONTROL_REJ_TOO_MANY = 4,    /* more detections than ALLOC_MAX_DETS */
    CONTROL_REJ_DUPLICATE = 5,   /* the same arm state again (same seq, same feedback) */
    CONTROL_REJ_NKINDS = 6
} control_reject_t;

typedef struct {
    int64_t ticks;
    int64_t rx_state[2], rx_detections;
    int64_t rejected[CONTROL_REJ_NKINDS];   /* messages, by reason */
    int64_t rejected_detections;            /* single detections skipped in accepted lists */
    int64_t implausible_detections;         /* of those: outside the pick region, nearer a base
                                               than reach_min, or a size no part has */
    int64_t sender_restarts[2];             /* arm states whose seq or feedback time went back */
    int64_t safety_stops[2];                /* ticks an arm spent in SAFETY_STOP */
    int64_t placed, grasp_failures, aborts;
    int64_t adopted[2];                     /* parts found in a gripper at start, carried on */
    double  no_progress_s;                  /* s of planner time without a placement while
                                               parts are pending and the cell may move */
    int     stuck;                          /* no_progress_s >= control.no_progress_s */
    double  d_min_seen;                     /* m, smallest d_min since start (1e9 before) */
} control_stats_t;

/* What one tick sends. Commands are always filled (a stopped arm gets a zero twist);
 * the shell publishes twist[] every tick, gripper[] when send_gripper[i], status when
 * send_status. status.arms[i].safety_reason points to static strings. The shell fills
 * status.tick_us (compute time) itself. */
typedef struct {
    duet_twist_cmd_t      twist[2];
    duet_gripper_cmd_t    gripper[2];
    int                   send_gripper[2];
    int                   send_twist;      /* 0 while the arms run their own Home action */
    duet_arm_action_t     action[2];       /* operator's stop, home, clear faults ... */
    int                   send_action[2];  /* ... forwarded once to each driver */
    int                   send_status;
    duet_planner_status_t status;
} control_out_t;

/* Builds the planner from a loaded config. Returns NULL (and a reason in err) when a
 * parameter is unusable. The caller owns the result: control_destroy(). */
control_t *control_create(const duet_config_t *cfg, char *err, int err_len);
void       control_destroy(control_t *c);   /* NULL is fine */

/* Inputs. arm is the channel's arm (0 left, 1 right); t_us is the monotonic receive
 * time (us). Return CONTROL_OK or the reason the message was rejected (counted). */
control_reject_t control_feed_arm_state(control_t *c, int arm, const duet_arm_state_t *m,
                                        int64_t t_us);
control_reject_t control_feed_detections(control_t *c, const duet_detection_list_t *m,
                                         int64_t t_us);

/* One tick at monotonic time t_us; utime is the wall clock stamped on the outputs, and
 * the clock the arms' feedback_utime is on (the tool is moved on for its age). Each
 * tick advances the planner's time by one period (control_period_us), whatever t_us
 * says: the shell calls it once per period. */
void control_step(control_t *c, int64_t t_us, int64_t utime, control_out_t *out);

const control_stats_t *control_stats(const control_t *c);
/* 1 while the cell makes no progress (control_stats: stuck), with one line for the log
 * and the heartbeat in msg: "no progress for N s: K parts known, M placed" (K: parts
 * pending, ", A given up" when some were abandoned). 0 (msg "") otherwise. */
int control_no_progress(const control_t *c, char *msg, int msg_len);
const char *control_reject_name(control_reject_t r);
/* An operator command (duet-ctl); age_s is now minus its own stamp (s). The verdict
 * and the resulting mode go out in PLANNER_STATUS. */
op_verdict_t control_feed_operator(control_t *c, const duet_operator_cmd_t *m, double age_s);
const op_gate_t *control_operator(const control_t *c);
/* The loop period (us): 1e6 / control.rate_hz, rounded. control.c owns it: the shell's
 * fixed-rate loop (main.c), --replay of an lcm-logger log and the benchmarks all tick
 * at this period, and every duration the planner times (FSM dwell, gripper and pick
 * timeouts, the gripper refresh) is counted in ticks of exactly this length. */
int64_t control_period_us(const control_t *c);
/* Benchmark only (test/bench/bench_cell, simulation): the safety layer's separation
 * stop and slow-down off (safety_params_t.separation_off), to see what the planner does
 * alone. No config key and no process calls it. */
void control_bench_separation_off(control_t *c);
/* Arm (0/1)'s grip phase (fsm_grip_phase_t; meaningful while in GRIP, and FSM_GRIP_LIFT
 * while it lifts in PLACE: fsm_lifting), for the bench. */
int  control_grip_phase(const control_t *c, int arm);

#endif
