/* simloop checkpoints: a run written out and read back resumes where it was: parts
 * at their places (and in their bins), the arms at their joint angles, sim time and
 * contacts carried on; a half-written file never replaces a good one. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <errno.h>
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common/config.h"
#include "harness/harness.h"
#include "sim/scenario.h"
#include "sim/simloop.h"
#include "harness/test_main.h"

static duet_config_t g_cfg;
static simloop_t g_a, g_b;
static scenario_t g_sc, g_back;

static void test_round_trip(void **state)
{
    (void)state;
    char err[512];
    assert_int_equal(config_load("config/sim.conf", &g_cfg, err, sizeof err), 0);
    assert_int_equal(scenario_load("config/scenarios/mixed6.conf", &g_sc, err, sizeof err), 0);
    assert_int_equal(simloop_init(&g_a, &g_cfg, &g_sc, 0, err, sizeof err), 0);
    /* Move the left arm for 0.6 s so its joints are away from Home, then hold. */
    arm_fw_twist(&g_a.fw[0], v3(0.05, 0.02, -0.03), v3(0, 0, 0.2));
    for (int i = 0; i < 600; i++)
        simloop_step(&g_a);
    arm_fw_stop(&g_a.fw[0]);
    for (int i = 0; i < 400; i++)
        simloop_step(&g_a);
    g_a.contacts0 = 3; /* as if three collisions had happened before */
    char path[512];
    /* A folder that does not exist: the errno of the failed open, nothing written. */
    snprintf(path, sizeof path, "%s/no/such/dir/ck.conf", harness_tmpdir());
    assert_int_equal(simloop_checkpoint(&g_a, path), -ENOENT);
    snprintf(path, sizeof path, "%s/ck.conf", harness_tmpdir());
    assert_int_equal(simloop_checkpoint(&g_a, path), 0);

    assert_int_equal(scenario_load(path, &g_back, err, sizeof err), 0);
    assert_true(g_back.resume);
    assert_int_equal(g_back.n, g_sc.n);
    assert_true(fabs(g_back.t0 - simloop_time(&g_a)) < 1e-6);
    assert_int_equal(g_back.contacts0, 3);
    assert_int_equal(simloop_init(&g_b, &g_cfg, &g_back, 0, err, sizeof err), 0);
    assert_true(simloop_time(&g_b) >= g_back.t0 - 1e-9);
    assert_int_equal(simloop_contacts(&g_b), 3);
    for (int a = 0; a < 2; a++) {
        double qa[KIN_NJ], qb[KIN_NJ];
        world_joint_state(g_a.world, a, qa, NULL);
        world_joint_state(g_b.world, a, qb, NULL);
        for (int j = 0; j < KIN_NJ; j++)
            assert_true(fabs(qa[j] - qb[j]) < 2e-3);   /* held still by the firmware while settling */
    }
    for (int i = 0; i < g_sc.n; i++) {
        world_object_t oa, ob;
        world_object(g_a.world, i, &oa);
        world_object(g_b.world, i, &ob);
        assert_int_equal(oa.cls, ob.cls);
        assert_int_equal(oa.metric, ob.metric);
        assert_int_equal(oa.state, ob.state);
        assert_true(v3_dist(oa.pose.t, ob.pose.t) < 1e-3);
        v3_t xa = m3_col(oa.pose.R, 0), xb = m3_col(ob.pose.R, 0);
        assert_true(v3_dot(xa, xb) > cos(1.0 * M3D_PI / 180));
    }
    simloop_free(&g_a);
    simloop_free(&g_b);
}

static void test_grasp_count_and_bins(void **state)
{
    (void)state;
    char err[512], path[512];
    snprintf(path, sizeof path, "%s/ck2.conf", harness_tmpdir());
    /* A nut in the left arm's bin with one grasp behind it comes back sorted. */
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    v3_t bin = tf_apply(config_world_from_base(&g_cfg, 0), g_cfg.arm[0].drop);
    fprintf(f, "objects = ( { class = \"nut\"; size = 10; pose = [%.4f, %.4f, 0.0]; grasped = 1; } );\n"
               "resume = { time_s = 42.0; contacts = 0;\n"
               "  q_left = [0.0, 0.3, 2.2, 1.6, 1.0, 0.0]; q_right = [0.0, 0.3, 2.2, 1.6, 1.0, 0.0]; };\n",
            bin.x, bin.y);
    fclose(f);
    assert_int_equal(scenario_load(path, &g_back, err, sizeof err), 0);
    assert_int_equal(simloop_init(&g_b, &g_cfg, &g_back, 0, err, sizeof err), 0);
    world_object_t o;
    world_object(g_b.world, 0, &o);
    assert_int_equal(o.times_grasped, 1);
    assert_int_equal(o.state, WORLD_IN_BIN);
    assert_true(simloop_all_sorted(&g_b));
    assert_true(fabs(simloop_time(&g_b) - 42.0) < 1e-9);
    simloop_free(&g_b);
    /* A broken resume block is a clear error. */
    f = fopen(path, "w");
    fprintf(f, "objects = ( { class = \"nut\"; size = 10; pose = [0.3, 0.1, 0.0]; } );\n"
               "resume = { time_s = 1.0; contacts = 0; q_left = [0.0, 0.3]; q_right = [0,0,0,0,0,0]; };\n");
    fclose(f);
    assert_int_equal(scenario_load(path, &g_back, err, sizeof err), -1);
    assert_non_null(strstr(err, "resume.q_left must hold 6 joint angles"));
}

static void test_held_part_stays_held(void **state)
{
    (void)state;
    char err[512], path[512];
    snprintf(path, sizeof path, "%s/ck3.conf", harness_tmpdir());
    static scenario_t one;
    memset(&one, 0, sizeof one);
    one.n = 1;
    one.obj[0] = (world_object_spec_t){ .cls = WORLD_CLASS_NUT, .metric = 10, .x = 0.30, .y = 0.10 };
    assert_int_equal(simloop_init(&g_a, &g_cfg, &one, 0, err, sizeof err), 0);
    /* Put the nut in the left gripper where the tool is, lift for 0.5 s. */
    tf_t tool = tf_mul(g_a.cell.world.world_from_base[0], g_a.fw[0].tool);
    assert_int_equal(world_attach_object(g_a.world, 0, 0, tool, 0.8), 0);
    assert_int_equal(world_attach_object(g_a.world, 0, 0, tool, 0.8), -1); /* one part per gripper */
    g_a.fw[0].grip_target = 0.8;
    arm_fw_twist(&g_a.fw[0], v3(0, 0, 0.05), v3(0, 0, 0));
    for (int i = 0; i < 500; i++)
        simloop_step(&g_a);
    world_object_t before;
    world_object(g_a.world, 0, &before);
    assert_int_equal(before.state, WORLD_GRASPED);
    assert_int_equal(simloop_checkpoint(&g_a, path), 0);
    assert_int_equal(scenario_load(path, &g_back, err, sizeof err), 0);
    assert_int_equal(g_back.held[0], 1);
    assert_int_equal(simloop_init(&g_b, &g_cfg, &g_back, 0, err, sizeof err), 0);
    for (int i = 0; i < 1000; i++)  /* a second of the resumed run: still held */
        simloop_step(&g_b);
    world_object_t after;
    world_object(g_b.world, 0, &after);
    fprintf(stderr, "  held part moved %.2f mm across the restart\n", 1e3 * v3_dist(before.pose.t, after.pose.t));
    assert_int_equal(after.state, WORLD_GRASPED);
    assert_int_equal(after.grasped_by, 0);
    assert_int_equal(after.times_grasped, before.times_grasped);
    assert_true(v3_dist(before.pose.t, after.pose.t) < 0.005);
    simloop_free(&g_a);
    simloop_free(&g_b);
}

#define TESTS(X)                 \
    X(test_round_trip)           \
    X(test_grasp_count_and_bins) \
    X(test_held_part_stays_held)
DUET_TEST_MAIN(TESTS)
