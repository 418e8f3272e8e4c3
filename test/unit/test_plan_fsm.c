/* fsm: the upgrade_lock table against an independent oracle, symmetry, the scenarios
 * of docs/paper.md section 6 (both arms heading for the shared region, both reaching
 * PLACE together, an object vanishing mid-pick, gripper sequencing, a failed grasp),
 * the transition point, and a randomized 10^5-tick run: never two lock holders, never
 * a state with no way forward, and every arm keeps making progress. These run the
 * paper's lock (control.fsm = "paper"). The scoped lock: its hull distance against a
 * second implementation (separating directions), and a randomized run in a wide cell
 * where both arms may work at once: never two lock holders, nobody asks while nobody
 * holds the lock, two arms working without the lock only with sweeps scope_clear apart. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "plan/fsm.h"
#include "common/config.h"

#define PLAN_FIXTURE_SEED 0xD1B54A32D192ED03ull /* this test's own sequence */
#include "plan_fixture.h"
#include "harness/test_main.h"


/* Oracle written from docs/paper.md section 6, independently of fsm.c. */
static int oracle(int s0, int s1, double d0, double d1)
{
    int crit0 = s0 == 2 || s0 == 3 || s0 == 5 || s0 == 6;
    int crit1 = s1 == 2 || s1 == 3 || s1 == 5 || s1 == 6;
    int want0 = s0 == 1 || s0 == 4, want1 = s1 == 1 || s1 == 4;
    if (crit0 || crit1)
        return -1;
    if (want0 && want1)
        return d1 < d0 ? 1 : 0;
    return want0 ? 0 : (want1 ? 1 : -1);
}

static void test_upgrade_table(void **st)
{
    (void)st;
    const double dists[3][2] = { { 0.1, 0.2 }, { 0.2, 0.1 }, { 0.15, 0.15 } };
    for (int a = 0; a < FSM_NSTATES; a++)
        for (int b = 0; b < FSM_NSTATES; b++)
            for (int k = 0; k < 3; k++) {
                fsm_state_t s[2] = { (fsm_state_t)a, (fsm_state_t)b };
                int got = fsm_upgrade_lock(s, dists[k]);
                assert_int_equal(got, oracle(a, b, dists[k][0], dists[k][1]));
                /* Symmetry: swapping the arms mirrors the answer (except exact ties,
                 * which go to the left arm either way). */
                fsm_state_t sw[2] = { (fsm_state_t)b, (fsm_state_t)a };
                double dw[2] = { dists[k][1], dists[k][0] };
                int got_sw = fsm_upgrade_lock(sw, dw);
                if (k < 2)
                    assert_int_equal(got_sw, got < 0 ? -1 : 1 - got);
            }
    /* The published both-in-PLACE asymmetry is gone: PLACE/PLACE picks the nearer. */
    fsm_state_t pp[2] = { FSM_PLACE, FSM_PLACE };
    double d_r[2] = { 0.3, 0.1 }, d_l[2] = { 0.1, 0.3 };
    assert_int_equal(fsm_upgrade_lock(pp, d_r), 1);
    assert_int_equal(fsm_upgrade_lock(pp, d_l), 0);
    double dn[2] = { NAN, 0.3 };
    assert_int_equal(fsm_upgrade_lock(pp, dn), 1);   /* NaN distance loses */
    assert_true(fsm_is_critical(FSM_GRIP) && !fsm_is_critical(FSM_PLACE));
    assert_string_equal(fsm_state_name(FSM_PLACE_LOCK), "PLACE_LOCK");
}

static fsm_params_t P;

static void inputs(fsm_arm_in_t in[2])
{
    memset(in, 0, 2 * sizeof in[0]);
    in[0].home = v3(0.165, -0.07, 0.20);
    in[0].drop = v3(0.218, -0.15, 0.20);
    in[0].base = v3(0, 0, 0);
    in[1].home = v3(0.596, -0.07, 0.20);
    in[1].drop = v3(0.543, -0.15, 0.20);
    in[1].base = v3(0.761, 0, 0);
    for (int i = 0; i < 2; i++) {
        in[i].tool = in[i].home;
        in[i].object_id = -1;
    }
}

/* s: the control period of these tests (100 Hz, the configured rate). */
#define DT 0.01

static void setup_params(void)
{
    fsm_from_config(sim_cfg(), &P);
    P.scoped = 0;              /* the paper's lock (test_scoped_* for the other) */
    P.gripper_settle = 0.03;   /* 3 ticks */
    P.gripper_max = 0.10;      /* 10 ticks */
    P.dwell = 0.02;            /* 2 ticks */
}

/* The common start of a scenario: default parameters, both arms IDLE at home. */
static void begin(fsm_arm_t a[2], fsm_arm_in_t in[2])
{
    setup_params();
    fsm_init(a);
    inputs(in);
}

/* Offer arm input `in` the object `id` at `target`. */
static void claim(fsm_arm_in_t *in, int id, v3_t target)
{
    in->target_valid = 1;
    in->object_id = id;
    in->target = target;
}

/* Randomized runs: an arm without a target gets a new one (x in [xlo, xhi], |y| <= ymax,
 * yaw random) with probability 0.05 a tick; a target vanishes with probability p_vanish. */
static void random_targets(fsm_arm_in_t in[2], int *next_id, double xlo, double xhi, double ymax,
                           double p_vanish)
{
    for (int i = 0; i < 2; i++) {
        if (!in[i].target_valid && urand(0, 1) < 0.05) {
            in[i].target_valid = 1;
            in[i].object_id = (*next_id)++;
            in[i].target = v3(urand(xlo, xhi), urand(-ymax, ymax), 0.01);
            in[i].target_yaw = urand(-3, 3);
        } else if (in[i].target_valid && urand(0, 1) < p_vanish) {
            in[i].target_valid = 0;
        }
    }
}

/* The arm's task ended this tick (placed, failed grasp or aborted). */
static int task_over(const fsm_arm_t *a)
{
    return a->event == FSM_EV_PLACED || a->event == FSM_EV_GRASP_FAILED || a->event == FSM_EV_ABORTED;
}

/* Randomized runs: the gripper lags its command by a random fraction a tick and, closing,
 * stops on a part at 0.6 nine times in ten. */
static void lag_gripper(const fsm_arm_t *a, fsm_arm_in_t *in)
{
    double g = a->gripper_cmd;
    if (a->state == FSM_GRIP && a->phase == FSM_GRIP_CLOSE && urand(0, 1) < 0.9 && g > 0.6)
        g = 0.6;
    in->gripper += (g - in->gripper) * urand(0.1, 0.5);
}

/* Both arms get targets near the middle of the table in the same tick. */
static void test_shared_region(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    claim(&in[0], 10, v3(0.36, 0.00, 0.01));   /* left's tool is nearer its target */
    claim(&in[1], 11, v3(0.42, 0.02, 0.01));
    in[1].tool = v3(0.65, 0.1, 0.2);
    fsm_step(&P, a, in, DT);                    /* IDLE -> PICK, then the lock */
    assert_int_equal(a[0].event, FSM_EV_STARTED);
    assert_int_equal(a[0].state, FSM_PICK_LOCK);
    assert_int_equal(a[1].state, FSM_PICK);
    assert_true(a[1].waiting && !a[0].waiting);
    /* The waiting arm's goal keeps the clearance from the other's goal. */
    double h = hypot(a[1].goal.x - a[0].task_goal.x, a[1].goal.y - a[0].task_goal.y);
    assert_true(h >= P.transition_clearance - 1e-9 || v3_dist(a[1].goal, in[1].home) < 1e-12);
    assert_true(a[0].zcon.kind == IAPF_Z_FLOOR);
    assert_true(fabs(a[0].goal.z - (0.01 + P.approach_height)) < 1e-12);
    /* Next tick nothing changes hands. */
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].state, FSM_PICK_LOCK);
    assert_int_equal(a[1].state, FSM_PICK);
}

/* Run arm 0 through a full pick with an ideal tool and gripper; arm 1 waits. */
static void test_pick_sequence_and_gripper(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    claim(&in[0], 5, v3(0.30, -0.10, 0.01));
    in[0].target_yaw = 0.4;
    in[0].tool_yaw = 0.4;
    int seen[FSM_NSTATES] = { 0 }, grasped = 0, placed = 0;
    for (int k = 0; k < 400 && !placed; k++) {
        fsm_step(&P, a, in, DT);
        seen[a[0].state] = 1;
        /* Ideal arm: the tool is where the goal was; the gripper follows in 2 ticks,
         * and stops at 0.6 on the part. */
        in[0].tool = a[0].goal;
        double g = a[0].gripper_cmd;
        if (a[0].state == FSM_GRIP && a[0].phase == FSM_GRIP_CLOSE && g > 0.6)
            g = 0.6;
        in[0].gripper += (g - in[0].gripper) * 0.5;
        if (a[0].state == FSM_GRIP && a[0].phase == FSM_GRIP_DESCEND)
            assert_true(a[0].gripper_cmd == 0.0);        /* open while descending */
        if (a[0].event == FSM_EV_GRASPED)
            grasped = 1;
        if (a[0].event == FSM_EV_PLACED)
            placed = 1;
        if (a[0].state == FSM_PLACE_LOCK || a[0].state == FSM_PLACE)
            assert_true(a[0].gripper_cmd == 1.0);        /* holding */
        assert_false(fsm_is_critical(a[0].state) && fsm_is_critical(a[1].state));
    }
    assert_true(grasped && placed);
    for (int s = FSM_PICK_LOCK; s <= FSM_DONE; s++)
        if (s != FSM_PLACE)   /* PLACE -> PLACE_LOCK happens inside one tick when free */
            assert_true(seen[s]);
}

/* A grasp that closes on nothing: lift, DONE, never PLACE. */
static void test_failed_grasp(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    claim(&in[0], 5, v3(0.30, -0.10, 0.01));
    int failed = 0;
    for (int k = 0; k < 400; k++) {
        fsm_step(&P, a, in, DT);
        in[0].tool = a[0].goal;
        in[0].gripper += (a[0].gripper_cmd - in[0].gripper) * 0.5;   /* closes fully */
        assert_true(a[0].state != FSM_PLACE && a[0].state != FSM_PLACE_LOCK);
        if (a[0].event == FSM_EV_GRASP_FAILED)
            failed = 1;
        if (failed && a[0].state == FSM_IDLE) {
            in[0].target_valid = 0;
            break;
        }
    }
    assert_true(failed);
    assert_int_equal(a[0].state, FSM_IDLE);
}

/* The object vanishes mid-pick: the arm gives up, releases the lock, the other arm
 * (waiting in PICK) gets it. */
static void test_vanish_mid_pick(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    claim(&in[0], 1, v3(0.33, 0.0, 0.01));
    claim(&in[1], 2, v3(0.43, 0.0, 0.01));
    in[1].tool = v3(0.7, 0.2, 0.2);
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].state, FSM_PICK_LOCK);
    assert_int_equal(a[1].state, FSM_PICK);
    in[0].target_valid = 0;                       /* gone (alloc released it) */
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].event, FSM_EV_ABORTED);
    assert_int_equal(a[0].state, FSM_DONE);
    assert_int_equal(a[1].state, FSM_PICK_LOCK);  /* the same tick */
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].state, FSM_IDLE);
    assert_true(v3_dist(a[0].goal, in[0].home) < 1e-12);
    /* A target that changes identity under an arm also aborts the pick. */
    in[0].target_valid = 1;
    in[0].object_id = 7;
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].state, FSM_PICK);       /* waits: the right arm holds the lock */
    in[0].object_id = 8;
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].event, FSM_EV_ABORTED);
}

/* NaN targets: an idle arm does not start on one; an arm picking a target that turns
 * NaN gives up (aborts, lock released) instead of chasing it; goals stay finite. */
static void test_nan_targets(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    claim(&in[0], 3, v3(NAN, 0.0, 0.01));
    for (int k = 0; k < 5; k++) {
        fsm_step(&P, a, in, DT);
        assert_int_equal(a[0].state, FSM_IDLE);
        assert_int_equal(a[0].event, FSM_EV_NONE);
        assert_true(v3_isfinite(a[0].goal) && v3_dist(a[0].goal, in[0].home) < 1e-12);
    }
    in[0].target = v3(0.30, -0.10, 0.01);
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].state, FSM_PICK_LOCK);
    in[0].target.z = NAN;                       /* the same object, now NaN */
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].event, FSM_EV_ABORTED);
    assert_int_equal(a[0].state, FSM_DONE);
    assert_false(fsm_is_critical(a[0].state));
    assert_true(v3_isfinite(a[0].goal) && v3_isfinite(a[0].target));
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].state, FSM_IDLE);
    assert_true(v3_isfinite(a[0].goal));
}

/* Both arms arrive in PLACE in the same tick: exactly one gets PLACE_LOCK, the nearer. */
static void test_both_place_together(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    for (int side = 0; side < 2; side++) {
        fsm_init(a);
        for (int i = 0; i < 2; i++) {
            a[i].state = FSM_GRIP;
            a[i].phase = FSM_GRIP_LIFT;
            a[i].grasped = 1;
            a[i].object_id = i;
            a[i].target = v3(0.35 + 0.05 * i, 0.0, 0.01);
            in[i].tool = v3(a[i].target.x, 0.0, 0.2);   /* both lifted */
        }
        /* Make `side` the nearer to its drop. */
        in[side].tool = v3(in[side].drop.x, in[side].drop.y + 0.05, 0.2);
        fsm_step(&P, a, in, DT);
        assert_true(fsm_is_critical(a[side].state));
        assert_int_equal(a[side].state, FSM_PLACE_LOCK);
        assert_int_equal(a[1 - side].state, FSM_PLACE);
        assert_true(a[1 - side].waiting);
    }
}

static void test_transition_point(void **st)
{
    (void)st;
    setup_params();
    v3_t home = v3(0.165, -0.07, 0.2), base = v3(0, 0, 0);
    /* Other arm far away: go all the way (within reach). */
    v3_t q = fsm_transition_point(&P, home, v3(0.25, -0.05, 0.1), base, v3(0.7, 0.3, 0.1), v3(0.7, 0.3, 0.2));
    assert_true(fabs(q.x - 0.25) < 1e-12 && fabs(q.y + 0.05) < 1e-12 && q.z == 0.2);
    /* Other arm's goal near ours: stop short by the clearance. */
    q = fsm_transition_point(&P, home, v3(0.45, 0.0, 0.1), base, v3(0.47, 0.0, 0.1), v3(0.6, 0, 0.2));
    assert_true(hypot(q.x - 0.47, q.y) >= P.transition_clearance - 1e-12);
    assert_true(hypot(q.x, q.y) <= P.transition_reach + 1e-12);
    /* Nothing fits: home. */
    q = fsm_transition_point(&P, home, v3(0.2, 0.0, 0.1), base, v3(0.17, -0.07, 0.1), v3(0.6, 0, 0.2));
    assert_true(v3_dist(q, home) == 0.0);
}

/* Randomized: two arms, random targets appearing and vanishing, tools moving a random
 * fraction toward their goals, grippers lagging, for 10^5 ticks. */
static void test_randomized(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    P.pick_timeout = 4.0;      /* 400 ticks */
    int next_id = 100;
    int since_change[2] = { 0, 0 }, max_still[2] = { 0, 0 };
    fsm_state_t prev[2] = { FSM_IDLE, FSM_IDLE };
    long placed = 0, aborted = 0, locks = 0;
    for (long k = 0; k < 100000; k++) {
        /* New targets for idle arms; occasional vanishing (before GRIP). */
        random_targets(in, &next_id, 0.2, 0.55, 0.25, 0.002);
        for (int i = 0; i < 2; i++) {
            if (in[i].target_valid && urand(0, 1) < 0.3)
                in[i].target = v3_add(in[i].target, v3(urand(-1e-3, 1e-3), urand(-1e-3, 1e-3), 0));
        }
        fsm_step(&P, a, in, DT);
        /* Invariant 1: at most one lock holder. */
        assert_false(fsm_is_critical(a[0].state) && fsm_is_critical(a[1].state));
        /* Invariant 2: no state with no way forward: if nobody holds the lock, nobody
         * may be left asking for it. */
        if (!fsm_is_critical(a[0].state) && !fsm_is_critical(a[1].state))
            assert_false(a[0].state == FSM_PICK || a[0].state == FSM_PLACE ||
                         a[1].state == FSM_PICK || a[1].state == FSM_PLACE);
        for (int i = 0; i < 2; i++) {
            if (task_over(&a[i])) {
                placed += a[i].event == FSM_EV_PLACED;
                aborted += a[i].event == FSM_EV_ABORTED;
                in[i].target_valid = 0;   /* allocation drops the claim */
            }
            if (a[i].state == FSM_PICK_LOCK && prev[i] != FSM_PICK_LOCK)
                locks++;
            since_change[i] = a[i].state == prev[i] ? since_change[i] + 1 : 0;
            if (since_change[i] > max_still[i])
                max_still[i] = since_change[i];
            prev[i] = a[i].state;
            /* Move: a random fraction of the way to the goal (never quite arriving
             * sometimes); the yaw follows; the gripper lags and stops on a part. */
            double f = urand(0.0, 0.6);
            in[i].tool = v3_add(in[i].tool, v3_scale(v3_sub(a[i].goal, in[i].tool), f));
            in[i].tool_yaw = a[i].goal_yaw;
            lag_gripper(&a[i], &in[i]);
        }
    }
    /* Progress: many objects placed by both arms together, and no arm stuck in a state
     * longer than the bounded timeouts allow. */
    assert_true(placed > 1000);
    assert_true(locks > 1000);
    for (int i = 0; i < 2; i++)
        assert_true(max_still[i] < 2000);
    (void)aborted;
}

/* Ticks (1-based) until arm 0's event is `ev`, at most `max_ticks`; the inputs stay as
 * they are. -1 when it never comes. */
static int ticks_to_event(const fsm_params_t *p, fsm_arm_t a[2], const fsm_arm_in_t in[2], int ev,
                          double dt, int max_ticks)
{
    for (int k = 1; k <= max_ticks; k++) {
        fsm_step(p, a, in, dt);
        if (a[0].event == ev)
            return k;
    }
    return -1;
}

/* Ticks an arm spends in `state` (from its first tick there) until `ev`, at period dt,
 * with the configured parameters; the tool stays put and the gripper never moves. */
static int ticks_until(fsm_state_t state, int phase, int ev, v3_t tool, double dt)
{
    fsm_params_t p;
    fsm_from_config(sim_cfg(), &p);
    p.scoped = 0;
    p.funnel = 0;   /* the paper's descent: a dwell at the approach point */
    fsm_arm_t a[2];
    fsm_init(a);
    fsm_arm_in_t in[2];
    inputs(in);
    a[0].state = state;
    a[0].phase = phase;
    a[0].object_id = 5;
    a[0].grasped = state == FSM_PLACE_LOCK || state == FSM_UNGRIP;
    a[0].target = v3(0.30, -0.10, 0.01);
    claim(&in[0], 5, a[0].target);
    in[0].tool = tool;
    in[0].gripper = 0.5;                      /* half closed: neither open nor empty */
    return ticks_to_event(&p, a, in, ev, dt, 100000);
}

/* Every duration is in seconds: the configured ones mean the same times at 100 Hz, 1 kHz
 * and 300 Hz, to the tick nearest to each (the gripper timeout 2 s, the dwell 0.05 s, the
 * pick timeout 30 s: "longer than", so one tick later). */
static void test_durations_in_seconds(void **st)
{
    (void)st;
    fsm_params_t p;
    fsm_from_config(sim_cfg(), &p);
    const double rates[3] = { 100.0, 1000.0, 300.0 };
    for (int r = 0; r < 3; r++) {
        double dt = 1.0 / rates[r];
        /* UNGRIP with fingers that never open: PLACED after gripper_max. */
        v3_t far = v3(0.1, 0.3, 0.3);
        int n = ticks_until(FSM_UNGRIP, 0, FSM_EV_PLACED, far, dt);
        assert_int_equal(n, (int)lround(p.gripper_max / dt));
        /* PICK_LOCK at the approach point, yaw aligned: GRIP after the dwell. */
        v3_t at = v3(0.30, -0.10, 0.01 + p.approach_height);
        n = ticks_until(FSM_PICK_LOCK, 0, FSM_EV_GRIP_BEGIN, at, dt);
        assert_int_equal(n, (int)lround(p.dwell / dt));
        /* PICK_LOCK never arriving: aborted one tick after pick_timeout. */
        n = ticks_until(FSM_PICK_LOCK, 0, FSM_EV_ABORTED, far, dt);
        assert_int_equal(n, (int)lround(p.pick_timeout / dt) + 1);
    }
    /* The durations come from their keys (seconds in config/common.conf). */
    assert_true(p.dwell == sim_cfg()->control.dwell && p.gripper_settle == sim_cfg()->control.gripper_settle &&
                p.gripper_max == sim_cfg()->control.gripper_max &&
                p.pick_timeout == sim_cfg()->control.pick_timeout);
}

/* Ticks from PICK_LOCK (target T, yaw aligned but for yaw_off) to GRIP with the tool held
 * at `tool` moving at `v`, under descent `funnel`; -1 when not within 100 ticks. */
#define FUNNEL_T v3(0.30, -0.10, 0.01)
static int grip_begin_ticks(int funnel, v3_t tool, v3_t v, double yaw_off, fsm_arm_t a[2])
{
    fsm_params_t p;
    fsm_from_config(sim_cfg(), &p);
    p.funnel = funnel;
    fsm_init(a);
    fsm_arm_in_t in[2];
    inputs(in);
    a[0].state = FSM_PICK_LOCK;
    a[0].lock = 1;
    a[0].object_id = 5;
    claim(&in[0], 5, FUNNEL_T);
    in[0].target_yaw = 0.4;
    in[0].tool_yaw = 0.4 + yaw_off;
    in[0].tool = tool;
    in[0].tool_v = v;
    return ticks_to_event(&p, a, in, FSM_EV_GRIP_BEGIN, DT, 100);
}

/* Funnel descent (fsm.h): GRIP begins within funnel_radius of the part horizontally, at
 * any height and speed, yaw aligned; its phases hand the funnel to iapf (approach height
 * while the fingers open, then down to the part). The paper's descent waits for the
 * tool at rest at the approach point. */
static void test_funnel_begins_on_the_move(void **st)
{
    (void)st;
    const duet_config_t *cfg = sim_cfg();
    const double r = cfg->control.funnel_radius, h = cfg->control.approach_height;
    assert_int_equal(cfg->control.descent, CONFIG_DESCENT_FUNNEL);   /* the default */
    fsm_arm_t a[2];
    const v3_t fast = v3(-0.3, 0.0, -0.05);
    /* 1 cm inside the radius at the carrying height, at full speed: at once. */
    assert_int_equal(grip_begin_ticks(1, v3(0.30 + r - 0.01, -0.10, 0.20), fast, 0.0, a), 1);
    assert_true(a[0].state == FSM_GRIP && a[0].zcon.kind == IAPF_Z_FUNNEL);
    /* Outside it, or with the wrist 0.2 rad off (yaw_tol 0.1): never. */
    assert_int_equal(grip_begin_ticks(1, v3(0.30 + r + 0.01, -0.10, 0.10), fast, 0.0, a), -1);
    assert_int_equal(grip_begin_ticks(1, v3(0.32, -0.10, 0.10), fast, 0.2, a), -1);
    /* Vertical: not on the move, even at the approach point; at rest there after the dwell. */
    v3_t at = v3(0.30, -0.10, 0.01 + h);
    assert_int_equal(grip_begin_ticks(0, v3(0.32, -0.10, 0.10), fast, 0.0, a), -1);
    assert_int_equal(grip_begin_ticks(0, at, fast, 0.0, a), -1);
    assert_int_equal(grip_begin_ticks(0, at, v3(0, 0, 0), 0.0, a), (int)lround(cfg->control.dwell / DT));
    assert_int_equal(a[0].zcon.kind, IAPF_Z_NONE);   /* GRIP_OPEN: the field to the approach point */
    /* The funnel's shape per phase: open at approach height, then the descent's floor. */
    fsm_params_t p;
    fsm_from_config(cfg, &p);
    fsm_arm_in_t in[2];
    inputs(in);
    assert_int_equal(grip_begin_ticks(1, v3(0.35, -0.10, 0.15), fast, 0.0, a), 1);
    claim(&in[0], 5, FUNNEL_T);
    in[0].target_yaw = in[0].tool_yaw = 0.4;
    in[0].tool = v3(0.35, -0.10, 0.15);
    const iapf_zcon_t *z = &a[0].zcon;
    assert_int_equal(a[0].phase, FSM_GRIP_OPEN);
    assert_true(z->z_lo == 0.01 + h && z->z_core == 0.01 + h && z->z_hi == 0.01 + h);
    in[0].gripper = a[0].gripper_cmd;   /* the fingers at the pre-grasp width */
    for (int k = 0; k < 100 && a[0].phase == FSM_GRIP_OPEN; k++)
        fsm_step(&p, a, in, DT);
    assert_int_equal(a[0].phase, FSM_GRIP_DESCEND);
    assert_int_equal(z->kind, IAPF_Z_FUNNEL);
    assert_true(z->z_lo == 0.01 && fabs(z->z_core - (0.01 + cfg->control.funnel_clear)) < 1e-12 &&
                fabs(z->z_hi - (0.01 + h)) < 1e-12);
    assert_true(z->r_core == cfg->control.funnel_core && z->r_top == r);
}

/* Ideal arm for the adoption tests: the tool moves toward the goal at most 1 cm a tick;
 * the gripper follows *grip_goal, the last command that went out (none goes out while
 * the FSM holds the gripper: it goes on with the previous planner's), at half the gap
 * a tick, but stops at `part` (0.8: a part between the fingers; > 1: nothing, it closes
 * fully). */
static void ideal_arm(const fsm_arm_t *a, fsm_arm_in_t *in, double part, double *grip_goal)
{
    in->tool = v3_add(in->tool, v3_clamp_norm(v3_sub(a->goal, in->tool), 0.01));
    if (!fsm_gripper_held(a))
        *grip_goal = a->gripper_cmd;
    double g = in->gripper + (*grip_goal - in->gripper) * 0.5;
    in->gripper = g > part ? part : g;
}

/* What every adoption keeps (fsm.h, fsm_adopt_t): no gripper command at all until the
 * fingers have settled, never an open one while a part may be held, and a close only at
 * the carrying height (0.20 here); the arm stands still while its fingers settle or
 * close, and rises straight up. */
static void assert_adoption_rules(const fsm_arm_t *a, const fsm_arm_in_t *in, v3_t start)
{
    switch (a->adopt) {
    case FSM_ADOPT_SETTLE:
        assert_true(fsm_gripper_held(a) && v3_dist(a->goal, start) < 1e-12);
        break;
    case FSM_ADOPT_RAISE:
        assert_true(fsm_gripper_held(a));
        assert_true(fabs(a->goal.x - start.x) < 1e-12 && fabs(a->goal.y - start.y) < 1e-12);
        assert_true(a->goal.z == 0.20 && a->zcon.kind == IAPF_Z_LIFT);
        break;
    case FSM_ADOPT_CHECK:
        assert_true(!fsm_gripper_held(a) && a->gripper_cmd == 1.0);
        assert_true(in->tool.z >= 0.20 - P.lift_tol - 0.01);
        assert_true(v3_dist(a->goal, a->target) < 1e-12);   /* stands still */
        break;
    case FSM_ADOPT_LIFT:
        assert_int_equal(a->state, FSM_PLACE);
        assert_true(a->goal.z == 0.20 && a->zcon.kind == IAPF_Z_LIFT);
        break;
    default:
        assert_false(fsm_gripper_held(a));
        break;
    }
}

/* A restarted planner finds arm 0 low over the table with its gripper closed on a part
 * (0.8, between open and empty): no gripper command goes out until the fingers have
 * settled, it rises straight up with the gripper as the last planner left it, closes at
 * the carrying height, asks for the lock only there, never opens the gripper before
 * UNGRIP at the drop, and places the part (ADOPTED once, PLACED once). A claim offered
 * meanwhile is not taken. Both arms adopting at once never hold the lock together. */
static void test_adopt_holding(void **st)
{
    (void)st;
    setup_params();
    for (int both_arms = 0; both_arms < 2; both_arms++) {
        fsm_arm_t a[2];
        fsm_init(a);
        fsm_arm_in_t in[2];
        inputs(in);
        const v3_t start[2] = { v3(0.36, 0.02, 0.012), v3(0.42, 0.05, 0.03) };
        double grip_goal[2] = { 1.0, 1.0 };   /* the killed planner had closed them */
        int narms = both_arms ? 2 : 1;
        for (int i = 0; i < narms; i++) {
            in[i].tool = start[i];
            in[i].gripper = 0.8;
            assert_int_equal(fsm_adopt(&P, &a[i], &in[i]), 1);
            assert_int_equal(a[i].adopt, FSM_ADOPT_SETTLE);
            assert_adoption_rules(&a[i], &in[i], start[i]);
        }
        claim(&in[0], 9, v3(0.30, -0.10, 0.01));   /* a claim offered at once */
        int adopted[2] = { 0, 0 }, placed[2] = { 0, 0 }, raised[2] = { 0, 0 }, lock_while_low = 0;
        for (int k = 0; k < 600 && !(placed[0] && (!both_arms || placed[1])); k++) {
            fsm_step(&P, a, in, DT);
            for (int i = 0; i < narms; i++) {
                if (a[i].event == FSM_EV_ADOPTED) {
                    adopted[i]++;
                    in[0].target_valid = 0;              /* the planner's claim is the part */
                }
                if (a[i].event == FSM_EV_PLACED)
                    placed[i]++;
                raised[i] |= a[i].adopt == FSM_ADOPT_RAISE;
                assert_true(a[i].state != FSM_PICK && a[i].state != FSM_GRIP);
                if (a[i].state != FSM_UNGRIP && !placed[i] && a[i].state != FSM_DONE)
                    assert_true(fsm_gripper_held(&a[i]) || a[i].gripper_cmd == 1.0);
                assert_adoption_rules(&a[i], &in[i], start[i]);
                if (fsm_is_critical(a[i].state) && in[i].tool.z < 0.20 - P.lift_tol - 0.01 && !placed[i])
                    lock_while_low = 1;
                ideal_arm(&a[i], &in[i], a[i].state == FSM_UNGRIP ? 0.0 : 0.8, &grip_goal[i]);
            }
            assert_false(fsm_is_critical(a[0].state) && fsm_is_critical(a[1].state));
        }
        for (int i = 0; i < narms; i++) {
            assert_true(raised[i]);
            assert_int_equal(adopted[i], 1);
            assert_int_equal(placed[i], 1);
        }
        assert_false(lock_while_low);
    }
}

/* Found low over the table at rest at a pre-grasp opening (0.6: a descent cut short)
 * with nothing between the fingers: closing there would catch the part they straddle,
 * so nothing is commanded until the arm has risen; closed in the air it reaches
 * gripper_empty, opens, and the arm takes a claim. Found at its drop with the fingers
 * opening (UNGRIP cut short: the part falls into the bin), the gripper is left to open
 * and never closed again. */
static void test_adopt_pregrasp_or_releasing(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    const v3_t start = v3(0.33, 0.05, 0.03);
    in[0].tool = start;
    in[0].gripper = 0.6;
    double grip_goal = 0.6;   /* the killed planner's pre-grasp command */
    assert_int_equal(fsm_adopt(&P, &a[0], &in[0]), 1);
    int k, opened = 0, raised = 0, checked = 0;
    for (k = 0; k < 300 && !opened; k++) {
        fsm_step(&P, a, in, DT);
        assert_true(a[0].event != FSM_EV_ADOPTED);
        assert_int_equal(a[0].state, FSM_IDLE);
        assert_adoption_rules(&a[0], &in[0], start);
        raised |= a[0].adopt == FSM_ADOPT_RAISE;
        checked |= a[0].adopt == FSM_ADOPT_CHECK;
        if (!fsm_gripper_held(&a[0]) && a[0].gripper_cmd > 0.6)
            assert_true(in[0].tool.z >= 0.20 - P.lift_tol - 0.01);   /* closes only in the air */
        if (a[0].adopt == FSM_ADOPT_NONE) {
            assert_true(in[0].gripper >= P.gripper_empty);   /* judged closed, in the air */
            assert_true(a[0].gripper_cmd == 0.0);
            opened = 1;
        }
        ideal_arm(&a[0], &in[0], 2.0, &grip_goal);
    }
    assert_true(opened && raised && checked);
    claim(&in[0], 4, v3(0.30, -0.10, 0.01));
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].event, FSM_EV_STARTED);

    /* At the drop, opening. */
    begin(a, in);
    in[1].tool = in[1].drop;
    in[1].gripper = 0.7;
    grip_goal = 0.0;          /* UNGRIP's command */
    assert_int_equal(fsm_adopt(&P, &a[1], &in[1]), 1);
    for (k = 0; k < 100 && a[1].adopt != FSM_ADOPT_NONE; k++) {
        fsm_step(&P, a, in, DT);
        assert_true(a[1].adopt == FSM_ADOPT_SETTLE || a[1].adopt == FSM_ADOPT_NONE);
        assert_true(fsm_gripper_held(&a[1]) == (a[1].adopt == FSM_ADOPT_SETTLE));
        ideal_arm(&a[1], &in[1], 2.0, &grip_goal);
    }
    assert_int_equal(a[1].adopt, FSM_ADOPT_NONE);
    assert_true(in[1].gripper <= P.gripper_open_tol && a[1].gripper_cmd == 0.0);
    assert_true(a[1].event != FSM_EV_ADOPTED && !a[1].grasped);
}

/* Closed on nothing (the reading reaches gripper_empty): once the fingers have stopped
 * the gripper opens and the arm goes on with a claim, never closed again by the new
 * planner. An open gripper, or an arm already working, is taken as it is. The decision
 * waits for the fingers to stop: a gripper still closing when the planner starts is not
 * judged on its first reading. */
static void test_adopt_empty_or_open(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    in[0].gripper = 0.5;                 /* still closing, on nothing */
    double grip_goal = 1.0;
    assert_int_equal(fsm_adopt(&P, &a[0], &in[0]), 1);
    int k, opened = 0;
    for (k = 0; k < 100 && !opened; k++) {
        fsm_step(&P, a, in, DT);
        assert_true(a[0].event != FSM_EV_ADOPTED);
        assert_int_equal(a[0].state, FSM_IDLE);
        if (a[0].adopt == FSM_ADOPT_NONE) {
            assert_true(in[0].gripper >= P.gripper_empty);   /* judged closed, not at 0.5 */
            assert_true(a[0].gripper_cmd == 0.0);
            opened = 1;
        } else {
            assert_int_equal(a[0].adopt, FSM_ADOPT_SETTLE);
            assert_true(fsm_gripper_held(&a[0]));
        }
        ideal_arm(&a[0], &in[0], 2.0, &grip_goal);
    }
    assert_true(opened);
    claim(&in[0], 4, v3(0.30, -0.10, 0.01));
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[0].event, FSM_EV_STARTED);
    /* Open: nothing to adopt. Not IDLE: nothing to adopt. */
    fsm_init(a);
    inputs(in);
    in[0].gripper = P.gripper_open_tol;
    assert_int_equal(fsm_adopt(&P, &a[0], &in[0]), 0);
    assert_int_equal(a[0].adopt, FSM_ADOPT_NONE);
    in[0].gripper = NAN;
    assert_int_equal(fsm_adopt(&P, &a[0], &in[0]), 0);
    a[1].state = FSM_PLACE_LOCK;
    in[1].gripper = 0.8;
    assert_int_equal(fsm_adopt(&P, &a[1], &in[1]), 0);
    assert_int_equal(a[1].state, FSM_PLACE_LOCK);
}

/* Oracle: the gap between two convex sets is the largest gap between their shadows on
 * a line, over all directions (separating axes); 20000 directions, from below. */
static double hull_gap_oracle(const v3_t *a, int na, const v3_t *b, int nb)
{
    double best = 0.0;
    for (int k = 0; k < 20000; k++) {
        double th = M3D_PI * k / 20000.0, cx = cos(th), sy = sin(th);
        double alo = INFINITY, ahi = -INFINITY, blo = INFINITY, bhi = -INFINITY;
        for (int i = 0; i < na; i++) {
            double t = a[i].x * cx + a[i].y * sy;
            alo = fmin(alo, t);
            ahi = fmax(ahi, t);
        }
        for (int i = 0; i < nb; i++) {
            double t = b[i].x * cx + b[i].y * sy;
            blo = fmin(blo, t);
            bhi = fmax(bhi, t);
        }
        best = fmax(best, fmax(blo - ahi, alo - bhi));
    }
    return best;
}

static void test_scoped_hull_distance(void **st)
{
    (void)st;
    for (int trial = 0; trial < 400; trial++) {
        v3_t a[FSM_HULL_MAX], b[FSM_HULL_MAX];
        int na = 1 + (int)urand(0, FSM_HULL_MAX), nb = 1 + (int)urand(0, FSM_HULL_MAX);
        double ox = urand(-0.5, 1.0), oy = urand(-0.5, 0.5);
        for (int i = 0; i < na; i++)
            a[i] = v3(urand(-0.3, 0.3), urand(-0.3, 0.3), urand(0, 0.5));
        for (int i = 0; i < nb; i++)
            b[i] = v3(ox + urand(-0.3, 0.3), oy + urand(-0.3, 0.3), urand(0, 0.5));
        double got = fsm_hull_distance(a, na, b, nb), want = hull_gap_oracle(a, na, b, nb);
        /* The oracle samples directions pi/20000 apart: at a vertex-edge pair it falls
         * short by up to the edge's length times the step (1.2 m at most here). */
        assert_true(got >= want - 1e-9 && got <= want + 2e-4);
        assert_true(fabs(fsm_hull_distance(b, nb, a, na) - got) < 1e-12);
    }
    /* Touching and nested: 0. */
    v3_t sq[4] = { v3(0, 0, 0), v3(1, 0, 0), v3(1, 1, 0), v3(0, 1, 0) };
    v3_t in1[1] = { v3(0.5, 0.5, 3) }, edge[2] = { v3(1, 0.5, 0), v3(2, 0.5, 0) };
    assert_true(fsm_hull_distance(sq, 4, in1, 1) == 0.0);
    assert_true(fsm_hull_distance(sq, 4, edge, 2) < 1e-12);
}

/* The test's own sweep (fsm.h) of a working arm: the base square (or, sweep_links, the
 * link chain), tool, task goal, and home after a place (PLACE_LOCK, UNGRIP). */
static double sweep_gap(const fsm_params_t *p, const fsm_arm_t a[2], const fsm_arm_in_t in[2])
{
    v3_t h[2][KIN_NPTS + 3];
    int n[2];
    for (int i = 0; i < 2; i++) {
        double m = p->scope_margin;
        v3_t b = in[i].base;
        int k = 0;
        if (p->sweep_links) {
            for (int j = 0; j < KIN_NPTS; j++)
                h[i][k++] = in[i].links[j];
        } else {
            h[i][k++] = v3(b.x - m, b.y - m, 0);
            h[i][k++] = v3(b.x + m, b.y - m, 0);
            h[i][k++] = v3(b.x + m, b.y + m, 0);
            h[i][k++] = v3(b.x - m, b.y + m, 0);
        }
        h[i][k++] = in[i].tool;
        h[i][k++] = a[i].task_goal;
        if (a[i].state == FSM_PLACE_LOCK || a[i].state == FSM_UNGRIP)
            h[i][k++] = in[i].home;
        n[i] = k;
    }
    return hull_gap_oracle(h[0], n[0], h[1], n[1]);
}

/* A link chain for the randomized runs: base, shoulder above it, an elbow bent up to
 * 0.1 m beside the base-tool line (the side drifting with the tool's y), the tool last.
 * With elbow_out the points after the shoulder start halfway out along base -> tool, as
 * the Gen3 Lite's frame 2 origin is its elbow, 0.28 m from the shoulder
 * (docs/gen3-lite.md): near the base only the base and the shoulder are left. */
static void fake_links_at(fsm_arm_in_t *in, int elbow_out)
{
    v3_t b = in->base, t = in->tool;
    v3_t d = v3(t.x - b.x, t.y - b.y, 0.0);
    double L = v3_norm(d);
    v3_t side = L > 1e-9 ? v3(-d.y / L, d.x / L, 0.0) : v3(0, 1, 0);
    double bend = 0.1 * sin(7.0 * t.y + 3.0 * t.x);
    in->links[0] = b;
    in->links[1] = v3(b.x, b.y, b.z + 0.24);
    for (int j = 2; j < KIN_NPTS - 1; j++) {
        double f = elbow_out ? 0.5 + 0.5 * (j - 2.0) / (KIN_NPTS - 2.0) : (j - 1.0) / (KIN_NPTS - 1.0);
        in->links[j] = v3_add(v3_add(b, v3_scale(v3_sub(t, b), f)), v3_scale(side, bend * sin(3.14159 * f)));
        in->links[j].z = 0.3;
    }
    in->links[KIN_NPTS - 1] = t;
}

static void fake_links(fsm_arm_in_t *in) { fake_links_at(in, 0); }

/* Scoped lock, randomized: a wide cell (bases 1.6 m apart) with targets anywhere between,
 * tools moving at most 0.3 m/s toward their goals, 10^5 ticks; the base-square sweeps
 * with the d_slow clearance, or (links) the link chains' with d_stop's; the lift after a
 * grasp free (without the lock) or locked. Here the tools are the nearest features
 * (test_scoped_links_base for the bases and shoulders). */
static void scoped_randomized(int links, int free_lift)
{
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    P.scoped = 1;
    P.sweep_links = links;
    P.free_lift = free_lift;
    if (links) {
        duet_config_t cfg = *sim_cfg();
        cfg.control.scope_clearance = CONFIG_CLEAR_STOP;
        fsm_params_t q;
        fsm_from_config(&cfg, &q);
        P.scope_clear = q.scope_clear;
        assert_true(P.scope_clear < 0.238 + cfg.control.scope_margin + 1e-9);
    }
    P.pick_timeout = 40.0;
    const double X = 1.6;
    in[1].base = v3(X, 0, 0);
    in[1].home = v3(X - 0.165, -0.07, 0.20);
    in[1].drop = v3(X - 0.218, -0.15, 0.20);
    in[1].tool = in[1].home;
    int next_id = 100;
    long placed[2] = { 0, 0 }, both_free = 0, both_work = 0, locked = 0, lifts = 0;
    for (long k = 0; k < 100000; k++) {
        random_targets(in, &next_id, 0.2, X - 0.2, 0.3, 0.0005);
        for (int i = 0; i < 2; i++)
            fake_links(&in[i]);
        fsm_step(&P, a, in, DT);
        /* An arm lifting in PLACE (free lift) does not ask yet. */
        int want = 0;
        for (int i = 0; i < 2; i++) {
            want |= (a[i].state == FSM_PICK || a[i].state == FSM_PLACE) && !fsm_lifting(&a[i]);
            assert_true(!fsm_lifting(&a[i]) || (free_lift && !a[i].lock));
            lifts += fsm_lifting(&a[i]);
        }
        /* One lock holder at most; the lock only in a critical state. */
        assert_false(a[0].lock && a[1].lock);
        for (int i = 0; i < 2; i++)
            assert_true(!a[i].lock || fsm_is_critical(a[i].state));
        /* Nobody asks while nobody holds the lock (no deadlock, no starvation by omission). */
        if (want)
            assert_true(a[0].lock || a[1].lock);
        int crit = fsm_is_critical(a[0].state) && fsm_is_critical(a[1].state);
        both_work += crit;
        locked += a[0].lock || a[1].lock;
        /* Two arms at work without the lock: sweeps apart (1 cm for the targets' jitter). */
        if (crit && !a[0].lock && !a[1].lock) {
            both_free++;
            assert_true(sweep_gap(&P, a, in) >= P.scope_clear - 0.01);
        }
        for (int i = 0; i < 2; i++) {
            if (task_over(&a[i])) {
                placed[i] += a[i].event == FSM_EV_PLACED;
                in[i].target_valid = 0;
            }
            v3_t step = v3_clamp_norm(v3_scale(v3_sub(a[i].goal, in[i].tool), urand(0.0, 0.6)), 0.003);
            in[i].tool = v3_add(in[i].tool, step);
            in[i].tool_v = v3_scale(step, 1.0 / DT);
            in[i].tool_yaw = a[i].goal_yaw;
            lag_gripper(&a[i], &in[i]);
        }
    }
    /* Both arms place parts, and they worked at once both with and without the lock. */
    assert_true(placed[0] > 100 && placed[1] > 100);
    assert_true(both_free > 1000 && both_work > both_free && locked > 1000);
    assert_true(free_lift ? lifts > 1000 : lifts == 0);
}

/* The link sweep keeps the base and shoulder (fsm.h): the left arm picks behind its base
 * (its tool and elbow 0.35 m and more behind it), the right arm works near the left base;
 * only the left base and shoulder are nearer the right's sweep than scope_clear, so the
 * left arm must wait for the lock rather than start working without it. */
static void test_scoped_links_base(void **st)
{
    (void)st;
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    P.scoped = 1;
    P.sweep_links = 1;
    /* Off the bases' line y = 0: fsm_hull_distance counts a degenerate triangle's whole
     * line as inside (conservative), and a base and shoulder are one point from above. */
    fake_links(&in[0]);
    in[1].tool = v3(0.22, 0.03, 0.10);              /* right arm reaching toward the left base */
    fake_links(&in[1]);
    claim(&in[1], 11, v3(0.22, 0.03, 0.01));
    fsm_step(&P, a, in, DT);
    assert_int_equal(a[1].state, FSM_PICK_LOCK);    /* near the idle left: it takes the lock */
    in[0].tool = v3(-0.35, -0.05, 0.20);
    fake_links(&in[0]);
    for (int j = 2; j < KIN_NPTS - 1; j++)          /* the chain folded back: elbow on */
        in[0].links[j] = v3(-0.35 - 0.01 * j, -0.05 - 0.003 * j * j, 0.3);
    claim(&in[0], 10, v3(-0.40, -0.08, 0.01));
    fsm_step(&P, a, in, DT);
    /* The chain without base and shoulder (x <= -0.35) would be 0.57 m clear of the right's
     * sweep (x >= 0.22); with them it is 0.22 m, less than scope_clear. */
    assert_true(P.scope_clear > 0.23 && P.scope_clear < 0.56);
    assert_int_equal(a[0].state, FSM_PICK);
    assert_false(a[0].lock);
    assert_true(a[1].lock);
}

/* A point around base b: 0.15 .. rmax m from it (xy), any bearing, at height z. */
static v3_t around(v3_t b, double rmax, double z)
{
    double r = urand(0.15, rmax), th = urand(-3.14159, 3.14159);
    return v3(b.x + r * cos(th), b.y + r * sin(th), z);
}

/* The real cell (config/common.conf: bases 0.761 m apart, facing each other), 4000 random
 * decisions: the right arm starts a pick anywhere within 0.6 m of its base, then the left
 * asks for one anywhere around its own (behind and beside it too), its elbow halfway out
 * (fake_links_at), the tools anywhere on their way. Whenever the left starts working
 * without the lock while the right works (with it or without), the test's own sweeps
 * (sweep_gap: the whole chain) are scope_clear apart. Here a base or shoulder can be the
 * nearest feature: a sweep without them fails this (planted: it did, at the first such
 * start), as it fails test_scoped_links_base. */
static void test_scoped_real_decisions(void **st)
{
    (void)st;
    long free_starts = 0, waits = 0;
    for (int trial = 0; trial < 4000; trial++) {
        fsm_arm_t a[2];
        fsm_arm_in_t in[2];
        begin(a, in);
        P.scoped = 1;
        P.sweep_links = 1;
        fake_links_at(&in[0], 1);
        in[1].tool = around(in[1].base, 0.6, urand(0.05, 0.3));
        fake_links_at(&in[1], 1);
        claim(&in[1], 11, around(in[1].base, 0.6, 0.01));
        fsm_step(&P, a, in, DT);
        in[0].tool = around(in[0].base, 0.6, urand(0.05, 0.3));
        fake_links_at(&in[0], 1);
        claim(&in[0], 10, around(in[0].base, 0.6, 0.01));
        fsm_step(&P, a, in, DT);
        if (a[0].state != FSM_PICK_LOCK || !fsm_is_critical(a[1].state)) {
            waits += a[0].state == FSM_PICK;
            continue;
        }
        if (!a[0].lock) {           /* the right works, with the lock or without */
            free_starts++;
            assert_true(sweep_gap(&P, a, in) >= P.scope_clear - 1e-9);
        }
    }
    assert_true(free_starts > 500 && waits > 300);
}

static void test_scoped_randomized(void **st) { (void)st; scoped_randomized(0, 1); }
static void test_scoped_randomized_links(void **st) { (void)st; scoped_randomized(1, 1); }
static void test_scoped_randomized_locked_lift(void **st) { (void)st; scoped_randomized(0, 0); }

/* Free lift (fsm.h): the left arm closes on a part mid-table while the right waits in
 * PICK for a part 0.1 m away. Free: the grasp ends GRIP, the left lifts in PLACE without
 * the lock (straight up: goal above the grasp point, IAPF_Z_LIFT), and the right takes
 * the lock at once; the left asks for no lock until it is up, then waits for the right.
 * Locked: the left lifts in GRIP holding the lock and the right waits until it is up. */
static long free_lift_run(int free_lift, long *right_start)
{
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    P.scoped = 1;
    P.free_lift = free_lift;
    v3_t part = v3(0.38, 0.05, 0.01);
    a[0].state = FSM_GRIP;
    a[0].phase = FSM_GRIP_CLOSE;
    a[0].object_id = 5;
    a[0].lock = 1;
    a[0].grip_prev = a[0].grip_start = 0.4;
    a[0].target = part;
    claim(&in[0], 5, part);
    in[0].tool = part;
    in[0].gripper = 0.4;
    a[1].state = FSM_PICK;
    a[1].object_id = 6;
    claim(&in[1], 6, v3(0.48, 0.05, 0.01));
    in[1].tool = v3(0.55, -0.05, 0.20);
    *right_start = -1;
    for (long k = 1; k <= 2000; k++) {
        if (in[0].gripper < 0.6 - 1e-9)
            in[0].gripper += 0.05;
        fsm_step(&P, a, in, DT);
        assert_false(a[0].lock && a[1].lock);
        if (*right_start < 0 && a[1].state == FSM_PICK_LOCK)
            *right_start = k;
        if (fsm_lifting(&a[0])) {
            assert_true(free_lift);
            assert_int_equal(a[0].state, FSM_PLACE);
            assert_false(a[0].lock);
            assert_int_equal(a[0].zcon.kind, IAPF_Z_LIFT);
            assert_true(fabs(a[0].goal.x - part.x) < 1e-12 && fabs(a[0].goal.y - part.y) < 1e-12);
            assert_true(fabs(a[0].goal.z - (part.z + P.lift_height)) < 1e-12);
        }
        /* The lift: 3 mm a tick straight up. */
        if (fsm_lifting(&a[0]) || (a[0].state == FSM_GRIP && a[0].phase == FSM_GRIP_LIFT))
            in[0].tool.z += 0.003;
        if (a[0].state == FSM_PLACE && !fsm_lifting(&a[0]))
            return k;                   /* up: asks for the lock (the right holds it) */
    }
    return -1;
}

static void test_scoped_free_lift(void **st)
{
    (void)st;
    long right_free, right_locked;
    long up_free = free_lift_run(1, &right_free);
    long up_locked = free_lift_run(0, &right_locked);
    /* The grasp is decided at tick 6 (test_scoped_close); the lift of 0.14 m takes 47. */
    assert_true(up_free > 40 && up_free < 60);
    assert_true(right_free >= 6 && right_free <= 8);          /* at the grasp */
    assert_true(right_locked >= up_locked);                    /* after the lift */
}

/* Ticks of GRIP_CLOSE until the grasp is decided: the fingers start at the pre-grasp 0.4
 * and, if `moves`, close 0.05 a tick onto a part at 0.6, else stay (not started yet). */
static int close_ticks(int scoped, int moves)
{
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    P.scoped = scoped;
    P.gripper_settle = 0.5;
    P.gripper_max = 2.0;
    a[0].state = FSM_GRIP;
    a[0].phase = FSM_GRIP_CLOSE;
    a[0].object_id = 5;
    a[0].lock = 1;
    a[0].grip_prev = a[0].grip_start = 0.4;
    a[0].target = v3(0.3, -0.1, 0.01);
    in[0].tool = a[0].target;
    in[0].gripper = 0.4;
    for (int k = 1; k <= 1000; k++) {
        if (moves && in[0].gripper < 0.6 - 1e-9)
            in[0].gripper += 0.05;
        fsm_step(&P, a, in, DT);
        if (a[0].event == FSM_EV_GRASPED || a[0].event == FSM_EV_GRASP_FAILED)
            return k;
    }
    return -1;
}

/* Scoped: a close is decided once the fingers moved and stopped (still 2 ticks after
 * they reach the part at tick 4), not after the 0.5 s settle; fingers that never moved
 * still get the settle (still before starting means nothing). The paper's rule waits. */
static void test_scoped_close(void **st)
{
    (void)st;
    assert_int_equal(close_ticks(1, 1), 6);
    assert_int_equal(close_ticks(0, 1), 51);   /* settle at tick 50, then the 2-tick dwell */
    assert_int_equal(close_ticks(1, 0), 51);
    assert_int_equal(close_ticks(0, 0), 51);
}

/* Ticks from UNGRIP until PLACED with the fingers at `reading` (0 open .. 1 closed),
 * a part grasped with pre-grasp opening 0.4. */
static int ungrip_ticks(int scoped, double reading)
{
    fsm_arm_t a[2];
    fsm_arm_in_t in[2];
    begin(a, in);
    P.scoped = scoped;
    P.gripper_settle = 0.5;
    P.gripper_max = 2.0;
    a[0].state = FSM_UNGRIP;
    a[0].object_id = 5;
    a[0].grasped = 1;
    a[0].pregrasp = 0.4;
    a[0].lock = 1;
    in[0].tool = in[0].drop;
    in[0].gripper = reading;
    return ticks_to_event(&P, a, in, FSM_EV_PLACED, DT, 1000);
}

/* Scoped: UNGRIP is over once the fingers are as open as before the grasp (dwell 2
 * ticks), not fully open after the 0.5 s settle; the paper's rule waits for both. */
static void test_scoped_ungrip(void **st)
{
    (void)st;
    assert_int_equal(ungrip_ticks(1, 0.35), 2);     /* past the pre-grasp width: dwell */
    assert_int_equal(ungrip_ticks(0, 0.35), 200);   /* paper: gripper_max (not open) */
    assert_int_equal(ungrip_ticks(1, 0.45), 200);   /* still holding: gripper_max */
    assert_int_equal(ungrip_ticks(0, 0.05), 50);    /* open: settle */
    assert_int_equal(ungrip_ticks(1, 0.05), 2);
}

#define TESTS(X)                      \
    X(test_upgrade_table)             \
    X(test_shared_region)             \
    X(test_pick_sequence_and_gripper) \
    X(test_failed_grasp)              \
    X(test_vanish_mid_pick)           \
    X(test_nan_targets)               \
    X(test_both_place_together)       \
    X(test_transition_point)          \
    X(test_randomized)                \
    X(test_durations_in_seconds)      \
    X(test_funnel_begins_on_the_move) \
    X(test_adopt_holding)             \
    X(test_adopt_empty_or_open)       \
    X(test_adopt_pregrasp_or_releasing) \
    X(test_scoped_hull_distance)      \
    X(test_scoped_randomized)         \
    X(test_scoped_randomized_links) \
    X(test_scoped_randomized_locked_lift) \
    X(test_scoped_free_lift) \
    X(test_scoped_real_decisions)   \
    X(test_scoped_links_base)       \
    X(test_scoped_close) \
    X(test_scoped_ungrip)
DUET_TEST_MAIN(TESTS)
