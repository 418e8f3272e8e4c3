/* lockstep: see lockstep.h. */
#include "harness/lockstep/lockstep.h"

#include <math.h>
#include <string.h>

void lockstep_init(lockstep_t *ls, simloop_t *sim, const duet_config_t *cfg, int64_t period_us,
                   int64_t det_period_us, double det_sigma, uint64_t seed)
{
    memset(ls, 0, sizeof *ls);
    ls->sim = sim;
    ls->cfg = cfg;
    ls->period_us = period_us;
    ls->det_period_us = det_period_us;
    ls->det_sigma = det_sigma;
    ls->rng = seed ? seed : 1;
}

int lockstep_start(lockstep_t *ls, simloop_t *sim, const duet_config_t *cfg, const char *path, char *err, int n)
{
    static scenario_t sc;   /* large; simloop_init copies what it keeps */
    if (scenario_load(path, &sc, err, n) != 0 || simloop_init(sim, cfg, &sc, 0, err, n) != 0)
        return -1;
    lockstep_init(ls, sim, cfg, 10000, 33333, 0.0, 1);
    return 0;
}

/* xorshift + Box-Muller: seeded, platform independent. */
static double noise(lockstep_t *ls, double sigma)
{
    uint64_t *r = &ls->rng;
    *r ^= *r << 13; *r ^= *r >> 7; *r ^= *r << 17;
    double u1 = ((*r >> 11) + 1.0) / 9007199254740993.0;
    *r ^= *r << 13; *r ^= *r >> 7; *r ^= *r << 17;
    double u2 = (*r >> 11) / 9007199254740992.0;
    return sigma * sqrt(-2.0 * log(u1)) * cos(2.0 * M3D_PI * u2);
}

void lockstep_arm_state(const lockstep_t *ls, int arm, int64_t utime, duet_arm_state_t *m)
{
    const arm_fw_t *fw = &ls->sim->fw[arm];
    memset(m, 0, sizeof *m);
    m->utime = m->feedback_utime = utime;
    m->seq = ls->seq;
    m->arm = (int8_t)arm;
    m->link = DUET_ARM_STATE_T_LINK_CONNECTED;
    m->fresh = 1;
    for (int j = 0; j < KIN_NJ; j++) {
        m->q[j] = ang_wrap(fw->q[j]);
        m->qd[j] = fw->qd[j];
    }
    v3_t xyz, eul;
    arm_fw_pose(fw, &xyz, &eul);
    v3_to_array(xyz, m->tool_xyz);
    v3_to_array(eul, m->tool_euler);
    m->has_twist = 1;
    m->tool_twist[0] = fw->tool_v.x; m->tool_twist[1] = fw->tool_v.y; m->tool_twist[2] = fw->tool_v.z;
    m->tool_twist[3] = fw->tool_w.x; m->tool_twist[4] = fw->tool_w.y; m->tool_twist[5] = fw->tool_w.z;
    m->gripper = world_gripper_position(ls->sim->world, arm);
    m->arm_mode = (int32_t)fw->mode;
    m->fault_bank_a = fw->fault_bank_a;
    m->faulted = fw->mode == ARM_FW_FAULT || fw->mode == ARM_FW_ESTOP;
    m->fault_text = "";
}

int lockstep_detections(lockstep_t *ls)
{
    tf_t left_from_world = tf_inverse(ls->cfg->cell.world_from_left);
    const double s = ls->det_sigma;
    int n = 0;
    for (int i = 0; i < world_object_count(ls->sim->world) && n < WORLD_MAX_OBJECTS; i++) {
        world_object_t o;
        if (world_object(ls->sim->world, i, &o) != 0 || o.state != WORLD_ON_TABLE)
            continue;
        duet_detection_t *d = &ls->dets[n++];
        memset(d, 0, sizeof *d);
        d->cls = (int8_t)o.cls;
        d->score = 0.95f;
        v3_t p = tf_apply(left_from_world, o.pose.t);
        if (s > 0.0) {
            /* z first: the order the bench's noise always had (its draws were the
             * arguments of one call, which this compiler evaluates right to left). */
            double nz = noise(ls, 0.5 * s), ny = noise(ls, s), nx = noise(ls, s);
            p = v3(p.x + nx, p.y + ny, p.z + nz);
        }
        v3_to_array(p, d->xyz_base_left);
        v3_t ax = tf_rotate(left_from_world, m3_col(o.pose.R, 0));
        d->yaw = atan2(ax.y, ax.x);
        d->size = o.size;
        d->depth_m = (float)(0.75 - p.z);
    }
    return n;
}

/* Slot of the delay lines `delay` ticks ago: no older than the first tick, nor than the
 * lines reach. */
static int line_slot(const lockstep_t *ls, int delay)
{
    int64_t back = delay < 0 ? 0 : delay > LOCKSTEP_MAX_DELAY ? LOCKSTEP_MAX_DELAY : delay;
    if (back > ls->seq)
        back = ls->seq;
    return (int)((ls->seq - back) % (LOCKSTEP_MAX_DELAY + 1));
}

/* The planner's inputs at t_us: both arm states (state_delay_ticks old), and
 * detections when due. */
static void feed(lockstep_t *ls, control_t *c, int64_t t_us)
{
    for (int a = 0; a < 2; a++) {
        lockstep_arm_state(ls, a, t_us, &ls->state_line[line_slot(ls, 0)][a]);
        control_feed_arm_state(c, a, &ls->state_line[line_slot(ls, ls->state_delay_ticks)][a], t_us);
    }
    if (t_us >= ls->next_det) {
        duet_detection_list_t dl;
        memset(&dl, 0, sizeof dl);
        dl.utime = dl.frame_utime = t_us;
        dl.frame_seq = ls->det_seq++;
        dl.num = lockstep_detections(ls);
        dl.detections = ls->dets;
        control_feed_detections(c, &dl, t_us);
        ls->next_det += ls->det_period_us;
    }
}

int lockstep_tick(lockstep_t *ls, control_t *c)
{
    int64_t t_us = (int64_t)llround(simloop_time(ls->sim) * 1e6);
    if (t_us < ls->next_ctl)
        return 0;
    if (c) {
        feed(ls, c, t_us);
        control_step(c, t_us, t_us, &ls->out);
        int now = line_slot(ls, 0), then = line_slot(ls, ls->cmd_delay_ticks);
        for (int a = 0; a < 2; a++) {
            ls->cmd_line[now][a].twist = ls->out.twist[a];
            ls->cmd_line[now][a].gripper = ls->out.gripper[a];
            ls->cmd_line[now][a].send_gripper = ls->out.send_gripper[a];
            const duet_twist_cmd_t *tw = &ls->cmd_line[then][a].twist;
            arm_fw_twist(&ls->sim->fw[a], v3_from_array(tw->linear), v3_from_array(tw->angular));
            if (ls->cmd_line[then][a].send_gripper)
                arm_fw_gripper(&ls->sim->fw[a], ls->cmd_line[then][a].gripper.position, 0.0);
        }
    } else {
        for (int a = 0; a < 2; a++)
            arm_fw_twist(&ls->sim->fw[a], v3(0, 0, 0), v3(0, 0, 0));
    }
    ls->seq++;
    ls->next_ctl += ls->period_us;
    return c != NULL;
}
