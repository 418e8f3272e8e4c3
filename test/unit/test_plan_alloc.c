/* alloc: confirmation, claims by class and by nearest free arm (each object to exactly
 * one arm), tracking by position across frames and flicker, release on vanish and on
 * failure with bounded retries, held tracks, region filter, capacity. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <string.h>

#include "common/config.h"
#include "plan/alloc.h"

#include "plan_fixture.h"
#include "harness/test_main.h"

#define BOLT 0
#define NUT 1
#define S 1000000LL /* us */

static alloc_det_t det(double x, double y, int cls)
{
    alloc_det_t d;
    d.xyz = v3(x, y, 0.01);
    d.yaw = 0.3;
    d.size = 0.02;
    d.cls = cls;
    return d;
}

static alloc_t A;

static void init(alloc_mode_t mode)
{
    alloc_params_t p;
    alloc_from_config(sim_cfg(), &p);
    p.mode = mode;
    alloc_init(&A, &p);
}

static void frames(const alloc_det_t *d, int n, int64_t t0, int count)
{
    for (int k = 0; k < count; k++)
        alloc_update(&A, d, n, t0 + k * 50000);
}

static const v3_t tools[2] = { { 0.165, -0.07, 0.2 }, { 0.596, -0.07, 0.2 } };
static const int both[2] = { 1, 1 };

static void test_confirm_then_class_claims(void **st)
{
    (void)st;
    init(ALLOC_BY_CLASS);
    alloc_det_t d[2] = { det(0.40, 0.10, BOLT), det(0.35, -0.10, NUT) };
    int id[2];
    frames(d, 2, 0, 2);                     /* two sightings: not yet confirmed */
    alloc_assign(&A, both, tools, 100000, id);
    assert_int_equal(id[0], -1);
    assert_int_equal(id[1], -1);
    frames(d, 2, 100000, 1);                /* third: confirmed */
    alloc_assign(&A, both, tools, 150000, id);
    const alloc_track_t *l = alloc_get(&A, id[0]), *r = alloc_get(&A, id[1]);
    assert_non_null(l);
    assert_non_null(r);
    assert_int_equal(l->cls, NUT);          /* nuts left */
    assert_int_equal(r->cls, BOLT);         /* bolts right */
    assert_int_equal(l->owner, 0);
    assert_int_equal(r->owner, 1);
    /* A second call changes nothing: one claim per arm, one arm per object. */
    int id2[2];
    alloc_assign(&A, both, tools, 200000, id2);
    assert_int_equal(id2[0], -1);
    assert_int_equal(id2[1], -1);
    assert_int_equal(alloc_claim_of(&A, 0), id[0]);
    assert_int_equal(alloc_claim_of(&A, 1), id[1]);
    assert_int_equal(alloc_known(&A), 2);
}

static void test_nearest_free_arm(void **st)
{
    (void)st;
    init(ALLOC_NEAREST);
    /* One object, both arms free: the nearer arm gets it, the other gets nothing. */
    alloc_det_t d[1] = { det(0.45, -0.05, NUT) };
    frames(d, 1, 0, 3);
    int id[2];
    alloc_assign(&A, both, tools, 200000, id);
    assert_int_equal(id[0], -1);
    assert_true(id[1] >= 0);
    /* Two objects: each arm its nearest; only free arms claim. */
    init(ALLOC_NEAREST);
    alloc_det_t e[2] = { det(0.25, 0.05, BOLT), det(0.50, 0.0, BOLT) };
    frames(e, 2, 0, 3);
    int only_left[2] = { 1, 0 };
    alloc_assign(&A, only_left, tools, 200000, id);
    assert_true(id[0] >= 0 && id[1] == -1);
    assert_true(fabs(alloc_get(&A, id[0])->xyz.x - 0.25) < 1e-9);
    alloc_assign(&A, both, tools, 250000, id);
    assert_true(id[1] >= 0 && fabs(alloc_get(&A, id[1])->xyz.x - 0.50) < 1e-9);
}

static void test_tracking_and_flicker(void **st)
{
    (void)st;
    init(ALLOC_BY_CLASS);
    alloc_det_t d[1] = { det(0.30, 0.0, NUT) };
    frames(d, 1, 0, 3);
    int id[2];
    int left_only[2] = { 1, 0 };
    alloc_assign(&A, left_only, tools, 150000, id);
    int claim = id[0];
    assert_true(claim >= 0);
    /* The object drifts by 5 mm per frame: same track. */
    for (int k = 0; k < 10; k++) {
        alloc_det_t m = det(0.30 + 0.005 * k, 0.0, NUT);
        alloc_update(&A, &m, 1, 200000 + k * 50000);
    }
    assert_int_equal(alloc_claim_of(&A, 0), claim);
    assert_true(alloc_get(&A, claim)->xyz.x > 0.32);
    /* Flicker: 1.5 s without a sighting (vanish timeout 2 s): claim kept. */
    int lost[2];
    alloc_expire(&A, 700000 + 1500000, lost);
    assert_int_equal(lost[0], 0);
    assert_int_equal(alloc_claim_of(&A, 0), claim);
    /* A nut 10 cm away is another object; a bolt on top of the nut is too. */
    alloc_det_t o[2] = { det(0.45, 0.0, NUT), det(alloc_get(&A, claim)->xyz.x, 0.0, BOLT) };
    alloc_update(&A, o, 2, 2300000);
    assert_int_equal(alloc_known(&A), 3);
    /* Gone for good: released after the vanish timeout, a retry spent. */
    alloc_expire(&A, 700000 + 2100000, lost);
    assert_int_equal(lost[0], 1);
    assert_int_equal(alloc_claim_of(&A, 0), -1);
    assert_int_equal(alloc_get(&A, claim)->retries, 1);
    /* Unclaimed and unseen past the forget timeout: dropped. */
    alloc_expire(&A, 700000 + 5100000, NULL);
    assert_null(alloc_get(&A, claim));
}

static void test_retries_bounded(void **st)
{
    (void)st;
    init(ALLOC_BY_CLASS);
    alloc_det_t d[1] = { det(0.30, 0.0, NUT) };
    int64_t t = 0;
    frames(d, 1, t, 3);
    int left_only[2] = { 1, 0 }, id[2];
    int first = -1;
    for (int attempt = 0; attempt < 10; attempt++) {
        t += 3 * S;   /* past the cooldown */
        alloc_update(&A, d, 1, t);
        alloc_assign(&A, left_only, tools, t, id);
        if (attempt <= 3) {
            assert_true(id[0] >= 0);
            if (first < 0)
                first = id[0];
            assert_int_equal(id[0], first);          /* the same object, tracked */
            alloc_fail(&A, id[0], t);
            /* In cooldown: not claimable at once. */
            alloc_assign(&A, left_only, tools, t + 1000, id);
            assert_int_equal(id[0], -1);
        } else {
            assert_int_equal(id[0], -1);             /* abandoned after 3 retries */
        }
    }
    assert_true(alloc_get(&A, first)->abandoned);
    assert_int_equal(alloc_known(&A), 0);
    /* Its detections do not spawn a fresh track while it is still tracked. */
    alloc_update(&A, d, 1, t + 50000);
    assert_int_equal(alloc_known(&A), 0);
}

static void test_hold_and_done(void **st)
{
    (void)st;
    init(ALLOC_BY_CLASS);
    alloc_det_t d[1] = { det(0.30, 0.0, NUT) };
    frames(d, 1, 0, 3);
    int left_only[2] = { 1, 0 }, id[2];
    alloc_assign(&A, left_only, tools, 150000, id);
    alloc_hold(&A, id[0], 1);
    /* Held: never expires, and detections near it (the part in the fingers) are not
     * new objects. */
    int lost[2];
    alloc_expire(&A, 60 * S, lost);
    assert_int_equal(lost[0], 0);
    alloc_update(&A, d, 1, 60 * S);
    assert_int_equal(alloc_known(&A), 1);
    alloc_done(&A, id[0]);
    assert_null(alloc_get(&A, id[0]));
    assert_int_equal((int)A.sorted, 1);
    assert_int_equal(alloc_claim_of(&A, 0), -1);
}

static void test_region_reach_capacity(void **st)
{
    (void)st;
    init(ALLOC_BY_CLASS);
    alloc_det_t d[4] = { det(0.30, 0.0, 2),            /* reference class: ignored */
                         det(0.30, 0.60, NUT),         /* off the table */
                         det(0.30, 0.0, NUT), det(0.30, 0.0, NUT) };
    d[3].xyz.z = 0.15;                                /* in the air (a held part) */
    frames(d, 4, 0, 3);
    assert_int_equal(alloc_known(&A), 1);
    assert_true(A.ignored == 9);
    /* Beyond reach of the left arm (0.48 m): never claimed by it. */
    init(ALLOC_BY_CLASS);
    alloc_det_t far[1] = { det(0.55, 0.20, NUT) };
    frames(far, 1, 0, 3);
    int id[2];
    alloc_assign(&A, both, tools, 200000, id);
    assert_int_equal(id[0], -1);
    /* Parts in a bin (near a drop pose) are sorted already: ignored. */
    init(ALLOC_BY_CLASS);
    alloc_det_t inbin[1] = { det(0.218 + 0.05, -0.15, NUT) };
    frames(inbin, 1, 0, 3);
    assert_int_equal(alloc_known(&A), 0);
    /* Capacity: 40 objects 4 cm apart fill the 32 slots, the rest are counted. */
    alloc_params_t cp;
    alloc_from_config(sim_cfg(), &cp);
    cp.bin_half = 0.0;
    alloc_init(&A, &cp);
    alloc_det_t many[40];
    for (int k = 0; k < 40; k++)
        many[k] = det(0.10 + 0.04 * (k % 10), -0.3 + 0.1 * (k / 10), k % 2);
    alloc_update(&A, many, 40, 0);
    assert_int_equal(alloc_known(&A), ALLOC_MAX_TRACKS);
    assert_true(A.overflow == 8);
    /* NULL or negative counts are harmless: nothing read, nothing added or counted. */
    int known0 = alloc_known(&A);
    int64_t ignored0 = (int64_t)A.ignored, overflow0 = (int64_t)A.overflow;
    alloc_update(&A, NULL, 5, 1);
    assert_int_equal(alloc_known(&A), known0);
    assert_true((int64_t)A.ignored == ignored0 && (int64_t)A.overflow == overflow0);
    alloc_update(&A, many, -3, 2);
    assert_int_equal(alloc_known(&A), known0);
    assert_true((int64_t)A.ignored == ignored0 && (int64_t)A.overflow == overflow0);
    /* And a negative count does not clear the tracks either: the next frame of the
     * same parts matches them (no new track, no overflow). */
    alloc_update(&A, many, 40, 3);
    assert_int_equal(alloc_known(&A), known0);
}

/* Each parameter comes from its own key; forget_timeout is never below vanish_timeout;
 * the bins are under the drop poses and the bases where the cell puts them. */
static void test_from_config(void **st)
{
    (void)st;
    duet_config_t cfg = *sim_cfg();
    double *keys[] = { &cfg.control.assoc_radius, &cfg.control.vanish_timeout, &cfg.control.forget_timeout,
                       &cfg.control.retry_cooldown, &cfg.control.reach_max };
    for (unsigned k = 0; k < sizeof keys / sizeof keys[0]; k++)
        *keys[k] = 0.05 + 0.01 * k;
    cfg.control.alloc_mode = CONFIG_ALLOC_NEAREST;
    cfg.control.arm_class[0] = 0;
    cfg.control.arm_class[1] = 1;
    cfg.control.confirm_hits = 7;
    cfg.control.max_retries = 9;
    cfg.control.pick_min = v3(0.1, -0.3, -0.02);
    cfg.control.pick_max = v3(0.6, 0.3, 0.05);
    alloc_params_t p;
    alloc_from_config(&cfg, &p);
    const double got[] = { p.assoc_radius, p.vanish_timeout, p.forget_timeout, p.retry_cooldown,
                           p.reach_max };
    for (unsigned k = 0; k < sizeof got / sizeof got[0]; k++)
        assert_true(got[k] == 0.05 + 0.01 * k);
    assert_true(p.mode == ALLOC_NEAREST && p.arm_class[0] == 0 && p.arm_class[1] == 1);
    assert_true(p.confirm_hits == 7 && p.max_retries == 9);
    assert_true(v3_dist(p.region_min, cfg.control.pick_min) == 0.0);
    assert_true(v3_dist(p.region_max, cfg.control.pick_max) == 0.0);
    cfg.control.forget_timeout = cfg.control.vanish_timeout - 0.01;
    alloc_from_config(&cfg, &p);
    assert_true(p.forget_timeout == cfg.control.vanish_timeout);
    /* The bin footprint: half the inner width plus the wall, from cell.bin_*. */
    cfg.cell.bin_size = 0.2;
    cfg.cell.bin_wall = 0.01;
    alloc_from_config(&cfg, &p);
    assert_true(fabs(p.bin_half - 0.11) < 1e-12);
    /* The shipped cell: bases 0.761 m apart, bins under the drop poses (world xy). */
    alloc_from_config(sim_cfg(), &p);
    for (int i = 0; i < 2; i++) {
        tf_t wb = config_world_from_base(sim_cfg(), i);
        assert_true(v3_dist(p.arm_base[i], wb.t) == 0.0);
        assert_true(v3_dist(p.bin_xy[i], tf_apply(wb, sim_cfg()->arm[i].drop)) == 0.0);
    }
    assert_true(fabs(p.bin_half - 0.075) < 1e-12);   /* 0.14 m inside, 5 mm walls */
    assert_true(fabs(p.arm_base[1].x - p.arm_base[0].x - 0.761) < 1e-9);
}

/* Bin membership is the bin's real footprint (0.14 m square inside, 5 mm walls, edges
 * along world x and y): a part that fell 0.10 m from a drop pose, outside the walls,
 * is on the table and picked (the old 0.12 m radius called it binned and the cell idled
 * with it for ever); one inside the walls is sorted and never picked. */
static void test_bin_footprint(void **st)
{
    (void)st;
    const duet_config_t *cfg = sim_cfg();
    v3_t drop[2];
    for (int i = 0; i < 2; i++)
        drop[i] = tf_apply(config_world_from_base(cfg, i), cfg->arm[i].drop);
    alloc_params_t p;
    alloc_from_config(cfg, &p);
    /* Outside: 0.10 m from the left drop pose toward the table centre (+x, the issue's
     * 0.102 m fall), and 0.10 m along y; just outside the wall's outer edge. */
    const v3_t out[] = { v3(drop[0].x + 0.10, drop[0].y, 0.01), v3(drop[0].x, drop[0].y + 0.10, 0.01),
                         v3(drop[0].x + 0.08, drop[0].y - 0.05, 0.01),
                         v3(drop[1].x - 0.077, drop[1].y, 0.01) };
    const v3_t in[] = { drop[0], v3(drop[0].x + 0.06, drop[0].y - 0.06, 0.01),
                        v3(drop[1].x - 0.074, drop[1].y + 0.074, 0.01), v3(drop[1].x, drop[1].y + 0.03, 0.0) };
    for (unsigned k = 0; k < sizeof out / sizeof out[0]; k++)
        assert_false(alloc_in_bin(&p, out[k]));
    for (unsigned k = 0; k < sizeof in / sizeof in[0]; k++)
        assert_true(alloc_in_bin(&p, in[k]));
    /* Through the tracker: the part beside the left bin is claimed by the left arm (a
     * nut), the one in the bin never is. */
    init(ALLOC_BY_CLASS);
    alloc_det_t beside[1] = { det(drop[0].x + 0.10, drop[0].y, NUT) };
    beside[0].xyz.y = drop[0].y;
    alloc_det_t inside[1] = { det(drop[0].x + 0.05, drop[0].y + 0.02, NUT) };
    frames(beside, 1, 0, 3);
    frames(inside, 1, 200000, 3);
    assert_int_equal(alloc_known(&A), 1);
    int id[2];
    alloc_assign(&A, both, tools, 400000, id);
    const alloc_track_t *t = alloc_get(&A, id[0]);
    assert_non_null(t);
    assert_true(fabs(t->xyz.x - (drop[0].x + 0.10)) < 1e-9);
    assert_int_equal(id[1], -1);
    /* Picked once: after it is placed nothing of it is left to claim. */
    alloc_hold(&A, id[0], 1);
    alloc_done(&A, id[0]);
    alloc_assign(&A, both, tools, 500000, id);
    assert_int_equal(id[0], -1);
    assert_true(A.sorted == 1);
}

/* A part found in a gripper after a restart is that arm's held task: claimed by it,
 * never matched or expired, detections right at it are not a new object, placing it
 * counts; it is pending (as are confirmed and abandoned tracks, not unconfirmed ones). */
static void test_adopt_and_pending(void **st)
{
    (void)st;
    init(ALLOC_BY_CLASS);
    int ab = -1;
    assert_int_equal(alloc_pending(&A, &ab), 0);
    assert_int_equal(ab, 0);
    int id = alloc_adopt(&A, 1, v3(0.45, 0.05, 0.03), 0);
    assert_true(id >= 0);
    assert_int_equal(alloc_claim_of(&A, 1), id);
    const alloc_track_t *t = alloc_get(&A, id);
    assert_non_null(t);
    assert_true(t->held && t->owner == 1 && t->cls == BOLT);
    assert_int_equal(alloc_pending(&A, NULL), 1);
    /* The part itself seen where it hangs: no new track; held: never expires. */
    alloc_det_t d[1] = { det(0.45, 0.05, BOLT) };
    frames(d, 1, 0, 5);
    alloc_expire(&A, 60 * S, NULL);
    assert_int_equal(alloc_known(&A), 1);
    assert_non_null(alloc_get(&A, id));
    /* One unconfirmed sighting elsewhere is not pending yet. */
    alloc_det_t other[1] = { det(0.30, 0.20, NUT) };
    alloc_update(&A, other, 1, 61 * S);
    assert_int_equal(alloc_pending(&A, NULL), 1);
    alloc_update(&A, other, 1, 61 * S + 50000);
    alloc_update(&A, other, 1, 61 * S + 100000);
    assert_int_equal(alloc_pending(&A, NULL), 2);
    alloc_done(&A, id);
    assert_true(A.sorted == 1);
    assert_null(alloc_get(&A, id));
    assert_int_equal(alloc_pending(&A, NULL), 1);
    /* Abandoned after max_retries: still pending (it lies there), counted as given up. */
    int nut = alloc_claim_of(&A, 0);
    int ids[2];
    for (int k = 0; k <= sim_cfg()->control.max_retries; k++) {
        int64_t t_us = 62 * S + k * 10 * S;
        alloc_update(&A, other, 1, t_us);
        alloc_assign(&A, both, tools, t_us, ids);
        nut = ids[0];
        assert_true(nut >= 0);
        alloc_fail(&A, nut, t_us);
    }
    assert_true(alloc_get(&A, nut)->abandoned);
    assert_int_equal(alloc_pending(&A, &ab), 1);
    assert_int_equal(ab, 1);
    assert_int_equal(alloc_known(&A), 0);
    /* No slot free: -1, and placing it (alloc_done(-1)) still counts; a bad arm: -1. */
    init(ALLOC_NEAREST);
    for (int k = 0; k < ALLOC_MAX_TRACKS; k++)
        assert_true(alloc_adopt(&A, k % 2, v3(0.1 + 0.01 * k, 0, 0.1), 0) >= 0);
    assert_int_equal(alloc_get(&A, alloc_claim_of(&A, 0))->cls, -1);   /* class unknown */
    assert_int_equal(alloc_adopt(&A, 0, v3(0.5, 0, 0.1), 0), -1);
    assert_int_equal(alloc_adopt(&A, 2, v3(0.5, 0, 0.1), 0), -1);
    alloc_done(&A, -1);
    assert_true(A.sorted == 1);
}

/* alloc_peek names the track alloc_assign would claim for that arm alone from the same
 * point (the oracle: alloc_assign on a copy), in random scenes of both classes and both
 * modes, and claims nothing itself (the alloc_t is unchanged byte for byte). */
static void test_peek_is_the_next_claim(void **st)
{
    (void)st;
    for (int trial = 0; trial < 400; trial++) {
        init(trial % 2 ? ALLOC_NEAREST : ALLOC_BY_CLASS);
        alloc_det_t d[12];
        int n = 1 + (int)urand(0.0, 11.0);
        for (int k = 0; k < n; k++)
            d[k] = det(urand(0.15, 0.60), urand(-0.20, 0.25), urand(0.0, 1.0) < 0.5 ? BOLT : NUT);
        frames(d, n, 0, 3);
        int arm = trial % 4 < 2 ? 0 : 1;
        v3_t from = v3(urand(0.1, 0.7), urand(-0.2, 0.3), 0.2);
        static alloc_t before, copy;
        before = A;
        int peek = alloc_peek(&A, arm, from, 150000);
        assert_memory_equal(&before, &A, sizeof A);
        copy = A;
        int only[2] = { arm == 0, arm == 1 }, id[2];
        v3_t at[2] = { from, from };
        alloc_assign(&copy, only, at, 150000, id);
        assert_int_equal(peek, id[arm]);
    }
}

#define TESTS(X)                      \
    X(test_peek_is_the_next_claim)    \
    X(test_confirm_then_class_claims) \
    X(test_nearest_free_arm)          \
    X(test_tracking_and_flicker)      \
    X(test_retries_bounded)           \
    X(test_hold_and_done)             \
    X(test_region_reach_capacity)     \
    X(test_from_config)               \
    X(test_bin_footprint)             \
    X(test_adopt_and_pending)
DUET_TEST_MAIN(TESTS)
