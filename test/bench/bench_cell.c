/* bench_cell: iAPF against classic APF on K seeded near-goal-conflict scenarios.
 *
 *   build/bench/bench_cell [--runs K] [--objects N] [--seed S] [--time-limit S]
 *                          [--config FILE] [--mode M] [--verbose]
 *   M: all (default: iapf, apf, iapf_nosafety, apf_nosafety) | both (iapf, apf) |
 *      nosafety (the two _nosafety) | iapf | apf | iapf_nosafety | apf_nosafety
 *
 * Each scenario runs once per planner mode in lockstep: the real planner core
 * (control_t, the same object duet-control runs) against the simulated cell (simloop:
 * the ODE world and both arms' firmware models), at the configured control rate in sim
 * time, as fast as the CPU allows. The bus, the Kortex link and the detector are left
 * out so the runs are deterministic and fast; detections come from the ground truth
 * (every part on the table, at 30 Hz, with 1 mm of seeded position noise), which is
 * what the planner would get from a perfect detector. The cell process tests cover
 * the full chain.
 *
 * The *_nosafety modes are SIMULATION ONLY: the same planner with the safety layer's
 * separation stop and slow-down switched off (control_bench_separation_off; no config
 * key reaches it), to see what each planner does on its own. A contact faults both
 * simulated arms (the firmware's collision detection), so such a run ends at its first
 * contact.
 *
 * Metrics per mode, over all runs:
 *   success         share of parts sorted into their right bin
 *   objects_per_min parts sorted per minute of sim time
 *   efficiency      sum of the scenes' lower bounds (cell_bound.h: the arms' limits,
 *                   heights, gripper times, best order, both arms at once, no waiting)
 *                   over the sum of their sim times
 *   min_dist_m      smallest true inter-arm capsule (surface) distance seen
 *   near_misses     times the two arms' capsules (surfaces, as min_dist_m) came within
 *                   safety.link_clearance_m of each other, counted once per approach (a
 *                   new one after the gap has opened to NEAR_HYST_M beyond it again)
 *   path_m          mean tool path length per arm and run
 *   jerk            mean |d^3 x / dt^3| of the tool (m/s^3), from the commanded twist
 *   oscillations    sign changes of the commanded velocity along the path, per arm and
 *                   run (each axis, ignoring speeds below 5 mm/s), after the component
 *                   moved within the last OSC_STILL_S in the same FSM state (osc_count.h:
 *                   a reversal after a stop is a new move, one across a change of state a
 *                   corner between two task phases)
 *   osc_raw         every such sign change, stops or not (the count before osc_count.h)
 *   osc_goal        the same, counted only while the arm heads for one goal (the same
 *                   FSM state, grip phase and goal), moves towards it (v . (goal - tool)
 *                   > 0) faster than 2 cm/s, with both signs beyond 2 cm/s: a reversal
 *                   for a new goal (down to a part, then up) or a waiting arm's drift
 *                   between its transition point, home and the other arm is not counted
 *   <phase>_s       where the time goes, arm-seconds per run (both arms), from each
 *                   arm's FSM state and safety level each tick: travel (PICK_LOCK,
 *                   PLACE_LOCK beyond FINE_M of the goal), fine (within it), grasp (GRIP
 *                   opening, descending, closing), lift (GRIP lifting, or PLACE in a free lift), place (UNGRIP),
 *                   wait (PICK, PLACE: waiting for the lock), idle (IDLE, DONE: nothing
 *                   claimed), slow (any safety slow-down), stop (safety stop); slow and
 *                   stop take the tick whatever the state
 *   contacts        arm-arm collisions (total)
 *   both_work_s     seconds per run both arms were working (critical states) at once
 *   lock_s          seconds per run one arm held the priority lock: the serialised
 *                   chain (with the lock held nearly all the time, the scene takes the sum
 *                   of the parts' locked phases, whatever the other arm does meanwhile)
 *   yaw_wait_s      arm-seconds per run in PICK_LOCK within reach_tol of the approach
 *                   point with the wrist not yet within yaw_tol of the grasp yaw: part of
 *                   fine, the time the tool waits for the wrist's turn
 *   free_close      ticks with both arms working (critical states) and neither holding
 *                   the lock while the planner's d_min was under its d_slow: the scoped
 *                   lock's promise (src/plan/fsm.h) is 0
 *   free_min_m      smallest planner d_min (centre lines) with both arms working and at
 *                   least one of them without the lock (-1: never): with control.scope_clear = "stop" the scoped
 *                   lock promises at least d_stop at 2 v_max (0.238 m) less the links'
 *                   excursion beyond the sweeps that scope_margin_m covers
 *   stop_margin_m   smallest d_min - d_stop the planner saw (centre lines, its own
 *                   d_stop for the closing speed of the tick): under 0 the separation
 *                   stop had to act
 *   sweep_out_m     how far (seen from above) a link chain point came outside the hull
 *                   of its arm's base square (half-width control.scope_margin_m) and
 *                   tool: the scoped lock's sweeps (src/plan/fsm.h) assume the links
 *                   within scope_margin_m of it, so it must stay under that
 *                   (control.scope_sweep = "square" only; the links' sweeps contain
 *                   the chain itself: 0)
 * Ends with one BENCH line per mode.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/config.h"
#include "common/log.h"
#include "control/control.h"
#include "plan/fsm.h"
#include "plan/grasp.h"
#include "plan/safety.h"
#include "core/kin.h"
#include "core/segdist.h"
#include "tools/bench/cell_bound.h"
#include "sim/scenario.h"
#include "sim/simloop.h"
#include "harness/lockstep/lockstep.h"
#include "bench/osc_count.h"

/* Where the time goes (see the top). */
enum { PH_TRAVEL, PH_FINE, PH_GRASP, PH_LIFT, PH_PLACE, PH_WAIT, PH_IDLE, PH_SLOW, PH_STOP, PH_N };
static const char *k_phase[PH_N] = { "travel", "fine", "grasp", "lift", "place", "wait", "idle", "slow", "stop" };
/* m: "fine" is the last 3 cm to a PICK_LOCK or PLACE_LOCK goal: there the attraction's
 * command (about 1.25 d m/s near a goal, config/common.conf's control section) is under
 * 4 cm/s, and the arm creeps to reach_tol or drop_tol and dwells. */
#define FINE_M 0.03
/* m/s: oscillations' dead band; s: a reversal after the component stood still longer
 * than OSC_STILL_S is a stop and a new move, not an oscillation (osc_count.h). */
#define OSC_DEAD 0.005
#define OSC_STILL_S 1.0
/* m/s: osc_goal's speed threshold, 1/15 of the 0.3 m/s limit (0.2 mm per 10 ms tick). */
#define OSC_MOVING 0.02
/* m: a goal that jumps further than this in one tick is a new goal (the tracked part
 * moves by the 1 mm detection noise, a transition point in steps of 10 % of its path). */
#define OSC_SAME_GOAL 0.01
/* m: a near miss ends when the gap is this much wider than link_clearance again (the
 * distance jitters by millimetres from tick to tick; one approach is one near miss). */
#define NEAR_HYST_M 0.01
/* Roles for the oscillation split: the lock holder, the arm waiting for it, idle. */
enum { ROLE_HOLD, ROLE_WAIT, ROLE_IDLE, ROLE_N };

typedef struct {
    int    runs, parts, sorted, contacts, near_misses;
    double sim_s, min_dist, path, jerk_sum, stop_s, bound_s;
    double phase_s[PH_N];
    long   jerk_n, osc, osc_raw, osc_goal, osc_role[ROLE_N], osc_goal_role[ROLE_N];
    int    timeouts, excluded;
    long   free_close;
    double free_min;         /* m, smallest d_min with both arms working without the lock */
    double both_work_s, lock_s, yaw_wait_s;
    double stop_margin, sweep_out;
} mode_stats_t;

typedef struct {
    v3_t   last_pos;
    int    has_pos;
    v3_t   v_prev, a_prev;
    int    n_v;
    osc_axis_t ax[3];        /* oscillations (osc_count.h) */
    /* osc_goal */
    int    has_seg, seg_state, seg_phase;
    v3_t   seg_goal;
    int    gsign[3];
    /* --osc-log */
    v3_t   last_goal;
    double goal_t;           /* s, sim time of the goal's last jump (> OSC_SAME_GOAL) */
    int    last_state;
    double state_t;          /* s, sim time of the last FSM state change */
} arm_track_t;

/* --osc-log FILE: one line per sign change of `oscillations`, to see where they come
 * from (which arm, state, term); lines "goal ..." for each osc_goal count (goal_log) and
 * "start ..." for how each working phase begins (track_arm). */
static FILE *g_osc_log;
typedef struct {
    const char *mode;
    unsigned long long seed;
    int arm;
    double t;
    const duet_arm_plan_t *P;
} osc_ctx_t;

/* The planners: name, control.mode, safety stops off. */
typedef struct {
    const char *name;
    int         mode;
    int         nosafety;
} bench_mode_t;
static const bench_mode_t k_modes[] = {
    { "iapf", CONFIG_MODE_IAPF, 0 },
    { "apf", CONFIG_MODE_APF, 0 },
    { "iapf_nosafety", CONFIG_MODE_IAPF, 1 },
    { "apf_nosafety", CONFIG_MODE_APF, 1 },
};
#define N_MODES 4

static int role_of(int state)
{
    if (fsm_is_critical((fsm_state_t)state))
        return ROLE_HOLD;
    return state == FSM_PICK || state == FSM_PLACE ? ROLE_WAIT : ROLE_IDLE;
}

static void osc_log(const osc_ctx_t *x, const arm_track_t *t, int axis, double v_old, double v_new)
{
    if (!g_osc_log || !x)
        return;
    const duet_arm_plan_t *P = x->P;
    fprintf(g_osc_log, "%s %llu %d %.2f %s %d %.4f %.4f %.2f %.2f %.1f %.1f %.1f %.1f %d %.4f %.2f\n", x->mode, x->seed,
            x->arm, x->t, fsm_state_name((fsm_state_t)P->state), axis, v_old, v_new, x->t - t->goal_t,
            x->t - t->state_t, P->f_att[axis], P->f_home[axis], P->f_rep[axis], P->f_damp[axis], P->safety,
            P->pos_err, t->ax[axis].still_s);
}

static void track_arm(arm_track_t *t, v3_t pos, v3_t v, double dt, int state, mode_stats_t *st,
                      const osc_ctx_t *x)
{
    if (x) {
        v3_t g = v3_from_array(x->P->goal_xyz);
        if (!t->has_pos || v3_dist(g, t->last_goal) > OSC_SAME_GOAL)
            t->goal_t = x->t;
        t->last_goal = g;
        if (!t->has_pos || state != t->last_state) {
            t->state_t = x->t;
            /* --osc-log: "start", how each working phase begins: the speed (m/s) and the
             * cosine between the velocity and the way to the new goal (-1: straight back). */
            if (g_osc_log && t->has_pos && (state == FSM_PICK_LOCK || state == FSM_PLACE_LOCK)) {
                v3_t to = v3_sub(g, pos);
                double sp = v3_norm(v), cs = sp > 1e-9 && v3_norm(to) > 1e-9 ? v3_dot(v, to) / (sp * v3_norm(to)) : 0.0;
                fprintf(g_osc_log, "start %s %llu %d %.2f %s %s %.4f %.3f %.4f\n", x->mode, x->seed, x->arm, x->t,
                        fsm_state_name((fsm_state_t)t->last_state), fsm_state_name((fsm_state_t)state), sp, cs,
                        v3_norm(to));
            }
        }
        t->last_state = state;
    }
    if (t->has_pos)
        st->path += v3_dist(pos, t->last_pos);
    t->last_pos = pos;
    t->has_pos = 1;
    if (t->n_v >= 1) {
        v3_t a = v3_scale(v3_sub(v, t->v_prev), 1.0 / dt);
        if (t->n_v >= 2) {
            st->jerk_sum += v3_norm(v3_scale(v3_sub(a, t->a_prev), 1.0 / dt));
            st->jerk_n++;
        }
        t->a_prev = a;
    }
    t->v_prev = v;
    t->n_v++;
    const double c[3] = {v.x, v.y, v.z};
    for (int k = 0; k < 3; k++) {
        int raw = 0, old = t->ax[k].sign;
        double still = t->ax[k].still_s;
        if (osc_axis_step(&t->ax[k], c[k], dt, OSC_DEAD, OSC_STILL_S, state, &raw)) {
            st->osc++;
            st->osc_role[role_of(state)]++;
        }
        if (raw) {
            st->osc_raw++;
            t->ax[k].still_s = still;   /* for the log line */
            osc_log(x, t, k, (double)old, c[k]);
            t->ax[k].still_s = 0.0;
        }
    }
}

/* --osc-log: one line per osc_goal count, "goal" first (the other columns as osc_log's,
 * with the grip phase after the state and the goal's distance for pos_err). */
static void goal_log(const osc_ctx_t *x, const arm_track_t *t, int phase, int axis, int old, double v,
                     double err)
{
    if (!g_osc_log || !x)
        return;
    const duet_arm_plan_t *P = x->P;
    fprintf(g_osc_log, "goal %s %llu %d %.2f %s %d %d %d %.4f %.2f %.2f %.1f %.1f %.1f %.1f %d %.4f\n", x->mode,
            x->seed, x->arm, x->t, fsm_state_name((fsm_state_t)P->state), phase, axis, old, v, x->t - t->goal_t,
            x->t - t->state_t, P->f_att[axis], P->f_home[axis], P->f_rep[axis], P->f_damp[axis], P->safety, err);
}

/* osc_goal (see the top): sign changes while heading for one goal, towards it. */
static void track_goal(arm_track_t *t, v3_t pos, v3_t v, v3_t goal, int state, int phase, mode_stats_t *st,
                       const osc_ctx_t *x)
{
    int same = t->has_seg && state == t->seg_state && phase == t->seg_phase &&
               v3_dist(goal, t->seg_goal) < OSC_SAME_GOAL;
    if (!same)
        t->gsign[0] = t->gsign[1] = t->gsign[2] = 0;
    t->has_seg = 1;
    t->seg_state = state;
    t->seg_phase = phase;
    t->seg_goal = goal;
    if (v3_norm(v) < OSC_MOVING || v3_dot(v, v3_sub(goal, pos)) <= 0.0)
        return;
    const double c[3] = {v.x, v.y, v.z};
    for (int k = 0; k < 3; k++) {
        int sg = c[k] > OSC_MOVING ? 1 : (c[k] < -OSC_MOVING ? -1 : 0);
        if (sg != 0) {
            if (t->gsign[k] != 0 && sg != t->gsign[k]) {
                st->osc_goal++;
                st->osc_goal_role[role_of(state)]++;
                goal_log(x, t, phase, k, t->gsign[k], c[k], v3_dist(goal, pos));
            }
            t->gsign[k] = sg;
        }
    }
}

static int phase_of(const duet_arm_plan_t *P, int grip_phase)
{
    if (P->safety == DUET_ARM_PLAN_T_SAFETY_STOP)
        return PH_STOP;
    if (P->safety == DUET_ARM_PLAN_T_SAFETY_SLOW)
        return PH_SLOW;
    switch (P->state) {
    case FSM_PICK_LOCK:
    case FSM_PLACE_LOCK: return P->pos_err < FINE_M ? PH_FINE : PH_TRAVEL;
    case FSM_GRIP: return grip_phase == FSM_GRIP_LIFT ? PH_LIFT : PH_GRASP;
    case FSM_UNGRIP: return PH_PLACE;
    case FSM_PICK: return PH_WAIT;
    case FSM_PLACE: return grip_phase == FSM_GRIP_LIFT ? PH_LIFT : PH_WAIT;  /* free lift */
    default: return PH_IDLE;
    }
}

/* How far (m, seen from above) arm a's link chain points lie outside the convex hull of
 * a square of half-width m about its base and its tool: the part of the scoped lock's
 * sweep (src/plan/fsm.h) that the current pose must fill, within m. */
static double sweep_outside(const simloop_t *s, const duet_config_t *cfg, int a, double m)
{
    v3_t pts[KIN_NPTS];
    kin_chain_points(s->fw[a].q, KIN_TOOL_GRIPPER, config_world_from_base(cfg, a), pts);
    v3_t b = pts[0];
    v3_t hull[5] = { v3(b.x - m, b.y - m, 0), v3(b.x + m, b.y - m, 0), v3(b.x + m, b.y + m, 0),
                     v3(b.x - m, b.y + m, 0), pts[KIN_NPTS - 1] };
    double worst = 0.0;
    for (int k = 1; k < KIN_NPTS - 1; k++) {
        double d = fsm_hull_distance(&pts[k], 1, hull, 5);
        worst = d > worst ? d : worst;
    }
    return worst;
}

/* Per tick, the cell as a whole: both arms working, the scoped lock's promise, the
 * separation margin, and the links against the sweep model (see the top). */
static void track_cell(const simloop_t *s, const duet_config_t *cfg, const duet_planner_status_t *S, double dt,
                       mode_stats_t *st)
{
    int working = fsm_is_critical((fsm_state_t)S->arms[0].state) && fsm_is_critical((fsm_state_t)S->arms[1].state);
    if (working)
        st->both_work_s += dt;
    if (S->arms[0].lock || S->arms[1].lock)
        st->lock_s += dt;
    if (working && !S->arms[0].lock && !S->arms[1].lock && S->d_min >= 0.0 && S->d_min < S->d_slow)
        st->free_close++;
    if (working && (!S->arms[0].lock || !S->arms[1].lock) && S->d_min >= 0.0 && S->d_min < st->free_min)
        st->free_min = S->d_min;
    if (S->d_min >= 0.0 && S->d_min - S->d_stop < st->stop_margin)
        st->stop_margin = S->d_min - S->d_stop;
    for (int a = 0; a < 2 && cfg->control.scope_sweep == CONFIG_SWEEP_SQUARE; a++) {
        double o = sweep_outside(s, cfg, a, cfg->control.scope_margin);
        st->sweep_out = o > st->sweep_out ? o : st->sweep_out;
    }
}

/* The scene's lower bound (cell_bound.h) from the parts as they lie at t = 0. */
static double scene_bound(const simloop_t *s, const duet_config_t *cfg, int *excluded)
{
    bound_params_t p;
    p.v_max = cfg->limits.linear;
    p.a_max = cfg->limits.linear_accel;
    p.approach_height = cfg->control.approach_height;
    p.lift_height = cfg->control.lift_height;
    p.gap_speed = world_params(s->world)->gripper_full_speed;  /* command speed 1, as the planner sends */
    p.pregrasp_margin = cfg->control.pregrasp_margin;
    p.stroke = cfg->control.gripper_stroke;
    p.by_class = cfg->control.alloc_mode == CONFIG_ALLOC_CLASS;
    p.arm_class[0] = cfg->control.arm_class[0];
    p.arm_class[1] = cfg->control.arm_class[1];
    p.reach_min = cfg->control.reach_min;
    p.reach_max = cfg->control.reach_max;
    bound_arms_t arms;
    for (int a = 0; a < 2; a++) {
        tf_t wb = config_world_from_base(cfg, a);
        v3_t pos, eul;
        arm_fw_pose(&s->fw[a], &pos, &eul);
        arms.start[a] = tf_apply(wb, pos);
        arms.drop[a] = tf_apply(wb, cfg->arm[a].drop);
        arms.base[a] = wb.t;
    }
    static bound_part_t parts[BOUND_MAX_PARTS];
    int n = 0;
    for (int i = 0; i < world_object_count(s->world) && n < BOUND_MAX_PARTS; i++) {
        world_object_t o;
        if (world_object(s->world, i, &o) != 0 || o.state != WORLD_ON_TABLE)
            continue;
        parts[n].grasp = grasp_point(o.pose.t, cfg->control.grasp_z_offset,
                                     cfg->cell.table_z + cfg->control.grasp_z_min);
        parts[n].size = o.size;
        parts[n].cls = o.cls;
        n++;
    }
    return bound_scene(&p, &arms, parts, n, excluded);
}

/* One scenario in one mode. Returns 0, or -1 on a set-up failure. */
static int run_one(const duet_config_t *base_cfg, const bench_mode_t *bm, uint64_t seed, int parts,
                   double time_limit, int verbose, mode_stats_t *st)
{
    static duet_config_t cfg;
    cfg = *base_cfg;
    cfg.control.mode = bm->mode;
    cfg.control.status_hz = cfg.control.rate_hz;

    scenario_region_t region;
    scenario_region_default(&region);
    region.conflict_share = 0.8;   /* near-goal conflicts: most parts in pairs mid-table */
    static scenario_t sc;
    if (scenario_random(seed, parts, &region, &sc) != 0) {
        fprintf(stderr, "bench_cell: scenario %llu could not be placed\n", (unsigned long long)seed);
        return -1;
    }
    static simloop_t s;
    char err[256];
    if (simloop_init(&s, &cfg, &sc, 0, err, sizeof err) != 0) {
        fprintf(stderr, "bench_cell: %s\n", err);
        return -1;
    }
    control_t *c = control_create(&cfg, err, sizeof err);
    if (!c) {
        fprintf(stderr, "bench_cell: %s\n", err);
        simloop_free(&s);
        return -1;
    }
    if (bm->nosafety)
        control_bench_separation_off(c);
    int excluded = 0;
    double bound = scene_bound(&s, &cfg, &excluded);
    const double link_clearance = cfg.safety.link_clearance;
    int near = 0, near_misses = 0;
    double phase_s[PH_N] = {0};
    static lockstep_t ls;
    const int64_t period_us = control_period_us(c);
    lockstep_init(&ls, &s, &cfg, period_us, 33333, 0.001, seed * 2654435761u + 1);
    arm_track_t track[2];
    memset(track, 0, sizeof track);
    double min_dist = 1e9, stop_s = 0;
    const control_out_t *out = &ls.out;
    int done = 0;
    while (!done) {
        if (lockstep_tick(&ls, c)) {
            for (int a = 0; a < 2; a++) {
                v3_t v = v3_from_array(out->twist[a].linear);
                tf_t wb = config_world_from_base(&cfg, a);
                v3_t pos, eul;
                arm_fw_pose(&s.fw[a], &pos, &eul);
                const duet_arm_plan_t *P = &out->status.arms[a];
                v3_t tool_w = tf_apply(wb, pos), v_w = tf_rotate(wb, v);
                osc_ctx_t x = { bm->name, (unsigned long long)seed, a, simloop_time(&s), P };
                track_arm(&track[a], tool_w, v_w, period_us * 1e-6, P->state, st, &x);
                int gph = control_grip_phase(c, a);
                track_goal(&track[a], tool_w, v_w, v3_from_array(P->goal_xyz), P->state, gph, st, &x);
                phase_s[phase_of(P, gph)] += period_us * 1e-6;
                if (P->state == FSM_PICK_LOCK && P->pos_err < cfg.control.reach_tol &&
                    fabs(P->yaw_err) >= cfg.control.yaw_tol)
                    st->yaw_wait_s += period_us * 1e-6;
                if (P->safety == DUET_ARM_PLAN_T_SAFETY_STOP)
                    stop_s += period_us * 1e-6;
            }
            track_cell(&s, &cfg, &out->status, period_us * 1e-6, st);
            double d = world_arm_distance(s.world, NULL);
            if (d < min_dist)
                min_dist = d;
            if (d < link_clearance && !near) {
                near_misses++;
                near = 1;
            } else if (d > link_clearance + NEAR_HYST_M) {
                near = 0;
            }
        }
        simloop_step(&s);
        if (simloop_all_sorted(&s) || simloop_time(&s) >= time_limit)
            done = 1;
        if (bm->nosafety && s.collisions > 0)
            done = 1;   /* both arms faulted: the run is over */
    }
    int sorted, remaining;
    world_sort_counts(s.world, &sorted, &remaining);
    if (!simloop_all_sorted(&s))
        st->timeouts++;
    st->runs++;
    st->parts += sorted + remaining;
    st->sorted += sorted;
    st->contacts += s.collisions;
    st->sim_s += simloop_time(&s);
    st->stop_s += stop_s;
    st->bound_s += bound;
    st->excluded += excluded;
    st->near_misses += near_misses;
    for (int k = 0; k < PH_N; k++)
        st->phase_s[k] += phase_s[k];
    if (min_dist < st->min_dist)
        st->min_dist = min_dist;
    if (verbose)
        fprintf(stderr, "  %-13s seed %-4llu sorted %d/%d in %6.1f s (bound %5.1f s)  min_dist %.3f m  "
                "near misses %d  contacts %d\n", bm->name, (unsigned long long)seed, sorted, sorted + remaining,
                simloop_time(&s), bound, min_dist, near_misses, s.collisions);
    if (verbose && !simloop_all_sorted(&s)) {
        const control_stats_t *cs = control_stats(c);
        fprintf(stderr, "    planner: placed %lld grasp failures %lld aborts %lld; parts not sorted:\n",
                (long long)cs->placed, (long long)cs->grasp_failures, (long long)cs->aborts);
        for (int i = 0; i < world_object_count(s.world); i++) {
            world_object_t o;
            if (world_object(s.world, i, &o) == 0 && o.state != WORLD_IN_BIN)
                fprintf(stderr, "      #%d %s M%d state %d at (%.3f, %.3f, %.3f) grasped %d times\n", o.id,
                        o.cls == WORLD_CLASS_NUT ? "nut" : "bolt", o.metric, o.state, o.pose.t.x, o.pose.t.y,
                        o.pose.t.z, o.times_grasped);
        }
    }
    control_destroy(c);
    simloop_free(&s);
    return 0;
}

static double per_run(const mode_stats_t *st, double x) { return x / (st->runs ? st->runs : 1); }
static double per_arm_run(const mode_stats_t *st, double x) { return x / (2.0 * (st->runs ? st->runs : 1)); }
static double success_of(const mode_stats_t *st) { return st->parts ? (double)st->sorted / st->parts : 0.0; }
static double opm_of(const mode_stats_t *st) { return st->sim_s > 0 ? st->sorted / (st->sim_s / 60.0) : 0.0; }
static double eff_of(const mode_stats_t *st) { return st->sim_s > 0 ? st->bound_s / st->sim_s : 0.0; }
static double jerk_of(const mode_stats_t *st) { return st->jerk_n ? st->jerk_sum / st->jerk_n : 0.0; }

static void print_line(const bench_mode_t *bm, const mode_stats_t *st)
{
    if (bm->nosafety) {
        printf("BENCH cell mode=%s contacts=%d near_misses=%d min_dist_m=%.4f success=%.4f objects_per_min=%.2f "
               "oscillations=%.1f osc_raw=%.1f osc_goal=%.1f runs=%d timeouts=%d\n",
               bm->name, st->contacts, st->near_misses, st->min_dist, success_of(st), opm_of(st),
               per_arm_run(st, (double)st->osc), per_arm_run(st, (double)st->osc_raw), per_arm_run(st, (double)st->osc_goal),
               st->runs, st->timeouts);
        return;
    }
    printf("BENCH cell mode=%s success=%.4f objects_per_min=%.2f efficiency=%.3f min_dist_m=%.4f "
           "oscillations=%.1f osc_raw=%.1f osc_goal=%.1f jerk=%.2f path_m=%.3f",
           bm->name, success_of(st), opm_of(st), eff_of(st), st->min_dist, per_arm_run(st, (double)st->osc),
           per_arm_run(st, (double)st->osc_raw), per_arm_run(st, (double)st->osc_goal), jerk_of(st), per_arm_run(st, st->path));
    for (int k = 0; k < PH_N; k++)
        printf(" %s_s=%.2f", k_phase[k], per_run(st, st->phase_s[k]));
    printf(" bound_s=%.2f both_work_s=%.2f lock_s=%.2f yaw_wait_s=%.2f contacts=%d near_misses=%d free_close=%ld free_min_m=%.4f stop_margin_m=%.4f "
           "sweep_out_m=%.4f runs=%d timeouts=%d\n", per_run(st, st->bound_s), per_run(st, st->both_work_s),
           per_run(st, st->lock_s), per_run(st, st->yaw_wait_s), st->contacts,
           st->near_misses, st->free_close, st->free_min < 1e8 ? st->free_min : -1.0, st->stop_margin, st->sweep_out,
           st->runs, st->timeouts);
}

static int mode_selected(const char *which, const bench_mode_t *bm)
{
    if (!strcmp(which, "all"))
        return 1;
    if (!strcmp(which, "both"))
        return !bm->nosafety;
    if (!strcmp(which, "nosafety"))
        return bm->nosafety;
    return !strcmp(which, bm->name);
}

int main(int argc, char **argv)
{
    int runs = 50, parts = 6, verbose = 0;
    uint64_t seed0 = 1000;
    double time_limit = 240.0;
    const char *cfg_path = "config/sim.conf";
    const char *which = "all";
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--runs") && i + 1 < argc) runs = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--objects") && i + 1 < argc) parts = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--seed") && i + 1 < argc) seed0 = strtoull(argv[++i], NULL, 10);
        else if (!strcmp(argv[i], "--time-limit") && i + 1 < argc) time_limit = atof(argv[++i]);
        else if (!strcmp(argv[i], "--config") && i + 1 < argc) cfg_path = argv[++i];
        else if (!strcmp(argv[i], "--mode") && i + 1 < argc) which = argv[++i];
        else if (!strcmp(argv[i], "--verbose")) verbose = 1;
        else if (!strcmp(argv[i], "--osc-log") && i + 1 < argc) {
            g_osc_log = fopen(argv[++i], "w");
            if (!g_osc_log) {
                fprintf(stderr, "bench_cell: cannot write --osc-log %s\n", argv[i]);
                return 2;
            }
        }
        else {
            fprintf(stderr, "usage: bench_cell [--runs K] [--objects N] [--seed S] [--time-limit S] [--config F] "
                            "[--mode all|both|nosafety|iapf|apf|iapf_nosafety|apf_nosafety] [--verbose]\n");
            return 2;
        }
    }
    int any = 0;
    for (int m = 0; m < N_MODES; m++)
        any |= mode_selected(which, &k_modes[m]);
    if (!any) {
        fprintf(stderr, "bench_cell: unknown --mode '%s': use all, both, nosafety, iapf, apf, iapf_nosafety "
                        "or apf_nosafety\n", which);
        return 2;
    }
    if (runs < 1 || parts < 1 || parts > BOUND_MAX_PARTS || !(time_limit > 0.0)) {
        fprintf(stderr, "bench_cell: --runs and --time-limit must be positive and --objects 1..%d\n",
                BOUND_MAX_PARTS);
        return 2;
    }
    log_init("bench_cell", LOG_WARN);
    static duet_config_t cfg;
    config_load_or_exit(cfg_path, &cfg);
    log_set_level(LOG_WARN);
    static mode_stats_t st[N_MODES];
    memset(st, 0, sizeof st);
    for (int m = 0; m < N_MODES; m++)
        st[m].min_dist = st[m].stop_margin = st[m].free_min = 1e9;
    clock_t t0 = clock();
    for (int k = 0; k < runs; k++) {
        for (int m = 0; m < N_MODES; m++) {
            if (!mode_selected(which, &k_modes[m]))
                continue;
            if (run_one(&cfg, &k_modes[m], seed0 + (uint64_t)k, parts, time_limit, verbose, &st[m]) != 0)
                return 1;
        }
    }
    double cpu = (double)(clock() - t0) / CLOCKS_PER_SEC;
    printf("%-13s %8s %8s %6s %10s %8s %8s %6s %8s %6s %8s %8s\n", "mode", "success", "obj/min", "eff",
           "min_dist_m", "path_m", "jerk", "osc", "osc_goal", "near", "contacts", "timeouts");
    for (int m = 0; m < N_MODES; m++) {
        const mode_stats_t *q = &st[m];
        if (!q->runs)
            continue;
        printf("%-13s %8.4f %8.2f %6.3f %10.4f %8.3f %8.2f %6.1f %8.1f %6d %8d %8d\n", k_modes[m].name,
               success_of(q), opm_of(q), eff_of(q), q->min_dist, per_arm_run(q, q->path), jerk_of(q),
               per_arm_run(q, (double)q->osc), per_arm_run(q, (double)q->osc_goal), q->near_misses, q->contacts,
               q->timeouts);
    }
    printf("\nwhere the time goes: arm-seconds summed over the %d scenes (both arms), share of all\n", runs);
    printf("%-13s", "mode");
    for (int k = 0; k < PH_N; k++)
        printf(" %13s", k_phase[k]);
    printf(" %9s %9s\n", "sim_s", "bound_s");
    for (int m = 0; m < N_MODES; m++) {
        const mode_stats_t *q = &st[m];
        if (!q->runs || k_modes[m].nosafety)
            continue;
        double all = 0.0;
        for (int k = 0; k < PH_N; k++)
            all += q->phase_s[k];
        printf("%-13s", k_modes[m].name);
        for (int k = 0; k < PH_N; k++)
            printf(" %7.1f %4.1f%%", q->phase_s[k], all > 0 ? 100.0 * q->phase_s[k] / all : 0.0);
        printf(" %9.1f %9.1f\n", q->sim_s, q->bound_s);
    }
    printf("\noscillations by role, per arm and run: lock holder / waiting for the lock / idle\n");
    printf("%-13s %20s   %20s\n", "mode", "oscillations", "osc_goal");
    for (int m = 0; m < N_MODES; m++) {
        const mode_stats_t *q = &st[m];
        if (q->runs)
            printf("%-13s %6.1f %6.1f %6.1f   %6.1f %6.1f %6.1f\n", k_modes[m].name,
                   per_arm_run(q, (double)q->osc_role[ROLE_HOLD]), per_arm_run(q, (double)q->osc_role[ROLE_WAIT]),
                   per_arm_run(q, (double)q->osc_role[ROLE_IDLE]), per_arm_run(q, (double)q->osc_goal_role[ROLE_HOLD]),
                   per_arm_run(q, (double)q->osc_goal_role[ROLE_WAIT]),
                   per_arm_run(q, (double)q->osc_goal_role[ROLE_IDLE]));
    }
    int excluded = 0;
    for (int m = 0; m < N_MODES; m++)
        excluded = st[m].excluded > excluded ? st[m].excluded : excluded;
    printf("(%d scenarios of %d parts, baseline = classic APF in the same run; *_nosafety = SIMULATION ONLY, "
           "the safety layer's separation stop and slow-down off; parts no arm may sort, left out of the "
           "bound: %d; %.0f s CPU)\n", runs, parts, excluded, cpu);
    for (int m = 0; m < N_MODES; m++)
        if (st[m].runs)
            print_line(&k_modes[m], &st[m]);
    return 0;
}
