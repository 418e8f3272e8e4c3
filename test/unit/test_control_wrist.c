/* control: the wrist's turn while an arm carries a part (control.wrist_turn, control.c
 * next_target) in lockstep with the simulated cell (control_t + simloop, the loop
 * bench-cell runs), on config/scenarios/mixed6.conf (three nuts, three bolts), against
 * the same run under "task" (the paper's: the wrist turns for a grasp only once the part
 * is claimed):
 *   - "next" turns the wrist while the arm carries (PLACE above the lift, PLACE_LOCK,
 *     UNGRIP) twice as often as "task", which turns it there only away from a joint-6
 *     limit it would reach at the drop (grasp_wrist_yaw: 417 of 1862 carrying ticks since
 *     a bolt neighbour stands for its axis in the grasp yaw's choice, grasp.h; 75 before);
 *   - "next" does not turn it while a part is being lifted off the table (a turning part
 *     would sweep its neighbours there; duet-control holds the yaw while lifting: without
 *     that, the joint-6 limit hold turned it at 0.49 rad/s). "task" still turns it there
 *     (0.31 rad/s here, its cause not looked into);
 *   - with "next" the tool waits less at the approach points for the wrist (PICK_LOCK
 *     within reach_tol, the yaw beyond yaw_tol), and the cell sorts at least as many
 *     parts in the same time. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "common/config.h"
#include "control/control.h"
#include "plan/fsm.h"
#include "sim/simloop.h"
#include "harness/lockstep/lockstep.h"
#include "harness/test_main.h"

static duet_config_t g_cfg;
static simloop_t g_sim;
static lockstep_t g_ls;

/* rad/s about z: above this the wrist is turning (the PD's hold of a settled yaw asks
 * a few hundredths). */
#define TURNING 0.1
#define RUN_S 30.0

typedef struct {
    long carry_ticks, carry_turning;  /* carrying above the lift; of them, turning */
    long lift_ticks;
    double lift_w_max;                /* rad/s, the largest turn while lifting */
    long yaw_wait;                    /* ticks at an approach point waiting for the wrist */
    int sorted;
} wrist_seen_t;

static void run(int wrist_turn, wrist_seen_t *seen)
{
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &g_cfg, err, sizeof err), 0);
    g_cfg.control.wrist_turn = wrist_turn;
    assert_int_equal(lockstep_start(&g_ls, &g_sim, &g_cfg, "config/scenarios/mixed6.conf", err, sizeof err), 0);
    control_t *c = control_create(&g_cfg, err, sizeof err);
    assert_non_null(c);
    memset(seen, 0, sizeof *seen);
    while (simloop_time(&g_sim) < RUN_S && !simloop_all_sorted(&g_sim)) {
        int ticked = lockstep_tick(&g_ls, c);
        simloop_step(&g_sim);
        if (!ticked)
            continue;
        for (int a = 0; a < 2; a++) {
            const duet_arm_plan_t *P = &g_ls.out.status.arms[a];
            int lifting = P->state == DUET_ARM_PLAN_T_STATE_PLACE && control_grip_phase(c, a) == FSM_GRIP_LIFT;
            int carrying = !lifting && (P->state == DUET_ARM_PLAN_T_STATE_PLACE ||
                                        P->state == DUET_ARM_PLAN_T_STATE_PLACE_LOCK ||
                                        P->state == DUET_ARM_PLAN_T_STATE_UNGRIP);
            double w = fabs(P->w_cmd[2]);
            seen->carry_ticks += carrying;
            seen->carry_turning += carrying && w > TURNING;
            seen->lift_ticks += lifting;
            if (lifting && w > seen->lift_w_max)
                seen->lift_w_max = w;
            seen->yaw_wait += P->state == DUET_ARM_PLAN_T_STATE_PICK_LOCK && P->pos_err < g_cfg.control.reach_tol &&
                              fabs(P->yaw_err) >= g_cfg.control.yaw_tol;
        }
    }
    int remaining;
    world_sort_counts(g_sim.world, &seen->sorted, &remaining);
    control_destroy(c);
    simloop_free(&g_sim);
}

static void test_wrist_turns_while_carrying(void **state)
{
    (void)state;
    wrist_seen_t next, task;
    run(CONFIG_WRIST_NEXT, &next);
    run(CONFIG_WRIST_TASK, &task);
    print_message("next: carrying %ld ticks, turning %ld; lifting %ld, max %.3f rad/s; yaw wait %ld; sorted %d\n",
                  next.carry_ticks, next.carry_turning, next.lift_ticks, next.lift_w_max, next.yaw_wait, next.sorted);
    print_message("task: carrying %ld ticks, turning %ld; lifting %ld, max %.3f rad/s; yaw wait %ld; sorted %d\n",
                  task.carry_ticks, task.carry_turning, task.lift_ticks, task.lift_w_max, task.yaw_wait, task.sorted);
    assert_true(next.carry_ticks > 100 && next.lift_ticks > 100);
    assert_true(next.carry_turning > 50);
    assert_true(next.carry_turning > 2 * task.carry_turning);
    assert_true(next.lift_w_max < TURNING);
    assert_true(next.yaw_wait < task.yaw_wait);
    assert_true(next.sorted >= task.sorted && next.sorted >= 5);
}

#define TESTS(X) \
    X(test_wrist_turns_while_carrying)
DUET_TEST_MAIN(TESTS)
