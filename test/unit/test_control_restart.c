/* control restarted mid-task, in lockstep with the simulated cell (control_t against
 * simloop: the ODE world and both arms' firmware models, ground-truth detections), as
 * duet-control would be after a SIGKILL and a restart by the launcher: the old
 * planner's commands stop, the driver's deadman halts the arm (modelled here by a zero
 * twist for the gap), and a fresh control_t finds the arms as they are.
 *   - killed mid-transport (PLACE_LOCK, part 0.08-0.20 m short of the bin, in the air;
 *     dropped there it would land outside the bin): the new planner never opens
 *     the gripper before the drop, goes to PLACE with the part and drops it in its bin;
 *   - killed just after the grasp closed (GRIP, part at the table): the same, lifted
 *     first; the part is grasped once in all (never dropped and picked again);
 *   - the same with the cell disabled at start (the real cell's operator.start_enabled
 *     = false): no gripper command goes out (the gripper stays closed as it was left),
 *     nothing moves until the operator enables the cell, then the part is carried on;
 *   - a gripper found closed on nothing: opened once its fingers are seen still, and
 *     the cell sorts everything;
 *   - killed in the descent with the fingers open at the pre-grasp width just above the
 *     part: no gripper command until the arm has risen; the part is grasped once.
 *   - a gripper is judged only by a healthy state (no command while the link is down);
 *   - a part lying 0.10 m from a drop pose, outside the bin, is picked once; one inside
 *     the bin never.
 * Oracles are the simulator's: which part each gripper holds, times grasped, object
 * state (in its bin), not the planner's own counters. The lockstep loop is the one
 * bench-cell runs (test/harness/lockstep). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common/config.h"
#include "control/control.h"
#include "sim/simloop.h"
#include "harness/lockstep/lockstep.h"
#include "harness/test_main.h"

static duet_config_t g_cfg;
static simloop_t g_sim;
static lockstep_t g_ls;

/* One physics step; at the control rate first the planner's inputs and tick (c NULL:
 * no planner, the arms get zero twists as the driver's deadman would send). Returns 1
 * when the planner ticked (g_ls.out holds its commands). Detections are exact. */
static int step(control_t *c)
{
    int ticked = lockstep_tick(&g_ls, c);
    simloop_step(&g_sim);
    return ticked;
}

static void start(const char *scenario_text)
{
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &g_cfg, err, sizeof err), 0);
    assert_true(fabs(g_cfg.control.rate_hz - 100.0) < 1e-9);   /* step() ticks every 10 ms */
    const char *path = "build/test/test_control_restart.scenario";
    FILE *f = fopen(path, "w");
    assert_non_null(f);
    fputs(scenario_text, f);
    fclose(f);
    assert_int_equal(lockstep_start(&g_ls, &g_sim, &g_cfg, path, err, sizeof err), 0);
}

static control_t *planner_enabled(int enabled)
{
    char err[256];
    duet_config_t cfg = g_cfg;
    cfg.control.start_enabled = enabled;
    control_t *c = control_create(&cfg, err, sizeof err);
    assert_non_null(c);
    return c;
}

static control_t *planner(void) { return planner_enabled(1); }

enum { KILL_IN_TRANSPORT = 0, KILL_AFTER_GRASP = 1, KILL_IN_TRANSPORT_DISABLED = 2 };

/* One nut (left arm) and one bolt (right arm). The planner is killed when the left arm
 * carries the nut (at `when`), the arms halt for 0.3 s, a new planner takes over. */
static void restart_while_holding(int when)
{
    start("name = \"restart\";\n"
          "objects = ( { class = \"nut\"; size = 10; pose = [0.30, 0.12, 20.0]; },\n"
          "            { class = \"bolt\"; size = 8; length = 0.04; pose = [0.47, 0.16, -30.0]; } );\n");
    control_t *c = planner();
    int64_t ticks_in_lock = 0;   /* in PLACE or PLACE_LOCK */
    int killed = 0;
    for (int k = 0; k < 60000 && !killed; k++) {
        if (!step(c))
            continue;
        const duet_arm_plan_t *L = &g_ls.out.status.arms[0];
        int held = world_grasped_object(g_sim.world, 0);
        ticks_in_lock = L->state == DUET_ARM_PLAN_T_STATE_PLACE_LOCK || L->state == DUET_ARM_PLAN_T_STATE_PLACE
                            ? ticks_in_lock + 1 : 0;
        if (when != KILL_AFTER_GRASP && held >= 0 && ticks_in_lock > 0) {
            /* Half way: the part high in the air, 0.08-0.20 m short of the bin centre
             * (the drop fell 17.5 cm and landed 0.102 m from the drop pose). */
            world_object_t o;
            world_object(g_sim.world, held, &o);
            v3_t b = g_sim.cell.world.bin_center[0];
            double d = hypot(o.pose.t.x - b.x, o.pose.t.y - b.y);
            killed = o.pose.t.z > 0.10 && d > 0.08 && d < 0.20;
        }
        if (when == KILL_AFTER_GRASP && held >= 0 && L->state == DUET_ARM_PLAN_T_STATE_GRIP)
            killed = 1;
    }
    assert_true(killed);
    const int part = world_grasped_object(g_sim.world, 0);
    const int right_part = world_grasped_object(g_sim.world, 1);   /* it may carry too */
    assert_true(part >= 0);
    v3_t tool_at_kill;
    {
        world_object_t o;
        world_object(g_sim.world, part, &o);
        tool_at_kill = o.pose.t;
    }
    control_destroy(c);
    for (int k = 0; k < 300; k++)
        step(NULL);   /* the gap: deadman stop, no gripper command */
    assert_int_equal(world_grasped_object(g_sim.world, 0), part);
    double reading = world_gripper_position(g_sim.world, 0);
    assert_true(reading > g_cfg.control.gripper_open_tol && reading < g_cfg.control.gripper_empty);

    if (when == KILL_IN_TRANSPORT_DISABLED) {
        /* The real cell starts disabled (operator.start_enabled = false), after a
         * restart too: 5 s with nobody enabling it. No gripper command goes out (the
         * gripper goes on closed as the killed planner left it), the arm does not
         * move, the part stays. */
        c = planner_enabled(0);
        int grip_cmds = 0;
        for (int k = 0; k < 5000; k++) {
            if (!step(c))
                continue;
            grip_cmds += g_ls.out.send_gripper[0];
            for (int j = 0; j < 3; j++)
                assert_true(g_ls.out.twist[0].linear[j] == 0.0 && g_ls.out.twist[0].angular[j] == 0.0);
        }
        assert_int_equal(grip_cmds, 0);
        assert_int_equal(world_grasped_object(g_sim.world, 0), part);
        duet_operator_cmd_t m;
        memset(&m, 0, sizeof m);
        m.seq = 1;
        m.sender = (char *)"test@host:1";
        m.command = DUET_OPERATOR_CMD_T_ENABLE;
        assert_int_equal(control_feed_operator(c, &m, 0.0), OP_TAKEN);
    } else {
        c = planner();
    }
    int ungrip = 0, saw_place = 0, first_grip_cmds = 0, picked_before_drop = 0;
    double lowest_xy_move_z = 1.0;
    for (int k = 0; k < 120000 && !simloop_all_sorted(&g_sim); k++) {
        if (!step(c))
            continue;
        const duet_arm_plan_t *L = &g_ls.out.status.arms[0];
        if (L->state == DUET_ARM_PLAN_T_STATE_UNGRIP)
            ungrip = 1;
        if (ungrip)
            continue;
        /* Until the drop: the gripper is only ever commanded closed, the part stays in
         * it, the arm works on nothing else, and it is in PLACE with the part. */
        if (g_ls.out.send_gripper[0]) {
            assert_true(g_ls.out.gripper[0].position == 1.0);
            first_grip_cmds++;
        }
        assert_int_equal(world_grasped_object(g_sim.world, 0), part);
        if (L->state == DUET_ARM_PLAN_T_STATE_PICK || L->state == DUET_ARM_PLAN_T_STATE_PICK_LOCK ||
            L->state == DUET_ARM_PLAN_T_STATE_GRIP)
            picked_before_drop = 1;
        if (L->state == DUET_ARM_PLAN_T_STATE_PLACE || L->state == DUET_ARM_PLAN_T_STATE_PLACE_LOCK)
            saw_place = 1;
        /* Lifted before it travels: 2 cm sideways from the kill point only above 0.10 m. */
        world_object_t o;
        world_object(g_sim.world, part, &o);
        if (hypot(o.pose.t.x - tool_at_kill.x, o.pose.t.y - tool_at_kill.y) > 0.02 && o.pose.t.z < lowest_xy_move_z)
            lowest_xy_move_z = o.pose.t.z;
    }
    fprintf(stderr, "kill at part (%.3f %.3f %.3f), drop pose %.3f m away; c2 placed %lld adopted %lld/%lld failures %lld aborts %lld\n",
            tool_at_kill.x, tool_at_kill.y, tool_at_kill.z,
            hypot(tool_at_kill.x - g_sim.cell.world.bin_center[0].x, tool_at_kill.y - g_sim.cell.world.bin_center[0].y),
            (long long)control_stats(c)->placed, (long long)control_stats(c)->adopted[0],
            (long long)control_stats(c)->adopted[1], (long long)control_stats(c)->grasp_failures,
            (long long)control_stats(c)->aborts);
    assert_true(first_grip_cmds >= 1);   /* the close went out (and was refreshed) */
    assert_true(saw_place && ungrip);
    assert_false(picked_before_drop);
    assert_true(lowest_xy_move_z > 0.10);
    assert_true(simloop_all_sorted(&g_sim));
    const control_stats_t *st = control_stats(c);
    assert_true(st->adopted[0] == 1);
    assert_true(st->adopted[1] == (right_part >= 0 ? 1 : 0));
    for (int i = 0; i < world_object_count(g_sim.world); i++) {
        world_object_t o;
        world_object(g_sim.world, i, &o);
        assert_int_equal(o.state, WORLD_IN_BIN);
        assert_int_equal(o.times_grasped, 1);   /* picked once: never dropped and re-picked */
    }
    assert_int_equal(simloop_contacts(&g_sim), 0);
    fprintf(stderr, "restart %s: part carried to its bin, all sorted at sim %.1f s, placed %lld (right arm held %s),"
            " lowest z moving sideways %.3f m\n",
            when == KILL_AFTER_GRASP ? "after the grasp" : when == KILL_IN_TRANSPORT ? "mid-transport"
                                                                             : "mid-transport, disabled at start",
            simloop_time(&g_sim),
            (long long)st->placed, right_part >= 0 ? "one too" : "none", lowest_xy_move_z);
    control_destroy(c);
    simloop_free(&g_sim);
}

static void test_restart_mid_transport(void **st)
{
    (void)st;
    restart_while_holding(KILL_IN_TRANSPORT);
}

static void test_restart_disabled_at_start(void **st)
{
    (void)st;
    restart_while_holding(KILL_IN_TRANSPORT_DISABLED);
}

static void test_restart_after_grasp(void **st)
{
    (void)st;
    restart_while_holding(KILL_AFTER_GRASP);
}

/* The left gripper is closed on nothing when the planner starts (at gripper_empty or
 * more: it holds nothing): no command until the fingers have been still for
 * gripper_settle, then it opens, and the cell sorts the part. */
static void test_restart_empty_closed(void **st)
{
    (void)st;
    start("name = \"restart-empty\";\n"
          "objects = ( { class = \"nut\"; size = 8; pose = [0.30, 0.10, 0.0]; } );\n");
    arm_fw_gripper(&g_sim.fw[0], 1.0, 1.0);
    for (int k = 0; k < 1500; k++)
        step(NULL);
    assert_true(world_gripper_position(g_sim.world, 0) >= g_cfg.control.gripper_empty);
    control_t *c = planner();
    int sent = 0, opened_at = -1, k;
    for (k = 0; k < 60000 && !simloop_all_sorted(&g_sim); k++) {
        if (!step(c) || !g_ls.out.send_gripper[0])
            continue;
        if (sent++ == 0) {
            assert_true(g_ls.out.gripper[0].position == 0.0);   /* first command: open */
            opened_at = (int)control_stats(c)->ticks;
        }
    }
    assert_true(opened_at > 0);
    /* Opened once the fingers were seen still (gripper_settle at least), not at once. */
    assert_true(opened_at * 0.01 + 1e-9 >= g_cfg.control.gripper_settle);
    assert_true(simloop_all_sorted(&g_sim));
    assert_true(control_stats(c)->adopted[0] == 0);
    control_destroy(c);
    simloop_free(&g_sim);
}

/* Killed in the descent to a part, the fingers open at the pre-grasp width just above
 * it (the integration test's kill that re-picked a part: the restarted planner closed
 * the gripper there, the fingers caught the part's top, it slipped out, and it was
 * picked again). The new planner sends no gripper command until the arm has risen to
 * the carrying height, closes on nothing there, opens, and picks the part: grasped once,
 * in its bin. Oracles: the simulator's grasp count and the tool height at each gripper
 * command. */
static void test_restart_in_descent(void **st)
{
    (void)st;
    start("name = \"restart-descent\";\n"
          "objects = ( { class = \"nut\"; size = 10; pose = [0.30, 0.12, 20.0]; } );\n");
    control_t *c = planner();
    int killed = 0;
    for (int k = 0; k < 60000 && !killed; k++) {
        if (!step(c))
            continue;
        const duet_arm_plan_t *L = &g_ls.out.status.arms[0];
        world_object_t o;
        world_object(g_sim.world, 0, &o);
        killed = L->state == DUET_ARM_PLAN_T_STATE_GRIP && L->gripper_cmd > g_cfg.control.gripper_open_tol &&
                 L->gripper_cmd < 0.99 && L->tool_xyz[2] < o.pose.t.z + 0.03;
    }
    assert_true(killed);
    control_destroy(c);
    for (int k = 0; k < 300; k++)
        step(NULL);   /* the gap: deadman stop, no gripper command */
    assert_int_equal(world_grasped_object(g_sim.world, 0), -1);
    const double reading = world_gripper_position(g_sim.world, 0);
    assert_true(reading > g_cfg.control.gripper_open_tol && reading < g_cfg.control.gripper_empty);
    const double carry = g_cfg.arm[0].home.z - 0.02;   /* fsm.c lift_tol (0.01) + 1 cm */
    c = planner();
    int cmds = 0;
    double lowest_cmd_z = 1.0;
    for (int k = 0; k < 120000 && !simloop_all_sorted(&g_sim); k++) {
        if (!step(c) || !g_ls.out.send_gripper[0])
            continue;
        const duet_arm_plan_t *L = &g_ls.out.status.arms[0];
        if (cmds++ == 0) {
            fprintf(stderr, "descent kill: gripper %.3f; first command %.2f at z %.3f m\n", reading,
                    g_ls.out.gripper[0].position, L->tool_xyz[2]);
            assert_true(L->tool_xyz[2] >= carry);   /* in the air, not over the part */
        }
        if (L->state == DUET_ARM_PLAN_T_STATE_IDLE && L->tool_xyz[2] < lowest_cmd_z)
            lowest_cmd_z = L->tool_xyz[2];
    }
    assert_true(cmds >= 1);
    assert_true(lowest_cmd_z >= carry);      /* no command low while adopting (IDLE) */
    assert_true(simloop_all_sorted(&g_sim));
    world_object_t o;
    world_object(g_sim.world, 0, &o);
    assert_int_equal(o.state, WORLD_IN_BIN);
    assert_int_equal(o.times_grasped, 1);
    assert_true(control_stats(c)->adopted[0] == 0);
    assert_int_equal(simloop_contacts(&g_sim), 0);
    control_destroy(c);
    simloop_free(&g_sim);
}

/* A part that fell 0.10 m from the left drop pose (toward the table, outside the bin's
 * walls; the old 0.12 m radius counted it as binned) is re-detected and picked once, into
 * its bin; a part inside the bin is never touched. */
static void test_dropped_part_picked_once(void **st)
{
    (void)st;
    char text[512];
    v3_t drop;
    {
        char err[256];
        duet_config_t cfg;
        assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
        drop = tf_apply(config_world_from_base(&cfg, 0), cfg.arm[0].drop);
    }
    snprintf(text, sizeof text,
             "name = \"dropped\";\n"
             "objects = ( { class = \"nut\"; size = 8; pose = [%.3f, %.3f, 0.0]; },\n"
             "            { class = \"nut\"; size = 8; pose = [%.3f, %.3f, 15.0]; } );\n",
             drop.x, drop.y + 0.10, drop.x + 0.03, drop.y - 0.02);
    start(text);
    world_object_t o;
    world_object(g_sim.world, 0, &o);
    assert_int_equal(o.state, WORLD_ON_TABLE);
    world_object(g_sim.world, 1, &o);
    assert_int_equal(o.state, WORLD_IN_BIN);
    control_t *c = planner();
    for (int k = 0; k < 60000 && !simloop_all_sorted(&g_sim); k++)
        step(c);
    fprintf(stderr, "dropped part: sorted at sim %.1f s\n", simloop_time(&g_sim));
    assert_true(simloop_all_sorted(&g_sim));
    world_object(g_sim.world, 0, &o);
    assert_int_equal(o.times_grasped, 1);
    world_object(g_sim.world, 1, &o);
    assert_int_equal(o.times_grasped, 0);
    /* And nothing left to do: the planner goes idle, it is not looking for more. */
    for (int k = 0; k < 3000; k++)
        step(c);
    world_object(g_sim.world, 0, &o);
    assert_int_equal(o.times_grasped, 1);
    world_object(g_sim.world, 1, &o);
    assert_int_equal(o.times_grasped, 0);
    assert_true(control_stats(c)->placed == 1);
    control_destroy(c);
    simloop_free(&g_sim);
}

/* The planner judges a gripper only by a healthy state (connected, fresh, not
 * faulted): while the driver reports the link down its reading (0 here, open) says
 * nothing, so no gripper command goes out at all; the first healthy state shows the
 * part (0.8) and the first command is closed. */
static void test_adopt_waits_for_a_healthy_state(void **st)
{
    (void)st;
    static const double q_home[6] = { -0.0181, 0.2347, 2.1408, -1.5708, -1.2355, 1.5522 };
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &g_cfg, err, sizeof err), 0);
    control_t *c = planner();
    int64_t t = 1000000;
    int sent = 0;
    for (int k = 0; k < 200; k++) {
        t += 10000;
        int healthy = k >= 100;
        for (int a = 0; a < 2; a++) {
            duet_arm_state_t m;
            memset(&m, 0, sizeof m);
            m.utime = m.feedback_utime = t;
            m.seq = k;
            m.arm = (int8_t)a;
            m.link = healthy ? DUET_ARM_STATE_T_LINK_CONNECTED : DUET_ARM_STATE_T_LINK_DISCONNECTED;
            m.fresh = healthy;
            memcpy(m.q, q_home, sizeof m.q);
            m.gripper = healthy ? 0.8 : 0.0;
            m.fault_text = (char *)"";
            assert_int_equal(control_feed_arm_state(c, a, &m, t), CONTROL_OK);
        }
        control_step(c, t, t, &g_ls.out);
        for (int a = 0; a < 2; a++) {
            if (!healthy)
                assert_false(g_ls.out.send_gripper[a]);
            else if (g_ls.out.send_gripper[a]) {
                assert_true(g_ls.out.gripper[a].position == 1.0);
                sent++;
            }
        }
    }
    assert_true(sent >= 2);   /* both arms, once their fingers were seen still */
    control_destroy(c);
}

/* Not a restart but the first start: two idle arms standing at home (iAPF, control.rest
 * = "hold") start at rest (iapf.h) and stay still until the field asks more than
 * rest_release. Under rest = "paper" the field's repulsion between them pushes them
 * apart from the first tick (to 0.03 m/s in 70 ms), and a pick that came then turned
 * the arm straight back: bench-cell counted that as an oscillation in nearly every
 * scene (issue 13). Oracle: the commands, and the firmware's tool positions. */
static void test_idle_arms_start_at_rest(void **st)
{
    (void)st;
    for (int rest = 0; rest < 2; rest++) {
        start("name = \"empty\";\nobjects = ();\n");
        g_cfg.control.rest = rest ? CONFIG_REST_HOLD : CONFIG_REST_PAPER;
        control_t *c = planner();
        v3_t p0[2], eul;
        for (int a = 0; a < 2; a++)
            arm_fw_pose(&g_sim.fw[a], &p0[a], &eul);
        double top = 0.0, moved = 0.0;
        for (int k = 0, ticks = 0; ticks < 100; k++) {
            if (!step(c))
                continue;
            ticks++;
            for (int a = 0; a < 2; a++) {
                const double *l = g_ls.out.twist[a].linear;
                top = fmax(top, sqrt(l[0] * l[0] + l[1] * l[1] + l[2] * l[2]));
            }
        }
        for (int a = 0; a < 2; a++) {
            v3_t p;
            arm_fw_pose(&g_sim.fw[a], &p, &eul);
            moved = fmax(moved, v3_dist(p, p0[a]));
        }
        if (rest) {
            assert_true(top == 0.0);
            assert_true(moved < 1e-3);
        } else {
            assert_true(top > 0.02);
            assert_true(moved > 5e-3);
        }
        control_destroy(c);
        simloop_free(&g_sim);
    }
}

#define TESTS(X)                            \
    X(test_restart_mid_transport)           \
    X(test_restart_after_grasp)             \
    X(test_restart_disabled_at_start)       \
    X(test_restart_empty_closed)            \
    X(test_adopt_waits_for_a_healthy_state) \
    X(test_restart_in_descent)               \
    X(test_dropped_part_picked_once)         \
    X(test_idle_arms_start_at_rest)
DUET_TEST_MAIN(TESTS)
