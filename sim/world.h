/* world: the ODE model of the dual-arm cell: table, two Gen3 Lite arms with 2-finger
 * grippers, drop bins, nuts and bolts.
 *
 * Frames: "world" is the left-arm base frame (config.h); every pose in and out of this
 * module is in world unless a name says otherwise. Units: m, kg, s, rad.
 *
 * Model (docs/platform-notes.md, ODE section, for what was measured to work):
 * - Each arm: 6 rigid links on hinge joints along the classic DH z axes (core/kin.h),
 *   driven by hinge velocity motors (dParamVel + dParamFMax). The links carry the
 *   gravity-compensated behaviour of the real arm (gravity is off on arm links: the
 *   firmware's gravity compensation is not what is being simulated). Collision shapes
 *   are capsules on the kin_chain_points segments, radii from the real arm's outer
 *   dimensions. Measured joint angle = the angle at creation + the hinge angle.
 * - Gripper: the fingers close along the Kortex tool frame's y axis (frame 6's x; the
 *   tool frame is frame 6 then Rz(+90 deg)), their tips at the tool point, so with the
 *   tool pointing down (Euler (0, 180 deg, yaw)) they close along base direction
 *   yaw + 90 deg; a bolt with its axis at angle a is grasped across with yaw = a
 *   (mod 180 deg). Two finger boxes on the last link, moved kinematically toward the
 *   commanded gap at the commanded speed; closing stops when both fingers touch the
 *   same part, and then a fixed joint welds the part to the last link (the grasp that
 *   works in platform-notes.md); finger-part contacts are skipped while welded; opening
 *   releases it.
 * - Objects: ISO 4032 nuts (hexagonal convex prisms) and ISO 4017 hex bolts (convex
 *   hex head + cylindrical shank) in steel; masses from their volume.
 * - Table: an ODE plane at cell.table_z (multi-point, stable resting contacts); parts
 *   outside the table's extent count as lost. Bins: thin boxes on the table.
 * - Contacts: dContactApprox1 | SoftERP | SoftCFM; adjacent links skipped; no contact
 *   between links of the same arm; a touch between the two arms after they were
 *   apart for WORLD_COLLISION_DEBOUNCE_S is counted as a collision
 *   (world_arm_contacts) and reported by world_step's return value (contact that
 *   chatters as the arms bounce or separate stays one collision).
 * - 1 kHz dWorldQuickStep, auto-disable of resting parts.
 * Ownership: world_create() returns a world the caller frees with world_destroy().
 * Not thread-safe: one thread owns a world. ODE is initialised once per process
 * (world_create does it; dCloseODE is never called while a world exists).
 */
#ifndef DUET_SIM_WORLD_H
#define DUET_SIM_WORLD_H

#include <stdint.h>

#include "core/kin.h"
#include "core/math3d.h"

#define WORLD_MAX_OBJECTS 64
#define WORLD_NARMS 2

/* Object classes: numbered as detection_t.CLASS_*. */
#define WORLD_CLASS_BOLT 0
#define WORLD_CLASS_NUT  1

/* Object states: numbered as sim_object_t.STATE_*. */
#define WORLD_ON_TABLE  0
#define WORLD_GRASPED   1
#define WORLD_IN_BIN    2
#define WORLD_LOST      3
#define WORLD_WRONG_BIN 4

typedef struct {
    tf_t   world_from_base[WORLD_NARMS]; /* arm placement */
    double q0[WORLD_NARMS][KIN_NJ];      /* rad, initial joint angles */
    double table_z;                      /* m, table surface height */
    v3_t   table_min, table_max;         /* m, xy extent of the table top (z ignored) */
    v3_t   bin_center[WORLD_NARMS];      /* m, bin centre on the table (z ignored) */
    int    bin_class[WORLD_NARMS];       /* WORLD_CLASS_* that belongs in each bin */
    double bin_size;                     /* m, inner width of a square bin (0.14) */
    double bin_height;                   /* m, wall height (0.04) */
    double bin_wall;                     /* m, wall thickness (0.005) */
    double physics_hz;                   /* steps per second of sim time (1000) */
    int    solver_iterations;            /* QuickStep iterations (20) */
    double gripper_stroke;               /* m, finger gap when open (0.085) */
    double gripper_full_speed;           /* m/s of gap change at command speed 1 (0.1) */
    int    no_auto_disable;              /* 1: resting parts never sleep (tests) */
} world_params_t;

/* Defaults for the paper's cell (paper.md section 5): right base at x = 0.761 m
 * rotated 180 deg, arms at the firmware Home angles, bins under the drop poses. */
void world_params_default(world_params_t *p);

typedef struct {
    int    cls;          /* WORLD_CLASS_* */
    int    metric;       /* M size: 6, 8, 10, 12 */
    double length;       /* m, bolt shank length (0: the typical 30/40 mm) */
    double x, y, yaw;    /* m, m, rad: placement on the table, world */
    int    times_grasped;/* carried over by a checkpoint (0 for a new part) */
} world_object_spec_t;

/* ISO sizes (m) of an M`metric` nut or bolt head: across flats, height (nut
 * thickness or head height) and hole/shank diameter. Returns 0, or -1 for an unknown
 * size. ISO 4032 (nuts) and ISO 4017 (hex head bolts), nominal values. */
int world_fastener_size(int metric, double *across_flats, double *height, double *diameter);

typedef struct {
    int    id;
    int    cls;          /* WORLD_CLASS_* */
    int    metric;
    int    state;        /* WORLD_* state */
    tf_t   pose;         /* world_from_object in render.h's conventions: a nut's origin
                            at its centre, z along its axis, a flat's normal along x;
                            a bolt's origin mid-length on its axis, x from head to tip */
    double size;         /* m, width across the gripper direction (across flats for a
                            nut, shank diameter for a bolt) */
    double across_flats, height, diameter, length; /* m, ISO dimensions */
    double mass;         /* kg */
    int    times_grasped;
    int    grasped_by;   /* arm index, or -1 */
} world_object_t;

typedef struct world world_t;

/* Creates the world (and initialises ODE the first time). NULL on failure. */
world_t *world_create(const world_params_t *p);
void     world_destroy(world_t *w); /* NULL is fine */

/* Adds an object resting on the table. Returns its id (>= 0), or -1 (full, bad spec). */
int  world_add_object(world_t *w, const world_object_spec_t *spec);
int  world_object_count(const world_t *w);
/* Fills *out for object i (0 .. count-1). Returns 0, or -1 for a bad index. */
int  world_object(const world_t *w, int i, world_object_t *out);

/* Joint velocity commands (rad/s) for arm's hinge motors, held until changed. */
void world_set_joint_velocity(world_t *w, int arm, const double qd[KIN_NJ]);
/* Gripper: position 0 open .. 1 closed, speed > 0 in 1/s of position (1 = full stroke
 * in about stroke / gripper_full_speed s). */
void world_set_gripper(world_t *w, int arm, double position, double speed);

/* One physics step of 1 / physics_hz s. Returns the number of new arm-arm contacts
 * begun in this step (0 normally). */
int  world_step(world_t *w);
/* Runs steps for `seconds` with the arms holding still (parts settle). */
void world_settle(world_t *w, double seconds);

/* Measured joint angles (rad, unwrapped: creation angle + hinge angle) and speeds. */
void   world_joint_state(const world_t *w, int arm, double q[KIN_NJ], double qd[KIN_NJ]);
/* Measured gripper position 0 open .. 1 closed. */
double world_gripper_position(const world_t *w, int arm);
/* The object welded in arm's gripper, or -1. */
int    world_grasped_object(const world_t *w, int arm);
/* Puts object obj at pose (world_from_object, world_object_t conventions) welded in
 * arm's gripper with the fingers at gripper position (0 open .. 1 closed): how a
 * resumed run gets back a part that was held at the checkpoint. The grasp count is not
 * changed. Returns 0, or -1 (bad index, the gripper already holds a part). */
int    world_attach_object(world_t *w, int arm, int obj, tf_t pose, double position);
/* Pose of link `link` (1..6) of `arm` in world, from the physics. */
tf_t   world_link_pose(const world_t *w, int arm, int link);

double  world_time(const world_t *w);        /* s of sim time since create */
int64_t world_steps(const world_t *w);
double  world_dt(const world_t *w);          /* s per step */
#define WORLD_COLLISION_DEBOUNCE_S 0.1 /* s apart before a touch is a new collision */
int     world_arm_contacts(const world_t *w);/* arm-arm collisions since create */
int     world_arms_touching(const world_t *w);/* 1 while the arms are in contact */

/* Capsule model of the arms for distances and rendering: for each of the KIN_NSEG
 * chain segments, its radius (m). The segments come from kin_chain_points. */
double world_link_radius(int seg);
/* True minimum surface distance between the two arms' link capsules (m, < 0 when
 * they overlap), from the measured joint angles; also the centre-line distance
 * (m) if axis_dist is not NULL. */
double world_arm_distance(const world_t *w, double *axis_dist);

/* Counts objects sorted into the right bin and the rest (lost ones included). A part
 * is in a bin when its centre lies inside the bin's walls (bin_size square around
 * bin_center, edges along world x and y) below their top: one that fell beside a bin,
 * or lies on its wall, is not sorted. */
void world_sort_counts(const world_t *w, int *sorted, int *remaining);

/* Finger boxes of arm for rendering: pose (world) and full sizes (m). */
void world_finger_boxes(const world_t *w, int arm, tf_t pose[2], v3_t size[2]);
const world_params_t *world_params(const world_t *w);

#endif
