/* pd: orientation PD controller on the axis-angle error (paper Eq. 18) and grasp yaw
 * selection (paper Eq. 20 and docs/paper.md section 4). Pure C99: no allocation, no I/O.
 *
 * Rotations are base-to-tool rotation matrices in one common frame; angular velocities
 * are in that frame, rad/s. "Tool down" is Kortex Euler (0, -180 deg, yaw):
 * R = Rz(yaw) Ry(-pi) Rx(0), the tool z axis pointing at the table.
 */
#ifndef DUET_PD_H
#define DUET_PD_H

#include <stdint.h>

#include "common/config.h"
#include "core/math3d.h"

/* Yaw symmetry periods (rad): a bolt looks the same after 180 deg, a hexagonal nut
 * after 60 deg (docs/paper.md section 4); anything else only after a full turn. */
#define PD_PERIOD_BOLT (M3D_PI)
#define PD_PERIOD_NUT  (M3D_PI / 3.0)
#define PD_PERIOD_NONE (2.0 * M3D_PI)

typedef struct {
    double kp;     /* 1/s, proportional gain on theta k (Eq. 18, scalar K_p) */
    double kd;     /* s, derivative gain on d/dt(theta k) */
    double d_lpf;  /* 0..1, weight of the newest derivative sample */
    double w_max;  /* rad/s, |omega| saturation (the arm's angular limit) */
} pd_params_t;

/* Derivative memory; caller-owned, cleared with pd_reset. */
typedef struct {
    int  init;
    v3_t e_prev;   /* rad, last error rotation vector */
    v3_t de;       /* rad/s, filtered derivative */
} pd_state_t;

/* The parameters from the config (control.kp_rot, kd_rot, limits.angular: values and
 * reasons in config/common.conf). */
void   pd_from_config(const duet_config_t *cfg, pd_params_t *p);
void   pd_reset(pd_state_t *s);

/* omega = kp theta k + kd d/dt(theta k), |omega| <= w_max, where (theta, k) is the
 * axis-angle of R_e = R_d R_c^T (Eq. 18). dt (s) > 0 for the derivative; dt <= 0 skips
 * it. err (may be NULL) receives theta k. Non-finite input gives zero. */
v3_t   pd_omega(const pd_params_t *p, pd_state_t *s, m3_t R_d, m3_t R_c, double dt, v3_t *err);

/* Tool-down rotation with the given yaw (rad). */
m3_t   pd_tool_down(double yaw);
/* The yaw (rad, (-pi, pi]) of a tool-down-like rotation, read from the tool x axis
 * projected on the base xy plane. */
double pd_tool_yaw(m3_t R);

/* Paper Eq. 20, degrees in and out: yaw_gripper = 270 - theta_deg, theta being the
 * OBB angle in the image of the published set-up. Kept for reference and tests; duet
 * works in the left base frame with yaw_tool = yaw_object + offset, the offset per class
 * from config (control.grasp_yaw_offset_*: it depends on the axis the fingers close
 * along; see pd.c and config/common.conf). */
double pd_eq20_yaw_deg(double theta_deg);

/* Wrist-reachable grasp yaw. obj_yaw (rad) is the object's yaw modulo `period` (rad,
 * > 0); offset (rad) maps it to a tool yaw (0 for a bolt
 * when the fingers close along tool y, as in duet-sim).
 * Among the equivalent yaws obj_yaw + offset + k period, returns the one nearest
 * yaw_cur whose joint-6 angle stays inside [q6_lo + margin, q6_hi - margin], given
 * that a tool-yaw change dy moves joint 6 by q6_per_yaw * dy (-1 with the tool down).
 * If none fits, the candidate with the smallest limit violation. */
double pd_grasp_yaw(double obj_yaw, double period, double offset, double yaw_cur,
                    double q6_cur, double q6_lo, double q6_hi, double margin,
                    double q6_per_yaw);

/* As pd_grasp_yaw, but among the wrist-feasible equivalents prefers one whose fingers
 * stay clear of neighbouring parts: the fingers are at +-half_gap (m) from the part
 * along the closing direction (tool yaw + close_offset, rad); nb[k] are the neighbours'
 * positions relative to the part (m, xy, n_nb >= 0). Clearance (the smallest finger-
 * neighbour distance) is capped at clear_enough (m); the best capped clearance wins,
 * then the nearest yaw. Without neighbours it is pd_grasp_yaw. */
double pd_grasp_yaw_clear(double obj_yaw, double period, double offset, double yaw_cur,
                          double q6_cur, double q6_lo, double q6_hi, double margin,
                          double q6_per_yaw, const double nb[][2], int n_nb,
                          double half_gap, double close_offset, double clear_enough);

#endif
