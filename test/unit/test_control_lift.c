/* control: the free lift (src/plan/fsm.h, control.lift) in lockstep with the simulated
 * cell (control_t + simloop, the loop bench-cell runs), on the near-goal conflict of
 * config/scenarios/conflict2.conf (a nut and a bolt 3 cm apart mid-table):
 *   - free (the default under iAPF): the left arm lifts its nut in PLACE without the
 *     lock while the right holds it and comes for the bolt; the right, which otherwise
 *     ignores the other arm (repulsion charge 0), is pushed away from the lifter
 *     (f_rep non-zero) only while the left lifts, and then only near it: always with
 *     the links' d_min under d_slow at v_max, never beyond it (control.c's
 *     holder_yield; d_slow from config/common.conf's safety section);
 *   - locked: the left lifts in GRIP holding the lock, and the right has not started
 *     its pick when the lift ends.
 * The lifted part is the simulator's (world_grasped_object), not the planner's word. */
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
#include "plan/fsm.h"
#include "sim/simloop.h"
#include "harness/lockstep/lockstep.h"
#include "harness/test_main.h"

static duet_config_t g_cfg;
static simloop_t g_sim;
static lockstep_t g_ls;

typedef struct {
    long lift_ticks;            /* the left lifting its part in PLACE (fsm_lifting) */
    long lift_in_grip;          /* the left lifting in GRIP (GRIP_LIFT) */
    long rep_while_lifting;     /* right holds the lock, left lifts: right's |f_rep| > 0 */
    long held_alone;            /* right holds the lock, left does not lift */
    long rep_while_not;         /* ... and right's |f_rep| > 0 then */
    long right_started_in_lift; /* the right in PICK_LOCK while the left lifts in GRIP */
    long lift_near, rep_near;   /* holding while the left lifts, d_min < d_slow(v_max); pushed */
    long lift_far, rep_far;     /* ... d_min >= d_slow(v_max); pushed */
} lift_seen_t;

static double norm3(const double v[3]) { return sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]); }

/* Runs conflict2 for 7 s of sim time (the left grasps at about 3.8 s) with control.lift. */
static void run(int lift, lift_seen_t *seen)
{
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &g_cfg, err, sizeof err), 0);
    assert_int_equal(g_cfg.control.mode, CONFIG_MODE_IAPF);
    g_cfg.control.lift = lift;
    assert_int_equal(lockstep_start(&g_ls, &g_sim, &g_cfg, "config/scenarios/conflict2.conf", err, sizeof err), 0);
    control_t *c = control_create(&g_cfg, err, sizeof err);
    assert_non_null(c);
    memset(seen, 0, sizeof *seen);
    /* d_slow: C + v (T_r + T_s) + S_s + Z at one arm's top speed, + the slow margin */
    const double far = g_cfg.safety.link_clearance +
                       g_cfg.limits.linear * (g_cfg.safety.reaction_time + g_cfg.safety.stopping_time) +
                       g_cfg.safety.stopping_distance + g_cfg.safety.position_uncertainty + g_cfg.safety.slow_margin;
    while (simloop_time(&g_sim) < 7.0) {
        int ticked = lockstep_tick(&g_ls, c);
        simloop_step(&g_sim);
        if (!ticked)
            continue;
        const duet_arm_plan_t *L = &g_ls.out.status.arms[0], *R = &g_ls.out.status.arms[1];
        int lifting = L->state == DUET_ARM_PLAN_T_STATE_PLACE && control_grip_phase(c, 0) == FSM_GRIP_LIFT;
        int in_grip = L->state == DUET_ARM_PLAN_T_STATE_GRIP && control_grip_phase(c, 0) == FSM_GRIP_LIFT;
        if (lifting) {
            assert_false(L->lock);
            assert_true(world_grasped_object(g_sim.world, 0) >= 0);   /* it carries the nut */
        }
        seen->lift_ticks += lifting;
        seen->lift_in_grip += in_grip;
        seen->right_started_in_lift += in_grip && R->state == DUET_ARM_PLAN_T_STATE_PICK_LOCK;
        if (R->lock) {
            seen->rep_while_lifting += lifting && norm3(R->f_rep) > 0.0;
            seen->held_alone += !lifting;
            seen->rep_while_not += !lifting && norm3(R->f_rep) > 0.0;
            double d = g_ls.out.status.d_min;
            seen->lift_near += lifting && d < far;
            seen->rep_near += lifting && d < far && norm3(R->f_rep) > 0.0;
            seen->lift_far += lifting && d >= far;
            seen->rep_far += lifting && d >= far && norm3(R->f_rep) > 0.0;
        }
    }
    control_destroy(c);
    simloop_free(&g_sim);
}

static void test_free_lift_holder_yields(void **state)
{
    (void)state;
    lift_seen_t s;
    run(CONFIG_LIFT_AUTO, &s);
    print_message("free lift: %ld ticks lifting, right pushed in %ld (near %ld of %ld, far %ld of %ld); "
                  "right holding alone %ld, pushed %ld\n", s.lift_ticks, s.rep_while_lifting, s.rep_near,
                  s.lift_near, s.rep_far, s.lift_far, s.held_alone, s.rep_while_not);
    assert_true(s.lift_ticks > 30 && s.lift_in_grip == 0);
    assert_true(s.rep_while_lifting > 30);          /* the holder yields to the lifter */
    assert_true(s.lift_near > 10 && s.rep_near == s.lift_near);   /* near it: always */
    assert_true(s.lift_far > 10 && s.rep_far == 0);               /* across the cell: never */
    assert_true(s.held_alone > 30 && s.rep_while_not == 0);
}

static void test_locked_lift_serialises(void **state)
{
    (void)state;
    lift_seen_t s;
    run(CONFIG_LIFT_LOCKED, &s);
    assert_true(s.lift_in_grip > 30 && s.lift_ticks == 0);
    assert_int_equal(s.right_started_in_lift, 0);
}

#define TESTS(X)                         \
    X(test_free_lift_holder_yields)      \
    X(test_locked_lift_serialises)
DUET_TEST_MAIN(TESTS)
