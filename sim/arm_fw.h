/* arm_fw: a firmware-like model of one Kinova Gen3 Lite arm, for the simulator.
 * Pure C99: no allocation, no I/O, no globals, no ODE. The simulator feeds it the
 * measured joint state every physics tick and applies the joint velocities it returns
 * to the hinge motors; the Kortex endpoint calls the command functions.
 *
 * Behaviour emulated (docs/kortex-protocol.md, "Behaviour worth emulating";
 * docs/gen3-lite.md, "Limits"):
 * - a twist (BASE frame) keeps executing until a new command, Stop, a fault, an
 *   e-stop or the connection inactivity stop (arm_fw_stop from the endpoint); new
 *   twists take effect at the arm's ~40 Hz high-level command tick (cmd_period);
 * - onboard IK: damped least squares on the geometric Jacobian (core/kin.h), with a
 *   joint leaving the solve when it would pass its limit, joint speed limits, and the
 *   Cartesian limits of Kinova's Gen3 Lite simulation (0.3 m/s, 0.85 rad/s, 0.4 m/s^2
 *   and 0.4 rad/s^2 acceleration);
 * - the commanded twist is integrated into a reference pose that the IK tracks with a
 *   proportional correction, so a held twist moves the tool in a straight line without
 *   drifting in orientation (the reference resets to the measured pose when a limit
 *   stops the arm, as a real controller would not wind up);
 * - a Home action (REACH_JOINT_ANGLES) that moves every joint in sync, reporting
 *   ACTION_START, then ACTION_END or ACTION_ABORT;
 * - faults (external, e.g. a collision) and the e-stop halt the arm at once; commands
 *   are then refused until ClearFaults.
 * Units: m, rad, s inside; the Kortex endpoint converts to deg and deg/s at the wire.
 */
#ifndef DUET_SIM_ARM_FW_H
#define DUET_SIM_ARM_FW_H

#include <stdint.h>

#include "core/kin.h"

/* Every function here that can fail returns 0 or one of these (negative), named by
 * arm_fw_strerror(). The endpoint maps the command errors to Kortex sub-codes. */
#define ARM_FW_ERR_FAULT  (-22) /* ROBOT_IN_FAULT */
#define ARM_FW_ERR_ESTOP  (-25) /* ROBOT_IN_EMERGENCY_STOP */
#define ARM_FW_ERR_ARG    (-2)  /* non-finite or out-of-range argument */
#define ARM_FW_ERR_SOLVE  (-3)  /* a least-squares or IK solve did not converge */

/* "robot in fault" etc. for an ARM_FW_ERR_* (or 0); static storage. */
const char *arm_fw_strerror(int rc);

typedef enum {
    ARM_FW_IDLE = 0,        /* holding position */
    ARM_FW_TWIST = 1,       /* executing a twist */
    ARM_FW_JOINT_SPEEDS = 2,/* executing joint speeds */
    ARM_FW_ACTION = 3,      /* running the Home action */
    ARM_FW_FAULT = 4,       /* halted by a fault until ClearFaults */
    ARM_FW_ESTOP = 5        /* halted by the e-stop until ClearFaults */
} arm_fw_mode_t;

/* Action events, numbered as Kortex ActionEvent. */
#define ARM_FW_EV_NONE  0
#define ARM_FW_EV_END   1
#define ARM_FW_EV_ABORT 2
#define ARM_FW_EV_START 4

/* Fault bits (fault_bank_a). */
#define ARM_FW_FAULT_COLLISION   (1u << 0) /* contact with the other arm */
#define ARM_FW_FAULT_JOINT_LIMIT (1u << 1) /* reserved: limits stop, never fault, today */

typedef struct {
    double lin_max;        /* m/s, tool linear speed limit (0.3) */
    double ang_max;        /* rad/s, tool angular speed limit (0.85) */
    double lin_acc;        /* m/s^2 (0.4) */
    double ang_acc;        /* rad/s^2 (0.4) */
    double stop_acc;       /* m/s^2 and rad/s^2 used to brake on Stop (2.0) */
    double qd_max[KIN_NJ]; /* rad/s, joint speed limits (URDF: 1.6, J6 3.2) */
    double dls_lambda;     /* damping of the least squares, (1/s units mixed) (0.02) */
    double limit_margin;   /* rad: a joint this close to its limit may only move inward */
    double pose_gain;      /* 1/s: correction gain toward the reference pose (5) */
    double ref_reset_lin;  /* m: reference error beyond which the reference resets */
    double ref_reset_ang;  /* rad */
    double home_q[KIN_NJ]; /* rad, the Home action's joint angles */
    double home_speed;     /* rad/s, peak joint speed of the Home action (0.5) */
    double home_tol;       /* rad, Home ends when every joint is this close */
    double cmd_period;     /* s: a new twist takes effect at the next tick of the
                              arm's high-level command loop (0.025: ~40 Hz); 0 = at
                              once */
} arm_fw_params_t;

/* Kinova-like defaults: see arm_fw.c for where each value comes from. */
void arm_fw_default_params(arm_fw_params_t *p);

typedef struct {
    arm_fw_params_t p;
    arm_fw_mode_t mode;
    uint32_t fault_bank_a;   /* ARM_FW_FAULT_* bits, cleared by ClearFaults */

    double q[KIN_NJ];        /* rad, measured (last tick) */
    double qd[KIN_NJ];       /* rad/s, measured */
    tf_t   tool;             /* measured tool pose, base frame */
    v3_t   tool_v, tool_w;   /* m/s, rad/s: measured tool twist, base frame */

    v3_t   cmd_v, cmd_w;     /* the twist being executed (target of the ramp), base */
    v3_t   pend_v, pend_w;   /* the last twist received, waiting for the command tick */
    int    pend;
    double cmd_clock;        /* s since the last command-loop tick */
    v3_t   cur_v, cur_w;     /* the acceleration-limited twist being executed */
    tf_t   ref;              /* reference pose the IK tracks while in TWIST */
    int    ref_valid;
    double cmd_qd[KIN_NJ];   /* joint speeds commanded (JOINT_SPEEDS mode) */
    double out_qd[KIN_NJ];   /* joint speeds sent to the motors by the last tick */
    int    braking;          /* Stop received: braking to rest at stop_acc */

    /* Home action. */
    double home_from[KIN_NJ];
    double home_T;           /* s, duration */
    double home_t;           /* s, elapsed */

    /* Gripper: position 0 open .. 1 closed. The actuator is in the world model. */
    double grip_target;
    double grip_speed;       /* 1/s, position units per second, > 0 */

    /* Pending action events for ActionTopic notifications (small FIFO). */
    int    ev[8];
    int    ev_head, ev_count;
    int64_t ev_dropped;

    int64_t limit_stops;     /* ticks where a joint limit removed a joint from the IK */
    int64_t cmd_count;       /* accepted commands */
} arm_fw_t;

/* Starts idle at q0 (rad), gripper open. */
void arm_fw_init(arm_fw_t *fw, const arm_fw_params_t *p, const double q0[KIN_NJ]);

/* Twist in the base frame: v m/s, w rad/s. Speeds above the limits are clamped (as the
 * firmware does). Aborts a running action. */
int  arm_fw_twist(arm_fw_t *fw, v3_t v_base, v3_t w_base);
/* Joint speeds rad/s (all six). Clamped to qd_max. */
int  arm_fw_joint_speeds(arm_fw_t *fw, const double qd[KIN_NJ]);
/* Gripper position command, 0 open .. 1 closed (clamped). speed 1/s (> 0; 0 = default). */
int  arm_fw_gripper(arm_fw_t *fw, double position, double speed);
/* Stop: zero twist, brake to rest; aborts an action. Also what the connection
 * inactivity timeout calls. Never refused. */
void arm_fw_stop(arm_fw_t *fw);
/* ApplyEmergencyStop: halts at once, commands refused until ClearFaults. */
void arm_fw_estop(arm_fw_t *fw);
/* An external fault (e.g. ARM_FW_FAULT_COLLISION): halts at once. */
void arm_fw_fault(arm_fw_t *fw, uint32_t bits);
/* ClearFaults: back to IDLE from FAULT or ESTOP. Returns 0. */
int  arm_fw_clear_faults(arm_fw_t *fw);
/* Starts the Home action. Refused in FAULT/ESTOP. */
int  arm_fw_home(arm_fw_t *fw);

/* One firmware tick of dt s: q, qd measured (rad, rad/s). Writes the joint velocity
 * command for the motors (rad/s) into qd_out. */
void arm_fw_tick(arm_fw_t *fw, const double q[KIN_NJ], const double qd[KIN_NJ], double dt,
                 double qd_out[KIN_NJ]);

/* Pops the oldest pending action event (ARM_FW_EV_*); ARM_FW_EV_NONE when empty. */
int  arm_fw_pop_event(arm_fw_t *fw);

/* Kortex-style readings. Joint angle in degrees wrapped to [0, 360). */
double arm_fw_deg_wrapped(double q_rad);
/* Tool pose in the base frame: xyz m, Euler (Kortex R = Rz Ry Rx) in rad. */
void arm_fw_pose(const arm_fw_t *fw, v3_t *xyz, v3_t *euler);
/* The commanded pose (the reference while in TWIST, else the measured pose). */
void arm_fw_commanded_pose(const arm_fw_t *fw, v3_t *xyz, v3_t *euler);
/* 1 when the mode accepts motion commands. */
int  arm_fw_can_move(const arm_fw_t *fw);
const char *arm_fw_mode_name(arm_fw_mode_t m);

/* Damped least squares step (exposed for tests): qd = J^T (J J^T + l^2 I)^-1 twist,
 * with columns whose mask entry is 0 left out. twist = (vx vy vz wx wy wz).
 * Returns 0, or ARM_FW_ERR_SOLVE if the system could not be solved (qd set to 0). */
int  arm_fw_dls(double J[6][KIN_NJ], const double twist[6], double lambda,
                const int mask[KIN_NJ], double qd[KIN_NJ]);

/* Position IK by iterated damped least squares from the seed q (rad, in place):
 * the tool at `goal` (base frame), at most `iters` iterations. Used at start-up (the
 * initial and Home joint angles from a configured tool pose); not in a control tick.
 * Returns 0 when within 0.1 mm and 1 mrad and inside the joint limits, else
 * ARM_FW_ERR_SOLVE. */
int  arm_fw_ik_pose(const tf_t *goal, double q[KIN_NJ], int iters);

#endif
