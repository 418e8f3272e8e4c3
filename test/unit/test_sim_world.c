/* sim world: parts at rest stay put, the measured joints agree with FK of the physics,
 * hinge velocity motors track, grasp-lift-release with the fixed-joint grasp, and
 * arm-arm contact is detected and counted. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>

#include "sim/arm_fw.h"
#include "sim/world.h"
#include "harness/test_main.h"

static world_t *make_world(void)
{
    world_params_t p;
    world_params_default(&p);
    world_t *w = world_create(&p);
    assert_non_null(w);
    return w;
}

/* Ten parts of every size resting on the table: after settling, none moves more than
 * 1 mm (nor turns more than 1 deg) over 10 s. */
static void rest_drift(int auto_disable)
{
    world_params_t p;
    world_params_default(&p);
    p.no_auto_disable = !auto_disable;
    world_t *w = world_create(&p);
    int metric[4] = { 6, 8, 10, 12 };
    for (int i = 0; i < 10; i++) {
        world_object_spec_t s = { i % 2 ? WORLD_CLASS_NUT : WORLD_CLASS_BOLT, metric[i % 4], 0,
                                  0.25 + 0.05 * (i % 5), 0.05 + 0.1 * (i / 5), 0.3 * i, 0 };
        assert_true(world_add_object(w, &s) >= 0);
    }
    world_settle(w, 1.0);
    world_object_t a[10], b[10];
    for (int i = 0; i < 10; i++)
        world_object(w, i, &a[i]);
    world_settle(w, 10.0);
    double worst = 0, worst_ang = 0;
    for (int i = 0; i < 10; i++) {
        world_object(w, i, &b[i]);
        double d = v3_dist(a[i].pose.t, b[i].pose.t);
        double ang = v3_norm(m3_to_rotvec(m3_mul(b[i].pose.R, m3_transpose(a[i].pose.R))));
        worst = fmax(worst, d);
        worst_ang = fmax(worst_ang, ang);
        assert_int_equal(b[i].state, WORLD_ON_TABLE);
        /* Resting heights: a nut lies flat, a bolt on its head and shank. */
        if (b[i].cls == WORLD_CLASS_NUT)
            assert_true(fabs(b[i].pose.t.z - b[i].height / 2) < 1e-3);
        else
            assert_true(b[i].pose.t.z > b[i].diameter / 2 - 1e-3 && b[i].pose.t.z < b[i].across_flats / 2 + 1e-3);
    }
    fprintf(stderr, "rest drift over 10 s (auto-disable %s): max %.3g mm, %.3g deg\n", auto_disable ? "on" : "off",
            worst * 1e3, worst_ang * 180 / M3D_PI);
    assert_true(worst < 1e-3);
    assert_true(worst_ang < 1.0 * M3D_PI / 180);
    world_destroy(w);
}

/* As duet-sim runs (resting parts sleep), and with every part awake all the time
 * (the contact model alone must hold them). */
static void test_rest_drift(void **state)
{
    (void)state;
    rest_drift(1);
    rest_drift(0);
}

/* The measured joints reproduce the simulated links through FK, and the velocity
 * motors follow a joint speed command. */
static void test_joints_track(void **state)
{
    (void)state;
    world_t *w = make_world();
    double qd[KIN_NJ] = { 0.3, -0.2, 0.25, 0.4, -0.3, 0.5 };
    world_set_joint_velocity(w, 0, qd);
    double q0[KIN_NJ], q[KIN_NJ], qdm[KIN_NJ];
    world_joint_state(w, 0, q0, NULL);
    for (int i = 0; i < 1000; i++)
        world_step(w);
    world_joint_state(w, 0, q, qdm);
    for (int k = 0; k < KIN_NJ; k++) {
        assert_true(fabs(qdm[k] - qd[k]) < 0.01);
        assert_true(fabs((q[k] - q0[k]) - qd[k] * 1.0) < 0.01);
    }
    tf_t frames[KIN_NJ];
    kin_fk(q, KIN_TOOL_GRIPPER, frames);
    for (int k = 1; k <= KIN_NJ; k++) {
        tf_t link = world_link_pose(w, 0, k);
        assert_true(v3_dist(link.t, frames[k - 1].t) < 1e-3);
        double ang = v3_norm(m3_to_rotvec(m3_mul(link.R, m3_transpose(frames[k - 1].R))));
        assert_true(ang < 2e-3);
    }
    world_destroy(w);
}

/* Arm 0's firmware model with the default parameters, at the arm's joint angles now. */
static void fw_start(world_t *w, arm_fw_t *fw)
{
    arm_fw_params_t fp;
    arm_fw_default_params(&fp);
    double q[KIN_NJ];
    world_joint_state(w, 0, q, NULL);
    arm_fw_init(fw, &fp, q);
}

/* Drives arm 0's tool with the firmware model (as duet-sim does) and returns it. */
static void fw_run(world_t *w, arm_fw_t *fw, double seconds)
{
    int n = (int)(seconds / world_dt(w) + 0.5);
    for (int i = 0; i < n; i++) {
        double q[KIN_NJ], qd[KIN_NJ], cmd[KIN_NJ];
        world_joint_state(w, 0, q, qd);
        arm_fw_tick(fw, q, qd, world_dt(w), cmd);
        world_set_joint_velocity(w, 0, cmd);
        world_set_gripper(w, 0, fw->grip_target, fw->grip_speed);
        world_step(w);
    }
}

/* Moves the tool to xyz (base frame) pointing down, by twists toward it. */
static void fw_goto(world_t *w, arm_fw_t *fw, v3_t goal, double seconds)
{
    double dt = 0.01;
    for (double t = 0; t < seconds; t += dt) {
        v3_t e = v3_sub(goal, fw->tool.t);
        m3_t Rd = m3_from_euler(v3(0, M3D_PI, M3D_PI / 2));
        v3_t er = m3_to_rotvec(m3_mul(Rd, m3_transpose(fw->tool.R)));
        arm_fw_twist(fw, v3_clamp_norm(v3_scale(e, 3.0), 0.15), v3_clamp_norm(v3_scale(er, 2.0), 0.8));
        fw_run(w, fw, dt);
    }
    arm_fw_stop(fw);
    fw_run(w, fw, 0.3);
}

/* The onboard IK inside the physics (hinge motors): a held twist is followed within
 * 5 mm/s (measured ~2) and 1 mm of the straight line, orientation within 0.2 deg,
 * over 1.5 s. */
static void test_ik_tracking_ode(void **state)
{
    (void)state;
    world_t *w = make_world();
    arm_fw_t fw;
    fw_start(w, &fw);
    fw_goto(w, &fw, v3(0.30, 0.0, 0.20), 4.0);
    tf_t T0 = fw.tool;
    v3_t v = v3(0.08, 0.05, -0.04);
    arm_fw_twist(&fw, v, v3(0, 0, 0));
    fw_run(w, &fw, 0.4);
    T0 = fw.tool;
    double worst_v = 0, worst_line = 0, worst_rot = 0;
    for (int i = 0; i < 1500; i++) {
        fw_run(w, &fw, 0.001);
        worst_v = fmax(worst_v, v3_dist(fw.tool_v, v));
        v3_t d = v3_sub(fw.tool.t, T0.t);
        v3_t u = v3_unit_or(v, v3(1, 0, 0));
        worst_line = fmax(worst_line, v3_norm(v3_sub(d, v3_scale(u, v3_dot(d, u)))));
        worst_rot = fmax(worst_rot, v3_norm(m3_to_rotvec(m3_mul(fw.tool.R, m3_transpose(T0.R)))));
    }
    fprintf(stderr, "ODE joints: twist error %.3g mm/s, off line %.3g mm, rotation %.3g deg\n", worst_v * 1e3,
            worst_line * 1e3, worst_rot * 180 / M3D_PI);
    assert_true(worst_v < 5e-3);
    assert_true(worst_line < 1e-3);
    assert_true(worst_rot < 0.2 * M3D_PI / 180);
    world_destroy(w);
}

static void test_grasp_lift_release(void **state)
{
    (void)state;
    world_t *w = make_world();
    /* A nut in front of the left arm, fingers will close across its flats. */
    world_object_spec_t s = { WORLD_CLASS_NUT, 10, 0, 0.35, 0.10, 0.0, 0 };
    int id = world_add_object(w, &s);
    assert_true(id >= 0);
    world_settle(w, 0.5);
    world_object_t o0;
    world_object(w, id, &o0);

    arm_fw_t fw;
    fw_start(w, &fw);
    /* Above, then down to 3 mm below the nut's top (fingertips above the table). */
    fw_goto(w, &fw, v3(0.35, 0.10, 0.10), 6.0);
    fw_goto(w, &fw, v3(0.35, 0.10, o0.height - 0.003 + 0.0), 3.0);
    assert_true(v3_dist(fw.tool.t, v3(0.35, 0.10, o0.height - 0.003)) < 0.005);
    arm_fw_gripper(&fw, 1.0, 1.0);
    fw_run(w, &fw, 1.5);
    assert_int_equal(world_grasped_object(w, 0), id);
    double gp = world_gripper_position(w, 0);
    /* Stalled on the part: the gap equals the across-flats width (+- finger skin). */
    assert_true(fabs((1 - gp) * world_params(w)->gripper_stroke - o0.across_flats) < 0.002);
    world_object_t og;
    world_object(w, id, &og);
    assert_int_equal(og.state, WORLD_GRASPED);
    v3_t tool_before = fw.tool.t;
    /* Lift 0.1 m. */
    fw_goto(w, &fw, v3_add(tool_before, v3(0, 0, 0.10)), 3.0);
    world_object(w, id, &og);
    double lift = og.pose.t.z - o0.pose.t.z;
    fprintf(stderr, "lifted %.4f m (tool %.4f m)\n", lift, fw.tool.t.z - tool_before.z);
    assert_true(fabs(lift - (fw.tool.t.z - tool_before.z)) < 0.002);
    assert_true(lift > 0.095);
    /* The part rides with the gripper: it keeps its offset from the tool. */
    v3_t off0 = v3_sub(og.pose.t, fw.tool.t);
    fw_goto(w, &fw, v3_add(fw.tool.t, v3(0.05, 0.0, 0)), 2.0);
    world_object(w, id, &og);
    assert_true(v3_dist(v3_sub(og.pose.t, fw.tool.t), off0) < 0.002);
    /* Release: it falls and rests on the table. */
    arm_fw_gripper(&fw, 0.0, 1.0);
    fw_run(w, &fw, 1.5);
    assert_int_equal(world_grasped_object(w, 0), -1);
    world_object(w, id, &og);
    assert_int_equal(og.state, WORLD_ON_TABLE);
    assert_true(og.pose.t.z < o0.pose.t.z + 0.003);
    assert_int_equal(og.times_grasped, 1);
    world_destroy(w);
}

/* Every size of nut and bolt is grasped with the fingertips at the part's centroid
 * height (not below 3 mm above the table), as the planner grasps. */
static void test_grasp_sizes(void **state)
{
    (void)state;
    int metric[4] = { 6, 8, 10, 12 };
    for (int k = 0; k < 8; k++) {
        world_t *w = make_world();
        world_object_spec_t s = { k < 4 ? WORLD_CLASS_NUT : WORLD_CLASS_BOLT, metric[k % 4], 0, 0.35, 0.10, M3D_PI / 2, 0 };
        int id = world_add_object(w, &s);
        world_settle(w, 0.3);
        world_object_t o0;
        world_object(w, id, &o0);
        arm_fw_t fw;
        fw_start(w, &fw);
        /* fw_goto holds tool yaw 90 deg: the fingers close along base x, across a
         * bolt whose axis is along y. */
        double z = fmax(0.003, o0.pose.t.z);
        fw_goto(w, &fw, v3(o0.pose.t.x, o0.pose.t.y, 0.06), 5.0);
        fw_goto(w, &fw, v3(o0.pose.t.x, o0.pose.t.y, z), 2.0);
        arm_fw_gripper(&fw, 1.0, 1.0);
        fw_run(w, &fw, 1.2);
        fprintf(stderr, "%s M%d: centroid z %.4f m, tip z %.4f m, grasped %d, gripper %.2f\n",
                k < 4 ? "nut " : "bolt", metric[k % 4], o0.pose.t.z, fw.tool.t.z, world_grasped_object(w, 0) == id,
                world_gripper_position(w, 0));
        assert_int_equal(world_grasped_object(w, 0), id);
        world_destroy(w);
    }
}

/* A part dropped over its bin counts as sorted; over the other bin as wrong. */
static void test_bins(void **state)
{
    (void)state;
    world_t *w = make_world();
    const world_params_t *p = world_params(w);
    world_object_spec_t n = { WORLD_CLASS_NUT, 8, 0, p->bin_center[0].x, p->bin_center[0].y, 0, 0 };
    world_object_spec_t b = { WORLD_CLASS_NUT, 8, 0, p->bin_center[1].x, p->bin_center[1].y, 0, 0 };
    world_add_object(w, &n);
    world_add_object(w, &b);
    world_settle(w, 0.2);
    world_object_t o;
    world_object(w, 0, &o);
    assert_int_equal(o.state, WORLD_IN_BIN);
    world_object(w, 1, &o);
    assert_int_equal(o.state, WORLD_WRONG_BIN);
    int sorted, rem;
    world_sort_counts(w, &sorted, &rem);
    assert_int_equal(sorted, 1);
    assert_int_equal(rem, 1);
    world_destroy(w);

    /* Membership is the bin's real footprint (0.14 m inside): a nut that fell 0.10 m
     * from the drop pose lies beside the bin, on the table, and is not sorted; one
     * 0.05 m off centre is in it. With wider bins (bin_size, walls and count alike)
     * the same spot is inside. */
    for (int wide = 0; wide < 2; wide++) {
        world_params_t wp;
        world_params_default(&wp);
        if (wide)
            wp.bin_size = 0.24;
        w = world_create(&wp);
        assert_non_null(w);
        v3_t c = wp.bin_center[0];
        world_object_spec_t beside = { WORLD_CLASS_NUT, 8, 0, c.x + 0.10, c.y, 0, 0 };
        world_object_spec_t in = { WORLD_CLASS_NUT, 8, 0, c.x + 0.05, c.y - 0.02, 0, 0 };
        world_add_object(w, &beside);
        world_add_object(w, &in);
        world_settle(w, 0.2);
        world_object(w, 0, &o);
        assert_int_equal(o.state, wide ? WORLD_IN_BIN : WORLD_ON_TABLE);
        world_object(w, 1, &o);
        assert_int_equal(o.state, WORLD_IN_BIN);
        world_sort_counts(w, &sorted, &rem);
        assert_int_equal(sorted, wide ? 2 : 1);
        assert_int_equal(rem, wide ? 0 : 1);
        world_destroy(w);
    }
}

/* Swinging the left arm's first joint toward the right arm's tool: one collision,
 * counted once, and the capsule distance goes through zero; touches are debounced. */
static void test_arm_contact(void **state)
{
    (void)state;
    world_t *w = make_world();
    double d0 = world_arm_distance(w, NULL);
    assert_true(d0 > 0);
    double qd[KIN_NJ] = { -0.4, 0, 0, 0, 0, 0 };
    int began = 0;
    double dmin = d0;
    for (int i = 0; i < 4000 && !began; i++) {
        world_set_joint_velocity(w, 0, qd);
        began += world_step(w);
        dmin = fmin(dmin, world_arm_distance(w, NULL));
    }
    fprintf(stderr, "arm contact after %.3f s, d0 %.3f m, dmin %.4f m\n", world_time(w), d0, dmin);
    assert_int_equal(began, 1);
    assert_int_equal(world_arm_contacts(w), 1);
    assert_true(dmin < 0.005);
    /* Back off briefly and touch again: apart for less than the debounce, the same
     * collision; back off for longer: a new one. */
    double back[KIN_NJ] = { 0.4, 0, 0, 0, 0, 0 };
    for (int pass = 0; pass < 2; pass++) {
        int back_steps = pass == 0 ? 20 : 400, apart = 0, touched = 0;
        for (int i = 0; i < back_steps; i++) {
            world_set_joint_velocity(w, 0, back);
            world_step(w);
            apart += !world_arms_touching(w);
        }
        for (int i = 0; i < 3000 && !touched; i++) {
            world_set_joint_velocity(w, 0, qd);
            world_step(w);
            touched = world_arms_touching(w);
            apart += !touched;
        }
        assert_true(touched);
        fprintf(stderr, "touched again after %.3f s apart: %d collision(s)\n", apart * world_dt(w), world_arm_contacts(w));
        assert_true(pass == 0 ? apart * world_dt(w) < WORLD_COLLISION_DEBOUNCE_S : apart * world_dt(w) > WORLD_COLLISION_DEBOUNCE_S);
        assert_int_equal(world_arm_contacts(w), pass == 0 ? 1 : 2);
    }
    world_destroy(w);
}

#define TESTS(X)               \
    X(test_joints_track)       \
    X(test_rest_drift)         \
    X(test_bins)               \
    X(test_ik_tracking_ode)    \
    X(test_grasp_lift_release) \
    X(test_grasp_sizes)        \
    X(test_arm_contact)
DUET_TEST_MAIN(TESTS)
