/* control: closed-loop pick-and-place of both arms through control_step(), with the
 * real Gen3 Lite kinematics. A kinematic cell stands in for the arms and the camera:
 * each tick the commanded twist (own base) is turned into joint rates by damped least
 * squares and integrated; the gripper moves at a finite speed and stops on a part;
 * a grasped part follows the tool; a part released within a bin's reach counts as
 * sorted. Detections are the parts on the table, with a little noise and flicker.
 * Checks: every part sorted, each by the arm of its class, and the inter-arm distance
 * never below the static part of d_stop. No processes, no bus. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/config.h"
#include "control/control.h"
#include "core/armdist.h"
#include "core/kin.h"
#include "plan/safety.h"
#include "harness/fixture.h"
#include "harness/test_main.h"
#ifdef CYCLE_USE_FW
#include "sim/arm_fw.h"
#endif

static uint64_t rng = 0x1234567887654321ull;
static double urand(double lo, double hi)
{
    rng ^= rng >> 12;
    rng ^= rng << 25;
    rng ^= rng >> 27;
    return lo + (hi - lo) * ((double)((rng * 0x2545F4914F6CDD1Dull) >> 11) * (1.0 / 9007199254740992.0));
}

#define MAXP 8
typedef struct {
    v3_t xyz;        /* world */
    int cls;
    int state;       /* 0 table, 1 held by arm, 2 sorted, 3 dropped wrong */
    int by;          /* arm holding / that sorted it */
    double yaw;
} part_t;

typedef struct {
    duet_config_t cfg;
    control_t *ctl;
    double q[2][6];
    double grip[2];
    double grip_cmd[2];
    part_t parts[MAXP];
    int nparts;
    int64_t t;
    double d_min_seen;
    int ticks_below_dstop;
    int sorted_by_wrong_arm;
    int placed[2];
    /* Forced-conflict scenes: the arm states carry the tool twist (world velocity of the
     * last tick, by FK differences), so the test knows the closing speed the planner
     * sees and can check d_stop against the formula. */
    int send_twist;
    v3_t v_tool[2];
    /* Intruder scene: while set, the right arm ignores its commands and its tool moves
     * at this world velocity (a hand-guided or runaway arm). */
    int intrude;
    v3_t intruder_v;
#ifdef CYCLE_USE_FW
    arm_fw_t fw[2];
#endif
} cell_t;

static void cell_init(cell_t *c, int mode_apf, int alloc_nearest)
{
    memset(c, 0, sizeof *c);
    config_load_or_exit("config/sim.conf", &c->cfg);
    c->cfg.control.mode = mode_apf ? CONFIG_MODE_APF : CONFIG_MODE_IAPF;
    c->cfg.control.alloc_mode = alloc_nearest ? CONFIG_ALLOC_NEAREST : CONFIG_ALLOC_CLASS;
    char err[256];
    c->ctl = control_create(&c->cfg, err, sizeof err);
    assert_non_null(c->ctl);
    /* A folded, tool-down start: the controller brings the tools home first. */
    const double q0[6] = { 0.0, 0.35, 2.1, -1.57, -0.8, 1.57 };
    for (int a = 0; a < 2; a++)
        memcpy(c->q[a], q0, sizeof q0);
#ifdef CYCLE_USE_FW
    arm_fw_params_t fp;
    arm_fw_default_params(&fp);
    for (int a = 0; a < 2; a++)
        arm_fw_init(&c->fw[a], &fp, q0);
#endif
    c->t = 1000000;
    c->d_min_seen = 1e9;
}

static tf_t tool_world(const cell_t *c, int a)
{
    return tf_mul(config_world_from_base(&c->cfg, a), kin_fk(c->q[a], KIN_TOOL_GRIPPER, NULL));
}

static void feed(cell_t *c, int64_t n)
{
    for (int a = 0; a < 2; a++) {
        duet_arm_state_t s;
        memset(&s, 0, sizeof s);
        s.utime = s.feedback_utime = c->t;
        s.seq = n;
        s.arm = (int8_t)a;
        s.link = DUET_ARM_STATE_T_LINK_CONNECTED;
        s.fresh = 1;
        memcpy(s.q, c->q[a], sizeof s.q);
        for (int j = 0; j < 6; j++)
            s.q[j] = ang_wrap(s.q[j]);
        s.gripper = c->grip[a];
        s.fault_text = (char *)"";
        if (c->send_twist) {
            m3_t Rbw = m3_transpose(config_world_from_base(&c->cfg, a).R);
            v3_t vb = m3_apply(Rbw, c->v_tool[a]);
            s.has_twist = 1;
            s.tool_twist[0] = vb.x;
            s.tool_twist[1] = vb.y;
            s.tool_twist[2] = vb.z;
        }
        assert_int_equal(control_feed_arm_state(c->ctl, a, &s, c->t), CONTROL_OK);
    }
    /* Camera at 20 FPS: parts on the table, 1 mm noise, 10 % of sightings missed, and a
     * part under a gripper (within 5 cm, xy) hidden from the overhead camera. */
    if (n % 5 == 0) {
        duet_detection_t d[MAXP];
        int k = 0;
        v3_t tw[2] = { tool_world(c, 0).t, tool_world(c, 1).t };
        for (int i = 0; i < c->nparts; i++) {
            if (c->parts[i].state != 0 || urand(0, 1) < 0.1)
                continue;
            int hidden = 0;
            for (int a = 0; a < 2; a++)
                if (hypot(tw[a].x - c->parts[i].xyz.x, tw[a].y - c->parts[i].xyz.y) < 0.05)
                    hidden = 1;
            if (hidden)
                continue;
            double x = c->parts[i].xyz.x + urand(-0.001, 0.001);  /* x's noise first, then y's */
            double y = c->parts[i].xyz.y + urand(-0.001, 0.001);
            d[k] = harness_detection(c->parts[i].cls, x, y, c->parts[i].xyz.z, 0.015);
            d[k].yaw = c->parts[i].yaw;
            k++;
        }
        duet_detection_list_t dl = harness_detection_list(d, k, 0, 0, 0);
        assert_int_equal(control_feed_detections(c->ctl, &dl, c->t), CONTROL_OK);
    }
}

static void physics(cell_t *c, const control_out_t *o, double dt)
{
    for (int a = 0; a < 2; a++) {
        v3_t before = tool_world(c, a).t;
        double J[6][KIN_NJ], qd[KIN_NJ];
        kin_jacobian(c->q[a], KIN_TOOL_GRIPPER, J);
        v3_t v = v3_from_array(o->twist[a].linear), w = v3_from_array(o->twist[a].angular);
        if (a == 1 && c->intrude) {
            v = m3_apply(m3_transpose(config_world_from_base(&c->cfg, a).R), c->intruder_v);
            w = v3(0, 0, 0);
        }
        /* Cartesian limits of the simulated arm: 0.3 m/s, 0.85 rad/s. */
        assert_true(v3_norm(v) <= 0.3 + 1e-9);
        assert_true(v3_norm(w) <= 0.85 + 1e-9);
#ifdef CYCLE_USE_FW
        /* The simulator's firmware model: twist in, joint speeds out at 1 kHz. */
        (void)J;
        (void)qd;
        arm_fw_twist(&c->fw[a], v, w);
        int sub = (int)(dt / 0.001 + 0.5);
        for (int k = 0; k < sub; k++) {
            double out[KIN_NJ];
            arm_fw_tick(&c->fw[a], c->q[a], c->fw[a].out_qd, 0.001, out);
            for (int j = 0; j < 6; j++)
                c->q[a][j] += out[j] * 0.001;
        }
#else
        safety_joint_rates(J, v, w, qd);
        for (int j = 0; j < 6; j++) {
            double lim = 1.6;
            qd[j] = qd[j] > lim ? lim : (qd[j] < -lim ? -lim : qd[j]);
            c->q[a][j] += qd[j] * dt;
        }
        kin_clamp_to_limits(c->q[a]);
#endif
        c->grip_cmd[a] = o->gripper[a].position;
        /* Gripper: 1 full stroke per second; stops at 0.6 on a part. */
        tf_t tw = tool_world(c, a);
        double target = c->grip_cmd[a];
        int on_part = -1;
        for (int i = 0; i < c->nparts; i++) {
            part_t *p = &c->parts[i];
            if ((p->state == 0 && v3_dist(p->xyz, tw.t) < 0.012) || (p->state == 1 && p->by == a))
                on_part = i;
        }
        if (on_part >= 0 && target > 0.6)
            target = 0.6;
        double step = 1.0 * dt;
        double e = target - c->grip[a];
        c->grip[a] += e > step ? step : (e < -step ? -step : e);
        if (on_part >= 0) {
            part_t *p = &c->parts[on_part];
            if (p->state == 0 && c->grip[a] >= 0.59) {
                p->state = 1;
                p->by = a;
            }
            if (p->state == 1 && c->grip[a] < 0.3) {
                /* Released: in a bin if over one of the drops, else back on the table. */
                for (int b = 0; b < 2; b++) {
                    v3_t drop = tf_apply(config_world_from_base(&c->cfg, b), c->cfg.arm[b].drop);
                    if (hypot(tw.t.x - drop.x, tw.t.y - drop.y) < 0.05) {
                        p->state = 2;
                        c->placed[a]++;
                        if (c->cfg.control.alloc_mode == CONFIG_ALLOC_CLASS && c->cfg.control.arm_class[a] != p->cls)
                            c->sorted_by_wrong_arm++;
                    }
                }
                if (p->state == 1) {
                    p->state = 0;
                    p->xyz = v3(tw.t.x, tw.t.y, 0.01);
                }
            }
            if (p->state == 1)
                p->xyz = tw.t;
        }
        c->v_tool[a] = v3_scale(v3_sub(tw.t, before), 1.0 / dt);
    }
}

static int remaining(const cell_t *c)
{
    int n = 0;
    for (int i = 0; i < c->nparts; i++)
        n += c->parts[i].state != 2;
    return n;
}

/* Runs until every part is sorted or max_ticks pass. Returns the ticks used. */
static int64_t run(cell_t *c, int64_t max_ticks, double *dstop_static)
{
    static control_out_t out;
    double dt = (double)control_period_us(c->ctl) * 1e-6;
    *dstop_static = c->cfg.safety.link_clearance + c->cfg.safety.stopping_distance +
                    c->cfg.safety.position_uncertainty;
    int64_t n;
    for (n = 0; n < max_ticks && remaining(c) > 0; n++) {
        feed(c, n);
        control_step(c->ctl, c->t, c->t, &out);
        if (out.status.d_min >= 0.0 && out.status.d_min < c->d_min_seen)
            c->d_min_seen = out.status.d_min;
        if (out.status.d_min >= 0.0 && out.status.d_min < out.status.d_stop)
            c->ticks_below_dstop++;
        /* At most one lock holder, every tick. */
        assert_false(out.status.arms[0].lock && out.status.arms[1].lock);
        if (getenv("CYCLE_DEBUG") && n % atoi(getenv("CYCLE_DEBUG")) == 0)
            for (int a = 0; a < 2; a++) {
                const duet_arm_plan_t *P = &out.status.arms[a];
                fprintf(stderr, "t=%6.2f %c st=%d obj=%d saf=%d(%s) tool=(%.3f %.3f %.3f) goal=(%.3f %.3f %.3f) err=%.3f yawerr=%.2f v=(%.3f %.3f %.3f) grip=%.2f dmin=%.3f\n",
                        n * 0.01, a ? 'R' : 'L', P->state, P->object_id, P->safety, P->safety_reason,
                        P->tool_xyz[0], P->tool_xyz[1], P->tool_xyz[2], P->goal_xyz[0], P->goal_xyz[1], P->goal_xyz[2],
                        P->pos_err, P->yaw_err, P->v_cmd[0], P->v_cmd[1], P->v_cmd[2], c->grip[a], out.status.d_min);
        if (getenv("CYCLE_DEBUG") && n % atoi(getenv("CYCLE_DEBUG")) == 0)
            for (int a = 0; a < 2; a++)
                fprintf(stderr, "   q%c = %.2f %.2f %.2f %.2f %.2f %.2f\n", a ? 'R' : 'L', c->q[a][0], c->q[a][1], c->q[a][2], c->q[a][3], c->q[a][4], c->q[a][5]);
            }
        physics(c, &out, dt);
        c->t += control_period_us(c->ctl);
    }
    return n;
}

static void add_part(cell_t *c, double x, double y, int cls, double yaw)
{
    part_t *p = &c->parts[c->nparts++];
    p->xyz = v3(x, y, 0.01);
    p->cls = cls;
    p->yaw = yaw;
    p->state = 0;
    p->by = -1;
}

static void report(const char *name, cell_t *c, int64_t ticks)
{
    const control_stats_t *s = control_stats(c->ctl);
    fprintf(stderr, "%s: %lld ticks (%.1f s), placed L%d R%d, remaining %d, d_min %.3f m, "
            "ticks below d_stop %d, safety stop ticks L%lld R%lld, fails %lld, aborts %lld\n",
            name, (long long)ticks, ticks * 0.01, c->placed[0], c->placed[1], remaining(c),
            c->d_min_seen, c->ticks_below_dstop, (long long)s->safety_stops[0],
            (long long)s->safety_stops[1], (long long)s->grasp_failures, (long long)s->aborts);
}

/* Four parts spread over the table (clear of the bins under the drop poses, at
 * y = -0.15), two of each class, some on the "wrong" side. */
static void test_cycle_iapf_class(void **state)
{
    (void)state;
    static cell_t c;
    cell_init(&c, 0, 0);
    add_part(&c, 0.30, 0.05, 1, 0.3);    /* nut, left side */
    add_part(&c, 0.45, 0.00, 0, 1.0);    /* bolt, right side */
    add_part(&c, 0.38, 0.12, 1, -0.5);   /* nut, middle */
    add_part(&c, 0.50, 0.15, 0, 2.0);    /* bolt */
    double dstop0;
    int64_t ticks = run(&c, 60000, &dstop0);
    report("iapf/class", &c, ticks);
    assert_int_equal(remaining(&c), 0);
    assert_int_equal(c.sorted_by_wrong_arm, 0);
    assert_true(c.d_min_seen >= dstop0);
    control_destroy(c.ctl);
}

/* Near-goal conflict: both parts in the middle of the table, close to each other. */
static void test_cycle_near_goal_conflict(void **state)
{
    (void)state;
    static cell_t c;
    cell_init(&c, 0, 0);
    add_part(&c, 0.37, -0.02, 1, 0.0);   /* nut for the left arm */
    add_part(&c, 0.40, 0.03, 0, 0.7);    /* bolt for the right arm */
    double dstop0;
    int64_t ticks = run(&c, 40000, &dstop0);
    report("iapf/conflict", &c, ticks);
    assert_int_equal(remaining(&c), 0);
    assert_true(c.d_min_seen >= dstop0);
    control_destroy(c.ctl);
}

/* The classic APF baseline must complete the same task (the comparison is about how). */
static void test_cycle_apf_nearest(void **state)
{
    (void)state;
    static cell_t c;
    cell_init(&c, 1, 1);
    add_part(&c, 0.30, 0.05, 1, 0.3);
    add_part(&c, 0.45, 0.00, 0, 1.0);
    add_part(&c, 0.38, 0.12, 1, -0.5);
    double dstop0;
    int64_t ticks = run(&c, 60000, &dstop0);
    report("apf/nearest", &c, ticks);
    assert_int_equal(remaining(&c), 0);
    assert_true(c.d_min_seen >= dstop0);
    control_destroy(c.ctl);
}

/* Six parts at random places on the table (seeded): three of each class. */
static void test_cycle_random_six(void **state)
{
    (void)state;
    static cell_t c;
    const char *seed = getenv("CYCLE_SEED");
    int runs = getenv("CYCLE_RUNS") ? atoi(getenv("CYCLE_RUNS")) : 1;
    int failed = 0;
    for (int r = 0; r < runs; r++) {
        rng = 0x9E3779B97F4A7C15ull ^ (uint64_t)((seed ? atoi(seed) : 7) + r * 7919);
        cell_init(&c, 0, 0);
        for (int k = 0; k < 6; k++) {
            double x, y;
            int ok;
            do {
                /* Keep parts 5 cm apart and within reach of both bases. */
                x = urand(0.22, 0.54);
                y = urand(-0.20, 0.20);
                /* Within tool-down reach (control.reach_max_m) of its class's arm. */
                ok = (k % 2 == 1) ? hypot(x, y) < 0.46 : hypot(0.761 - x, y) < 0.46;
                /* Clear of the bins (cell.bin_size_m square footprints under the drops). */
                if (hypot(x - 0.218, y + 0.15) < 0.14 || hypot(x - 0.543, y + 0.15) < 0.14)
                    ok = 0;
                for (int j = 0; j < c.nparts; j++)
                    if (hypot(c.parts[j].xyz.x - x, c.parts[j].xyz.y - y) < 0.05)
                        ok = 0;
            } while (!ok);
            add_part(&c, x, y, k % 2, urand(-3.0, 3.0));
        }
        double dstop0;
        int64_t ticks = run(&c, 120000, &dstop0);
        report("iapf/random6", &c, ticks);
        if (remaining(&c) != 0 || c.d_min_seen < dstop0)
            failed++;
        control_destroy(c.ctl);
    }
    assert_int_equal(failed, 0);
}

/* ------------------------------------------------------------- forced conflict scenes */

/* What a forced-conflict scene saw. */
typedef struct {
    int    slow_ticks;        /* arm-ticks at SLOW for separation, with 0 < scale < 1 */
    int    stop_ticks;        /* arm-ticks at STOP for separation */
    int    stop_approach;     /* arm-ticks stopped for separation yet commanded closer */
    int    stop_too_fast;     /* arm-ticks stopped for separation faster than retreat_speed */
    int    stop_holder;       /* arm-ticks stopped for separation while holding the lock */
    int    stop_holder_moving;/* of those: commanded any motion (the holder may not back away) */
    double max_v_close;       /* m/s, largest closing speed the arm states reported */
    double max_dstop_err;     /* m, largest |status d_stop - formula| */
    double max_dstop;         /* m, largest d_stop reported */
    int64_t intrude_at;       /* tick the right arm starts to intrude (-1: never) */
    int     intrude_on_grip;  /* 1: it starts when the left arm, holding the lock, is in GRIP */
} conflict_t;

/* d_stop = C + v_rel (T_r + T_s) + S_s + Z (docs/paper.md, safety section; ISO/TS 15066
 * 5.5.4), written out here from the config so the test does not trust safety_d_stop. */
static double dstop_formula(const duet_config_t *cfg, double v_rel)
{
    return cfg->safety.link_clearance + (v_rel > 0.0 ? v_rel : 0.0) *
           (cfg->safety.reaction_time + cfg->safety.stopping_time) +
           cfg->safety.stopping_distance + cfg->safety.position_uncertainty;
}

/* Both arms' goals on one point between the bases: each arm's home (own base) is set
 * to world (x, y, z), and with no parts on the table home is the goal. norep: no
 * repulsion (charge_obs 0), so only the safety layer keeps the arms apart. */
/* The planner made anew from c->cfg (after a test changed it). */
static void control_remake(cell_t *c)
{
    control_destroy(c->ctl);
    char err[256];
    c->ctl = control_create(&c->cfg, err, sizeof err);
    assert_non_null(c->ctl);
}

/* cell_init's cell (sim.conf's allocation, by class) with both homes at (x, y, z)
 * world, the obstacle charge off when norep, twists sent. The folded start reaches the
 * homes within a second. */
static void conflict_init(cell_t *c, int mode_apf, double x, double y, double z, int norep)
{
    cell_init(c, mode_apf, 0);
    if (norep)
        c->cfg.control.charge_obs = 0.0;
    for (int a = 0; a < 2; a++)
        c->cfg.arm[a].home = tf_apply(tf_inverse(config_world_from_base(&c->cfg, a)), v3(x, y, z));
    control_remake(c);
    c->send_twist = 1;
}

static void run_conflict(cell_t *c, int64_t ticks, conflict_t *r)
{
    static control_out_t out;
    int64_t intrude_at = r->intrude_at;
    int intrude_on_grip = r->intrude_on_grip;
    memset(r, 0, sizeof *r);
    r->intrude_at = intrude_at;
    r->intrude_on_grip = intrude_on_grip;
    double dt = (double)control_period_us(c->ctl) * 1e-6;
    for (int64_t n = 0; n < ticks; n++) {
        feed(c, n);
        control_step(c->ctl, c->t, c->t, &out);
        const duet_planner_status_t *S = &out.status;
        if (S->d_min >= 0.0 && S->d_min < c->d_min_seen)
            c->d_min_seen = S->d_min;
        if (S->d_min >= 0.0 && S->d_min < S->d_stop)
            c->ticks_below_dstop++;
        assert_false(S->arms[0].lock && S->arms[1].lock);
        /* The closing speed from the twists this tick's arm states carried, along the
         * unit vector from the right arm's closest point to the left's. */
        v3_t cl = v3_from_array(S->closest_xyz_left), cr = v3_from_array(S->closest_xyz_right);
        v3_t away = v3_sub(cl, cr);
        double dn = v3_norm(away);
        if (S->d_min > 0.01 && dn > 1e-6) {
            away = v3_scale(away, 1.0 / dn);
            double v_close = -v3_dot(v3_sub(c->v_tool[0], c->v_tool[1]), away);
            if (v_close > r->max_v_close)
                r->max_v_close = v_close;
            double e = fabs(S->d_stop - dstop_formula(&c->cfg, v_close));
            if (e > r->max_dstop_err)
                r->max_dstop_err = e;
            if (S->d_stop > r->max_dstop)
                r->max_dstop = S->d_stop;
            for (int a = 0; a < 2; a++) {
                const duet_arm_plan_t *P = &S->arms[a];
                v3_t v = v3_from_array(P->v_cmd);
                v3_t away_a = a == 0 ? away : v3_scale(away, -1.0);
                if (P->safety == 1 && strcmp(P->safety_reason, "separation below d_slow") == 0 &&
                    P->speed_scale > 0.0 && P->speed_scale < 1.0)
                    r->slow_ticks++;
                if (P->safety == 2 && strcmp(P->safety_reason, "separation below d_stop") == 0) {
                    r->stop_ticks++;
                    if (v3_dot(v, away_a) < -1e-9)
                        r->stop_approach++;
                    if (v3_norm(v) > c->cfg.safety.retreat_speed + 1e-9)
                        r->stop_too_fast++;
                    if (P->lock) {
                        r->stop_holder++;
                        if (v3_norm(v) != 0.0 || v3_norm(v3_from_array(P->w_cmd)) != 0.0)
                            r->stop_holder_moving++;
                    }
                }
            }
        }
        if (c->intrude) {
            /* The right tool heads for the left tool at 0.15 m/s until the centre lines
             * are 3 cm inside the static d_stop, then holds still. */
            v3_t to = v3_sub(tool_world(c, 0).t, tool_world(c, 1).t);
            double dstop0 = dstop_formula(&c->cfg, 0.0);
            c->intruder_v = S->d_min > dstop0 - 0.03 ? v3_scale(v3_unit_or(to, v3(0, 0, 0)), 0.15) : v3(0, 0, 0);
        }
        physics(c, &out, dt);
        c->t += control_period_us(c->ctl);
        if (n == r->intrude_at || (r->intrude_on_grip && S->arms[0].lock && S->arms[0].state == DUET_ARM_PLAN_T_STATE_GRIP))
            c->intrude = 1;
    }
}

static void conflict_report(const char *name, cell_t *c, const conflict_t *r)
{
    const control_stats_t *s = control_stats(c->ctl);
    fprintf(stderr, "%s: d_min %.3f m, ticks below d_stop %d, slow arm-ticks %d, stop arm-ticks %d "
            "(approaching %d, too fast %d), safety stops L%lld R%lld, max closing %.3f m/s, "
            "max d_stop %.3f m, d_stop error %.2e m\n",
            name, c->d_min_seen, c->ticks_below_dstop, r->slow_ticks, r->stop_ticks,
            r->stop_approach, r->stop_too_fast, (long long)s->safety_stops[0],
            (long long)s->safety_stops[1], r->max_v_close, r->max_dstop, r->max_dstop_err);
}

/* What every forced conflict must show: the arms came inside d_slow and were slowed
 * there, reached d_stop and were stopped there (only backing away, at most
 * retreat_speed), never went below d_stop, and d_stop followed the closing speed. */
static void conflict_check(cell_t *c, const conflict_t *r, double min_v_close)
{
    const control_stats_t *s = control_stats(c->ctl);
    double dstop0 = dstop_formula(&c->cfg, 0.0);
    assert_true(c->d_min_seen < dstop0 + c->cfg.safety.slow_margin);   /* inside d_slow */
    assert_int_equal(c->ticks_below_dstop, 0);
    assert_true(c->d_min_seen >= dstop0);
    (void)s;
    assert_true(r->slow_ticks > 0);
    assert_int_equal(r->stop_approach, 0);
    assert_int_equal(r->stop_too_fast, 0);
    /* d_stop wired to the closing speed: the arms closed fast enough that the dynamic
     * part of d_stop mattered, and the reported d_stop is the formula's every tick. */
    assert_true(r->max_v_close > min_v_close);
    assert_true(r->max_dstop > dstop0 + min_v_close * (c->cfg.safety.reaction_time + c->cfg.safety.stopping_time));
    assert_true(r->max_dstop_err < 1e-6);
}

/* A forced conflict of 1500 ticks (conflict_init's arguments), reported as name and
 * checked (conflict_check with min_v_close m/s). */
static void same_goal_conflict(const char *name, int mode_apf, double x, double y, double z, int norep,
                               double min_v_close)
{
    static cell_t c;
    conflict_t r = { .intrude_at = -1 };
    conflict_init(&c, mode_apf, x, y, z, norep);
    run_conflict(&c, 1500, &r);
    conflict_report(name, &c, &r);
    conflict_check(&c, &r, min_v_close);
    control_destroy(c.ctl);
}

/* Both goals on the table's centre line, no repulsion: only the safety layer. */
static void test_conflict_same_goal_norep(void **state)
{
    (void)state;
    same_goal_conflict("conflict/same-goal/no-repulsion", 0, 0.38, 0.0, 0.20, 1, 0.1);
}

/* The same with the classic APF's repulsion on: the field does not keep them out of
 * d_slow on its own when the goals coincide. */
static void test_conflict_same_goal_apf(void **state)
{
    (void)state;
    same_goal_conflict("conflict/same-goal/apf", 1, 0.38, 0.05, 0.15, 0, 0.04);
}

/* The right arm runs into the left one (it ignores its commands from 4 s on) and
 * pushes 3 cm inside d_stop: the left arm must stop there, only backing away at no more
 * than retreat_speed, and both arms' commands must be stops. */
static void test_conflict_intruder_stop(void **state)
{
    (void)state;
    static cell_t c;
    conflict_t r = { .intrude_at = 400 };
    conflict_init(&c, 0, 0.0, 0.0, 0.0, 0);
    c.cfg.arm[0].home = v3(0.33, 0.0, 0.20);    /* left: a goal on the centre line */
    control_remake(&c);
    run_conflict(&c, 1200, &r);
    conflict_report("conflict/intruder", &c, &r);
    const control_stats_t *s = control_stats(c.ctl);
    double dstop0 = dstop_formula(&c.cfg, 0.0);
    assert_true(c.d_min_seen < dstop0 - 0.02);
    assert_true(c.ticks_below_dstop > 0);
    assert_true(r.slow_ticks > 0);
    /* Every tick below d_stop is a separation stop for both arms. */
    assert_true(r.stop_ticks >= 2 * c.ticks_below_dstop);
    assert_true(s->safety_stops[0] >= c.ticks_below_dstop);
    assert_true(s->safety_stops[1] >= c.ticks_below_dstop);
    assert_int_equal(r.stop_approach, 0);
    assert_int_equal(r.stop_too_fast, 0);
    assert_true(r.max_dstop_err < 1e-6);
    control_destroy(c.ctl);
}

/* The same intrusion while the left arm holds the priority lock (it is picking a nut
 * on the centre line; the intruder sets off when the holder begins GRIP there, as a
 * fixed tick would find a fast cell's holder gone): the holder is stopped outright, no
 * backing away. */
static void test_conflict_intruder_lock_holder(void **state)
{
    (void)state;
    static cell_t c;
    conflict_t r = { .intrude_at = -1, .intrude_on_grip = 1 };
    conflict_init(&c, 0, 0.0, 0.0, 0.0, 0);
    config_load_or_exit("config/sim.conf", &c.cfg);   /* the published homes back */
    control_remake(&c);
    add_part(&c, 0.33, 0.02, 1, 0.0);         /* a nut: the left arm's class */
    run_conflict(&c, 1200, &r);
    conflict_report("conflict/intruder/lock-holder", &c, &r);
    fprintf(stderr, "  lock holder stopped %d ticks, moving on %d of them\n", r.stop_holder, r.stop_holder_moving);
    assert_true(c.ticks_below_dstop > 0);
    assert_true(r.stop_holder > 0);
    assert_int_equal(r.stop_holder_moving, 0);
    assert_int_equal(r.stop_approach, 0);
    control_destroy(c.ctl);
}

#define TESTS(X)                          \
    X(test_cycle_iapf_class)              \
    X(test_cycle_near_goal_conflict)      \
    X(test_cycle_apf_nearest)             \
    X(test_cycle_random_six)              \
    X(test_conflict_same_goal_norep)      \
    X(test_conflict_same_goal_apf)        \
    X(test_conflict_intruder_stop)        \
    X(test_conflict_intruder_lock_holder)
DUET_TEST_MAIN(TESTS)
