/* cell_bound: a lower bound on the time a scene's sorting takes, from what the arms can
 * do, for bench_cell's `efficiency = bound / actual`. Pure C99, no I/O.
 *
 * Each part costs its arm, with the tool moving rest to rest at the Cartesian limits
 * (v_max, a_max; limits.linear_mps and limits.linear_accel_mps2, docs/gen3-lite.md):
 *   pick  from the previous position through the approach point (approach_height above
 *         the grasp point, control.approach_height_m) straight down to the grasp point:
 *         one move of length |from - approach| + approach_height;
 *   close the fingers from the pre-grasp gap onto the part (the simulator's gripper gap
 *         speed, sim/world.h gripper_full_speed, over size + control.pregrasp_margin_m
 *         less the size, the pre-grasp gap capped at the stroke);
 *   place up lift_height (control.lift_height_m) and straight to the drop pose: one move
 *         of length lift_height + |lift point - drop|;
 *   open  the fingers by the same margin, enough to let go of the part.
 * A move of length L takes 2 sqrt(L / a_max) when it never reaches v_max, otherwise
 * L / v_max + v_max / a_max. The bound leaves out what an arm may overlap with a move
 * (opening to the pre-grasp width, turning the wrist), every dwell and settle time of
 * the FSM, the detector's first sightings and the last part's fall into its bin: it is
 * below anything a cell can reach, never above.
 *
 * Order: every part but an arm's first starts from the drop pose, so the order changes
 * only which part is first; the best order is exact by trying each part first (the same
 * minimum as every permutation, for any number of parts). Both arms work at once and
 * never wait: the scene takes the longer arm's time. Allocation: by class (each part to
 * the arm sorting its class, control.left_class/right_class), or with allocation
 * "nearest" the best split over all 2^n assignments (n <= BOUND_EXACT_MAX), each part to
 * an arm that reaches it (control.reach_min_m .. reach_max_m from its base, horizontal);
 * beyond that, half the sum of each part's cheaper cycle (below any split's longer arm).
 * A part no arm may sort is left out (and counted).
 */
#ifndef DUET_CELL_BOUND_H
#define DUET_CELL_BOUND_H

#include "core/math3d.h"

#define BOUND_MAX_PARTS 64
#define BOUND_EXACT_MAX 16

typedef struct {
    double v_max, a_max;          /* m/s, m/s^2 */
    double approach_height;       /* m */
    double lift_height;           /* m */
    double gap_speed;             /* m/s of finger gap */
    double pregrasp_margin;       /* m */
    double stroke;                /* m, finger gap fully open */
    int    by_class;              /* 1: each part goes to the arm of its class */
    int    arm_class[2];
    double reach_min, reach_max;  /* m, horizontal from a base */
} bound_params_t;

typedef struct {
    v3_t   start[2];              /* m, world: each tool at t = 0 */
    v3_t   drop[2];               /* m, world: each drop pose */
    v3_t   base[2];               /* m, world: each base origin */
} bound_arms_t;

typedef struct {
    v3_t   grasp;                 /* m, world: the grasp point (grasp_point) */
    double size;                  /* m, width across the fingers */
    int    cls;
} bound_part_t;

/* s, one rest-to-rest move of length L (m). */
double bound_move_time(const bound_params_t *p, double L);
/* s, one arm sorting parts[idx[0..n-1]] in its best order from start. */
double bound_arm_time(const bound_params_t *p, v3_t start, v3_t drop, const bound_part_t *parts,
                      const int *idx, int n);
/* s, the scene's bound (the longer arm). *excluded (may be NULL) = parts no arm may sort. */
double bound_scene(const bound_params_t *p, const bound_arms_t *arms, const bound_part_t *parts, int n,
                   int *excluded);

#endif
