/* bench_control: duet-control tick time for both arms (FK, full 7x7 distance matrix,
 * forces, PD, FSM, allocation, safety, and encoding the twist, gripper and status
 * messages) over 10^5 ticks fed with moving arm states and a detection frame every
 * third tick. Baseline in the same run: kin_fk + armdist_compute alone (the geometry
 * every tick needs), to show what the planner adds.
 * Ends with: BENCH control p50_us=... p99_us=... */
#define _POSIX_C_SOURCE 200809L
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/config.h"
#include "control/control.h"
#include "core/armdist.h"
#include "core/kin.h"

#define NTICKS 100000

static double now_us(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec * 1e6 + ts.tv_nsec * 1e-3;
}

static int cmp_d(const void *a, const void *b)
{
    double x = *(const double *)a, y = *(const double *)b;
    return x < y ? -1 : x > y;
}

static double pct(double *v, int n, double p)
{
    int k = (int)(p * (n - 1) + 0.5);
    return v[k];
}

int main(int argc, char **argv)
{
    const char *path = argc > 1 ? argv[1] : "config/sim.conf";
    static duet_config_t cfg;
    config_load_or_exit(path, &cfg);
    char err[256];
    control_t *ctl = control_create(&cfg, err, sizeof err);
    if (!ctl) {
        fprintf(stderr, "%s\n", err);
        return 1;
    }
    static double t_tick[NTICKS], t_base[NTICKS];
    static uint8_t buf[16384];
    duet_arm_state_t st[2];
    memset(st, 0, sizeof st);
    duet_detection_t dets[6];
    memset(dets, 0, sizeof dets);
    for (int k = 0; k < 6; k++) {
        dets[k].cls = (int8_t)(k % 2);
        dets[k].score = 0.9f;
        dets[k].xyz_base_left[0] = 0.25 + 0.05 * k;
        dets[k].xyz_base_left[1] = -0.15 + 0.06 * k;
        dets[k].xyz_base_left[2] = 0.01;
        dets[k].yaw = 0.3 * k;
        dets[k].size = 0.02;
    }
    duet_detection_list_t dl;
    memset(&dl, 0, sizeof dl);
    dl.num = 6;
    dl.detections = dets;
    static control_out_t out;
    const double q0[6] = { 0.0, 0.35, 2.1, -1.57, -0.8, 1.57 };
    volatile double sink = 0.0;
    int64_t t = 1000000;
    for (int n = 0; n < NTICKS; n++) {
        for (int a = 0; a < 2; a++) {
            st[a].arm = (int8_t)a;
            st[a].seq = n;
            st[a].utime = st[a].feedback_utime = t;
            st[a].link = DUET_ARM_STATE_T_LINK_CONNECTED;
            st[a].fresh = 1;
            st[a].fault_text = (char *)"";
            for (int j = 0; j < 6; j++)
                st[a].q[j] = q0[j] + 0.3 * sin(1e-3 * n + j + a);
            st[a].gripper = 0.0;
        }
        double t0 = now_us();
        control_feed_arm_state(ctl, 0, &st[0], t);
        control_feed_arm_state(ctl, 1, &st[1], t);
        if (n % 3 == 0)
            control_feed_detections(ctl, &dl, t);
        control_step(ctl, t, t, &out);
        int len = 0;
        for (int a = 0; a < 2; a++) {
            len += duet_twist_cmd_t_encode(buf, 0, sizeof buf, &out.twist[a]);
            len += duet_gripper_cmd_t_encode(buf, 0, sizeof buf, &out.gripper[a]);
        }
        len += duet_planner_status_t_encode(buf, 0, sizeof buf, &out.status);
        double t1 = now_us();
        t_tick[n] = t1 - t0;
        sink += len;

        /* Baseline: the geometry alone. */
        double b0 = now_us();
        v3_t pts[2][KIN_NPTS];
        for (int a = 0; a < 2; a++)
            kin_chain_points(st[a].q, KIN_TOOL_GRIPPER, config_world_from_base(&cfg, a), pts[a]);
        armdist_t ad;
        armdist_compute(pts[0], pts[1], 0, &ad);
        double b1 = now_us();
        t_base[n] = b1 - b0;
        sink += ad.d_min;
        t += control_period_us(ctl);
    }
    qsort(t_tick, NTICKS, sizeof t_tick[0], cmp_d);
    qsort(t_base, NTICKS, sizeof t_base[0], cmp_d);
    double p50 = pct(t_tick, NTICKS, 0.50), p99 = pct(t_tick, NTICKS, 0.99);
    double b50 = pct(t_base, NTICKS, 0.50), b99 = pct(t_base, NTICKS, 0.99);
    const control_stats_t *s = control_stats(ctl);
    printf("control tick (both arms, feed + step + encode), %d ticks: p50 %.2f us, p99 %.2f us, max %.2f us\n",
           NTICKS, p50, p99, t_tick[NTICKS - 1]);
    printf("baseline geometry only (2x chain FK + 7x7 armdist): p50 %.2f us, p99 %.2f us; tick/geometry p50 ratio %.1f\n",
           b50, b99, b50 > 0 ? p50 / b50 : 0.0);
    printf("goal p99 <= 50 us: %s (rejected %lld, sink %g)\n", p99 <= 50.0 ? "met" : "NOT met",
           (long long)(s->rejected[1] + s->rejected[2] + s->rejected[3]), (double)sink);
    printf("BENCH control p50_us=%.2f p99_us=%.2f baseline_geom_p50_us=%.2f\n", p50, p99, b50);
    control_destroy(ctl);
    return 0;
}
