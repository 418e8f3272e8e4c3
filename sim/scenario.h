/* scenario: the parts on the table at the start of a run, from a file in
 * config/scenarios/ or from a seeded random generator.
 *
 * File format (libconfig):
 *   name = "mixed6";
 *   objects = (
 *     { class = "nut";  size = 8;  pose = [0.30, 0.10, 15.0]; },
 *     { class = "bolt"; size = 10; length = 0.04; pose = [0.38, 0.15, -40.0]; }
 *   );
 * class "nut" | "bolt"; size: the M size (6, 8, 10, 12); length (bolts, optional): m,
 * shank length; pose: [x m, y m, yaw deg] on the table in the world (left base) frame.
 *
 * Random scenes: parts anywhere in the region, no two overlapping, and a share of
 * "near-goal conflicts": a nut and a bolt (going to different arms) close together in
 * the shared middle of the table, so both arms want the same place at once.
 * Deterministic: the same seed gives the same scene on every machine (own PRNG).
 */
#ifndef DUET_SIM_SCENARIO_H
#define DUET_SIM_SCENARIO_H

#include <stdint.h>

#include "world.h"

typedef struct {
    char name[64];
    int  n;
    world_object_spec_t obj[WORLD_MAX_OBJECTS];
    /* A checkpoint (simloop_checkpoint) resumes a run: its sim time, contact count
     * and the arms' joint angles. Absent (resume = 0) in scenario files. */
    int    resume;
    double t0;                          /* s of sim time at the checkpoint */
    int    contacts0;                   /* arm-arm collisions before it */
    double q0[WORLD_NARMS][KIN_NJ];     /* rad */
    double grip[WORLD_NARMS];           /* gripper positions, 0 open .. 1 closed */
    int    held[WORLD_MAX_OBJECTS];     /* 0 on the table, 1 + arm when in a gripper */
    tf_t   held_pose[WORLD_MAX_OBJECTS];/* world pose of a held part */
} scenario_t;

typedef struct {
    double xmin, xmax, ymin, ymax;   /* m, world: where parts may be placed */
    double mid_xmin, mid_xmax;       /* m, world: the shared middle (conflicts) */
    double conflict_share;           /* 0..1: fraction of parts placed in conflict pairs */
    /* Reach: a part must lie within reach of the arm its class goes to (nuts: left,
     * bolts: right; paper.md section 5) to be sortable at all. */
    double nut_base_x, nut_base_y;   /* m, world: the left base */
    double bolt_base_x, bolt_base_y; /* m, world: the right base */
    double reach;                    /* m, horizontal radius from that base */
} scenario_region_t;

/* The default region for the paper's cell: in the camera's view, clear of the bins,
 * each part within reach of its arm (tool down at table height: about 0.52 m from
 * the base, by IK of the Gen3 Lite; 0.47 kept, inside the planner's 0.48). */
void scenario_region_default(scenario_region_t *r);

/* Loads a scenario file (or a checkpoint: an optional
 *   resume = { time_s = 12.3; contacts = 0; q_left = [6 rad]; q_right = [6 rad]; };
 * with grip_left / grip_right gripper positions; per object an optional grasped = N,
 * the times it was lifted, and for a part in a gripper held = "left"|"right" with
 * held_pose = [x, y, z m, rx, ry, rz deg]).
 * Returns 0, or -1 with "file:line: problem" in err. */
int  scenario_load(const char *path, scenario_t *out, char *err, int err_len);
/* n random parts (n <= WORLD_MAX_OBJECTS) from seed. Returns 0, or -1 when n is out
 * of range or the parts cannot be placed without overlap. */
int  scenario_random(uint64_t seed, int n, const scenario_region_t *r, scenario_t *out);
/* Adds every part to the world. Returns 0, or -1 if one was refused. */
int  scenario_apply(const scenario_t *s, world_t *w);
/* Radius (m) of the footprint of a part lying on the table (for spacing). */
double scenario_footprint(const world_object_spec_t *o);

#endif
