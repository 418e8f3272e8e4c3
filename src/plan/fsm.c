/* fsm: see fsm.h. */
#include "plan/fsm.h"

#include "core/segdist.h"
#include "plan/safety.h"

#include <assert.h>
#include <stddef.h>
#include <math.h>

/* A gripper reading (0 open .. 1 closed) that changes by less than this in one tick:
 * the fingers have stopped, on the part or fully closed. */
#define FSM_GRIP_STILL 0.002
/* Scoped: a closing gripper whose reading rose this much since the close began has
 * started (4 mm of the 85 mm stroke): once still again it holds the part or is shut. */
#define FSM_GRIP_MOVED 0.05
/* m: in PICK_LOCK the tool travels at approach height, never more than this below it. */
#define FSM_APPROACH_FLOOR 0.01
/* Points of one arm's sweep at most (sweep_of). */
#define FSM_SWEEP_N 12

void fsm_from_config(const duet_config_t *cfg, fsm_params_t *p)
{
    p->reach_tol = cfg->control.reach_tol;
    p->reach_speed = cfg->control.reach_speed;
    p->grasp_tol = cfg->control.grasp_tol;
    p->drop_tol = cfg->control.drop_tol;
    p->yaw_tol = cfg->control.yaw_tol;
    p->dwell = cfg->control.dwell;
    p->approach_height = cfg->control.approach_height;
    p->grasp_band = cfg->control.grasp_band;
    p->lift_height = cfg->control.lift_height;
    p->gripper_open_tol = cfg->control.gripper_open_tol;
    p->gripper_empty = cfg->control.gripper_empty;
    p->gripper_settle = cfg->control.gripper_settle;
    p->gripper_max = cfg->control.gripper_max;
    p->pick_timeout = cfg->control.pick_timeout;
    p->transition_reach = cfg->control.transition_reach;
    p->transition_clearance = cfg->control.transition_clearance;
    /* Scoped lock: sweeps this far apart keep the arms outside d_slow even closing at
     * both arms' full speed (safety.h), plus the links' margin beside the base-tool plane. */
    safety_params_t sp;
    safety_from_config(cfg, &sp);
    p->scoped = cfg->control.fsm == CONFIG_FSM_SCOPED;
    p->scope_margin = cfg->control.scope_margin;
    p->sweep_links = cfg->control.scope_sweep == CONFIG_SWEEP_LINKS;
    p->scope_clear = safety_d_stop(&sp, 2.0 * cfg->limits.linear) + p->scope_margin +
                     (cfg->control.scope_clearance == CONFIG_CLEAR_SLOW ? sp.slow_margin : 0.0);
    p->a_max = cfg->limits.linear_accel;
    p->free_lift = p->scoped && (cfg->control.lift == CONFIG_LIFT_FREE ||
                                 (cfg->control.lift == CONFIG_LIFT_AUTO && cfg->control.mode == CONFIG_MODE_IAPF));
    p->funnel = cfg->control.descent == CONFIG_DESCENT_FUNNEL;
    p->funnel_radius = cfg->control.funnel_radius;
    p->funnel_clear = cfg->control.funnel_clear;
    p->funnel_core = cfg->control.funnel_core;
    /* Not config keys: the lift counts as done 1 cm short of lift_height; the z
     * constraints pull at 2 /s with 5 cm/s extra lift speed (iapf_zcon_t). */
    p->lift_tol = 0.01;
    p->k_z = 2.0;
    p->v_lift = 0.05;
}

void fsm_init(fsm_arm_t arms[2])
{
    for (int i = 0; i < 2; i++) {
        fsm_arm_t *a = &arms[i];
        a->state = FSM_IDLE;
        a->phase = FSM_GRIP_OPEN;
        a->dwell = a->timer = a->pick_time = 0.0;
        a->grasped = 0;
        a->object_id = -1;
        a->target = a->goal = a->task_goal = v3(0.0, 0.0, 0.0);
        a->target_yaw = a->goal_yaw = 0.0;
        a->zcon.kind = IAPF_Z_NONE;
        a->zcon.z_lo = a->zcon.z_hi = a->zcon.k_z = a->zcon.v_lift = 0.0;
        a->zcon.z_core = a->zcon.r_core = a->zcon.r_top = 0.0;
        a->gripper_cmd = 0.0;
        a->grip_prev = a->grip_start = 0.0;
        a->pregrasp = 0.0;
        a->waiting = a->uses_vision = 0;
        a->adopt = FSM_ADOPT_NONE;
        a->event = FSM_EV_NONE;
        a->lock = 0;
        a->cmd_age = 0.0;
    }
}

int fsm_is_critical(fsm_state_t s)
{
    return s == FSM_PICK_LOCK || s == FSM_GRIP || s == FSM_PLACE_LOCK || s == FSM_UNGRIP;
}

const char *fsm_state_name(fsm_state_t s)
{
    static const char *names[FSM_NSTATES] = { "IDLE", "PICK", "PICK_LOCK", "GRIP",
                                              "PLACE", "PLACE_LOCK", "UNGRIP", "DONE" };
    return (s >= 0 && s < FSM_NSTATES) ? names[s] : "?";
}

static int wants_lock(fsm_state_t s) { return s == FSM_PICK || s == FSM_PLACE; }

int fsm_lifting(const fsm_arm_t *a)
{
    assert(a != NULL);
    return a->state == FSM_PLACE && a->adopt == FSM_ADOPT_LIFT;
}

int fsm_upgrade_lock(const fsm_state_t st[2], const double dist[2])
{
    assert(st != NULL && dist != NULL);
    if (fsm_is_critical(st[0]) || fsm_is_critical(st[1]))
        return -1; /* the holder keeps the lock until its own progress releases it */
    int w0 = wants_lock(st[0]), w1 = wants_lock(st[1]);
    if (w0 && w1) {
        /* Both ask: distance priority (paper Fig. 10), ties to the left arm; a NaN
         * distance loses. */
        double d0 = isfinite(dist[0]) ? dist[0] : INFINITY;
        double d1 = isfinite(dist[1]) ? dist[1] : INFINITY;
        return d1 < d0 ? 1 : 0;
    }
    if (w0)
        return 0;
    if (w1)
        return 1;
    return -1;
}

static double hdist(v3_t a, v3_t b) { return hypot(a.x - b.x, a.y - b.y); }

/* Twice the signed area of (o, a, b) in xy. */
static double cross2(v3_t o, v3_t a, v3_t b) { return (a.x - o.x) * (b.y - o.y) - (a.y - o.y) * (b.x - o.x); }

/* q inside or on the triangle (a, b, c) in xy (a degenerate one counts its whole line:
 * conservative, it can only make the sweeps nearer). */
static int in_triangle(v3_t q, v3_t a, v3_t b, v3_t c)
{
    double d1 = cross2(a, b, q), d2 = cross2(b, c, q), d3 = cross2(c, a, q);
    int neg = d1 < 0.0 || d2 < 0.0 || d3 < 0.0, pos = d1 > 0.0 || d2 > 0.0 || d3 > 0.0;
    return !(neg && pos);
}

/* q inside the convex hull of h[0..n-1]: inside one of its triangles. */
static int in_hull(v3_t q, const v3_t *h, int n)
{
    for (int i = 0; i < n; i++)
        for (int j = i + 1; j < n; j++)
            for (int k = j + 1; k < n; k++)
                if (in_triangle(q, h[i], h[j], h[k]))
                    return 1;
    return 0;
}

double fsm_hull_distance(const v3_t *a, int na, const v3_t *b, int nb)
{
    assert(a != NULL && b != NULL && na >= 1 && na <= FSM_HULL_MAX && nb >= 1 && nb <= FSM_HULL_MAX);
    v3_t A[FSM_HULL_MAX], B[FSM_HULL_MAX];
    for (int i = 0; i < na; i++)
        A[i] = v3(a[i].x, a[i].y, 0.0);
    for (int i = 0; i < nb; i++)
        B[i] = v3(b[i].x, b[i].y, 0.0);
    for (int i = 0; i < na; i++)
        if (in_hull(A[i], B, nb))
            return 0.0;
    for (int i = 0; i < nb; i++)
        if (in_hull(B[i], A, na))
            return 0.0;
    /* Disjoint convex sets: the distance is between two edges, and every edge is the
     * segment of two of the points (the diagonals inside can only be further). */
    double best = INFINITY;
    for (int i = 0; i < na; i++)
        for (int j = i; j < na; j++)
            for (int k = 0; k < nb; k++)
                for (int l = k; l < nb; l++) {
                    double d = segdist(A[i], A[j], B[k], B[l]).dist;
                    if (d < best)
                        best = d;
                }
    return best;
}

v3_t fsm_transition_point(const fsm_params_t *p, v3_t home, v3_t goal, v3_t base,
                          v3_t other_goal, v3_t other_tool)
{
    assert(p != NULL);
    /* Ten steps along home -> goal, furthest first: bounded and deterministic. */
    for (int k = 10; k >= 1; k--) {
        double lam = k / 10.0;
        v3_t q = v3_add(home, v3_scale(v3_sub(goal, home), lam));
        q.z = home.z > goal.z ? home.z : goal.z; /* wait high, never low over the table */
        if (hdist(q, other_goal) >= p->transition_clearance &&
            hdist(q, other_tool) >= p->transition_clearance &&
            hdist(q, base) <= p->transition_reach)
            return q;
    }
    return home;
}

static void set_state(fsm_arm_t *a, fsm_state_t s)
{
    a->state = s;
    a->timer = 0.0;
    a->dwell = 0.0;
    a->phase = FSM_GRIP_OPEN;
}

/* Time t (s, counted in ticks of dt) has reached duration d at the tick nearest to it
 * (t is at least one tick wherever it is tested). */
static int reached(double t, double d, double dt) { return t + 0.5 * dt > d; }

/* t has gone on longer than d: at least one tick past reached(). */
static int exceeded(double t, double d, double dt) { return t - 0.5 * dt > d; }

/* Inside a tolerance for `need` seconds in a row (at least this tick). */
static int dwell(fsm_arm_t *a, int inside, double need, double dt)
{
    a->dwell = inside ? a->dwell + dt : 0.0;
    return inside && reached(a->dwell, need, dt);
}

/* Leaves the current grip phase for the next one: its timer starts again. */
static void next_phase(fsm_arm_t *a, fsm_grip_phase_t ph)
{
    a->phase = ph;
    a->timer = a->dwell = 0.0;
}

static v3_t approach_point(const fsm_params_t *p, v3_t target)
{
    return v3(target.x, target.y, target.z + p->approach_height);
}

/* Goal of the task for lock priority and waiting: the approach point or the drop. */
static v3_t task_goal_of(const fsm_params_t *p, const fsm_arm_t *a, const fsm_arm_in_t *in)
{
    switch (a->state) {
    case FSM_PICK:
    case FSM_PICK_LOCK:
        return approach_point(p, a->target);
    case FSM_GRIP:
        return a->target;
    case FSM_PLACE:
    case FSM_PLACE_LOCK:
    case FSM_UNGRIP:
        return in->drop;
    default:
        return in->home;
    }
}

/* PICK and PICK_LOCK: follow the tracked object; with the lock, dwell at the approach
 * point (aligned in yaw) to begin GRIP, or give up after pick_timeout. */
static void progress_pick(const fsm_params_t *p, fsm_arm_t *a, const fsm_arm_in_t *in, int target_ok,
                          double dt)
{
    if (!target_ok) {
        set_state(a, FSM_DONE);
        a->event = FSM_EV_ABORTED;
        return;
    }
    a->target = in->target;   /* follow the tracked object until GRIP */
    a->target_yaw = in->target_yaw;
    a->pregrasp = isfinite(in->pregrasp) && in->pregrasp > 0.0 && in->pregrasp < 1.0
                      ? in->pregrasp : 0.0;
    if (a->state != FSM_PICK_LOCK)
        return;
    a->pick_time += dt;
    double ey = fabs(ang_wrap(in->tool_yaw - a->target_yaw));
    int descend;
    if (p->funnel) {
        /* On the move: the funnel's law brakes each axis to the part by itself. */
        descend = hypot(in->tool.x - a->target.x, in->tool.y - a->target.y) < p->funnel_radius && ey < p->yaw_tol;
    } else {
        /* Slow as well as near: an arm that brakes hard (attraction = braking) is within
         * reach_tol at 0.1 m/s, and its xy momentum would swing the descent to and fro. */
        double e = v3_dist(in->tool, approach_point(p, a->target));
        int slow = v3_norm(in->tool_v) <= p->reach_speed;
        descend = dwell(a, e < p->reach_tol && ey < p->yaw_tol && slow, p->dwell, dt);
    }
    if (descend) {
        set_state(a, FSM_GRIP);
        a->event = FSM_EV_GRIP_BEGIN;
    } else if (exceeded(a->pick_time, p->pick_timeout, dt)) {
        set_state(a, FSM_DONE);
        a->event = FSM_EV_ABORTED;
    }
}

/* The tool is within grasp_tol of the grasp point and stays there while the fingers
 * close (gripper_settle) as it moves now. Going away from the point, it would go on for
 * that long (a late cell overshoots the point and rebounds: the fingers would close
 * above the part); going towards it is arriving, and the field holds it there.
 * (Judged per axis instead, a tool coming down the funnel's last millimetres while it
 * centres waits as well: bench-cell's efficiency 0.708 -> 0.671.) */
static int at_grasp_point(const fsm_params_t *p, const fsm_arm_t *a, const fsm_arm_in_t *in)
{
    v3_t off = v3_sub(in->tool, a->target);
    double d = v3_norm(off);
    double away = d > 0.0 ? v3_dot(in->tool_v, off) / d : 0.0;
    return d + (away > 0.0 ? away : 0.0) * p->gripper_settle < p->grasp_tol;
}

/* GRIP: open to the pre-grasp width, descend, close until the fingers stop, lift. */
static void progress_grip(const fsm_params_t *p, fsm_arm_t *a, const fsm_arm_in_t *in, double dt)
{
    switch (a->phase) {
    case FSM_GRIP_OPEN:
        /* Open to the pre-grasp width (not wider: neighbours), then descend. Scoped:
         * the settle time counts from the command (set in PICK_LOCK already). */
        if ((reached(p->scoped ? a->cmd_age : a->timer, p->gripper_settle, dt) &&
             fabs(in->gripper - a->pregrasp) <= p->gripper_open_tol) ||
            reached(a->timer, p->gripper_max, dt))
            next_phase(a, FSM_GRIP_DESCEND);
        break;
    case FSM_GRIP_DESCEND:
        a->pick_time += dt;
        if (dwell(a, at_grasp_point(p, a, in), p->dwell, dt)) {
            next_phase(a, FSM_GRIP_CLOSE);
            a->grip_prev = a->grip_start = in->gripper;
        } else if (exceeded(a->pick_time, p->pick_timeout, dt)) {
            /* Could not get down to it: lift away empty. */
            next_phase(a, FSM_GRIP_LIFT);
            a->grasped = 0;
            a->event = FSM_EV_GRASP_FAILED;
        }
        break;
    case FSM_GRIP_CLOSE: {
        /* Decide once the fingers have stopped (on the part or fully closed), or at
         * the latest after gripper_max. Still before they started means nothing:
         * gripper_settle gives them the time to start, unless (scoped) they already
         * moved and stopped again. */
        int still = fabs(in->gripper - a->grip_prev) < FSM_GRIP_STILL;
        int moved = p->scoped && in->gripper - a->grip_start >= FSM_GRIP_MOVED;
        a->grip_prev = in->gripper;
        if (reached(a->timer, p->gripper_max, dt) ||
            ((moved || reached(a->timer, p->gripper_settle, dt)) && dwell(a, still, p->dwell, dt))) {
            a->grasped = in->gripper < p->gripper_empty;
            a->event = a->grasped ? FSM_EV_GRASPED : FSM_EV_GRASP_FAILED;
            if (p->scoped && p->free_lift && a->grasped) {
                set_state(a, FSM_PLACE);     /* lifts from a->target without the lock */
                a->adopt = FSM_ADOPT_LIFT;
                a->lift_top = a->target.z + p->lift_height;   /* as GRIP_LIFT */
            } else {
                next_phase(a, FSM_GRIP_LIFT);
            }
        }
        break;
    }
    case FSM_GRIP_LIFT:
    default:
        if (in->tool.z >= a->target.z + p->lift_height - p->lift_tol ||
            reached(a->timer, p->pick_timeout, dt))
            set_state(a, a->grasped ? FSM_PLACE : FSM_DONE);
        break;
    }
}

/* The carrying height (m): transition points wait at the higher of home and drop. */
static double carry_z(const fsm_arm_in_t *in) { return in->home.z > in->drop.z ? in->home.z : in->drop.z; }

int fsm_adopt(const fsm_params_t *p, fsm_arm_t *a, const fsm_arm_in_t *in)
{
    if (a->state != FSM_IDLE || !v3_isfinite(in->tool) || !isfinite(in->gripper) ||
        !(in->gripper > p->gripper_open_tol))
        return 0;
    a->adopt = FSM_ADOPT_SETTLE;
    a->timer = a->dwell = 0.0;
    a->grip_prev = in->gripper;
    a->target = in->tool;           /* stands still here while the fingers settle */
    a->goal = a->task_goal = in->tool;
    a->gripper_cmd = in->gripper;
    a->zcon.kind = IAPF_Z_NONE;
    return 1;
}

int fsm_gripper_held(const fsm_arm_t *a)
{
    return a->adopt == FSM_ADOPT_SETTLE || a->adopt == FSM_ADOPT_RAISE;
}

/* The fingers have been still for a dwell after gripper_settle, or gripper_max passed
 * (the closing rule of GRIP_CLOSE). */
static int fingers_settled(const fsm_params_t *p, fsm_arm_t *a, const fsm_arm_in_t *in, double dt)
{
    int still = fabs(in->gripper - a->grip_prev) < FSM_GRIP_STILL;
    a->grip_prev = in->gripper;
    return reached(a->timer, p->gripper_max, dt) ||
           (reached(a->timer, p->gripper_settle, dt) && dwell(a, still, p->dwell, dt));
}

static void begin_check(fsm_arm_t *a, const fsm_arm_in_t *in)
{
    a->adopt = FSM_ADOPT_CHECK;
    a->timer = a->dwell = 0.0;
    a->grip_prev = in->gripper;
    a->target = in->tool;           /* stands still here while the fingers close */
}

/* FSM_ADOPT_SETTLE, RAISE and CHECK (fsm_adopt_t). */
static void progress_adopt(const fsm_params_t *p, fsm_arm_t *a, const fsm_arm_in_t *in, double dt)
{
    int between = in->gripper > p->gripper_open_tol && in->gripper < p->gripper_empty;
    switch (a->adopt) {
    case FSM_ADOPT_SETTLE:
        if (!fingers_settled(p, a, in, dt))
            return;
        if (!between) {
            a->adopt = FSM_ADOPT_NONE;   /* open, or closed on nothing: IDLE opens it */
        } else if (in->tool.z >= carry_z(in) - p->lift_tol) {
            begin_check(a, in);
        } else {
            a->adopt = FSM_ADOPT_RAISE;
            a->timer = a->dwell = 0.0;
            a->target = in->tool;       /* the raise starts here */
        }
        return;
    case FSM_ADOPT_RAISE:
        if (in->tool.z >= carry_z(in) - p->lift_tol || reached(a->timer, p->pick_timeout, dt))
            begin_check(a, in);
        return;
    case FSM_ADOPT_CHECK:
        if (!fingers_settled(p, a, in, dt))
            return;
        if (between) {
            set_state(a, FSM_PLACE);
            a->adopt = FSM_ADOPT_LIFT;  /* at the carrying height already, but for a timeout */
            a->lift_top = carry_z(in);
            a->grasped = 1;
            a->target = in->tool;
            a->event = FSM_EV_ADOPTED;
        } else {
            a->adopt = FSM_ADOPT_NONE;  /* closed on nothing: IDLE opens it */
        }
        return;
    default:
        return;
    }
}

/* Progress of one arm (no lock decisions here). */
static void progress(const fsm_params_t *p, fsm_arm_t *a, const fsm_arm_in_t *in, double dt)
{
    a->event = FSM_EV_NONE;
    a->timer += dt;
    a->cmd_age += dt;
    int target_ok = in->target_valid && v3_isfinite(in->target) && in->object_id == a->object_id;
    switch (a->state) {
    case FSM_IDLE:
        if (a->adopt != FSM_ADOPT_NONE) {
            progress_adopt(p, a, in, dt);
        } else if (in->target_valid && v3_isfinite(in->target)) {
            a->object_id = in->object_id;
            a->target = in->target;
            a->target_yaw = in->target_yaw;
            a->grasped = 0;
            set_state(a, FSM_PICK);
            a->event = FSM_EV_STARTED;
        }
        break;
    case FSM_PICK:
    case FSM_PICK_LOCK:
        progress_pick(p, a, in, target_ok, dt);
        break;
    case FSM_GRIP:
        progress_grip(p, a, in, dt);
        break;
    case FSM_PLACE:
        /* Waits for the lock; a part adopted or grasped with free_lift is lifted first
         * (as GRIP_LIFT: done 1 cm short of lift_top, or after pick_timeout). */
        if (a->adopt == FSM_ADOPT_LIFT &&
            (in->tool.z >= a->lift_top - p->lift_tol || reached(a->timer, p->pick_timeout, dt)))
            a->adopt = FSM_ADOPT_NONE;
        break;
    case FSM_PLACE_LOCK:
        if (dwell(a, v3_dist(in->tool, in->drop) < p->drop_tol, p->dwell, dt))
            set_state(a, FSM_UNGRIP);
        break;
    case FSM_UNGRIP:
        /* Scoped: the part is free once the fingers are as open as before the grasp
         * (the pre-grasp width: the part's size + pregrasp_margin); they open on. */
        if ((p->scoped && a->pregrasp > p->gripper_open_tol && dwell(a, in->gripper <= a->pregrasp, p->dwell, dt)) ||
            (reached(a->timer, p->gripper_settle, dt) && in->gripper <= p->gripper_open_tol) ||
            reached(a->timer, p->gripper_max, dt)) {
            a->event = FSM_EV_PLACED;
            a->grasped = 0;
            set_state(a, FSM_DONE);
        }
        break;
    case FSM_DONE:
    default:
        a->object_id = -1;
        a->grasped = 0;
        set_state(a, FSM_IDLE);
        break;
    }
    if (a->state == FSM_IDLE || a->state == FSM_DONE)
        a->pick_time = 0.0;
}

/* The funnel (fsm.h) from approach height down to z_core, then to z_lo. */
static void funnel_to(const fsm_params_t *p, fsm_arm_t *a, double z_lo, double z_core)
{
    a->zcon.kind = IAPF_Z_FUNNEL;
    a->zcon.z_lo = z_lo;
    a->zcon.z_core = z_core;
    a->zcon.z_hi = approach_point(p, a->target).z;
    a->zcon.r_core = p->funnel_core;
    a->zcon.r_top = p->funnel_radius;
}

/* GRIP's outputs by phase: open above the part, descend, close in a band, lift. */
static void grip_outputs(const fsm_params_t *p, fsm_arm_t *a)
{
    switch (a->phase) {
    case FSM_GRIP_OPEN:
        a->gripper_cmd = a->pregrasp;
        a->goal = approach_point(p, a->target);
        if (p->funnel)
            funnel_to(p, a, a->goal.z, a->goal.z);   /* held at approach height */
        break;
    case FSM_GRIP_DESCEND:
        a->gripper_cmd = a->pregrasp;
        if (p->funnel) {
            funnel_to(p, a, a->target.z, a->target.z + p->funnel_clear);
        } else {
            a->zcon.kind = IAPF_Z_FLOOR;
            a->zcon.z_lo = a->target.z - p->grasp_band;
        }
        break;
    case FSM_GRIP_CLOSE:
        a->gripper_cmd = 1.0;
        a->zcon.kind = IAPF_Z_BAND;
        a->zcon.z_lo = a->target.z - p->grasp_band;
        a->zcon.z_hi = a->target.z + p->grasp_band;
        break;
    case FSM_GRIP_LIFT:
    default:
        a->gripper_cmd = a->grasped ? 1.0 : 0.0;
        a->goal = v3(a->target.x, a->target.y, a->target.z + p->lift_height);
        a->zcon.kind = IAPF_Z_LIFT;
        a->zcon.z_lo = a->target.z;
        a->zcon.z_hi = a->target.z + p->lift_height;
        break;
    }
}

/* Straight up from a->target (the adoption's start, or the grasp) to height top. */
static void lift_to(fsm_arm_t *a, double top)
{
    a->goal = v3(a->target.x, a->target.y, top);
    a->zcon.kind = IAPF_Z_LIFT;
    a->zcon.z_lo = a->target.z;
    a->zcon.z_hi = top;
}

static void outputs(const fsm_params_t *p, fsm_arm_t *a, const fsm_arm_in_t *in,
                    const fsm_arm_t *other, const fsm_arm_in_t *oin)
{
    a->zcon.kind = IAPF_Z_NONE;
    a->zcon.k_z = p->k_z;
    a->zcon.v_lift = p->v_lift;
    a->zcon.z_lo = a->zcon.z_hi = a->zcon.z_core = a->zcon.r_core = a->zcon.r_top = 0.0;
    a->waiting = 0;
    a->uses_vision = 0;
    a->goal_yaw = a->target_yaw;
    a->task_goal = task_goal_of(p, a, in);
    a->goal = a->task_goal;
    switch (a->state) {
    case FSM_IDLE:
    case FSM_DONE:
        if (a->adopt == FSM_ADOPT_RAISE) {
            a->gripper_cmd = in->gripper;   /* held: not sent (fsm_gripper_held) */
            lift_to(a, carry_z(in));
            a->task_goal = a->goal;
        } else if (a->adopt == FSM_ADOPT_SETTLE || a->adopt == FSM_ADOPT_CHECK) {
            a->gripper_cmd = a->adopt == FSM_ADOPT_CHECK ? 1.0 : in->gripper;
            a->goal = a->task_goal = a->target;
        } else {
            a->gripper_cmd = 0.0;
        }
        break;
    case FSM_PLACE:
        if (a->adopt == FSM_ADOPT_LIFT) {
            a->gripper_cmd = 1.0;
            lift_to(a, a->lift_top);
            break;
        }
        /* fall through */
    case FSM_PICK:
        a->waiting = 1;
        a->uses_vision = a->state == FSM_PICK;
        a->gripper_cmd = a->state == FSM_PLACE ? 1.0 : 0.0;
        a->goal = fsm_transition_point(p, in->home, a->task_goal, in->base,
                                       other->task_goal, oin->tool);
        break;
    case FSM_PICK_LOCK:
        a->uses_vision = 1;
        a->gripper_cmd = a->pregrasp;
        a->zcon.kind = IAPF_Z_FLOOR; /* travel at approach height, never below it */
        a->zcon.z_lo = a->goal.z - FSM_APPROACH_FLOOR;
        break;
    case FSM_GRIP:
        grip_outputs(p, a);
        break;
    case FSM_PLACE_LOCK:
        a->gripper_cmd = 1.0;
        break;
    case FSM_UNGRIP:
        a->gripper_cmd = 0.0;
        break;
    default:
        break;
    }
}

/* Arm a's sweep (fsm.h, scoped lock): a square of half-width scope_margin about the base,
 * the tool, the task goal, and home but in a pick (PICK, PICK_LOCK, GRIP end in PLACE,
 * which asks again), and the drop too while adopting. Returns the number of points;
 * r = the tool's braking distance (m). */
static int sweep_of(const fsm_params_t *p, const fsm_arm_t *a, const fsm_arm_in_t *in,
                    v3_t pts[FSM_SWEEP_N], double *r)
{
    const double m = p->scope_margin;
    int n = 0;
    if (p->sweep_links) {
        for (int k = 0; k < KIN_NPTS; k++)
            pts[n++] = in->links[k];   /* the tool is the last */
    } else {
        pts[n++] = v3(in->base.x - m, in->base.y - m, 0.0);
        pts[n++] = v3(in->base.x + m, in->base.y - m, 0.0);
        pts[n++] = v3(in->base.x + m, in->base.y + m, 0.0);
        pts[n++] = v3(in->base.x - m, in->base.y + m, 0.0);
        pts[n++] = in->tool;
    }
    pts[n++] = task_goal_of(p, a, in);
    int pick = a->state == FSM_PICK || a->state == FSM_PICK_LOCK || a->state == FSM_GRIP;
    if (!pick || a->adopt != FSM_ADOPT_NONE)
        pts[n++] = in->home;
    if (a->adopt != FSM_ADOPT_NONE)
        pts[n++] = in->drop;
    double v2 = v3_isfinite(in->tool_v) ? v3_dot(in->tool_v, in->tool_v) : INFINITY;
    *r = v2 / (2.0 * p->a_max);
    return n;
}

/* Arm a starts its working state for the phase it asked for. */
static void start_work(fsm_arm_t *a, int lock)
{
    set_state(a, a->state == FSM_PICK ? FSM_PICK_LOCK : FSM_PLACE_LOCK);
    if (a->state == FSM_PICK_LOCK)
        a->pick_time = 0.0;
    a->lock = lock;
}

/* The scoped lock (fsm.h): clear sweeps work at once without it; near ones as the paper. */
static void scoped_lock(const fsm_params_t *p, fsm_arm_t arms[2], const fsm_arm_in_t in[2],
                        const fsm_state_t st[2], const double dist[2])
{
    int w[2] = { wants_lock(st[0]), wants_lock(st[1]) };
    if (!w[0] && !w[1])
        return;
    v3_t sw[2][FSM_SWEEP_N];
    double r[2];
    int n[2];
    for (int i = 0; i < 2; i++)
        n[i] = sweep_of(p, &arms[i], &in[i], sw[i], &r[i]);
    double gap = fsm_hull_distance(sw[0], n[0], sw[1], n[1]) - r[0] - r[1];
    if (gap >= p->scope_clear) {
        for (int i = 0; i < 2; i++)
            if (w[i])
                start_work(&arms[i], 0);
        return;
    }
    if (w[0] && w[1]) {
        /* Both ask, near each other: the paper's rule (nearer goal first). */
        int up = fsm_upgrade_lock(st, dist);
        if (up >= 0 && !arms[1 - up].lock)
            start_work(&arms[up], 1);
        return;
    }
    int i = w[0] ? 0 : 1, j = 1 - i;
    if (arms[j].lock)
        return;                  /* the holder keeps it: i waits */
    if (fsm_is_critical(arms[j].state))
        arms[j].lock = 1;        /* j works near i's coming motion: j goes on, i waits */
    else
        start_work(&arms[i], 1);
}

void fsm_step(const fsm_params_t *p, fsm_arm_t arms[2], const fsm_arm_in_t in[2], double dt)
{
    assert(p != NULL && arms != NULL && in != NULL);
    assert(dt > 0.0 && isfinite(dt)); /* fsm.h: dt > 0, the control period (s) */
    for (int i = 0; i < 2; i++)
        progress(p, &arms[i], &in[i], dt);
    /* An arm still adopting asks for no lock. */
    fsm_state_t st[2];
    for (int i = 0; i < 2; i++)
        st[i] = arms[i].adopt != FSM_ADOPT_NONE ? FSM_IDLE : arms[i].state;
    double dist[2];
    for (int i = 0; i < 2; i++)
        dist[i] = v3_dist(in[i].tool, task_goal_of(p, &arms[i], &in[i]));
    for (int i = 0; i < 2; i++)
        arms[i].lock = arms[i].lock && fsm_is_critical(arms[i].state);
    if (p->scoped) {
        scoped_lock(p, arms, in, st, dist);
    } else {
        int up = fsm_upgrade_lock(st, dist);
        if (up >= 0)
            start_work(&arms[up], 1);
    }
    /* Task goals first (the waiting arm's transition point needs the other's). */
    for (int i = 0; i < 2; i++)
        arms[i].task_goal = task_goal_of(p, &arms[i], &in[i]);
    for (int i = 0; i < 2; i++) {
        double prev = arms[i].gripper_cmd;
        outputs(p, &arms[i], &in[i], &arms[1 - i], &in[1 - i]);
        if (fabs(arms[i].gripper_cmd - prev) > p->gripper_open_tol)
            arms[i].cmd_age = 0.0;
    }
}
