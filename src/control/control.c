/* control: see control.h. One tick (control_step) runs nine named stages in order on
 * one tick_t: sense (FK of both arms, the full inter-arm distance matrix), allocate
 * (task allocation), grasp (the FSM's inputs), adopt (once per arm after a start: the
 * arm as it is found, fsm_adopt), fsm (the priority FSM and its task events), progress
 * (time without a placement), motion (iAPF linear and PD angular velocity), safety (the safety layer),
 * emit (the frame change to each arm's base, gripper commands, PLANNER_STATUS). The
 * planning cores themselves are in src/plan, each built from its own config section. */
#include "control/control.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plan/alloc.h"
#include "core/armdist.h"
#include "plan/fsm.h"
#include "plan/grasp.h"
#include "plan/iapf.h"
#include "core/kin.h"
#include "plan/pd.h"
#include "plan/safety.h"
#include "control/operator.h"

typedef struct {
    int     have;            /* a state was accepted */
    int64_t t_rx;            /* us, monotonic receive time of the latest */
    int64_t seq;
    int64_t feedback_utime;
    double  q[KIN_NJ];
    int     has_twist;
    double  twist[6];        /* own base */
    double  gripper;
    int     ok;              /* connected, fresh, not faulted */
    v3_t    tool_w;          /* world, from FK at the latest state */
    iapf_vel_t vel;          /* world-frame tool velocity */
} arm_in_t;

/* A grasp yaw chosen for a track, kept while the track's yaw stays within
 * GRASP_RECHOOSE_YAW of the yaw it was chosen for (detections jitter; equivalent
 * yaws a period apart must not flip the wrist to and fro). */
typedef struct {
    int    obj_id;                    /* -1: none chosen */
    double obj_yaw;                   /* rad, the track's yaw when chosen */
    double yaw;                       /* rad, the chosen tool yaw */
} yaw_choice_t;

struct control {
    duet_config_t cfg;
    iapf_params_t ip;
    pd_params_t   pp;
    fsm_params_t  fp;
    safety_params_t sp;
    alloc_t       alloc;
    fsm_arm_t     fsm[2];
    pd_state_t    pd[2];
    arm_in_t      in[2];
    tf_t          world_from_base[2];
    m3_t          base_from_world_R[2];
    double        world_yaw_of_left;  /* rad: world_from_left as a yaw */
    int64_t       det_t_rx;           /* us; 0 = none yet */
    int           have_det;
    int64_t       period_us;
    int           status_every;
    v3_t          v_prev[2], w_prev[2]; /* world, last command sent */
    v3_t          v_plan[2], w_plan[2]; /* world, last planner command (before safety) */
    double        hold_yaw[2];
    int           resting[2];         /* iapf_rest: the arm rests near its equilibrium */
    yaw_choice_t  grasp[2];           /* the claimed part's grasp yaw */
    yaw_choice_t  next[2];            /* the next part's, while the arm still carries one */
    int           hold_yaw_set[2];
    double        grip_sent[2];
    int64_t       grip_sent_tick[2];
    int64_t       seq;
    op_gate_t     op;                 /* what the operator allows */
    op_verdict_t  op_verdict;         /* of the latest operator command */
    int64_t       op_seq;             /* its seq, -1 none */
    char          op_sender[OP_SENDER_MAX];
    int           adopt_seen[2];      /* the arm's first inputs went to fsm_adopt */
    int64_t       progress_tick;      /* tick of the last progress (or reset) */
    int64_t       progress_placed;    /* placements counted then */
    control_stats_t st;
};

static const char *k_rej_names[CONTROL_REJ_NKINDS] = { "ok", "wrong arm", "non-finite",
                                                      "absurd value", "too many", "duplicate" };

const char *control_reject_name(control_reject_t r)
{
    return (r >= 0 && r < CONTROL_REJ_NKINDS) ? k_rej_names[r] : "?";
}

int64_t control_period_us(const control_t *c) { return c->period_us; }
const control_stats_t *control_stats(const control_t *c) { return &c->st; }
void control_bench_separation_off(control_t *c) { c->sp.separation_off = 1; }
int control_grip_phase(const control_t *c, int arm)
{
    const fsm_arm_t *a = &c->fsm[arm & 1];
    return fsm_lifting(a) ? FSM_GRIP_LIFT : a->phase;
}

control_t *control_create(const duet_config_t *cfg, char *err, int err_len)
{
    control_t *c = calloc(1, sizeof *c);
    if (!c) {
        snprintf(err, (size_t)err_len, "out of memory");
        return NULL;
    }
    c->cfg = *cfg;
    const double rate = cfg->control.rate_hz;
    /* Each planning core takes its own config section. */
    iapf_from_config(cfg, &c->ip);
    if (iapf_params_check(&c->ip) != 0) {
        snprintf(err, (size_t)err_len, "control: iapf parameters out of range (apf_d0 must exceed d_floor)");
        free(c);
        return NULL;
    }
    pd_from_config(cfg, &c->pp);
    fsm_from_config(cfg, &c->fp);
    safety_from_config(cfg, &c->sp);
    for (int i = 0; i < 2; i++) {
        c->world_from_base[i] = config_world_from_base(cfg, i);
        c->base_from_world_R[i] = m3_transpose(c->world_from_base[i].R);
    }
    m3_t Rl = cfg->cell.world_from_left.R;
    c->world_yaw_of_left = atan2(Rl.m[1][0], Rl.m[0][0]);
    alloc_params_t ap;
    alloc_from_config(cfg, &ap);
    alloc_init(&c->alloc, &ap);

    fsm_init(c->fsm);
    /* The arms are found standing (at start, or halted by the deadman after a restart):
     * they start at rest (iapf.h) and move when the field asks more than rest_release.
     * Not resting, two idle arms at home were pushed apart by their repulsion from the
     * first tick and turned back by the first pick (bench-cell, issue 13). */
    c->resting[0] = c->resting[1] = 1;
    for (int i = 0; i < 2; i++) {
        pd_reset(&c->pd[i]);
        iapf_vel_reset(&c->in[i].vel);
        c->grip_sent[i] = -1.0;
        c->grasp[i].obj_id = c->next[i].obj_id = -1;
        c->grip_sent_tick[i] = -1000000;   /* never sent: due at the first tick */
    }
    c->period_us = (int64_t)(1e6 / rate + 0.5);
    if (c->period_us < 1)
        c->period_us = 1;
    double se = rate / (cfg->control.status_hz > 0.0 ? cfg->control.status_hz : rate);
    c->status_every = se < 1.0 ? 1 : (int)(se + 0.5);
    c->st.d_min_seen = 1e9;
    /* Operator commands older than this by their own stamp are refused (s): a person
     * waits about a second for an answer; a backlog replayed later must not act. */
    const op_params_t opp = { .max_age_s = 1.0, .clock_skew_s = cfg->safety.clock_skew, .speed_min = 0.1 };
    op_init(&c->op, &opp, cfg->control.start_enabled);
    c->op_seq = -1;
    return c;
}

void control_destroy(control_t *c) { free(c); }

/* ---------------------------------------------------------------------------- inputs */

static int all_finite(const double *x, int n)
{
    for (int i = 0; i < n; i++)
        if (!isfinite(x[i]))
            return 0;
    return 1;
}

static int all_within(const double *x, int n, double lim)
{
    for (int i = 0; i < n; i++)
        if (fabs(x[i]) > lim)
            return 0;
    return 1;
}

static control_reject_t reject(control_t *c, control_reject_t r)
{
    c->st.rejected[r]++;
    return r;
}

control_reject_t control_feed_arm_state(control_t *c, int arm, const duet_arm_state_t *m,
                                        int64_t t_us)
{
    if (arm < 0 || arm > 1 || !m || m->arm != arm)
        return reject(c, CONTROL_REJ_WRONG_ARM);
    if (!all_finite(m->q, 6) || !all_finite(m->qd, 6) || !isfinite(m->gripper) ||
        (m->has_twist && !all_finite(m->tool_twist, 6)))
        return reject(c, CONTROL_REJ_NONFINITE);
    /* Joint angles are normalised to (-pi, pi]; speeds beyond 10 rad/s, twists beyond
     * 5 m/s or rad/s and gripper readings far outside 0..1 are not an arm. */
    if (!all_within(m->q, 6, M3D_PI + 1e-3) || !all_within(m->qd, 6, 10.0) ||
        m->gripper < -0.2 || m->gripper > 1.2 ||
        (m->has_twist && !all_within(m->tool_twist, 6, 5.0)) ||
        m->link < 0 || m->link > 2)
        return reject(c, CONTROL_REJ_ABSURD);
    arm_in_t *a = &c->in[arm];
    /* An exact repeat is dropped. Any other step back in seq or feedback time is a new
     * sender life (a restarted driver counts from 0 again), not an old message: refusing
     * it would lock the real driver out for as long as its predecessor had run, and one
     * message with a huge seq would lock it out for good. */
    if (a->have && m->seq == a->seq && m->feedback_utime == a->feedback_utime)
        return reject(c, CONTROL_REJ_DUPLICATE);
    if (a->have && (m->seq <= a->seq || m->feedback_utime < a->feedback_utime)) {
        c->st.sender_restarts[arm]++;
        iapf_vel_reset(&a->vel);   /* no velocity across two senders' clocks */
    }
    a->have = 1;
    a->t_rx = t_us;
    a->seq = m->seq;
    a->feedback_utime = m->feedback_utime;
    memcpy(a->q, m->q, sizeof a->q);
    a->has_twist = m->has_twist ? 1 : 0;
    memcpy(a->twist, m->tool_twist, sizeof a->twist);
    a->gripper = m->gripper;
    a->ok = m->link == DUET_ARM_STATE_T_LINK_CONNECTED && m->fresh && !m->faulted;
    /* Tool velocity: the arm's twist when it reports one, else FK differences over the
     * arm's own feedback clock (receive times jitter with the bus). */
    tf_t tool = tf_mul(c->world_from_base[arm], kin_fk(a->q, KIN_TOOL_GRIPPER, NULL));
    a->tool_w = tool.t;
    v3_t tw, *twp = NULL;
    if (a->has_twist) {
        tw = tf_rotate(c->world_from_base[arm], v3(a->twist[0], a->twist[1], a->twist[2]));
        twp = &tw;
    }
    int64_t ts = m->feedback_utime > 0 ? m->feedback_utime : t_us;
    iapf_vel_update(&a->vel, &c->ip, a->tool_w, ts, twp);
    c->st.rx_state[arm]++;
    return CONTROL_OK;
}

/* Smallest part width a detection may report (m): under an M6 thread's 6 mm by a margin. */
#define DET_SIZE_MIN_M 0.002

/* A part the cell could hold: in the pick region (world), not nearer either base than
 * reach_min (a phantom there drives the arm into its joint limits), and no wider than
 * the gripper opens. */
static int detection_plausible(const control_t *c, v3_t xyz, double size)
{
    const duet_config_t *cfg = &c->cfg;
    v3_t lo = cfg->control.pick_min, hi = cfg->control.pick_max;
    if (xyz.x < lo.x || xyz.x > hi.x || xyz.y < lo.y || xyz.y > hi.y || xyz.z < lo.z || xyz.z > hi.z)
        return 0;
    for (int i = 0; i < 2; i++) {
        v3_t b = c->world_from_base[i].t;
        if (hypot(xyz.x - b.x, xyz.y - b.y) < cfg->control.reach_min)
            return 0;
    }
    return size >= DET_SIZE_MIN_M && size <= cfg->control.gripper_stroke;
}

control_reject_t control_feed_detections(control_t *c, const duet_detection_list_t *m,
                                         int64_t t_us)
{
    if (!m || m->num < 0)
        return reject(c, CONTROL_REJ_ABSURD);
    if (m->num > ALLOC_MAX_DETS)
        return reject(c, CONTROL_REJ_TOO_MANY);
    alloc_det_t dets[ALLOC_MAX_DETS];
    int n = 0;
    for (int i = 0; i < m->num; i++) {
        const duet_detection_t *d = &m->detections[i];
        if (!all_finite(d->xyz_base_left, 3) || !isfinite(d->yaw) || !isfinite(d->size) ||
            !isfinite(d->score) || !all_within(d->xyz_base_left, 3, 5.0) || d->score < 0.0f ||
            d->score > 1.0f || d->size < 0.0 || d->size > 1.0 || d->cls < 0 || d->cls > 2) {
            c->st.rejected_detections++;
            continue;
        }
        if (d->cls == DUET_DETECTION_T_CLASS_REFERENCE)
            continue; /* the background class trained as negatives: never picked */
        v3_t xyz = tf_apply(c->cfg.cell.world_from_left, v3_from_array(d->xyz_base_left));
        if (!detection_plausible(c, xyz, d->size)) {
            c->st.rejected_detections++;
            c->st.implausible_detections++;
            continue;
        }
        alloc_det_t *o = &dets[n++];
        o->xyz = xyz;
        o->yaw = d->yaw + c->world_yaw_of_left;
        o->size = d->size;
        o->cls = d->cls;
    }
    alloc_update(&c->alloc, dets, n, t_us);
    c->det_t_rx = t_us;
    c->have_det = 1;
    c->st.rx_detections++;
    return CONTROL_OK;
}

op_verdict_t control_feed_operator(control_t *c, const duet_operator_cmd_t *m, double age_s)
{
    const char *sender = m && m->sender ? m->sender : "";
    op_verdict_t v = m ? op_command(&c->op, sender, m->seq, m->command, m->speed, age_s) : OP_REJ_INVALID;
    /* A retransmission of the command answered last (duet-ctl resends until it sees
     * the answer, and a loaded bus can bring the answer after the resend) acts never,
     * but the answer to (sender, seq) stays the first one: "repeat" in its place would
     * tell the operator a command that was taken had been refused. */
    if (v == OP_REJ_REPEAT && m->seq == c->op_seq && strcmp(sender, c->op_sender) == 0)
        return v;
    c->op_verdict = v;
    c->op_seq = m ? m->seq : -1;
    snprintf(c->op_sender, sizeof c->op_sender, "%s", sender);
    return v;
}

const op_gate_t *control_operator(const control_t *c) { return &c->op; }

/* ------------------------------------------------------------------------------ tick */

/* Fixed policy of the tick, by stage (the tunable gains, tolerances and limits are
 * config keys, control.* and safety.*). */
/* grasp: an object's grasp yaw is chosen once, and again only when its detected yaw
 * moves by more than this (rad, about 11 deg): re-choosing every tick could flip
 * between equivalent yaws as the arm moves. */
static const double GRASP_RECHOOSE_YAW = 0.2;
/* fsm: over its part the arm hides it from the overhead camera; from within this
 * horizontal distance (m) in PICK_LOCK the part's track is latched, so the occlusion
 * does not count as the part vanishing (a part really taken away then shows as a failed
 * grasp). */
static const double TRACK_LATCH_XY = 0.06;
/* motion: tilt first: while the tool is more than this (rad, about 17 deg) off vertical
 * only straighten it, holding the current yaw. A yaw turn about the world z axis with a
 * tilted tool is not a joint-6 turn, and the arm's IK answers it by swinging joints 1-5
 * (seen with the simulator's firmware model). */
static const double TILT_FIRST = 0.3;
/* emit: the gripper command goes out on change and at least this often (s), so that a
 * restarted driver learns it. */
static const double GRIPPER_REFRESH_S = 0.5;
/* m: within this of the base's z axis an azimuth is undefined (no joint-1 turn). */
static const double AZIMUTH_MIN_R = 1e-3;

/* What one tick computes, stage by stage (world frame). */
typedef struct {
    double       dt;                 /* s, one control period */
    int          have_both;          /* both arms have reported */
    int          moves;              /* the operator's gate: 0 = no new task, no FSM step
                                        (the gripper keeps what it holds), no motion */
    v3_t         pts[2][KIN_NPTS];   /* sense: chain points */
    tf_t         tool[2];            /* sense: tool poses */
    double       J[2][6][KIN_NJ];    /* sense: tool Jacobians (own base) */
    armdist_t    ad;                 /* sense: the inter-arm distance matrix */
    double       d_min;              /* m, sense: -1 without both arms */
    fsm_arm_in_t fin[2];             /* grasp: the FSM's inputs */
    int          next_valid[2];      /* grasp: next_yaw holds (control.wrist_turn) */
    double       next_yaw[2];        /* rad, grasp: the grasp yaw of the part the arm will
                                        claim next, for its wrist while it carries */
    v3_t         v[2], w[2];         /* motion: planner command (m/s, rad/s) */
    iapf_forces_t F[2];              /* motion: the force field's terms */
    double       goal_yaw[2];        /* rad, motion: the yaw the PD turns to */
    double       d_stop, d_slow;     /* m, safety */
    safety_out_t so[2];              /* safety: the commands that go out */
} tick_t;

static void v3_out(double d[3], v3_t v) { v3_to_array(v, d); }

static double period_of_class(int cls)
{
    return cls == DUET_DETECTION_T_CLASS_BOLT ? PD_PERIOD_BOLT
         : cls == DUET_DETECTION_T_CLASS_NUT ? PD_PERIOD_NUT : PD_PERIOD_NONE;
}

/* Change of the arm's azimuth about its base z axis (rad) from `from` to `to` (world
 * points): what joint 1 turns through between them. */
static double azimuth_change(const control_t *c, int arm, v3_t to, v3_t from)
{
    tf_t bw = tf_inverse(c->world_from_base[arm]);
    v3_t a = tf_apply(bw, from), b = tf_apply(bw, to);
    if (hypot(a.x, a.y) < AZIMUTH_MIN_R || hypot(b.x, b.y) < AZIMUTH_MIN_R)
        return 0.0;
    return ang_wrap(atan2(b.y, b.x) - atan2(a.y, a.x));
}

/* Joint 6 per unit of tool yaw: -1 with the tool down, +1 up (pd.h). */
static double q6_per_yaw(const tf_t *tool) { return tool->R.m[2][2] < 0.0 ? -1.0 : 1.0; }

/* Joint 6 (rad) once the arm reaches `goal` with its current tool yaw. */
static double q6_at(const control_t *c, int i, const tf_t *tool, v3_t goal)
{
    return c->in[i].q[5] - q6_per_yaw(tool) * azimuth_change(c, i, goal, tool->t);
}

/* s: the age of arm i's feedback at the tick (utime, wall clock us), within
 * 0 .. safety.state_max_age (older stops the arm anyway). */
static double feedback_age(const control_t *c, int i, int64_t utime)
{
    const arm_in_t *a = &c->in[i];
    double age = a->feedback_utime > 0 ? (double)(utime - a->feedback_utime) * 1e-6 : 0.0;
    return age > 0.0 ? fmin(age, c->cfg.safety.state_max_age) : 0.0;
}

/* sense: kinematics of both arms in the world frame and the inter-arm distances. The
 * tool's position is where the feedback puts it now: moved on by its velocity for the
 * feedback's age. A loaded machine delivers ARM_STATE 30 ms late; at 0.15 m/s that is
 * 4.5 mm, and braking for the part from the old position overshot it by as much (the
 * fingers then closed beside the part). The links, for the inter-arm distance, stay
 * as measured. */
static void stage_sense(control_t *c, int64_t utime, tick_t *k)
{
    for (int i = 0; i < 2; i++) {
        arm_in_t *a = &c->in[i];
        if (a->have) {
            kin_chain_points(a->q, KIN_TOOL_GRIPPER, c->world_from_base[i], k->pts[i]);
            k->tool[i] = tf_mul(c->world_from_base[i], kin_fk(a->q, KIN_TOOL_GRIPPER, NULL));
            k->tool[i].t = v3_add(k->tool[i].t, v3_scale(a->vel.v, feedback_age(c, i, utime)));
            kin_jacobian(a->q, KIN_TOOL_GRIPPER, k->J[i]);
        } else {
            for (int p = 0; p < KIN_NPTS; p++)
                k->pts[i][p] = c->world_from_base[i].t;
            k->tool[i] = c->world_from_base[i];
            memset(k->J[i], 0, sizeof k->J[i]);
        }
        if (!c->hold_yaw_set[i] && a->have) {
            c->hold_yaw[i] = pd_tool_yaw(k->tool[i].R);
            c->hold_yaw_set[i] = 1;
        }
    }
    armdist_compute(k->pts[0], k->pts[1], c->cfg.control.first_seg, &k->ad);
    k->d_min = k->have_both ? k->ad.d_min : -1.0;
    if (k->have_both && k->d_min < c->st.d_min_seen)
        c->st.d_min_seen = k->d_min;
}

/* allocate: track timeouts, then claims for the idle arms (none while the operator
 * holds the cell). */
static void stage_allocate(control_t *c, int64_t t_us, const tick_t *k)
{
    int lost[2], free_arm[2], claimed[2];
    alloc_expire(&c->alloc, t_us, lost);
    v3_t tool_pos[2] = { k->tool[0].t, k->tool[1].t };
    for (int i = 0; i < 2; i++)
        free_arm[i] = k->moves && c->in[i].have && c->adopt_seen[i] && c->fsm[i].state == FSM_IDLE &&
                      c->fsm[i].adopt == FSM_ADOPT_NONE;
    alloc_assign(&c->alloc, free_arm, tool_pos, t_us, claimed);
}

/* grasp: the tool yaw for grasping track t at target (m, world), from the tool's yaw now
 * (rad), cached in ch. */
static double grasp_yaw_of(control_t *c, int i, const tf_t *tool, const alloc_track_t *t, v3_t target,
                           double tool_yaw, yaw_choice_t *ch)
{
    const duet_config_t *cfg = &c->cfg;
    double period = period_of_class(t->cls);
    double dyaw = t->yaw - ch->obj_yaw;
    dyaw = dyaw - period * floor(dyaw / period + 0.5);
    if (ch->obj_id != t->id || fabs(dyaw) > GRASP_RECHOOSE_YAW) {
        /* Joint 6 at the grasp, predicted from the azimuth change (grasp.h); the fingers
         * close clear of the neighbours. */
        double lo[KIN_NJ], hi[KIN_NJ], nb[GRASP_NB_MAX][2];
        kin_joint_limits(lo, hi);
        double off = cfg->control.grasp_yaw_offset[t->cls == DUET_DETECTION_T_CLASS_NUT ? 1 : 0];
        int n_nb = grasp_neighbours(&c->alloc, t, nb);
        double half_gap = 0.5 * (t->size + cfg->control.pregrasp_margin);
        ch->yaw = pd_grasp_yaw_clear(
            t->yaw, period, off, tool_yaw, q6_at(c, i, tool, target), lo[5], hi[5],
            cfg->control.yaw_margin, q6_per_yaw(tool), (const double(*)[2])nb, n_nb, half_gap,
            cfg->control.finger_close_offset, cfg->control.finger_clearance);
        ch->obj_id = t->id;
        ch->obj_yaw = t->yaw;
    }
    return ch->yaw;
}

/* grasp: where the fingers take track t (m, world), above the table by grasp_z_min. */
static v3_t grasp_point_of(const control_t *c, const alloc_track_t *t)
{
    const duet_config_t *cfg = &c->cfg;
    return grasp_point(t->xyz, cfg->control.grasp_z_offset, cfg->cell.table_z + cfg->control.grasp_z_min);
}

/* grasp, for a claimed track t: the grasp point, the tool yaw and the pre-grasp opening. */
static void grasp_target(control_t *c, int i, const tf_t *tool, const alloc_track_t *t, fsm_arm_in_t *f)
{
    const duet_config_t *cfg = &c->cfg;
    f->target_valid = 1;
    f->object_id = t->id;
    f->target = grasp_point_of(c, t);
    f->target_yaw = grasp_yaw_of(c, i, tool, t, f->target, f->tool_yaw, &c->grasp[i]);
    f->pregrasp = grasp_pregrasp(t->size, cfg->control.pregrasp_margin, cfg->control.gripper_stroke);
}

/* An arm on its way to the bin with a part, above the table: not lifting it there (the
 * free lift and an adoption's are PLACE with FSM_ADOPT_LIFT). */
static int carrying(const fsm_arm_t *a)
{
    return (a->state == FSM_PLACE || a->state == FSM_PLACE_LOCK || a->state == FSM_UNGRIP) &&
           a->adopt == FSM_ADOPT_NONE;
}

/* grasp, for an arm that still carries its part: the grasp yaw of the part it will
 * claim next from its drop pose (alloc_peek), so that the wrist turns while it carries
 * (tick_t.next_yaw). None when joint 6 would end within yaw_margin of a limit at the
 * drop with it. */
static void next_target(control_t *c, int i, int64_t t_us, tick_t *k)
{
    const tf_t *tool = &k->tool[i];
    const fsm_arm_in_t *f = &k->fin[i];
    const duet_config_t *cfg = &c->cfg;
    const alloc_track_t *t = alloc_get(&c->alloc, alloc_peek(&c->alloc, i, f->drop, t_us));
    if (!t)
        return;
    double yaw = grasp_yaw_of(c, i, tool, t, grasp_point_of(c, t), f->tool_yaw, &c->next[i]);
    double lo[KIN_NJ], hi[KIN_NJ];
    kin_joint_limits(lo, hi);
    double q6 = q6_at(c, i, tool, f->drop) + q6_per_yaw(tool) * (yaw - f->tool_yaw);
    if (q6 < lo[5] + cfg->control.yaw_margin || q6 > hi[5] - cfg->control.yaw_margin)
        return;
    k->next_valid[i] = 1;
    k->next_yaw[i] = yaw;
}

/* grasp: the FSM's inputs of each arm, with its claimed object if it has one. */
static void stage_grasp(control_t *c, int64_t t_us, tick_t *k)
{
    const duet_config_t *cfg = &c->cfg;
    for (int i = 0; i < 2; i++) {
        fsm_arm_in_t *f = &k->fin[i];
        f->tool = k->tool[i].t;
        f->tool_v = c->in[i].vel.v;
        f->tool_yaw = pd_tool_yaw(k->tool[i].R);
        f->gripper = c->in[i].gripper;
        f->home = tf_apply(c->world_from_base[i], cfg->arm[i].home);
        f->drop = tf_apply(c->world_from_base[i], cfg->arm[i].drop);
        f->base = c->world_from_base[i].t;
        memcpy(f->links, k->pts[i], sizeof f->links);
        f->target_valid = 0;
        f->object_id = -1;
        f->target = f->home;
        f->target_yaw = c->hold_yaw[i];
        f->pregrasp = 0.0;
        k->next_valid[i] = 0;
        const alloc_track_t *t = alloc_get(&c->alloc, alloc_claim_of(&c->alloc, i));
        if (t && c->in[i].have)
            grasp_target(c, i, &k->tool[i], t, f);
        if (c->in[i].have && cfg->control.wrist_turn == CONFIG_WRIST_NEXT && carrying(&c->fsm[i]))
            next_target(c, i, t_us, k);
    }
}

/* adopt: a (re)started planner takes each arm as it finds it, once, at its first
 * healthy state (connected, fresh, not faulted: a gripper reading to go by): a gripper
 * that may hold a part is never opened, and closed only in the air (fsm_adopt). Until
 * then the arm gets no gripper command and no task. */
static void stage_adopt(control_t *c, const tick_t *k)
{
    for (int i = 0; i < 2; i++) {
        if (c->adopt_seen[i] || !c->in[i].have || !c->in[i].ok)
            continue;
        c->adopt_seen[i] = 1;
        fsm_adopt(&c->fp, &c->fsm[i], &k->fin[i]);
    }
}

/* fsm: the task events of arm i to the allocation and the counters. */
static void fsm_events(control_t *c, int i, int64_t t_us)
{
    fsm_arm_t *a = &c->fsm[i];
    switch (a->event) {
    case FSM_EV_GRIP_BEGIN: alloc_hold(&c->alloc, a->object_id, 1); break;
    case FSM_EV_GRASP_FAILED:
        alloc_fail(&c->alloc, a->object_id, t_us);
        c->st.grasp_failures++;
        break;
    case FSM_EV_PLACED:
        alloc_done(&c->alloc, a->object_id);
        c->st.placed++;
        break;
    case FSM_EV_ADOPTED:
        /* The part in the gripper becomes this arm's held task: placing it counts. */
        a->object_id = alloc_adopt(&c->alloc, i, c->in[i].tool_w, t_us);
        c->st.adopted[i]++;
        break;
    case FSM_EV_ABORTED:
        if (alloc_get(&c->alloc, a->object_id) && alloc_claim_of(&c->alloc, i) == a->object_id)
            alloc_fail(&c->alloc, a->object_id, t_us);
        c->st.aborts++;
        break;
    default: break;
    }
}

/* fsm: one FSM tick, its events, the occlusion latch and the yaw each arm holds. */
static void stage_fsm(control_t *c, int64_t t_us, const tick_t *k)
{
    if (k->moves)
        fsm_step(&c->fp, c->fsm, k->fin, k->dt);
    else
        c->fsm[0].event = c->fsm[1].event = FSM_EV_NONE;   /* each event counts once */
    for (int i = 0; i < 2; i++) {
        fsm_arm_t *a = &c->fsm[i];
        const tf_t *tool = &k->tool[i];
        fsm_events(c, i, t_us);
        if (a->state == FSM_PICK_LOCK && a->event == FSM_EV_NONE &&
            hypot(tool->t.x - a->target.x, tool->t.y - a->target.y) < TRACK_LATCH_XY)
            alloc_hold(&c->alloc, a->object_id, 1);
        if (a->state == FSM_PICK || a->state == FSM_PICK_LOCK || a->state == FSM_GRIP) {
            c->hold_yaw[i] = a->target_yaw;
        } else if (fsm_lifting(a)) {
            /* Lifting a part off the table: the wrist holds, whatever the drop asks (a
             * turning part sweeps its neighbours); turns wait for the carry. */
        } else if (carrying(a) && k->next_valid[i]) {
            c->hold_yaw[i] = k->next_yaw[i];
        } else if (c->in[i].have) {
            /* No object to align with: keep the yaw unless the wrist would end near its
             * limit at the goal (grasp_wrist_yaw). */
            double lo[KIN_NJ], hi[KIN_NJ];
            kin_joint_limits(lo, hi);
            c->hold_yaw[i] = grasp_wrist_yaw(c->hold_yaw[i], k->fin[i].tool_yaw,
                                             q6_at(c, i, tool, a->task_goal), q6_per_yaw(tool), hi[5]);
        }
    }
}

/* The share (0..1) of its repulsion a lock holder feels from a lifter at d_min (m, the
 * links' centre lines; < 0 unknown: none): all of it within d_stop at the largest speed
 * one arm closes with (v_max), none beyond that d_slow, linear between, so that the
 * holder gives way where the safety layer would slow it and not across the cell. iAPF's
 * repulsion reaches across it (k_rep / d^eta): felt at any distance, it bent the
 * holder's carry to the bin away from a lifter 0.25 m off and back when the lift ended
 * (bench-cell: a third of iAPF's holder oscillations, 1.5 s carries of 0.14 m). */
static double holder_yield(const control_t *c, double d_min)
{
    const double near = safety_d_stop(&c->sp, c->cfg.limits.linear), far = near + c->sp.slow_margin;
    if (!(d_min >= 0.0) || d_min >= far)
        return 0.0;
    return d_min <= near ? 1.0 : (far - d_min) / (far - near);
}

/* motion: the force field's linear velocity and the PD's angular velocity, each within
 * its limits and rate limits, per arm. */
static void stage_motion(control_t *c, tick_t *k)
{
    const duet_config_t *cfg = &c->cfg;
    const double dt = k->dt;
    v3_t away[2] = { k->ad.away_from_right, v3_scale(k->ad.away_from_right, -1.0) };
    for (int i = 0; i < 2; i++) {
        fsm_arm_t *a = &c->fsm[i];
        const tf_t *tool = &k->tool[i];
        int holder = fsm_is_critical(a->state);
        iapf_charges_t ch;
        ch.att = cfg->control.charge_goal;
        /* The holder ignores the other arm (by design), but for one lifting a part
         * without the lock below it (fsm.h, free lift): both yield near each other, the
         * lifter also drawn towards its home as it rises (without that: 39 near misses
         * in bench-cell's 50 scenes, against 0). */
        ch.rep = cfg->control.charge_obs;
        if (holder)
            ch.rep *= fsm_lifting(&c->fsm[1 - i]) ? holder_yield(c, k->d_min) : 0.0;
        ch.home = holder ? 0.0 : cfg->control.charge_obs;
        ch.damp = a->state == FSM_GRIP ? cfg->control.damp_grip : 1.0;
        ch.brake = holder;
        iapf_input_t ii;
        ii.r = tool->t;
        /* A waiting arm comes to rest at its transition point (iapf_aim). */
        ii.goal = a->waiting ? iapf_aim(&c->ip, &ch, k->fin[i].home, a->goal) : a->goal;
        ii.home = k->fin[i].home;
        ii.v = c->in[i].vel.v;
        ii.d_min = k->d_min;
        ii.away = away[i];
        /* The planner's rate limit runs on its own previous command: run on the output
         * instead, a safety scale s would pin the speed near a_max dt s / (1 - s). */
        /* Only an arm with no task phase of its own rests (iapf.h): waiting, idle. */
        if (holder)
            c->resting[i] = 0;
        k->v[i] = iapf_command(&c->ip, &ch, &ii, &a->zcon, c->v_plan[i], dt, holder ? NULL : &c->resting[i],
                               &k->F[i]);
        const int adopt_still = a->adopt == FSM_ADOPT_SETTLE || a->adopt == FSM_ADOPT_CHECK;
        if (adopt_still)
            k->v[i] = v3(0, 0, 0);   /* stands still while the fingers settle or close */
        c->v_plan[i] = k->v[i];

        double tilt = acos(fmax(-1.0, fmin(1.0, -tool->R.m[2][2])));
        k->goal_yaw[i] = tilt > TILT_FIRST ? k->fin[i].tool_yaw : c->hold_yaw[i];
        v3_t yaw_err_v;
        v3_t w = pd_omega(&c->pp, &c->pd[i], pd_tool_down(k->goal_yaw[i]), tool->R, dt, &yaw_err_v);
        v3_t dw = v3_clamp_norm(v3_sub(w, c->w_plan[i]), cfg->limits.angular_accel * dt);
        k->w[i] = v3_clamp_norm(v3_add(c->w_plan[i], dw), cfg->limits.angular);
        if (adopt_still)
            k->w[i] = v3(0, 0, 0);
        c->w_plan[i] = k->w[i];
    }
}

/* safety: d_stop and d_slow for the closing speed, the safety layer per arm, and the
 * acceleration limits on speeding up again after it held an arm back. */
static void stage_safety(control_t *c, int64_t t_us, tick_t *k)
{
    const duet_config_t *cfg = &c->cfg;
    const double dt = k->dt;
    v3_t away[2] = { k->ad.away_from_right, v3_scale(k->ad.away_from_right, -1.0) };
    double v_close = safety_closing_speed(c->in[0].vel.v, c->in[1].vel.v, k->ad.away_from_right);
    k->d_stop = safety_d_stop(&c->sp, v_close);
    k->d_slow = k->d_stop + c->sp.slow_margin;
    double age[2];
    for (int i = 0; i < 2; i++)
        age[i] = c->in[i].have ? (double)(t_us - c->in[i].t_rx) * 1e-6 : INFINITY;
    double state_age = age[0] > age[1] ? age[0] : age[1];
    double det_age = c->have_det ? (double)(t_us - c->det_t_rx) * 1e-6 : INFINITY;
    for (int i = 0; i < 2; i++) {
        safety_arm_in_t si;
        si.v = k->v[i];
        si.w = k->w[i];
        si.r = k->tool[i].t;
        si.away = away[i];
        memcpy(si.q, c->in[i].q, sizeof si.q);
        memcpy(si.J, k->J[i], sizeof si.J);
        si.R_base_from_world = c->base_from_world_R[i];
        si.state_age = state_age;
        si.det_age = det_age;
        si.uses_vision = c->fsm[i].uses_vision;
        si.may_retreat = !fsm_is_critical(c->fsm[i].state);
        si.arm_ok = c->in[i].have && c->in[i].ok;
        safety_out_t *so = &k->so[i];
        safety_apply(&c->sp, k->d_min, k->d_stop, k->d_slow, &si, so);
        if (so->level == SAFETY_STOP)
            c->st.safety_stops[i]++;
        /* Slowing down is never delayed. */
        double vmax = v3_norm(c->v_prev[i]) + cfg->limits.linear_accel * dt;
        double wmax = v3_norm(c->w_prev[i]) + cfg->limits.angular_accel * dt;
        so->v = v3_clamp_norm(so->v, vmax);
        so->w = v3_clamp_norm(so->w, wmax);
        /* The operator's speed (commissioning at 10 %, say) caps the limits; not
         * enabled, the arm stops at once and the planner ramps from zero after. */
        so->v = v3_clamp_norm(so->v, c->op.speed_scale * cfg->limits.linear);
        so->w = v3_clamp_norm(so->w, c->op.speed_scale * cfg->limits.angular);
        if (!k->moves) {
            so->v = so->w = c->v_plan[i] = c->w_plan[i] = v3(0, 0, 0);
            pd_reset(&c->pd[i]);
        }
        c->v_prev[i] = so->v;
        c->w_prev[i] = so->w;
    }
}

/* emit: arm i's twist (in its own base, Eq. 21) and gripper command. */
static void emit_commands(control_t *c, int i, const tick_t *k, int64_t utime, control_out_t *out)
{
    const fsm_arm_t *a = &c->fsm[i];
    v3_t vb = m3_apply(c->base_from_world_R[i], k->so[i].v);
    v3_t wb = m3_apply(c->base_from_world_R[i], k->so[i].w);
    duet_twist_cmd_t *tw = &out->twist[i];
    tw->utime = utime;
    tw->seq = c->seq;
    tw->arm = (int8_t)i;
    v3_out(tw->linear, vb);
    v3_out(tw->angular, wb);
    duet_gripper_cmd_t *g = &out->gripper[i];
    g->utime = utime;
    g->seq = c->seq;
    g->arm = (int8_t)i;
    g->position = a->gripper_cmd;
    /* On change, and every GRIPPER_REFRESH_S (to the nearest tick). */
    double since = (double)(c->st.ticks - c->grip_sent_tick[i]) * k->dt;
    if (a->gripper_cmd != c->grip_sent[i] || since + 0.5 * k->dt > GRIPPER_REFRESH_S) {
        /* Not before stage_adopt has seen the arm, nor while the adoption holds the
         * gripper as the last planner left it (fsm.h, FSM_ADOPT_SETTLE). */
        const int found = c->in[i].have && c->adopt_seen[i] && !fsm_gripper_held(a);
        out->send_gripper[i] = found;
        if (found) {
            c->grip_sent[i] = a->gripper_cmd;
            c->grip_sent_tick[i] = c->st.ticks;
        }
    }
}

/* emit: arm i's part of PLANNER_STATUS. */
static void emit_arm_status(const control_t *c, int i, const tick_t *k, duet_arm_plan_t *P)
{
    const fsm_arm_t *a = &c->fsm[i];
    const safety_out_t *so = &k->so[i];
    const iapf_forces_t *F = &k->F[i];
    P->state = (int8_t)a->state;
    P->lock = (int8_t)a->lock;
    P->object_id = a->object_id;
    P->safety = (int8_t)so->level;
    P->safety_reason = (char *)so->reason;
    P->speed_scale = so->scale;
    v3_out(P->tool_xyz, k->tool[i].t);
    v3_out(P->goal_xyz, a->goal);
    P->pos_err = v3_dist(a->goal, k->tool[i].t);
    P->yaw_err = ang_wrap(k->goal_yaw[i] - k->fin[i].tool_yaw);
    v3_out(P->f_att, F->f_att);
    v3_out(P->f_rep, F->f_rep);
    v3_out(P->f_home, F->f_home);
    v3_out(P->f_damp, F->f_damp);
    v3_out(P->f_total, F->f_total);
    v3_out(P->v_cmd, so->v);
    v3_out(P->w_cmd, so->w);
    P->gripper_cmd = a->gripper_cmd;
}

/* emit: both arms' commands and the whole PLANNER_STATUS. */
static void stage_emit(control_t *c, const tick_t *k, int64_t utime, control_out_t *out)
{
    duet_planner_status_t *S = &out->status;
    for (int i = 0; i < 2; i++) {
        emit_commands(c, i, k, utime, out);
        emit_arm_status(c, i, k, &S->arms[i]);
    }
    c->seq++;
    S->utime = utime;
    S->tick = c->st.ticks;
    S->mode = (int8_t)(c->ip.mode == IAPF_MODE_APF ? DUET_PLANNER_STATUS_T_MODE_APF
                                                   : DUET_PLANNER_STATUS_T_MODE_IAPF);
    S->d_min = k->d_min;
    S->d_stop = k->d_stop;
    S->d_slow = k->d_slow;
    S->closest_left = (int8_t)k->ad.seg_left;
    S->closest_right = (int8_t)k->ad.seg_right;
    v3_out(S->closest_xyz_left, k->ad.cp_left);
    v3_out(S->closest_xyz_right, k->ad.cp_right);
    for (int r = 0; r < KIN_NSEG; r++)
        for (int q = 0; q < KIN_NSEG; q++)
            S->dist[r][q] = k->ad.dist[r][q];
    S->tick_us = 0.0f;
    S->objects_sorted = (int32_t)c->alloc.sorted;
    S->objects_known = alloc_known(&c->alloc);
    S->operator_mode = (int8_t)c->op.mode;
    S->speed_scale = c->op.speed_scale;
    S->operator_seq = c->op_seq;
    S->operator_sender = c->op_sender;
    S->operator_verdict = (int8_t)c->op_verdict;
    out->send_status = (c->st.ticks % c->status_every) == 0;
    out->send_twist = c->op.mode != OP_HOMING;   /* a twist would cancel the Home action */
    int action = op_take_action(&c->op);
    for (int i = 0; i < 2; i++) {
        out->send_action[i] = action != 0;
        out->action[i].utime = utime;
        out->action[i].arm = (int8_t)i;
        out->action[i].action = (int8_t)action;
    }
}

/* progress: planner time since the last placement while parts are pending. Held still
 * by the operator (pause, stop, not enabled) or with nothing pending, the cell is not
 * stuck: the count starts again. */
static void stage_progress(control_t *c, const tick_t *k)
{
    int pending = alloc_pending(&c->alloc, NULL);
    if (!k->moves || pending == 0 || c->st.placed != c->progress_placed) {
        c->progress_tick = c->st.ticks;
        c->progress_placed = c->st.placed;
    }
    c->st.no_progress_s = (double)(c->st.ticks - c->progress_tick) * k->dt;
    c->st.stuck = c->st.no_progress_s + 0.5 * k->dt > c->cfg.control.no_progress_s;
}

int control_no_progress(const control_t *c, char *msg, int msg_len)
{
    if (msg_len > 0)
        msg[0] = '\0';
    if (!c->st.stuck)
        return 0;
    int abandoned = 0;
    int pending = alloc_pending(&c->alloc, &abandoned);
    if (msg_len > 0) {
        char ab[48] = "";
        if (abandoned > 0)
            snprintf(ab, sizeof ab, ", %d given up", abandoned);
        snprintf(msg, (size_t)msg_len, "no progress for %.0f s: %d part%s known%s, %lld placed",
                 floor(c->st.no_progress_s), pending, pending == 1 ? "" : "s", ab,
                 (long long)c->st.placed);
    }
    return 1;
}

void control_step(control_t *c, int64_t t_us, int64_t utime, control_out_t *out)
{
    tick_t k;
    memset(out, 0, sizeof *out);
    memset(&k, 0, sizeof k);
    c->st.ticks++;
    k.dt = (double)c->period_us * 1e-6;
    k.have_both = c->in[0].have && c->in[1].have;
    k.moves = op_moves(&c->op);

    stage_sense(c, utime, &k);
    stage_allocate(c, t_us, &k);
    stage_grasp(c, t_us, &k);
    stage_adopt(c, &k);
    stage_fsm(c, t_us, &k);
    stage_progress(c, &k);
    stage_motion(c, &k);
    stage_safety(c, t_us, &k);
    stage_emit(c, &k, utime, out);
}
