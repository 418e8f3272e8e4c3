/* kortex_convert: unit conversion and clamping between duet's SI side (m, m/s, rad,
 * rad/s, 0..1 gripper) and the Kortex wire (m, m/s, deg, deg/s, percent).
 * Pure: no I/O, no allocation, no globals.
 */
#ifndef DUET_KORTEX_CONVERT_H
#define DUET_KORTEX_CONVERT_H

#include <stdint.h>

#include "kortex/kortex_codec.h"

enum { KORTEX_CONV_OK = 0, KORTEX_CONV_CLAMPED = 1, KORTEX_CONV_REJECTED = -1 };

/* A BASE-frame TwistCommand from a tool twist in the arm's base frame: linear m/s,
 * angular rad/s. The linear and angular parts are each scaled down (direction kept)
 * to norms max_linear (m/s) and max_angular (rad/s) before conversion to deg/s.
 * Returns KORTEX_CONV_OK, KORTEX_CONV_CLAMPED (a part was scaled), or
 * KORTEX_CONV_REJECTED (a non-finite input or limit: *out is a zero twist). */
int kortex_twist_from_si(const double linear[3], const double angular[3], double max_linear,
                         double max_angular, kortex_twist_command_t *out);

/* A position-mode GripperCommand (finger 1) for position 0 open .. 1 closed, clamped.
 * Returns OK, CLAMPED, or REJECTED (NaN/inf: *out is left as a zero command). */
int kortex_gripper_from_si(double position, kortex_gripper_command_t *out);

/* Feedback in SI units. */
typedef struct {
    int      n_joints;        /* actuators reported (6 on a Gen3 Lite), <= 8 */
    double   q[KORTEX_MAX_JOINTS];  /* rad, normalised to (-pi, pi] */
    double   qd[KORTEX_MAX_JOINTS]; /* rad/s */
    double   tool_xyz[3];     /* m */
    double   tool_euler[3];   /* rad, R = Rz(z) Ry(y) Rx(x) */
    double   tool_twist[6];   /* m/s, rad/s */
    int      has_gripper;
    double   gripper;         /* 0 open .. 1 closed (clamped) */
    uint32_t active_state;    /* KORTEX_ARMSTATE_* */
    uint32_t fault_bank_a, fault_bank_b;  /* base fault banks, or-ed with actuator banks into a */
    int      faulted;         /* IN_FAULT state or a nonzero fault bank */
    int      finite;          /* 0 if any value was NaN/inf (those are set to 0) */
} kortex_state_si_t;

void kortex_feedback_to_si(const kortex_feedback_t *fb, kortex_state_si_t *out);

#endif
