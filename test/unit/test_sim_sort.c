/* sim end to end without the planner: a scripted pick-and-place through the firmware
 * twist interface (as a driver would send it) sorts a nut with the left arm and a bolt
 * with the right arm into their bins, using only ground-truth poses. Shows the cell
 * is solvable within the arm's limits: parts reachable, grasp heights workable, drop
 * poses over the bins, and the sorted count and exit condition right. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>

#include "sim/simloop.h"
#include "harness/test_main.h"

static simloop_t sim;

/* Runs both arms' scripted moves for `seconds`; arm `a` tracks goal (own base). */
static void step_for(double seconds)
{
    int n = (int)(seconds * 1000 + 0.5);
    for (int i = 0; i < n; i++)
        simloop_step(&sim);
}

/* P-control of one arm toward (p, yaw, tool down), 100 Hz like a planner; returns when
 * within 2 mm and 1 deg or after `timeout` s. */
static int go(int a, v3_t p, double yaw, double timeout)
{
    m3_t Rd = cell_tool_down(yaw);
    for (double t = 0; t < timeout; t += 0.01) {
        arm_fw_t *fw = &sim.fw[a];
        v3_t e = v3_sub(p, fw->tool.t);
        v3_t er = m3_to_rotvec(m3_mul(Rd, m3_transpose(fw->tool.R)));
        if (v3_norm(e) < 0.002 && v3_norm(er) < 0.017) {
            arm_fw_stop(fw);
            step_for(0.2);
            return 0;
        }
        arm_fw_twist(fw, v3_clamp_norm(v3_scale(e, 4.0), 0.25), v3_clamp_norm(v3_scale(er, 3.0), 0.8));
        step_for(0.01);
    }
    arm_fw_t *fw = &sim.fw[a];
    fprintf(stderr, "go: arm %d to (%.3f %.3f %.3f) yaw %.2f: at (%.4f %.4f %.4f), rot err %.2f deg, mode %s\n", a, p.x,
            p.y, p.z, yaw, fw->tool.t.x, fw->tool.t.y, fw->tool.t.z,
            v3_norm(m3_to_rotvec(m3_mul(Rd, m3_transpose(fw->tool.R)))) * 180 / M3D_PI, arm_fw_mode_name(fw->mode));
    arm_fw_stop(fw);
    return -1;
}

static void grip(int a, double pos)
{
    arm_fw_gripper(&sim.fw[a], pos, 1.0);
    step_for(1.2);
}

/* Yaw of the tool (own base) that closes the fingers across a part whose reference
 * axis is at world angle `axis`, nearest the current tool yaw modulo `period`. */
static double grasp_yaw(int a, double axis_world, double period)
{
    const tf_t *wfb = &sim.cell.world.world_from_base[a];
    double base_yaw = atan2(wfb->R.m[1][0], wfb->R.m[0][0]);
    double axis = axis_world - base_yaw;
    /* Fingers close along tool y = base direction yaw + 90 deg: across the axis when
     * yaw = axis. */
    /* Tool down, R = Rz(yaw) Ry(pi): the tool x axis points along yaw + pi. */
    const m3_t *R = &sim.fw[a].tool.R;
    double cur = ang_wrap(atan2(R->m[1][0], R->m[0][0]) + M3D_PI);
    return ang_nearest_equivalent(axis, period, cur);
}

static void pick_and_place(int a, int obj)
{
    world_object_t o;
    world_object(sim.world, obj, &o);
    tf_t bfw = tf_inverse(sim.cell.world.world_from_base[a]);
    v3_t c = tf_apply(bfw, o.pose.t);
    v3_t ax = m3_col(o.pose.R, 0);
    double yaw = grasp_yaw(a, atan2(ax.y, ax.x), o.cls == WORLD_CLASS_NUT ? M3D_PI / 3 : M3D_PI);
    if (o.cls == WORLD_CLASS_NUT) {
        /* A nut can be taken across any pair of flats: pick the one whose finger line
         * (yaw + 90 deg) is most nearly perpendicular to the nearest other part. */
        double best = -1, dir = 0;
        double dmin = 1e9;
        for (int i = 0; i < world_object_count(sim.world); i++) {
            world_object_t n;
            world_object(sim.world, i, &n);
            v3_t d = v3_sub(tf_apply(bfw, n.pose.t), c);
            if (i != obj && v3_norm(d) < dmin) {
                dmin = v3_norm(d);
                dir = atan2(d.y, d.x);
            }
        }
        double y0 = yaw;
        for (int k = -1; k <= 1; k++) {
            double y = ang_wrap(y0 + k * M3D_PI / 3);
            double score = fabs(sin(y + M3D_PI / 2 - dir)) - 0.01 * abs(k);
            if (fabs(y) < 2.5 && score > best) {
                best = score;
                yaw = y;
            }
        }
    }
    double z_grasp = 0.004; /* fingertips 4 mm above the table */
    /* Open only 2 cm wider than the part, as a careful planner would. */
    double w = o.cls == WORLD_CLASS_NUT ? o.across_flats * 1.155 : o.diameter;
    grip(a, 1.0 - (w + 0.02) / sim.cell.world.gripper_stroke);
    assert_int_equal(go(a, v3(c.x, c.y, 0.10), yaw, 8.0), 0);
    assert_int_equal(go(a, v3(c.x, c.y, z_grasp), yaw, 5.0), 0);
    grip(a, 1.0);
    if (world_grasped_object(sim.world, a) != obj) {
        world_object_t o2;
        world_object(sim.world, obj, &o2);
        v3_t tw = tf_apply(sim.cell.world.world_from_base[a], sim.fw[a].tool.t);
        fprintf(stderr, "no grasp: tool (%.4f %.4f %.4f) part (%.4f %.4f %.4f) was (%.4f %.4f) gripper %.3f\n", tw.x,
                tw.y, tw.z, o2.pose.t.x, o2.pose.t.y, o2.pose.t.z, o.pose.t.x, o.pose.t.y,
                world_gripper_position(sim.world, a));
    }
    assert_int_equal(world_grasped_object(sim.world, a), obj);
    assert_int_equal(go(a, v3(c.x, c.y, 0.15), yaw, 5.0), 0);
    v3_t drop = a == 0 ? v3(0.218, -0.15, 0.20) : v3(0.218, 0.15, 0.20); /* common.conf */
    assert_int_equal(go(a, drop, yaw, 10.0), 0);
    grip(a, 0.0);
    step_for(1.0);
    world_object(sim.world, obj, &o);
    assert_int_equal(o.state, WORLD_IN_BIN);
}

static void test_sort_two(void **state)
{
    (void)state;
    duet_config_t cfg;
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    /* One nut and one bolt well apart (a near-goal conflict is the planner's job). */
    static scenario_t sc; /* zeroed: not a resumed run */
    snprintf(sc.name, sizeof sc.name, "two");
    sc.n = 2;
    sc.obj[0] = (world_object_spec_t){ .cls = WORLD_CLASS_NUT, .metric = 10, .x = 0.30, .y = 0.10, .yaw = 0.2 };
    sc.obj[1] = (world_object_spec_t){ .cls = WORLD_CLASS_BOLT, .metric = 10, .length = 0.035, .x = 0.46, .y = 0.22,
                                       .yaw = 1.0 };
    assert_int_equal(simloop_init(&sim, &cfg, &sc, 0, err, sizeof err), 0);
    assert_false(simloop_all_sorted(&sim));
    /* Nut (object 0) with the left arm, then the bolt (1) with the right arm, one
     * after the other (no planner: no sharing of the middle). */
    pick_and_place(0, 0);
    assert_int_equal(go(0, cfg.arm[0].home, M3D_PI / 2, 8.0), 0);
    pick_and_place(1, 1);
    assert_true(simloop_all_sorted(&sim));
    fprintf(stderr, "sorted 2 parts in %.1f s of sim time, %d arm contacts\n", simloop_time(&sim),
            world_arm_contacts(sim.world));
    assert_int_equal(world_arm_contacts(sim.world), 0);
    simloop_free(&sim);
}

#define TESTS(X)     \
    X(test_sort_two)
DUET_TEST_MAIN(TESTS)
