/* kortex_convert: see kortex_convert.h. */
#include "kortex/kortex_convert.h"

#include <math.h>
#include <string.h>

#include "core/math3d.h"

#define RAD2DEG (180.0 / M3D_PI)
#define DEG2RAD (M3D_PI / 180.0)

/* Scales v (3) so that |v| <= max; returns 1 if it did. */
static int clamp_norm(double v[3], double max)
{
    double n = sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
    if (n <= max) return 0;
    if (n > 0) {
        double s = max / n;
        v[0] *= s; v[1] *= s; v[2] *= s;
    }
    return 1;
}

int kortex_twist_from_si(const double linear[3], const double angular[3], double max_linear,
                         double max_angular, kortex_twist_command_t *out)
{
    double l[3], a[3];
    int i, clamped = 0;
    memset(out, 0, sizeof *out);
    out->reference_frame = KORTEX_REF_FRAME_BASE;
    if (!isfinite(max_linear) || !isfinite(max_angular) || max_linear < 0 || max_angular < 0)
        return KORTEX_CONV_REJECTED;
    for (i = 0; i < 3; i++) {
        if (!isfinite(linear[i]) || !isfinite(angular[i])) return KORTEX_CONV_REJECTED;
        l[i] = linear[i];
        a[i] = angular[i];
    }
    clamped |= clamp_norm(l, max_linear);
    clamped |= clamp_norm(a, max_angular);
    for (i = 0; i < 3; i++) {
        out->linear[i] = (float)l[i];
        out->angular[i] = (float)(a[i] * RAD2DEG);  /* Twist.angular_* in deg/s (protocol doc) */
    }
    return clamped ? KORTEX_CONV_CLAMPED : KORTEX_CONV_OK;
}

int kortex_gripper_from_si(double position, kortex_gripper_command_t *out)
{
    int clamped = 0;
    memset(out, 0, sizeof *out);
    if (!isfinite(position)) return KORTEX_CONV_REJECTED;
    if (position < 0) { position = 0; clamped = 1; }
    if (position > 1) { position = 1; clamped = 1; }
    out->mode = KORTEX_GRIPPER_POSITION;
    out->gripper.n = 1;
    out->gripper.finger[0].finger_identifier = 1; /* Kinova's examples use finger 1 */
    out->gripper.finger[0].value = (float)position;
    return clamped ? KORTEX_CONV_CLAMPED : KORTEX_CONV_OK;
}

static double fin(double v, int *finite)
{
    if (isfinite(v)) return v;
    *finite = 0;
    return 0.0;
}

void kortex_feedback_to_si(const kortex_feedback_t *fb, kortex_state_si_t *out)
{
    int i, ok = 1;
    uint32_t act_faults = 0;
    memset(out, 0, sizeof *out);
    out->n_joints = fb->n_actuators < 0 ? 0 : fb->n_actuators > KORTEX_MAX_JOINTS ? KORTEX_MAX_JOINTS
                                                                                   : fb->n_actuators;
    for (i = 0; i < out->n_joints; i++) {
        /* Actuators report [0, 360) deg; duet wants (-pi, pi]. */
        out->q[i] = ang_wrap(fin(fb->actuator[i].position, &ok) * DEG2RAD);
        out->qd[i] = fin(fb->actuator[i].velocity, &ok) * DEG2RAD;
        act_faults |= fb->actuator[i].fault_bank_a;
    }
    for (i = 0; i < 3; i++) {
        out->tool_xyz[i] = fin(fb->base.tool_pose[i], &ok);
        out->tool_euler[i] = ang_wrap(fin(fb->base.tool_pose[3 + i], &ok) * DEG2RAD);
        out->tool_twist[i] = fin(fb->base.tool_twist[i], &ok);
        out->tool_twist[3 + i] = fin(fb->base.tool_twist[3 + i], &ok) * DEG2RAD;
    }
    out->has_gripper = fb->has_gripper;
    if (fb->has_gripper) {
        double g = fin(fb->gripper_position, &ok) / 100.0; /* percent */
        out->gripper = g < 0 ? 0 : g > 1 ? 1 : g;
    }
    out->active_state = fb->base.active_state;
    out->fault_bank_a = fb->base.fault_bank_a | act_faults;
    out->fault_bank_b = fb->base.fault_bank_b;
    out->faulted = fb->base.active_state == KORTEX_ARMSTATE_IN_FAULT || out->fault_bank_a != 0 ||
                   out->fault_bank_b != 0;
    out->finite = ok;
}
