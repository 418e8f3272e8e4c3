/* bench_cell: iAPF against classic APF on K seeded near-goal-conflict scenarios.
 *
 *   build/bench/bench_cell [--runs K] [--objects N] [--seed S] [--time-limit S]
 *                          [--config FILE] [--mode iapf|apf|both] [--verbose]
 *
 * Each scenario runs once per planner mode in lockstep: the real planner core
 * (control_t, the same object duet-control runs) against the simulated cell (simloop:
 * the ODE world and both arms' firmware models), at the configured control rate in sim
 * time, as fast as the CPU allows. The bus, the Kortex link and the detector are left
 * out so the runs are deterministic and fast; detections come from the ground truth
 * (every part on the table, at 30 Hz, with 1 mm of seeded position noise), which is
 * what the planner would get from a perfect detector. The cell process tests cover
 * the full chain.
 *
 * Metrics per mode, over all runs:
 *   success         share of parts sorted into their right bin
 *   objects_per_min parts sorted per minute of sim time
 *   min_dist_m      smallest true inter-arm capsule distance seen
 *   path_m          mean tool path length per arm and run
 *   jerk            mean |d^3 x / dt^3| of the tool (m/s^3), from the commanded twist
 *   oscillations    sign changes of the commanded velocity along the path, per arm and
 *                   run (each axis, ignoring speeds below 5 mm/s)
 *   stop_s          mean time per run an arm spent in safety stop
 *   contacts        arm-arm collisions (total)
 * Ends with one BENCH line per mode.
 */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/config.h"
#include "common/log.h"
#include "control/control.h"
#include "scenario.h"
#include "simloop.h"

typedef struct {
    int    runs, parts, sorted, contacts;
    double sim_s, min_dist, path, jerk_sum, stop_s;
    long   jerk_n, osc;
    int    timeouts;
} mode_stats_t;

typedef struct {
    v3_t   last_pos;
    int    has_pos;
    v3_t   v_prev, a_prev;
    int    n_v;
    int    sign[3];
} arm_track_t;

static uint64_t g_rng = 1;
static double noise(double sigma)
{
    /* xorshift + Box-Muller: seeded, platform independent */
    g_rng ^= g_rng << 13; g_rng ^= g_rng >> 7; g_rng ^= g_rng << 17;
    double u1 = ((g_rng >> 11) + 1.0) / 9007199254740993.0;
    g_rng ^= g_rng << 13; g_rng ^= g_rng >> 7; g_rng ^= g_rng << 17;
    double u2 = (g_rng >> 11) / 9007199254740992.0;
    return sigma * sqrt(-2.0 * log(u1)) * cos(2.0 * M3D_PI * u2);
}

static void arm_state_from_fw(const simloop_t *s, int arm, int64_t seq, int64_t utime, duet_arm_state_t *m)
{
    const arm_fw_t *fw = &s->fw[arm];
    memset(m, 0, sizeof *m);
    m->utime = utime;
    m->feedback_utime = utime;
    m->seq = seq;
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
    m->gripper = world_gripper_position(s->world, arm);
    m->arm_mode = (int32_t)fw->mode;
    m->fault_bank_a = fw->fault_bank_a;
    m->faulted = fw->mode == ARM_FW_FAULT || fw->mode == ARM_FW_ESTOP;
    m->fault_text = "";
}

/* Ground-truth detections: every part on the table, left base frame (= world here,
 * world_from_left is the identity in the shipped config; applied anyway). */
static int truth_detections(const simloop_t *s, const duet_config_t *cfg, duet_detection_t *dets, int max)
{
    tf_t left_from_world = tf_inverse(cfg->cell.world_from_left);
    int n = 0;
    for (int i = 0; i < world_object_count(s->world) && n < max; i++) {
        world_object_t o;
        if (world_object(s->world, i, &o) != 0 || o.state != WORLD_ON_TABLE)
            continue;
        duet_detection_t *d = &dets[n++];
        memset(d, 0, sizeof *d);
        d->cls = (int8_t)o.cls;
        d->score = 0.95f;
        v3_t p = tf_apply(left_from_world, o.pose.t);
        p = v3(p.x + noise(0.001), p.y + noise(0.001), p.z + noise(0.0005));
        v3_to_array(p, d->xyz_base_left);
        v3_t ax = tf_rotate(left_from_world, m3_col(o.pose.R, 0));
        d->yaw = atan2(ax.y, ax.x);
        d->size = o.size;
        d->depth_m = (float)(0.75 - p.z);
    }
    return n;
}

static void track_arm(arm_track_t *t, v3_t pos, v3_t v, double dt, mode_stats_t *st)
{
    if (t->has_pos)
        st->path += v3_dist(pos, t->last_pos);
    t->last_pos = pos;
    t->has_pos = 1;
    if (t->n_v >= 1) {
        v3_t a = v3_scale(v3_sub(v, t->v_prev), 1.0 / dt);
        if (t->n_v >= 2) {
            st->jerk_sum += v3_norm(v3_scale(v3_sub(a, t->a_prev), 1.0 / dt));
            st->jerk_n++;
        }
        t->a_prev = a;
    }
    t->v_prev = v;
    t->n_v++;
    const double c[3] = {v.x, v.y, v.z};
    for (int k = 0; k < 3; k++) {
        int sg = c[k] > 0.005 ? 1 : (c[k] < -0.005 ? -1 : 0);
        if (sg != 0) {
            if (t->sign[k] != 0 && sg != t->sign[k])
                st->osc++;
            t->sign[k] = sg;
        }
    }
}

/* One scenario in one mode. Returns 0, or -1 on a set-up failure. */
static int run_one(const duet_config_t *base_cfg, int mode, uint64_t seed, int parts, double time_limit,
                   int verbose, mode_stats_t *st)
{
    static duet_config_t cfg;
    cfg = *base_cfg;
    cfg.control.mode = mode;
    cfg.control.status_hz = cfg.control.rate_hz;

    scenario_region_t region;
    scenario_region_default(&region);
    region.conflict_share = 0.8;   /* near-goal conflicts: most parts in pairs mid-table */
    static scenario_t sc;
    if (scenario_random(seed, parts, &region, &sc) != 0) {
        fprintf(stderr, "bench_cell: scenario %llu could not be placed\n", (unsigned long long)seed);
        return -1;
    }
    static simloop_t s;
    char err[256];
    if (simloop_init(&s, &cfg, &sc, 0, err, sizeof err) != 0) {
        fprintf(stderr, "bench_cell: %s\n", err);
        return -1;
    }
    control_t *c = control_create(&cfg, err, sizeof err);
    if (!c) {
        fprintf(stderr, "bench_cell: %s\n", err);
        simloop_free(&s);
        return -1;
    }
    g_rng = seed * 2654435761u + 1;
    const int64_t period_us = control_period_us(c);
    const int64_t det_period_us = 33333;
    int64_t next_ctl = 0, next_det = 0, seq = 0, det_seq = 0;
    arm_track_t track[2];
    memset(track, 0, sizeof track);
    double min_dist = 1e9, stop_s = 0;
    static duet_detection_t dets[WORLD_MAX_OBJECTS];
    static control_out_t out;
    int done = 0;
    while (!done) {
        double t = simloop_time(&s);
        int64_t t_us = (int64_t)llround(t * 1e6);
        if (t_us >= next_ctl) {
            for (int a = 0; a < 2; a++) {
                duet_arm_state_t m;
                arm_state_from_fw(&s, a, seq, t_us, &m);
                control_feed_arm_state(c, a, &m, t_us);
            }
            seq++;
            if (t_us >= next_det) {
                duet_detection_list_t dl;
                memset(&dl, 0, sizeof dl);
                dl.utime = dl.frame_utime = t_us;
                dl.frame_seq = det_seq++;
                dl.num = truth_detections(&s, &cfg, dets, WORLD_MAX_OBJECTS);
                dl.detections = dets;
                control_feed_detections(c, &dl, t_us);
                next_det += det_period_us;
            }
            control_step(c, t_us, t_us, &out);
            for (int a = 0; a < 2; a++) {
                v3_t v = v3_from_array(out.twist[a].linear), w = v3_from_array(out.twist[a].angular);
                arm_fw_twist(&s.fw[a], v, w);
                if (out.send_gripper[a])
                    arm_fw_gripper(&s.fw[a], out.gripper[a].position, 0.0);
                tf_t wb = config_world_from_base(&cfg, a);
                v3_t pos, eul;
                arm_fw_pose(&s.fw[a], &pos, &eul);
                track_arm(&track[a], tf_apply(wb, pos), tf_rotate(wb, v), period_us * 1e-6, st);
                if (out.status.arms[a].safety == DUET_ARM_PLAN_T_SAFETY_STOP)
                    stop_s += period_us * 1e-6;
            }
            double d = world_arm_distance(s.world, NULL);
            if (d < min_dist)
                min_dist = d;
            next_ctl += period_us;
        }
        simloop_step(&s);
        if (simloop_all_sorted(&s) || simloop_time(&s) >= time_limit)
            done = 1;
    }
    int sorted, remaining;
    world_sort_counts(s.world, &sorted, &remaining);
    if (!simloop_all_sorted(&s))
        st->timeouts++;
    st->runs++;
    st->parts += sorted + remaining;
    st->sorted += sorted;
    st->contacts += s.collisions;
    st->sim_s += simloop_time(&s);
    st->stop_s += stop_s;
    if (min_dist < st->min_dist)
        st->min_dist = min_dist;
    if (verbose)
        fprintf(stderr, "  %-4s seed %-4llu sorted %d/%d in %6.1f s  min_dist %.3f m  contacts %d\n",
                mode == CONFIG_MODE_IAPF ? "iapf" : "apf", (unsigned long long)seed, sorted,
                sorted + remaining, simloop_time(&s), min_dist, s.collisions);
    if (verbose && !simloop_all_sorted(&s)) {
        const control_stats_t *cs = control_stats(c);
        fprintf(stderr, "    planner: placed %lld grasp failures %lld aborts %lld; parts not sorted:\n",
                (long long)cs->placed, (long long)cs->grasp_failures, (long long)cs->aborts);
        for (int i = 0; i < world_object_count(s.world); i++) {
            world_object_t o;
            if (world_object(s.world, i, &o) == 0 && o.state != WORLD_IN_BIN)
                fprintf(stderr, "      #%d %s M%d state %d at (%.3f, %.3f, %.3f) grasped %d times\n", o.id,
                        o.cls == WORLD_CLASS_NUT ? "nut" : "bolt", o.metric, o.state, o.pose.t.x, o.pose.t.y,
                        o.pose.t.z, o.times_grasped);
        }
    }
    control_destroy(c);
    simloop_free(&s);
    return 0;
}

static void print_line(const char *name, const mode_stats_t *st)
{
    double arms_runs = 2.0 * (st->runs ? st->runs : 1);
    printf("BENCH cell mode=%s success=%.4f objects_per_min=%.2f min_dist_m=%.4f path_m=%.3f jerk=%.2f "
           "oscillations=%.1f stop_s=%.2f contacts=%d runs=%d timeouts=%d\n",
           name, st->parts ? (double)st->sorted / st->parts : 0.0,
           st->sim_s > 0 ? st->sorted / (st->sim_s / 60.0) : 0.0, st->min_dist, st->path / arms_runs,
           st->jerk_n ? st->jerk_sum / st->jerk_n : 0.0, st->osc / arms_runs,
           st->stop_s / (st->runs ? st->runs : 1), st->contacts, st->runs, st->timeouts);
}

int main(int argc, char **argv)
{
    int runs = 50, parts = 6, verbose = 0;
    uint64_t seed0 = 1000;
    double time_limit = 240.0;
    const char *cfg_path = "config/sim.conf";
    const char *which = "both";
    for (int i = 1; i < argc; i++) {
        if (!strcmp(argv[i], "--runs") && i + 1 < argc) runs = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--objects") && i + 1 < argc) parts = atoi(argv[++i]);
        else if (!strcmp(argv[i], "--seed") && i + 1 < argc) seed0 = strtoull(argv[++i], NULL, 10);
        else if (!strcmp(argv[i], "--time-limit") && i + 1 < argc) time_limit = atof(argv[++i]);
        else if (!strcmp(argv[i], "--config") && i + 1 < argc) cfg_path = argv[++i];
        else if (!strcmp(argv[i], "--mode") && i + 1 < argc) which = argv[++i];
        else if (!strcmp(argv[i], "--verbose")) verbose = 1;
        else {
            fprintf(stderr, "usage: bench_cell [--runs K] [--objects N] [--seed S] [--time-limit S] "
                            "[--config F] [--mode iapf|apf|both] [--verbose]\n");
            return 2;
        }
    }
    log_init("bench_cell", LOG_WARN);
    static duet_config_t cfg;
    config_load_or_exit(cfg_path, &cfg);
    log_set_level(LOG_WARN);
    mode_stats_t st[2];
    memset(st, 0, sizeof st);
    st[0].min_dist = st[1].min_dist = 1e9;
    const char *names[2] = {"iapf", "apf"};
    clock_t t0 = clock();
    for (int k = 0; k < runs; k++) {
        for (int m = 0; m < 2; m++) {
            if (strcmp(which, "both") != 0 && strcmp(which, names[m]) != 0)
                continue;
            if (run_one(&cfg, m == 0 ? CONFIG_MODE_IAPF : CONFIG_MODE_APF, seed0 + (uint64_t)k, parts, time_limit,
                        verbose, &st[m]) != 0)
                return 1;
        }
    }
    double cpu = (double)(clock() - t0) / CLOCKS_PER_SEC;
    printf("%-5s %8s %8s %10s %8s %8s %6s %7s %8s %8s\n", "mode", "success", "obj/min", "min_dist_m", "path_m",
           "jerk", "osc", "stop_s", "contacts", "timeouts");
    for (int m = 0; m < 2; m++) {
        if (!st[m].runs)
            continue;
        double ar = 2.0 * st[m].runs;
        printf("%-5s %8.4f %8.2f %10.4f %8.3f %8.2f %6.1f %7.2f %8d %8d\n", names[m],
               st[m].parts ? (double)st[m].sorted / st[m].parts : 0.0, st[m].sorted / (st[m].sim_s / 60.0),
               st[m].min_dist, st[m].path / ar, st[m].jerk_n ? st[m].jerk_sum / st[m].jerk_n : 0.0,
               st[m].osc / ar, st[m].stop_s / st[m].runs, st[m].contacts, st[m].timeouts);
    }
    printf("(%d scenarios of %d parts, baseline = classic APF in the same run; %.0f s CPU)\n", runs, parts, cpu);
    for (int m = 0; m < 2; m++)
        if (st[m].runs)
            print_line(names[m], &st[m]);
    return 0;
}
