/* arm_fw: see arm_fw.h. */
#include "arm_fw.h"

#include <math.h>
#include <string.h>

void arm_fw_default_params(arm_fw_params_t *p)
{
    memset(p, 0, sizeof *p);
    /* Cartesian limits of Kinova's own Gen3 Lite simulation (kortex-protocol.md,
     * "Behaviour worth emulating"; gen3-lite.md, "Limits"). */
    p->lin_max = 0.3;
    p->ang_max = 0.85;
    p->lin_acc = 0.4;
    p->ang_acc = 0.4;
    /* Braking on Stop: the real arm stops well inside a second from 0.3 m/s; 2 m/s^2
     * stops it in 0.15 s / 2 cm. Not a published figure: a modelling choice. */
    p->stop_acc = 2.0;
    kin_joint_speed_limits(p->qd_max); /* URDF: 1.6 rad/s, J6 3.2 rad/s */
    p->dls_lambda = 0.02;
    p->limit_margin = 0.02;
    p->pose_gain = 5.0;
    p->ref_reset_lin = 0.02;
    p->ref_reset_ang = 0.1;
    /* MoveIt's "home" of the Gen3 Lite (gen3-lite.md, "Reference configurations"). */
    static const double home[KIN_NJ] = { 0.0, -0.28, 1.309, 0.0, -1.047, 0.0 };
    memcpy(p->home_q, home, sizeof home);
    p->home_speed = 0.5; /* rad/s: Kinova's simulation joint speed (gen3-lite.md) */
    p->home_tol = 0.005;
    /* "High-level commands run at about 40 Hz on the arm" (kortex-protocol.md). */
    p->cmd_period = 0.025;
}

static void push_event(arm_fw_t *fw, int ev)
{
    if (fw->ev_count >= (int)(sizeof fw->ev / sizeof fw->ev[0])) {
        fw->ev_dropped++;
        return;
    }
    int n = (int)(sizeof fw->ev / sizeof fw->ev[0]);
    fw->ev[(fw->ev_head + fw->ev_count) % n] = ev;
    fw->ev_count++;
}

int arm_fw_pop_event(arm_fw_t *fw)
{
    if (fw->ev_count == 0)
        return ARM_FW_EV_NONE;
    int n = (int)(sizeof fw->ev / sizeof fw->ev[0]);
    int ev = fw->ev[fw->ev_head];
    fw->ev_head = (fw->ev_head + 1) % n;
    fw->ev_count--;
    return ev;
}

static void measure(arm_fw_t *fw, const double q[KIN_NJ], const double qd[KIN_NJ])
{
    for (int i = 0; i < KIN_NJ; i++) {
        fw->q[i] = isfinite(q[i]) ? q[i] : 0.0;
        fw->qd[i] = isfinite(qd[i]) ? qd[i] : 0.0;
    }
    fw->tool = kin_fk(fw->q, KIN_TOOL_GRIPPER, NULL);
    double J[6][KIN_NJ];
    kin_jacobian(fw->q, KIN_TOOL_GRIPPER, J);
    double t[6] = { 0 };
    for (int r = 0; r < 6; r++)
        for (int c = 0; c < KIN_NJ; c++)
            t[r] += J[r][c] * fw->qd[c];
    fw->tool_v = v3(t[0], t[1], t[2]);
    fw->tool_w = v3(t[3], t[4], t[5]);
}

void arm_fw_init(arm_fw_t *fw, const arm_fw_params_t *p, const double q0[KIN_NJ])
{
    memset(fw, 0, sizeof *fw);
    fw->p = *p;
    fw->mode = ARM_FW_IDLE;
    double zero[KIN_NJ] = { 0 };
    measure(fw, q0, zero);
    fw->ref = fw->tool;
    fw->grip_target = 0.0;
    fw->grip_speed = 1.0;
}

int arm_fw_can_move(const arm_fw_t *fw)
{
    return fw->mode != ARM_FW_FAULT && fw->mode != ARM_FW_ESTOP;
}

static int refuse(const arm_fw_t *fw)
{
    if (fw->mode == ARM_FW_ESTOP)
        return ARM_FW_ERR_ESTOP;
    if (fw->mode == ARM_FW_FAULT)
        return ARM_FW_ERR_FAULT;
    return 0;
}

static void abort_action(arm_fw_t *fw)
{
    if (fw->mode == ARM_FW_ACTION)
        push_event(fw, ARM_FW_EV_ABORT);
}

int arm_fw_twist(arm_fw_t *fw, v3_t v, v3_t w)
{
    int r = refuse(fw);
    if (r)
        return r;
    if (!v3_isfinite(v) || !v3_isfinite(w))
        return ARM_FW_ERR_ARG;
    abort_action(fw);
    if (fw->mode != ARM_FW_TWIST) {
        /* Start from the executed twist of the current motion (zero from rest). */
        fw->cur_v = fw->tool_v;
        fw->cur_w = fw->tool_w;
        fw->ref = fw->tool;
        fw->ref_valid = 1;
    }
    fw->pend_v = v3_clamp_norm(v, fw->p.lin_max);
    fw->pend_w = v3_clamp_norm(w, fw->p.ang_max);
    fw->pend = 1;
    if (fw->p.cmd_period <= 0) {
        fw->cmd_v = fw->pend_v;
        fw->cmd_w = fw->pend_w;
        fw->pend = 0;
    } else if (fw->mode != ARM_FW_TWIST) {
        fw->cmd_v = fw->cur_v; /* hold the current motion until the command tick */
        fw->cmd_w = fw->cur_w;
    }
    fw->mode = ARM_FW_TWIST;
    fw->braking = 0;
    fw->cmd_count++;
    return 0;
}

int arm_fw_joint_speeds(arm_fw_t *fw, const double qd[KIN_NJ])
{
    int r = refuse(fw);
    if (r)
        return r;
    for (int i = 0; i < KIN_NJ; i++)
        if (!isfinite(qd[i]))
            return ARM_FW_ERR_ARG;
    abort_action(fw);
    for (int i = 0; i < KIN_NJ; i++) {
        double m = fw->p.qd_max[i];
        fw->cmd_qd[i] = qd[i] > m ? m : (qd[i] < -m ? -m : qd[i]);
    }
    fw->mode = ARM_FW_JOINT_SPEEDS;
    fw->braking = 0;
    fw->cmd_count++;
    return 0;
}

int arm_fw_gripper(arm_fw_t *fw, double position, double speed)
{
    int r = refuse(fw);
    if (r)
        return r;
    if (!isfinite(position) || !isfinite(speed))
        return ARM_FW_ERR_ARG;
    fw->grip_target = position < 0 ? 0 : (position > 1 ? 1 : position);
    fw->grip_speed = speed > 0 ? (speed > 2.0 ? 2.0 : speed) : 1.0;
    fw->cmd_count++;
    return 0;
}

void arm_fw_stop(arm_fw_t *fw)
{
    if (!arm_fw_can_move(fw))
        return;
    abort_action(fw);
    if (fw->mode == ARM_FW_TWIST || fw->mode == ARM_FW_JOINT_SPEEDS || fw->mode == ARM_FW_ACTION) {
        fw->cur_v = fw->tool_v;
        fw->cur_w = fw->tool_w;
        fw->braking = 1;
    }
    fw->cmd_v = v3(0, 0, 0);
    fw->cmd_w = v3(0, 0, 0);
    fw->pend = 0;
    memset(fw->cmd_qd, 0, sizeof fw->cmd_qd);
    fw->mode = ARM_FW_IDLE;
}

static void halt(arm_fw_t *fw)
{
    abort_action(fw);
    fw->cmd_v = fw->cmd_w = fw->cur_v = fw->cur_w = v3(0, 0, 0);
    fw->pend = 0;
    memset(fw->cmd_qd, 0, sizeof fw->cmd_qd);
    fw->braking = 0;
    fw->ref_valid = 0;
}

void arm_fw_estop(arm_fw_t *fw)
{
    halt(fw);
    fw->mode = ARM_FW_ESTOP;
}

void arm_fw_fault(arm_fw_t *fw, uint32_t bits)
{
    fw->fault_bank_a |= bits;
    if (fw->mode == ARM_FW_ESTOP)
        return;
    halt(fw);
    fw->mode = ARM_FW_FAULT;
}

int arm_fw_clear_faults(arm_fw_t *fw)
{
    if (fw->mode == ARM_FW_FAULT || fw->mode == ARM_FW_ESTOP) {
        fw->mode = ARM_FW_IDLE;
        fw->braking = 0;
    }
    fw->fault_bank_a = 0;
    return 0;
}

int arm_fw_home(arm_fw_t *fw)
{
    int r = refuse(fw);
    if (r)
        return r;
    abort_action(fw);
    double dmax = 0;
    for (int i = 0; i < KIN_NJ; i++) {
        fw->home_from[i] = fw->q[i];
        double d = fabs(fw->p.home_q[i] - fw->q[i]);
        if (d > dmax)
            dmax = d;
    }
    /* Cubic profile s = 3u^2 - 2u^3 peaks at 1.5 dq / T: T = 1.5 dmax / v_peak. */
    double v = fw->p.home_speed > 1e-3 ? fw->p.home_speed : 0.5;
    fw->home_T = 1.5 * dmax / v;
    if (fw->home_T < 0.05)
        fw->home_T = 0.05;
    fw->home_t = 0;
    fw->mode = ARM_FW_ACTION;
    fw->braking = 0;
    fw->cmd_count++;
    push_event(fw, ARM_FW_EV_START);
    return 0;
}

/* Solves A x = b for a symmetric positive definite n x n A (Cholesky). Returns -1 if A
 * is not positive definite to working precision. */
static int chol_solve(int n, double A[6][6], const double b[6], double x[6])
{
    double L[6][6] = { { 0 } };
    for (int i = 0; i < n; i++) {
        for (int j = 0; j <= i; j++) {
            double s = A[i][j];
            for (int k = 0; k < j; k++)
                s -= L[i][k] * L[j][k];
            if (i == j) {
                if (!(s > 1e-18))
                    return ARM_FW_ERR_SOLVE;
                L[i][i] = sqrt(s);
            } else {
                L[i][j] = s / L[j][j];
            }
        }
    }
    double y[6];
    for (int i = 0; i < n; i++) {
        double s = b[i];
        for (int k = 0; k < i; k++)
            s -= L[i][k] * y[k];
        y[i] = s / L[i][i];
    }
    for (int i = n - 1; i >= 0; i--) {
        double s = y[i];
        for (int k = i + 1; k < n; k++)
            s -= L[k][i] * x[k];
        x[i] = s / L[i][i];
    }
    return 0;
}

int arm_fw_dls(double J[6][KIN_NJ], const double twist[6], double lambda,
               const int mask[KIN_NJ], double qd[KIN_NJ])
{
    double A[6][6];
    for (int r = 0; r < 6; r++) {
        for (int c = 0; c < 6; c++) {
            double s = 0;
            for (int k = 0; k < KIN_NJ; k++)
                if (!mask || mask[k])
                    s += J[r][k] * J[c][k];
            A[r][c] = s + (r == c ? lambda * lambda : 0.0);
        }
    }
    double x[6];
    if (chol_solve(6, A, twist, x) != 0) {
        for (int k = 0; k < KIN_NJ; k++)
            qd[k] = 0;
        return ARM_FW_ERR_SOLVE;
    }
    for (int k = 0; k < KIN_NJ; k++) {
        double s = 0;
        if (!mask || mask[k])
            for (int r = 0; r < 6; r++)
                s += J[r][k] * x[r];
        qd[k] = s;
    }
    return 0;
}

/* Moves cur toward target by at most acc * dt (vector rate limit). */
static v3_t rate_limit(v3_t cur, v3_t target, double acc, double dt)
{
    v3_t d = v3_sub(target, cur);
    return v3_add(cur, v3_clamp_norm(d, acc * dt));
}

/* IK for the twist (v, w), base frame: joint limits and joint speed limits applied. */
static void solve_twist(arm_fw_t *fw, v3_t v, v3_t w, double qd_out[KIN_NJ])
{
    double J[6][KIN_NJ];
    kin_jacobian(fw->q, KIN_TOOL_GRIPPER, J);
    double lo[KIN_NJ], hi[KIN_NJ];
    kin_joint_limits(lo, hi);
    double tw[6] = { v.x, v.y, v.z, w.x, w.y, w.z };
    int mask[KIN_NJ];
    for (int i = 0; i < KIN_NJ; i++)
        mask[i] = 1;
    /* A joint at its limit whose solution pushes it outward leaves the solve; the
     * others take over what they can (at most KIN_NJ passes). With fewer than six
     * joints the full twist is out of reach: the rotation rows are then weighted
     * down (x 0.05) so that the tool keeps its commanded path and gives up the
     * rotation, instead of a least-squares compromise that moves it sideways. */
    double Jw[6][KIN_NJ], tww[6];
    memcpy(Jw, J, sizeof Jw);
    memcpy(tww, tw, sizeof tww);
    for (int pass = 0; pass < KIN_NJ; pass++) {
        arm_fw_dls(Jw, tww, fw->p.dls_lambda, mask, qd_out);
        int changed = 0;
        for (int i = 0; i < KIN_NJ; i++) {
            if (!mask[i])
                continue;
            if ((fw->q[i] >= hi[i] - fw->p.limit_margin && qd_out[i] > 0) ||
                (fw->q[i] <= lo[i] + fw->p.limit_margin && qd_out[i] < 0)) {
                mask[i] = 0;
                changed = 1;
            }
        }
        if (!changed)
            break;
        fw->limit_stops++;
        for (int r = 3; r < 6; r++) {
            tww[r] = 0.05 * tw[r];
            for (int c = 0; c < KIN_NJ; c++)
                Jw[r][c] = 0.05 * J[r][c];
        }
    }
    for (int i = 0; i < KIN_NJ; i++)
        if (!mask[i])
            qd_out[i] = 0;
}

/* Scales the whole joint velocity vector so that every joint is within its speed
 * limit (keeps the direction of the tool motion). */
static void scale_joint_speeds(const arm_fw_t *fw, double qd[KIN_NJ])
{
    double s = 1.0;
    for (int i = 0; i < KIN_NJ; i++) {
        double a = fabs(qd[i]);
        if (a > fw->p.qd_max[i] && a > 0)
            s = fmin(s, fw->p.qd_max[i] / a);
    }
    for (int i = 0; i < KIN_NJ; i++)
        qd[i] *= s;
}

static void tick_twist(arm_fw_t *fw, double dt, double qd_out[KIN_NJ])
{
    double acc_l = fw->braking ? fw->p.stop_acc : fw->p.lin_acc;
    double acc_a = fw->braking ? fw->p.stop_acc : fw->p.ang_acc;
    fw->cur_v = rate_limit(fw->cur_v, fw->cmd_v, acc_l, dt);
    fw->cur_w = rate_limit(fw->cur_w, fw->cmd_w, acc_a, dt);

    v3_t v = fw->cur_v, w = fw->cur_w;
    if (fw->ref_valid && !fw->braking) {
        /* Integrate the reference, then correct toward it. */
        fw->ref.t = v3_axpy(dt, fw->cur_v, fw->ref.t);
        fw->ref.R = m3_orthonormalize(m3_mul(m3_from_rotvec(v3_scale(fw->cur_w, dt)), fw->ref.R));
        v3_t ep = v3_sub(fw->ref.t, fw->tool.t);
        v3_t er = m3_to_rotvec(m3_mul(fw->ref.R, m3_transpose(fw->tool.R)));
        if (v3_norm(ep) > fw->p.ref_reset_lin || v3_norm(er) > fw->p.ref_reset_ang) {
            fw->ref = fw->tool; /* blocked by a limit: do not wind up */
        } else {
            v = v3_axpy(fw->p.pose_gain, ep, v);
            w = v3_axpy(fw->p.pose_gain, er, w);
        }
    }
    v = v3_clamp_norm(v, fw->p.lin_max);
    w = v3_clamp_norm(w, fw->p.ang_max);
    solve_twist(fw, v, w, qd_out);
    scale_joint_speeds(fw, qd_out);
}

static void tick_home(arm_fw_t *fw, double dt, double qd_out[KIN_NJ])
{
    fw->home_t += dt;
    double u = fw->home_t / fw->home_T;
    if (u > 1)
        u = 1;
    double s = 3 * u * u - 2 * u * u * u;
    double sd = (6 * u - 6 * u * u) / fw->home_T;
    int done = u >= 1;
    for (int i = 0; i < KIN_NJ; i++) {
        double dq = fw->p.home_q[i] - fw->home_from[i];
        double qdes = fw->home_from[i] + s * dq;
        qd_out[i] = sd * dq + 10.0 * (qdes - fw->q[i]);
        if (fabs(fw->p.home_q[i] - fw->q[i]) > fw->p.home_tol)
            done = 0;
    }
    scale_joint_speeds(fw, qd_out);
    if (done) {
        for (int i = 0; i < KIN_NJ; i++)
            qd_out[i] = 0;
        fw->mode = ARM_FW_IDLE;
        push_event(fw, ARM_FW_EV_END);
    } else if (fw->home_t > fw->home_T + 5.0) {
        /* Blocked (e.g. by an obstacle) for 5 s past the plan: give up as the firmware
         * would report a failed action. */
        for (int i = 0; i < KIN_NJ; i++)
            qd_out[i] = 0;
        fw->mode = ARM_FW_IDLE;
        push_event(fw, ARM_FW_EV_ABORT);
    }
}

void arm_fw_tick(arm_fw_t *fw, const double q[KIN_NJ], const double qd[KIN_NJ], double dt,
                 double qd_out[KIN_NJ])
{
    measure(fw, q, qd);
    for (int i = 0; i < KIN_NJ; i++)
        qd_out[i] = 0;
    if (!(dt > 0) || !isfinite(dt))
        dt = 0;
    fw->cmd_clock += dt;
    if (fw->cmd_clock + 1e-9 >= fw->p.cmd_period) {
        fw->cmd_clock = fw->cmd_clock >= 2 * fw->p.cmd_period ? 0 : fw->cmd_clock - fw->p.cmd_period;
        if (fw->pend && fw->mode == ARM_FW_TWIST) {
            fw->cmd_v = fw->pend_v;
            fw->cmd_w = fw->pend_w;
        }
        fw->pend = 0;
    }
    switch (fw->mode) {
    case ARM_FW_TWIST:
        tick_twist(fw, dt, qd_out);
        break;
    case ARM_FW_IDLE:
        if (fw->braking) {
            tick_twist(fw, dt, qd_out);
            if (v3_norm(fw->cur_v) < 1e-6 && v3_norm(fw->cur_w) < 1e-6)
                fw->braking = 0;
        }
        break;
    case ARM_FW_JOINT_SPEEDS:
        for (int i = 0; i < KIN_NJ; i++) {
            double lo[KIN_NJ], hi[KIN_NJ];
            kin_joint_limits(lo, hi);
            qd_out[i] = fw->cmd_qd[i];
            if ((fw->q[i] >= hi[i] - fw->p.limit_margin && qd_out[i] > 0) ||
                (fw->q[i] <= lo[i] + fw->p.limit_margin && qd_out[i] < 0))
                qd_out[i] = 0;
        }
        break;
    case ARM_FW_ACTION:
        tick_home(fw, dt, qd_out);
        break;
    case ARM_FW_FAULT:
    case ARM_FW_ESTOP:
        break;
    }
    for (int i = 0; i < KIN_NJ; i++)
        if (!isfinite(qd_out[i]))
            qd_out[i] = 0;
    memcpy(fw->out_qd, qd_out, sizeof fw->out_qd);
}

double arm_fw_deg_wrapped(double q_rad)
{
    if (!isfinite(q_rad))
        return 0.0;
    double d = fmod(q_rad * 180.0 / M3D_PI, 360.0);
    if (d < 0)
        d += 360.0;
    if (d >= 360.0)
        d = 0.0;
    return d;
}

void arm_fw_pose(const arm_fw_t *fw, v3_t *xyz, v3_t *euler)
{
    if (xyz)
        *xyz = fw->tool.t;
    if (euler)
        *euler = m3_to_euler(fw->tool.R);
}

void arm_fw_commanded_pose(const arm_fw_t *fw, v3_t *xyz, v3_t *euler)
{
    const tf_t *t = (fw->mode == ARM_FW_TWIST && fw->ref_valid) ? &fw->ref : &fw->tool;
    if (xyz)
        *xyz = t->t;
    if (euler)
        *euler = m3_to_euler(t->R);
}

const char *arm_fw_strerror(int rc)
{
    switch (rc) {
    case 0: return "ok";
    case ARM_FW_ERR_FAULT: return "robot in fault: ClearFaults first";
    case ARM_FW_ERR_ESTOP: return "robot in emergency stop: ClearFaults first";
    case ARM_FW_ERR_ARG: return "non-finite or out-of-range argument";
    case ARM_FW_ERR_SOLVE: return "solve did not converge";
    default: return "unknown arm_fw error";
    }
}

const char *arm_fw_mode_name(arm_fw_mode_t m)
{
    switch (m) {
    case ARM_FW_IDLE: return "idle";
    case ARM_FW_TWIST: return "twist";
    case ARM_FW_JOINT_SPEEDS: return "joint_speeds";
    case ARM_FW_ACTION: return "action";
    case ARM_FW_FAULT: return "fault";
    case ARM_FW_ESTOP: return "estop";
    }
    return "?";
}

int arm_fw_ik_pose(const tf_t *goal, double q[KIN_NJ], int iters)
{
    for (int it = 0; it < iters; it++) {
        tf_t T = kin_fk(q, KIN_TOOL_GRIPPER, NULL);
        v3_t ep = v3_sub(goal->t, T.t);
        v3_t er = m3_to_rotvec(m3_mul(goal->R, m3_transpose(T.R)));
        if (v3_norm(ep) < 1e-4 && v3_norm(er) < 1e-3)
            return kin_within_limits(q) ? 0 : -1;
        ep = v3_clamp_norm(ep, 0.05);
        er = v3_clamp_norm(er, 0.2);
        double J[6][KIN_NJ], tw[6] = { ep.x, ep.y, ep.z, er.x, er.y, er.z }, dq[KIN_NJ];
        kin_jacobian(q, KIN_TOOL_GRIPPER, J);
        arm_fw_dls(J, tw, 0.05, NULL, dq);
        for (int i = 0; i < KIN_NJ; i++)
            q[i] += dq[i];
        kin_clamp_to_limits(q);
    }
    return ARM_FW_ERR_SOLVE;
}
