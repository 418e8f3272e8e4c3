/* control: see control.h. One tick: FK of both arms, the full inter-arm distance matrix,
 * task allocation, the priority FSM, iAPF linear and PD angular velocity, the safety
 * layer, then the frame change to each arm's base. */
#include "control/control.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "plan/alloc.h"
#include "core/armdist.h"
#include "plan/fsm.h"
#include "plan/iapf.h"
#include "core/kin.h"
#include "plan/pd.h"
#include "plan/safety.h"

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
    int           grasp_obj_id[2];    /* object the cached grasp yaw belongs to */
    double        grasp_obj_yaw[2];   /* rad, its yaw when chosen */
    double        grasp_yaw[2];       /* rad, the chosen tool yaw */
    int           hold_yaw_set[2];
    double        grip_sent[2];
    int64_t       grip_sent_tick[2];
    int64_t       seq;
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

static int ticks_of(double s, double rate_hz)
{
    double t = s * rate_hz;
    return t < 1.0 ? 1 : (t > 1e9 ? 1000000000 : (int)(t + 0.5));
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

    iapf_defaults(&c->ip);
    c->ip.mode = cfg->control.mode == CONFIG_MODE_APF ? IAPF_MODE_APF : IAPF_MODE_IAPF;
    c->ip.k_att = cfg->control.k_att;
    c->ip.k_rep = cfg->control.k_rep;
    c->ip.k_home = cfg->control.k_home;
    c->ip.k_damp = cfg->control.k_damp;
    c->ip.eta = cfg->control.eta;
    c->ip.s = cfg->control.s;
    c->ip.d_floor = cfg->control.d_floor;
    c->ip.apf_d0 = cfg->control.apf_d0;
    c->ip.vel_lpf = cfg->control.vel_lpf;
    c->ip.v_max = cfg->limits.linear;
    c->ip.a_max = cfg->limits.linear_accel;
    if (iapf_params_check(&c->ip) != 0) {
        snprintf(err, (size_t)err_len, "control: iapf parameters out of range (apf_d0 must exceed d_floor)");
        free(c);
        return NULL;
    }

    pd_defaults(&c->pp);
    c->pp.kp = cfg->control.kp_rot;
    c->pp.kd = cfg->control.kd_rot;
    c->pp.w_max = cfg->limits.angular;

    fsm_defaults(&c->fp);
    c->fp.reach_tol = cfg->control.reach_tol;
    c->fp.grasp_tol = cfg->control.grasp_tol;
    c->fp.drop_tol = cfg->control.drop_tol;
    c->fp.yaw_tol = cfg->control.yaw_tol;
    c->fp.dwell = cfg->control.dwell;
    c->fp.approach_height = cfg->control.approach_height;
    c->fp.grasp_band = cfg->control.grasp_band;
    c->fp.lift_height = cfg->control.lift_height;
    c->fp.gripper_open_tol = cfg->control.gripper_open_tol;
    c->fp.gripper_empty = cfg->control.gripper_empty;
    c->fp.gripper_settle = cfg->control.gripper_settle;
    c->fp.gripper_max = cfg->control.gripper_max;
    c->fp.pick_timeout = cfg->control.pick_timeout;
    c->fp.transition_reach = cfg->control.transition_reach;
    c->fp.transition_clearance = cfg->control.transition_clearance;

    safety_defaults(&c->sp);
    c->sp.link_clearance = cfg->safety.link_clearance;
    c->sp.reaction_time = cfg->safety.reaction_time;
    c->sp.stopping_time = cfg->safety.stopping_time;
    c->sp.stopping_distance = cfg->safety.stopping_distance;
    c->sp.position_uncertainty = cfg->safety.position_uncertainty;
    c->sp.slow_margin = cfg->safety.slow_margin;
    c->sp.retreat_speed = cfg->safety.retreat_speed;
    c->sp.state_max_age = cfg->safety.state_max_age;
    c->sp.det_max_age = cfg->safety.det_max_age;
    c->sp.ws_min = cfg->limits.workspace_min;
    c->sp.ws_max = cfg->limits.workspace_max;
    c->sp.ws_horizon = cfg->safety.ws_horizon;
    c->sp.joint_margin = cfg->safety.joint_margin;
    c->sp.manip_slow = cfg->safety.manip_slow;
    c->sp.manip_min_scale = cfg->safety.manip_min_scale;

    for (int i = 0; i < 2; i++) {
        c->world_from_base[i] = config_world_from_base(cfg, i);
        c->base_from_world_R[i] = m3_transpose(c->world_from_base[i].R);
    }
    m3_t Rl = cfg->cell.world_from_left.R;
    c->world_yaw_of_left = atan2(Rl.m[1][0], Rl.m[0][0]);

    alloc_params_t ap;
    alloc_defaults(&ap);
    ap.mode = cfg->control.alloc_mode == CONFIG_ALLOC_NEAREST ? ALLOC_NEAREST : ALLOC_BY_CLASS;
    ap.arm_class[0] = cfg->control.arm_class[0];
    ap.arm_class[1] = cfg->control.arm_class[1];
    ap.assoc_radius = cfg->control.assoc_radius;
    ap.confirm_hits = cfg->control.confirm_hits;
    ap.vanish_timeout = cfg->control.vanish_timeout;
    ap.forget_timeout = cfg->control.forget_timeout > cfg->control.vanish_timeout
                            ? cfg->control.forget_timeout : cfg->control.vanish_timeout;
    ap.retry_cooldown = cfg->control.retry_cooldown;
    ap.max_retries = cfg->control.max_retries;
    ap.region_min = cfg->control.pick_min;
    ap.region_max = cfg->control.pick_max;
    ap.reach_max = cfg->control.reach_max;
    for (int i = 0; i < 2; i++) {
        ap.arm_base[i] = c->world_from_base[i].t;
        ap.exclude_xy[i] = tf_apply(c->world_from_base[i], cfg->arm[i].drop);
    }
    ap.exclude_radius = cfg->control.bin_exclusion;
    alloc_init(&c->alloc, &ap);

    fsm_init(c->fsm);
    for (int i = 0; i < 2; i++) {
        pd_reset(&c->pd[i]);
        iapf_vel_reset(&c->in[i].vel);
        c->grip_sent[i] = -1.0;
        c->grasp_obj_id[i] = -1;
        c->grip_sent_tick[i] = -1000000;
    }
    c->period_us = (int64_t)(1e6 / rate + 0.5);
    if (c->period_us < 1)
        c->period_us = 1;
    double se = rate / (cfg->control.status_hz > 0.0 ? cfg->control.status_hz : rate);
    c->status_every = se < 1.0 ? 1 : (int)(se + 0.5);
    c->st.d_min_seen = 1e9;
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
        alloc_det_t *o = &dets[n++];
        o->xyz = tf_apply(c->cfg.cell.world_from_left, v3_from_array(d->xyz_base_left));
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

/* ------------------------------------------------------------------------------ tick */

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
    if (hypot(a.x, a.y) < 1e-3 || hypot(b.x, b.y) < 1e-3)
        return 0.0;
    return ang_wrap(atan2(b.y, b.x) - atan2(a.y, a.x));
}

void control_step(control_t *c, int64_t t_us, int64_t utime, control_out_t *out)
{
    const duet_config_t *cfg = &c->cfg;
    const double dt = (double)c->period_us * 1e-6;
    v3_t pts[2][KIN_NPTS];
    tf_t tool[2];
    double J[2][6][KIN_NJ];
    int have_both = c->in[0].have && c->in[1].have;

    memset(out, 0, sizeof *out);
    c->st.ticks++;

    /* Kinematics of both arms, world frame. */
    for (int i = 0; i < 2; i++) {
        arm_in_t *a = &c->in[i];
        if (a->have) {
            kin_chain_points(a->q, KIN_TOOL_GRIPPER, c->world_from_base[i], pts[i]);
            tool[i] = tf_mul(c->world_from_base[i], kin_fk(a->q, KIN_TOOL_GRIPPER, NULL));
            kin_jacobian(a->q, KIN_TOOL_GRIPPER, J[i]);
        } else {
            for (int k = 0; k < KIN_NPTS; k++)
                pts[i][k] = c->world_from_base[i].t;
            tool[i] = c->world_from_base[i];
            memset(J[i], 0, sizeof J[i]);
        }
        if (!c->hold_yaw_set[i] && a->have) {
            c->hold_yaw[i] = pd_tool_yaw(tool[i].R);
            c->hold_yaw_set[i] = 1;
        }
    }
    armdist_t ad;
    armdist_compute(pts[0], pts[1], cfg->control.first_seg, &ad);
    double d_min = have_both ? ad.d_min : -1.0;
    if (have_both && d_min < c->st.d_min_seen)
        c->st.d_min_seen = d_min;

    /* Task allocation: timeouts, then claims for idle arms. */
    int lost[2];
    alloc_expire(&c->alloc, t_us, lost);
    int free_arm[2];
    v3_t tool_pos[2] = { tool[0].t, tool[1].t };
    for (int i = 0; i < 2; i++)
        free_arm[i] = c->in[i].have && c->fsm[i].state == FSM_IDLE;
    int claimed[2];
    alloc_assign(&c->alloc, free_arm, tool_pos, t_us, claimed);

    /* FSM. */
    fsm_arm_in_t fin[2];
    for (int i = 0; i < 2; i++) {
        fsm_arm_in_t *f = &fin[i];
        double yaw_cur = pd_tool_yaw(tool[i].R);
        f->tool = tool[i].t;
        f->tool_yaw = yaw_cur;
        f->gripper = c->in[i].gripper;
        f->home = tf_apply(c->world_from_base[i], cfg->arm[i].home);
        f->drop = tf_apply(c->world_from_base[i], cfg->arm[i].drop);
        f->base = c->world_from_base[i].t;
        f->target_valid = 0;
        f->object_id = -1;
        f->target = f->home;
        f->target_yaw = c->hold_yaw[i];
        f->pregrasp = 0.0;
        int id = alloc_claim_of(&c->alloc, i);
        const alloc_track_t *t = alloc_get(&c->alloc, id);
        if (t && c->in[i].have) {
            double zmin = cfg->cell.table_z + cfg->control.grasp_z_min;
            double z = t->xyz.z + cfg->control.grasp_z_offset;
            f->target_valid = 1;
            f->object_id = t->id;
            f->target = v3(t->xyz.x, t->xyz.y, z > zmin ? z : zmin);
            /* The grasp yaw is chosen once per object (and again only if its detected
             * yaw moves by more than 0.2 rad): re-choosing every tick could flip between
             * equivalent yaws as the arm moves. Tool down: joint 6 turns opposite to the
             * tool yaw (pd.h), and with the yaw held it follows joint 1 (the arm swings
             * about its base z axis), so joint 6 at the grasp is predicted from the
             * azimuth change to the target. */
            double period = period_of_class(t->cls);
            double dyaw = t->yaw - c->grasp_obj_yaw[i];
            dyaw = dyaw - period * floor(dyaw / period + 0.5);
            if (c->grasp_obj_id[i] != t->id || fabs(dyaw) > 0.2) {
                double q6_per_yaw = tool[i].R.m[2][2] < 0.0 ? -1.0 : 1.0;
                double lo[KIN_NJ], hi[KIN_NJ];
                kin_joint_limits(lo, hi);
                double q6_at = c->in[i].q[5] - q6_per_yaw * azimuth_change(c, i, f->target, tool[i].t);
                double off = cfg->control.grasp_yaw_offset[t->cls == DUET_DETECTION_T_CLASS_NUT ? 1 : 0];
                /* Neighbours within 0.1 m: the fingers should close clear of them. */
                double nb[ALLOC_MAX_TRACKS][2];
                int n_nb = 0;
                for (int k = 0; k < ALLOC_MAX_TRACKS; k++) {
                    const alloc_track_t *o = &c->alloc.tracks[k];
                    if (!o->used || o->id == t->id || o->held)
                        continue;
                    double dx = o->xyz.x - t->xyz.x, dy = o->xyz.y - t->xyz.y;
                    if (dx * dx + dy * dy < 0.01) {
                        nb[n_nb][0] = dx;
                        nb[n_nb][1] = dy;
                        n_nb++;
                    }
                }
                double half_gap = 0.5 * (t->size + cfg->control.pregrasp_margin);
                c->grasp_yaw[i] = pd_grasp_yaw_clear(
                    t->yaw, period, off, yaw_cur, q6_at, lo[5], hi[5], cfg->control.yaw_margin,
                    q6_per_yaw, (const double(*)[2])nb, n_nb, half_gap,
                    cfg->control.finger_close_offset, cfg->control.finger_clearance);
                c->grasp_obj_id[i] = t->id;
                c->grasp_obj_yaw[i] = t->yaw;
            }
            f->target_yaw = c->grasp_yaw[i];
            /* Open the fingers just wider than the part (stroke: gap at position 0). */
            double gap = t->size + cfg->control.pregrasp_margin;
            double pos = 1.0 - gap / cfg->control.gripper_stroke;
            f->pregrasp = pos < 0.0 ? 0.0 : (pos > 0.8 ? 0.8 : pos);
        }
    }
    fsm_step(&c->fp, c->fsm, fin, dt);
    for (int i = 0; i < 2; i++) {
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
        case FSM_EV_ABORTED:
            if (alloc_get(&c->alloc, a->object_id) && alloc_claim_of(&c->alloc, i) == a->object_id)
                alloc_fail(&c->alloc, a->object_id, t_us);
            c->st.aborts++;
            break;
        default: break;
        }
        /* Over its part the arm hides it from the overhead camera: from within 6 cm
         * (xy) in PICK_LOCK the track is latched, so the occlusion does not count as the
         * part vanishing (a part really taken away then shows as a failed grasp). */
        if (a->state == FSM_PICK_LOCK && a->event == FSM_EV_NONE &&
            hypot(tool[i].t.x - a->target.x, tool[i].t.y - a->target.y) < 0.06)
            alloc_hold(&c->alloc, a->object_id, 1);
        if (a->state == FSM_PICK || a->state == FSM_PICK_LOCK || a->state == FSM_GRIP) {
            c->hold_yaw[i] = a->target_yaw;
        } else if (c->in[i].have) {
            /* No object to align with: keep the yaw unless joint 6 would end up within
             * 1 rad of a limit at the goal; then turn to centre it there. */
            double q6_per_yaw = tool[i].R.m[2][2] < 0.0 ? -1.0 : 1.0;
            double yaw_cur = fin[i].tool_yaw;
            double base = c->in[i].q[5] - q6_per_yaw * azimuth_change(c, i, a->task_goal, tool[i].t);
            double q6_hold = base + q6_per_yaw * ang_wrap(c->hold_yaw[i] - yaw_cur);
            /* Only near a limit (within 0.3 rad at the goal), and then only as far as
             * needed to get 0.8 rad back: large wrist turns during a transfer make the
             * arm's IK swing the other joints too. */
            double lim = 2.60 - 0.3;
            if (fabs(q6_hold) > lim) {
                double want = q6_hold > 0.0 ? lim - 0.8 : -(lim - 0.8);
                double turn = q6_per_yaw * (want - base);
                if (turn > 3.0)
                    turn = 3.0;
                if (turn < -3.0)
                    turn = -3.0;
                c->hold_yaw[i] = ang_wrap(yaw_cur + turn);
            }
        }
    }

    /* Forces, orientation, safety, per arm. */
    v3_t away[2] = { ad.away_from_right, v3_scale(ad.away_from_right, -1.0) };
    double v_close = safety_closing_speed(c->in[0].vel.v, c->in[1].vel.v, ad.away_from_right);
    double d_stop = safety_d_stop(&c->sp, v_close);
    double d_slow = d_stop + c->sp.slow_margin;
    double age[2];
    for (int i = 0; i < 2; i++)
        age[i] = c->in[i].have ? (double)(t_us - c->in[i].t_rx) * 1e-6 : INFINITY;
    double state_age = age[0] > age[1] ? age[0] : age[1];
    double det_age = c->have_det ? (double)(t_us - c->det_t_rx) * 1e-6 : INFINITY;

    duet_planner_status_t *S = &out->status;
    for (int i = 0; i < 2; i++) {
        fsm_arm_t *a = &c->fsm[i];
        int holder = fsm_is_critical(a->state);
        iapf_charges_t ch;
        ch.att = cfg->control.charge_goal;
        ch.rep = holder ? 0.0 : cfg->control.charge_obs;
        ch.home = holder ? 0.0 : cfg->control.charge_obs;
        ch.damp = a->state == FSM_GRIP ? cfg->control.damp_grip : 1.0;
        iapf_input_t ii;
        ii.r = tool[i].t;
        ii.goal = a->goal;
        ii.home = fin[i].home;
        ii.v = c->in[i].vel.v;
        ii.d_min = d_min;
        ii.away = away[i];
        iapf_forces_t F;
        /* The planner's rate limit runs on its own previous command: run on the output
         * instead, a safety scale s would pin the speed near a_max dt s / (1 - s). */
        v3_t v = iapf_command(&c->ip, &ch, &ii, &a->zcon, c->v_plan[i], dt, &F);
        c->v_plan[i] = v;

        /* Tilt first: while the tool is more than 0.3 rad off vertical, hold the
         * current yaw and only straighten it. A yaw turn about the world z axis with a
         * tilted tool is not a joint-6 turn, and the arm's IK answers it by swinging
         * joints 1-5 (seen with the simulator's firmware model). */
        double tilt = acos(fmax(-1.0, fmin(1.0, -tool[i].R.m[2][2])));
        double goal_yaw = tilt > 0.3 ? fin[i].tool_yaw : c->hold_yaw[i];
        v3_t yaw_err_v;
        v3_t w = pd_omega(&c->pp, &c->pd[i], pd_tool_down(goal_yaw), tool[i].R, dt, &yaw_err_v);
        v3_t dw = v3_clamp_norm(v3_sub(w, c->w_plan[i]), cfg->limits.angular_accel * dt);
        w = v3_clamp_norm(v3_add(c->w_plan[i], dw), cfg->limits.angular);
        c->w_plan[i] = w;

        safety_arm_in_t si;
        si.v = v;
        si.w = w;
        si.r = tool[i].t;
        si.away = away[i];
        memcpy(si.q, c->in[i].q, sizeof si.q);
        memcpy(si.J, J[i], sizeof si.J);
        si.R_base_from_world = c->base_from_world_R[i];
        si.state_age = state_age;
        si.det_age = det_age;
        si.uses_vision = a->uses_vision;
        si.may_retreat = !holder;
        si.arm_ok = c->in[i].have && c->in[i].ok;
        safety_out_t so;
        safety_apply(&c->sp, d_min, d_stop, d_slow, &si, &so);
        if (so.level == SAFETY_STOP)
            c->st.safety_stops[i]++;
        /* Speeding up again after the safety layer held an arm back is limited by the
         * acceleration limits too; slowing down is never delayed. */
        double vmax = v3_norm(c->v_prev[i]) + cfg->limits.linear_accel * dt;
        double wmax = v3_norm(c->w_prev[i]) + cfg->limits.angular_accel * dt;
        so.v = v3_clamp_norm(so.v, vmax);
        so.w = v3_clamp_norm(so.w, wmax);
        c->v_prev[i] = so.v;
        c->w_prev[i] = so.w;

        /* Commands in the arm's own base (Eq. 21). */
        v3_t vb = m3_apply(c->base_from_world_R[i], so.v);
        v3_t wb = m3_apply(c->base_from_world_R[i], so.w);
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
        /* Gripper: on change, and every 0.5 s so a restarted driver learns it. */
        int64_t refresh = ticks_of(0.5, cfg->control.rate_hz);
        if (a->gripper_cmd != c->grip_sent[i] || c->st.ticks - c->grip_sent_tick[i] >= refresh) {
            out->send_gripper[i] = c->in[i].have;
            if (c->in[i].have) {
                c->grip_sent[i] = a->gripper_cmd;
                c->grip_sent_tick[i] = c->st.ticks;
            }
        }

        duet_arm_plan_t *P = &S->arms[i];
        P->state = (int8_t)a->state;
        P->lock = (int8_t)holder;
        P->object_id = a->object_id;
        P->safety = (int8_t)so.level;
        P->safety_reason = (char *)so.reason;
        P->speed_scale = so.scale;
        v3_out(P->tool_xyz, tool[i].t);
        v3_out(P->goal_xyz, a->goal);
        P->pos_err = v3_dist(a->goal, tool[i].t);
        P->yaw_err = ang_wrap(goal_yaw - fin[i].tool_yaw);
        v3_out(P->f_att, F.f_att);
        v3_out(P->f_rep, F.f_rep);
        v3_out(P->f_home, F.f_home);
        v3_out(P->f_damp, F.f_damp);
        v3_out(P->f_total, F.f_total);
        v3_out(P->v_cmd, so.v);
        v3_out(P->w_cmd, so.w);
        P->gripper_cmd = a->gripper_cmd;
    }
    c->seq++;

    S->utime = utime;
    S->tick = c->st.ticks;
    S->mode = (int8_t)(c->ip.mode == IAPF_MODE_APF ? DUET_PLANNER_STATUS_T_MODE_APF
                                                   : DUET_PLANNER_STATUS_T_MODE_IAPF);
    S->d_min = d_min;
    S->d_stop = d_stop;
    S->d_slow = d_slow;
    S->closest_left = (int8_t)ad.seg_left;
    S->closest_right = (int8_t)ad.seg_right;
    v3_out(S->closest_xyz_left, ad.cp_left);
    v3_out(S->closest_xyz_right, ad.cp_right);
    for (int r = 0; r < KIN_NSEG; r++)
        for (int k = 0; k < KIN_NSEG; k++)
            S->dist[r][k] = ad.dist[r][k];
    S->tick_us = 0.0f;
    S->objects_sorted = (int32_t)c->alloc.sorted;
    S->objects_known = alloc_known(&c->alloc);
    out->send_status = (c->st.ticks % c->status_every) == 0;
}
