/* grasp: how an arm takes a part, beside the yaw choice itself (pd_grasp_yaw_clear):
 * the grasp point, the fingers' pre-grasp opening, the neighbours the fingers must close
 * clear of, and the wrist yaw held while no part is to be aligned with.
 * Pure C99: no allocation, no I/O, no globals. World frame (left base): m, rad.
 *
 * Joint 6 and the tool yaw (pd.h): with the tool down joint 6 turns opposite to the tool
 * yaw (q6_per_yaw = -1; +1 with the tool up), and with the yaw held it follows joint 1
 * as the arm swings about its base z axis, so joint 6 at a goal is predicted from the
 * azimuth change to it (control.c). */
#ifndef DUET_GRASP_H
#define DUET_GRASP_H

#include "core/math3d.h"
#include "plan/alloc.h"

/* Neighbours of a part are the other unheld tracks within 0.1 m (xy) of it: squared,
 * m^2. Wider than the gripper's fully open gap (85 mm, control.gripper_stroke_m). */
#define GRASP_NEIGHBOUR_R2 0.01
/* m: a bolt neighbour is its axis, this far either side of its centre (detections give no
 * length): the longest in the simulated cell, M12 x 40 with its 7.5 mm head
 * (sim/scenario.c, ISO 4017), reaches 27.5 mm, its shank's tip 20 mm. A point at the
 * centre alone let a finger come down on the head of a bolt lying head towards the part. */
#define GRASP_BOLT_HALF_M 0.025
/* Points that stand for one neighbour: a bolt's axis sampled every 12.5 mm. */
#define GRASP_NB_PER_PART 5
#define GRASP_NB_MAX (GRASP_NB_PER_PART * ALLOC_MAX_TRACKS)
/* The fingers are never closed further than this before a grasp (gripper position,
 * 0 open .. 1 closed): a part reported too small still fits between them. */
#define GRASP_PREGRASP_MAX 0.8
/* rad: the held wrist yaw is turned only when joint 6 would end within this of its
 * limit at the goal, */
#define GRASP_WRIST_MARGIN 0.3
/* rad: and then only so far as to bring it this much further back inside, */
#define GRASP_WRIST_RECENTRE 0.8
/* rad: by at most this tool-yaw turn: large wrist turns during a transfer make the arm's
 * IK swing the other joints too. */
#define GRASP_WRIST_TURN_MAX 3.0

/* The grasp point of a part detected at `part`: z_offset (m) above its centre, never
 * below z_floor (m, world). */
v3_t grasp_point(v3_t part, double z_offset, double z_floor);

/* The gripper position (0 open .. 1 closed) that opens the fingers just wider than a
 * part of `size` (m): a gap of size + margin (m), with `stroke` (m, > 0) the gap at
 * position 0; clamped to 0 .. GRASP_PREGRASP_MAX. */
double grasp_pregrasp(double size, double margin, double stroke);

/* Points (m, xy, relative to track t) the fingers keep clear of: those of t's
 * neighbours, the other used tracks of a, not held by a grasp, within GRASP_NEIGHBOUR_R2:
 * a nut's centre, a bolt's axis (GRASP_NB_PER_PART points to GRASP_BOLT_HALF_M either
 * side along its yaw). Returns their number. */
int grasp_neighbours(const alloc_t *a, const alloc_track_t *t, double nb[GRASP_NB_MAX][2]);

/* The tool yaw to hold while no part is aligned with: hold_yaw (rad) unless joint 6 would
 * end within GRASP_WRIST_MARGIN of its limit q6_max (rad, the range is symmetric) at the
 * goal; then the yaw that brings it GRASP_WRIST_RECENTRE inside that, by a turn of at most
 * GRASP_WRIST_TURN_MAX from yaw_cur. q6_at_goal is joint 6 at the goal with the current
 * yaw (rad), q6_per_yaw +-1 (top). */
double grasp_wrist_yaw(double hold_yaw, double yaw_cur, double q6_at_goal, double q6_per_yaw,
                       double q6_max);

#endif
