/* fsm: the priority state machine of docs/paper.md section 6 (paper Fig. 7-8) for two arms.
 * Pure C99: no allocation, no I/O, no globals. One fsm_step per control tick, given the
 * tick's length dt in seconds: every duration is in seconds, so the same parameters
 * mean the same times at any control rate. A duration counts as elapsed at the tick
 * nearest to it (elapsed + dt/2 > duration), "longer than" one tick later.
 *
 * States (values equal arm_plan_t.STATE_*): IDLE, PICK, PICK_LOCK, GRIP, PLACE,
 * PLACE_LOCK, UNGRIP, DONE. PICK_LOCK, GRIP, PLACE_LOCK and UNGRIP are "critical": the
 * arm in one of them holds the priority lock. An arm enters a critical state only
 * through upgrade_lock (PICK -> PICK_LOCK, PLACE -> PLACE_LOCK), which grants it only when
 * the other arm is not critical, so at most one arm ever holds the lock. The rules are
 * symmetric (the published code's both-in-PLACE branch was not): when both arms ask in
 * the same tick the one nearer its goal wins, an exact tie goes to the left arm.
 *
 * An arm waiting for the lock (PICK or PLACE without it) heads for a transition point:
 * the point furthest along home -> goal that stays transition_clearance (horizontally)
 * away from the other arm's goal and tool and within transition_reach of its own base.
 *
 * Scoped lock (fsm_params_t.scoped, control.fsm = "scoped"): the critical states are the
 * "working" states, and an arm may work without the lock while its coming motion stays
 * clear of the other's. Each arm's sweep is the region its links can cover until its
 * current task phase ends, seen from above: the convex hull of a square of half-width
 * scope_margin about its base (the shoulder and an elbow folded behind or beside the
 * base), its tool, task goal and, unless it picks (PICK, PICK_LOCK, GRIP: these end in
 * PLACE, which asks again), home (where an idle arm goes; a waiting arm heads between
 * home and its goal), the tool widened by its braking distance |v|^2 / (2 a_max). The
 * links lie near the vertical plane through base and tool (bench-cell: sweep_out_m).
 * With sweep_links (control.scope_sweep = "links") the arm's link chain as it is now
 * (fsm_arm_in_t.links: the capsules' centre points, docs/gen3-lite.md's kinematics)
 * replaces the base square. A wanting arm (PICK, PLACE) whose sweep is at least
 * scope_clear from the other's starts working without the lock (lock = 0):
 * scope_clear = d_slow (control.scope_clear = "slow") or d_stop ("stop") at the largest
 * closing speed 2 v_max, plus scope_margin for the links beside the plane or swinging
 * beyond the hull of the chain now; with "stop" the safety layer may slow two arms
 * working without the lock, but never has to stop them. If the sweeps are nearer,
 * the lock decides as in the paper: an arm working without it is given it (it goes on,
 * the asker waits); a lock holder keeps it; two askers: the nearer goal wins; an idle
 * other: the asker takes it. So at most one arm holds the lock, two arms work at once
 * only with clear sweeps (rechecked at every phase change, since each phase's sweep is
 * fixed when it starts), and nobody asks for ever while nobody holds it. In this mode the
 * gripper waits (gripper_settle) count from the command's last change, not from the
 * phase: the gripper commanded to the pre-grasp width during PICK_LOCK need not settle
 * again in GRIP_OPEN; GRIP_CLOSE ends once the fingers have moved (FSM_GRIP_MOVED) and
 * stopped, without waiting out gripper_settle; and UNGRIP ends once the fingers are as open as the pre-grasp width
 * (the part's size + pregrasp_margin: the part is free) for a dwell, not fully open
 * after gripper_settle; they open on in DONE and IDLE.
 *
 * Free lift (free_lift, scoped only; control.lift): the grasp ends GRIP, and the arm
 * lifts its part in PLACE without the lock, straight up by lift_height as GRIP's lift
 * would (FSM_ADOPT_LIFT, the adopted part's lift, with lift_top above the grasp point),
 * before it asks for the lock to carry it to the bin. So
 * the other arm may take the lock and start its pick while this one still lifts: the
 * lift leaves the serialised chain (bench-cell: the lift was 1 s of each part's 5 s).
 * The lifter moves only up near the table (IAPF_Z_LIFT fades its horizontal motion in)
 * and the new holder is given the repulsion from it (fsm_lifting) where the safety layer
 * would slow them (duet-control's holder_yield: d_min under d_slow at v_max), so both
 * yield near each other; the safety layer still holds d_stop. Under APF, whose
 * repulsion ends at rho_0, the two crowd each other into the safety layer's slow-down
 * (bench-cell: 95 % of the parts sorted, 8.09 a minute against 11.13 locked):
 * control.lift = "auto" frees the lift under iAPF only.
 *
 * Funnel descent (funnel, control.descent = "funnel"): PICK_LOCK ends once the tool is
 * within funnel_radius of the part horizontally and aligned in yaw, at any height and
 * speed, and GRIP's open and descent use the funnel law (iapf.h, IAPF_Z_FUNNEL): it
 * holds approach height while the fingers open, then goes down inside a floor from
 * approach height at funnel_radius to funnel_clear above the grasp point at funnel_core
 * and to the grasp point. The paper's ("vertical") stops at the approach point (reach_tol,
 * reach_speed, a dwell) and descends straight down (IAPF_Z_FLOOR).
 *
 * Positions are world frame (left base), m; yaws rad about world z.
 */
#ifndef DUET_FSM_H
#define DUET_FSM_H

#include "common/config.h"
#include "core/kin.h"
#include "core/math3d.h"
#include "plan/iapf.h"

typedef enum {
    FSM_IDLE = 0, FSM_PICK = 1, FSM_PICK_LOCK = 2, FSM_GRIP = 3,
    FSM_PLACE = 4, FSM_PLACE_LOCK = 5, FSM_UNGRIP = 6, FSM_DONE = 7,
    FSM_NSTATES = 8
} fsm_state_t;

/* Phases of GRIP (gripper sequencing). */
typedef enum { FSM_GRIP_OPEN = 0, FSM_GRIP_DESCEND = 1, FSM_GRIP_CLOSE = 2, FSM_GRIP_LIFT = 3 } fsm_grip_phase_t;

/* Events of one tick, for task allocation and logs. */
enum {
    FSM_EV_NONE = 0,
    FSM_EV_STARTED = 1,       /* IDLE -> PICK with a target */
    FSM_EV_GRIP_BEGIN = 2,    /* PICK_LOCK -> GRIP: the target position is now latched */
    FSM_EV_GRASPED = 3,       /* the gripper closed on something */
    FSM_EV_GRASP_FAILED = 4,  /* the gripper closed on nothing */
    FSM_EV_PLACED = 5,        /* UNGRIP finished: the object is in the bin */
    FSM_EV_ABORTED = 6,       /* target lost or pick timed out before GRIP */
    FSM_EV_ADOPTED = 7        /* after a restart: the gripper was found closed on a part,
                                 now carried to the bin (PLACE) */
};

/* Adoption of an arm found after a (re)start of the planner (fsm_adopt). The gripper's
 * reading alone cannot tell a part between the fingers from a pre-grasp opening (the
 * part's size + pregrasp_margin, commanded before a descent): the fingers are at rest
 * at a width between open and empty either way. Closing low over the table to find out
 * catches the part the open fingers straddle (a second grasp of it, or a knocked part),
 * so the question is asked only in the air. */
typedef enum {
    FSM_ADOPT_NONE = 0,
    FSM_ADOPT_CHECK = 1,      /* IDLE, at the carrying height: the gripper commanded
                                 closed, the arm still until the fingers stop, then the
                                 reading decides as in GRIP: part held -> PLACE, empty ->
                                 open */
    FSM_ADOPT_LIFT = 2,       /* PLACE: straight up to lift_top first (an adoption's: the
                                 carrying height, the higher of home and drop), no lock
                                 asked until there; also every grasp's lift with
                                 free_lift (lift_height above the grasp; fsm_lifting) */
    FSM_ADOPT_SETTLE = 3,     /* IDLE: no gripper command at all (fsm_gripper_held: the
                                 gripper finishes the last planner's command: a close
                                 holds, an open at the drop releases into the bin, a
                                 pre-grasp width stays), the arm still until the fingers
                                 stop: open or empty -> NONE (IDLE opens it), between ->
                                 RAISE, or CHECK when already at the carrying height */
    FSM_ADOPT_RAISE = 4       /* IDLE: straight up to the carrying height, the gripper
                                 still held as it is, then CHECK */
} fsm_adopt_t;

typedef struct {
    double reach_tol;        /* m, PICK_LOCK -> GRIP: tool this near the approach point */
    double reach_speed;      /* m/s, ... and at most this fast (tool_v): arriving, not passing */
    double grasp_tol;        /* m, descent done: tool this near the grasp point */
    double drop_tol;         /* m, PLACE_LOCK -> UNGRIP */
    double yaw_tol;          /* rad, yaw aligned before descending */
    double dwell;            /* s, inside a tolerance this long (at least one tick) */
    double approach_height;  /* m, approach point above the grasp point */
    double grasp_band;       /* m, half width of the z band held while closing */
    double lift_height;      /* m, lift above the grasp point before PLACE */
    double lift_tol;         /* m */
    double gripper_open_tol; /* reading <= this counts as open (0 open .. 1 closed) */
    double gripper_empty;    /* reading >= this after closing: nothing grasped */
    double gripper_settle;   /* s the gripper gets after a command, at least */
    double gripper_max;      /* s after which a gripper phase ends regardless */
    double pick_timeout;     /* s, PICK_LOCK + GRIP (before closing) longer: abort */
    double k_z;              /* 1/s, z constraint gain (iapf_zcon_t) */
    double v_lift;           /* m/s, extra lift speed */
    double transition_reach;     /* m, horizontal distance from own base */
    double transition_clearance; /* m */
    int    scoped;               /* 1: the scoped lock (see the top), 0: the paper's */
    double scope_margin;         /* m, the links beside the base-tool plane (> 0) */
    double scope_clear;          /* m, sweeps this far apart need no lock */
    int    sweep_links;          /* 1: the sweep's body is the link chain now (fsm_arm_in_t.links),
                                    0: the square of half-width scope_margin about the base */
    double a_max;                /* m/s^2, the tool's braking for the sweeps */
    int    free_lift;            /* scoped only, 1: the lift after a grasp is done in PLACE
                                    without the lock (FSM_ADOPT_LIFT, see the top) */
    int    funnel;               /* 1: the funnel descent (see the top), 0: vertical */
    double funnel_radius;        /* m, horizontal: GRIP begins within it; the funnel's top */
    double funnel_clear;         /* m above the grasp point, the floor at funnel_core */
    double funnel_core;          /* m, horizontal: the floor's core (< funnel_radius) */
} fsm_params_t;

/* Per-arm inputs of one tick (world frame). */
typedef struct {
    v3_t   tool;             /* m */
    v3_t   tool_v;           /* m/s, tool velocity (the scoped lock's braking distance) */
    double tool_yaw;         /* rad */
    double gripper;          /* measured 0 open .. 1 closed */
    v3_t   home, drop;       /* m */
    v3_t   base;             /* m, own base origin */
    v3_t   links[KIN_NPTS];  /* m, the link chain points now (kin_chain_points; sweep_links) */
    int    target_valid;     /* 1: a claimed object exists */
    int    object_id;
    v3_t   target;           /* m, grasp point of the claimed object */
    double target_yaw;       /* rad, the tool yaw for the grasp (pd_grasp_yaw) */
    double pregrasp;         /* gripper position to open to before a grasp (0 = fully
                                open): just wider than the part, to miss its neighbours */
} fsm_arm_in_t;

/* Per-arm state and outputs. */
typedef struct {
    fsm_state_t state;
    int    phase;            /* fsm_grip_phase_t while in GRIP */
    double dwell;            /* s, time inside the current tolerance */
    double timer;            /* s, time in the current state/phase */
    double pick_time;        /* s, time since PICK_LOCK began */
    int    grasped;          /* 1 when holding an object */
    double grip_prev;        /* gripper reading of the previous tick (CLOSE) */
    double grip_start;       /* gripper reading when CLOSE began */
    double pregrasp;         /* latched pre-grasp opening (fsm_arm_in_t) */
    int    object_id;        /* -1 when none */
    v3_t   target;           /* latched grasp point */
    double target_yaw;
    int    adopt;            /* fsm_adopt_t */
    double lift_top;         /* m, FSM_ADOPT_LIFT's height: the carrying height (adoption)
                                or lift_height above the grasp point (free lift) */
    int    lock;             /* 1: holds the priority lock (paper: every critical state) */
    double cmd_age;          /* s since gripper_cmd last changed (by > gripper_open_tol) */
    /* outputs */
    v3_t   goal;             /* m, world: what the force field attracts to */
    v3_t   task_goal;        /* m: the goal of the task (not the transition point) */
    double goal_yaw;         /* rad */
    iapf_zcon_t zcon;
    double gripper_cmd;      /* 0 open .. 1 closed */
    int    waiting;          /* 1: heading for the transition point */
    int    uses_vision;      /* 1: the goal comes from detections */
    int    event;            /* FSM_EV_* of this tick */
} fsm_arm_t;

/* The parameters from the config (section control: values, units and reasons in
 * config/common.conf). */
void fsm_from_config(const duet_config_t *cfg, fsm_params_t *p);
void fsm_init(fsm_arm_t arms[2]);
/* 1 for PICK_LOCK, GRIP, PLACE_LOCK, UNGRIP. */
int  fsm_is_critical(fsm_state_t s);
/* 1 while the arm lifts a part in PLACE without the lock (FSM_ADOPT_LIFT: after an
 * adoption, or a grasp with free_lift): it asks for no lock yet, and the lock holder
 * yields to it (duet-control gives the holder the repulsion then). */
int  fsm_lifting(const fsm_arm_t *a);
const char *fsm_state_name(fsm_state_t s);

/* A planner that (re)starts finds the arm as it is: call once per arm, with that arm's
 * first inputs, before its first fsm_step. An IDLE arm whose gripper is not open
 * (reading > gripper_open_tol) may hold a part: no gripper command goes out until the
 * fingers have stopped (FSM_ADOPT_SETTLE: a restart never opens a gripper, nor closes
 * one low over the table), then one at rest between open and empty is raised to the
 * carrying height and checked there (FSM_ADOPT_RAISE, FSM_ADOPT_CHECK): carried to its
 * bin (event FSM_EV_ADOPTED, PLACE) or, closed on nothing, opened. Returns 1 when the
 * adoption began, 0 when the arm is taken as it is (open gripper, or not IDLE). */
int  fsm_adopt(const fsm_params_t *p, fsm_arm_t *a, const fsm_arm_in_t *in);
/* 1 while the adoption leaves the gripper as the last planner left it (FSM_ADOPT_SETTLE,
 * FSM_ADOPT_RAISE): no gripper command goes out; gripper_cmd then mirrors the reading. */
int  fsm_gripper_held(const fsm_arm_t *a);

/* One tick of dt seconds (> 0, the control period): progress of each arm, then
 * upgrade_lock, then goals and gripper commands. */
void fsm_step(const fsm_params_t *p, fsm_arm_t arms[2], const fsm_arm_in_t in[2], double dt);

/* The lock rule alone (exposed for tests): returns the arm (0/1) that upgrades this tick,
 * or -1. dist[i] = distance of arm i to its task goal. */
int  fsm_upgrade_lock(const fsm_state_t st[2], const double dist[2]);

/* The scoped lock's geometry (exposed for tests): the horizontal distance (m, >= 0)
 * between the convex hulls of a[0..na-1] and b[0..nb-1] (z ignored; 1 <= n <= 8). */
#define FSM_HULL_MAX 12
double fsm_hull_distance(const v3_t *a, int na, const v3_t *b, int nb);

/* Transition point for arm i waiting while the other works (see top). */
v3_t fsm_transition_point(const fsm_params_t *p, v3_t home, v3_t goal, v3_t base,
                          v3_t other_goal, v3_t other_tool);

#endif
