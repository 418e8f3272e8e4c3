/* iapf: each force term against its formula (paper Eq. 12-17), charges, the APF
 * baseline, saturation and rate limit, z constraints, the velocity estimator, each
 * parameter from its own config key (values only in config/common.conf), and the Lyapunov property of the lock holder's
 * closed loop (docs/paper.md section 7). */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <string.h>

#include "common/config.h"
#include "plan/iapf.h"

#define PLAN_FIXTURE_SEED 0x9E3779B97F4A7C15ull /* this test's own sequence */
#include "plan_fixture.h"
#include "harness/test_main.h"


#define EPS 1e-9
static void near3(v3_t a, v3_t b, double tol)
{
    assert_true(fabs(a.x - b.x) <= tol && fabs(a.y - b.y) <= tol && fabs(a.z - b.z) <= tol);
}

static const iapf_charges_t all_on = { 0.1, 0.01, 0.01, 1.0, 0 };  /* paper: c_goal, c_obs */
static const iapf_charges_t holder = { 0.1, 0.0, 0.0, 1.0, 1 };

static iapf_input_t input(void)
{
    iapf_input_t in;
    in.r = v3(0.3, 0.0, 0.2);
    in.goal = v3(0.3, 0.4, 0.2);     /* 0.4 m along +y */
    in.home = v3(0.0, 0.0, 0.2);     /* 0.3 m along -x */
    in.v = v3(0.1, 0.0, 0.0);
    in.d_min = 0.25;
    in.away = v3(0.0, 0.0, 1.0);
    return in;
}

/* A lone arm (no other arm: d_min < 0) starting at rest at home, after 30 s of the
 * closed loop at 100 Hz (the command integrated as the arm's velocity). */
static iapf_input_t settle(const iapf_params_t *p, const iapf_charges_t *c, v3_t home, v3_t goal)
{
    iapf_input_t in;
    in.r = home;
    in.home = home;
    in.goal = goal;
    in.v = v3(0, 0, 0);
    in.d_min = -1;
    in.away = v3(0, 0, 0);
    v3_t vcmd = v3(0, 0, 0);
    for (int k = 0; k < 3000; k++) {
        vcmd = iapf_command(p, c, &in, NULL, vcmd, 0.01, NULL, NULL);
        in.r = v3_axpy(0.01, vcmd, in.r);
        in.v = vcmd;
    }
    return in;
}


/* The paper's force law alone: no braking floor, repulsion along `away` as it is. */
static void paper_terms(iapf_params_t *p)
{
    p->braking = 0;
    p->rep_horizontal = 0;
}

/* The configured parameters under the paper's force law (paper_terms). */
static iapf_params_t paper_params(void)
{
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    paper_terms(&p);
    return p;
}

static void test_terms_exact(void **st)
{
    (void)st;
    iapf_params_t p = paper_params();
    iapf_input_t in = input();
    iapf_forces_t f;
    iapf_forces(&p, &all_on, &in, &f);
    double ka = 5e4 * 0.1, kh = 6e5 * 0.01, kr = 3000 * 0.01;
    near3(f.f_att, v3(0, ka * (exp(0.4) - 1.0), 0), 1e-9);          /* Eq. 12 */
    near3(f.f_rep, v3(0, 0, kr / pow(0.25, 2.3)), 1e-9);            /* Eq. 13 */
    near3(f.f_home, v3(-kh * (exp(0.3) - 1.0), 0, 0), 1e-9);        /* Eq. 14 */
    near3(f.f_damp, v3(-100.0 * 0.1, 0, 0), 1e-12);                 /* Eq. 15 */
    v3_t sum = v3_add(v3_add(f.f_att, f.f_rep), v3_add(f.f_home, f.f_damp));
    near3(f.f_total, sum, 1e-9);                                    /* Eq. 16 */
    near3(f.v_raw, v3_scale(sum, 1.0 / 4000.0), 1e-12);             /* Eq. 17 */
    /* The numbers behind the tuning: 0.4 m from the goal the attraction alone asks
     * for 0.61 m/s (saturated to 0.3), 1 cm from it 1.26 cm/s. */
    assert_true(fabs(v3_norm(f.f_att) / 4000.0 - 0.6148) < 1e-3);
}

static void test_charges_and_holder(void **st)
{
    (void)st;
    iapf_params_t p = paper_params();
    iapf_input_t in = input();
    iapf_forces_t f;
    iapf_forces(&p, &holder, &in, &f);
    near3(f.f_rep, v3(0, 0, 0), 0);
    near3(f.f_home, v3(0, 0, 0), 0);
    near3(f.f_total, v3_add(f.f_att, f.f_damp), 1e-12);
    iapf_charges_t none = { 0, 0, 0, 0, 0 };
    iapf_forces(&p, &none, &in, &f);
    near3(f.f_total, v3(0, 0, 0), 0);
    /* Unknown d_min (< 0): no repulsion even with the charge on. */
    in.d_min = -1.0;
    iapf_forces(&p, &all_on, &in, &f);
    near3(f.f_rep, v3(0, 0, 0), 0);
    /* Below d_floor repulsion stays at its d_floor value. */
    in.d_min = 1e-9;
    iapf_forces(&p, &all_on, &in, &f);
    assert_true(fabs(f.f_rep.z - 30.0 / pow(p.d_floor, 2.3)) < 1e-6);
    /* At the goal the attraction is exactly zero (no NaN from u(0)). */
    in = input();
    in.goal = in.r;
    iapf_forces(&p, &all_on, &in, &f);
    near3(f.f_att, v3(0, 0, 0), 0);
}

static void test_apf_mode(void **st)
{
    (void)st;
    iapf_params_t p = paper_params();
    p.mode = IAPF_MODE_APF;
    iapf_input_t in = input();
    in.d_min = 0.1;
    iapf_forces_t f;
    iapf_forces(&p, &all_on, &in, &f);
    near3(f.f_att, v3(0, 5000.0 * 0.4, 0), 1e-9);                          /* quadratic well */
    near3(f.f_rep, v3(0, 0, 30.0 * (1 / 0.1 - 1 / 0.3) / 0.01), 1e-9);    /* FIRAS */
    near3(f.f_home, v3(0, 0, 0), 0);                                      /* no home term */
    in.d_min = 0.31;
    iapf_forces(&p, &all_on, &in, &f);
    near3(f.f_rep, v3(0, 0, 0), 0);                                       /* beyond rho_0 */
    iapf_potential_t V = iapf_potential(&p, &all_on, &in);
    assert_true(fabs(V.att - 0.5 * 5000 * 0.16) < 1e-9);
    assert_true(V.rep == 0.0 && V.home == 0.0);
}

static void test_potentials(void **st)
{
    (void)st;
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    iapf_input_t in = input();
    iapf_potential_t V = iapf_potential(&p, &all_on, &in);
    assert_true(fabs(V.att - 5000 * (exp(0.4) - 1)) < 1e-9);
    assert_true(fabs(V.rep - 30 / pow(0.25, 2.3)) < 1e-9);
    assert_true(fabs(V.home - 6000 * (exp(0.3) - 1)) < 1e-9);
    assert_true(fabs(V.total - V.att - V.rep - V.home) < 1e-9);
    in.r.x = NAN;
    V = iapf_potential(&p, &all_on, &in);
    assert_true(V.total == 0.0);
}

static void test_nonfinite_inputs(void **st)
{
    (void)st;
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    double bad[] = { NAN, INFINITY, -INFINITY };
    for (int k = 0; k < 3; k++)
        for (int field = 0; field < 6; field++) {
            iapf_input_t in = input();
            switch (field) {
            case 0: in.r.y = bad[k]; break;
            case 1: in.goal.z = bad[k]; break;
            case 2: in.home.x = bad[k]; break;
            case 3: in.v.x = bad[k]; break;
            case 4: in.d_min = bad[k]; break;
            default: in.away.y = bad[k]; break;
            }
            iapf_forces_t f;
            v3_t v = iapf_command(&p, &all_on, &in, NULL, v3(0, 0, 0), 0.01, NULL, &f);
            assert_true(v3_isfinite(v) && v3_norm(v) == 0.0);
            assert_true(v3_isfinite(f.f_total));
        }
    /* Huge distances: exponentials clamped, still finite and saturated. */
    iapf_input_t in = input();
    in.goal = v3(1e6, 0, 0);
    v3_t v = iapf_command(&p, &all_on, &in, NULL, v3(0, 0, 0), 0.0, NULL, NULL);
    assert_true(v3_isfinite(v) && fabs(v3_norm(v) - 0.3) < 1e-12);
}

static void test_saturation_rate(void **st)
{
    (void)st;
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    v3_t v = iapf_saturate(&p, v3(3, 4, 0), v3(0, 0, 0), 0.0);
    near3(v, v3(0.18, 0.24, 0), 1e-12);                  /* |v| = 0.3, same direction */
    v = iapf_saturate(&p, v3(0.3, 0, 0), v3(0, 0, 0), 0.01);
    near3(v, v3(0.004, 0, 0), 1e-12);                    /* 0.4 m/s^2 * 10 ms */
    v = iapf_saturate(&p, v3(0.1, 0, 0), v3(0.1, 0.001, 0), 0.01);
    near3(v, v3(0.1, 0, 0), 1e-12);                      /* small change passes */
    for (int i = 0; i < 1000; i++) {
        v3_t prev = v3(urand(-0.2, 0.2), urand(-0.2, 0.2), urand(-0.2, 0.2));
        v3_t want = v3(urand(-2, 2), urand(-2, 2), urand(-2, 2));
        v3_t out = iapf_saturate(&p, want, prev, 0.01);
        assert_true(v3_norm(out) <= 0.3 + 1e-12);
        assert_true(v3_norm(v3_sub(out, v3_clamp_norm(prev, 0.3))) <= 0.004 + 1e-9 ||
                    v3_norm(prev) > 0.3);
    }
}

static void test_zconstraints(void **st)
{
    (void)st;
    iapf_zcon_t z = { IAPF_Z_FLOOR, 0.10, 0.0, 2.0, 0.05, 0.0, 0.0, 0.0 };
    v3_t v = iapf_zconstrain(&z, 0.12, v3(0.1, 0, -0.2));
    near3(v, v3(0.1, 0, -0.2), 0);                       /* above the floor: free */
    v = iapf_zconstrain(&z, 0.09, v3(0.1, 0, -0.2));
    near3(v, v3(0.1, 0, 0.02), 1e-12);                   /* below: climbs back, 2 /s */
    z.kind = IAPF_Z_BAND;
    z.z_lo = 0.01;
    z.z_hi = 0.02;
    v = iapf_zconstrain(&z, 0.015, v3(0, 0, -0.1));
    near3(v, v3(0, 0, -0.1), 0);                         /* inside: free */
    v = iapf_zconstrain(&z, 0.01, v3(0, 0, -0.1));
    near3(v, v3(0, 0, 0), 0);                            /* on the edge: held */
    v = iapf_zconstrain(&z, 0.03, v3(0.05, 0, 0.1));
    near3(v, v3(0.05, 0, 2.0 * (0.015 - 0.03)), 1e-12);  /* outside: back to the middle */
    z.kind = IAPF_Z_LIFT;
    z.z_lo = 0.01;
    z.z_hi = 0.16;
    v = iapf_zconstrain(&z, 0.01, v3(0.2, 0.1, 0.0));
    assert_true(v.x == 0.0 && v.y == 0.0 && v.z >= 0.05);  /* at grasp height: straight up */
    v = iapf_zconstrain(&z, 0.085, v3(0.2, 0.1, 0.0));
    near3(v, v3(0.1, 0.05, fmax(0.05, 2.0 * (0.16 - 0.085))), 1e-12);
    v = iapf_zconstrain(&z, 0.17, v3(0.2, 0.1, -0.01));
    near3(v, v3(0.2, 0.1, -0.01), 0);                    /* clear: unchanged */
}

static void test_velocity_estimator(void **st)
{
    (void)st;
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    iapf_vel_t e;
    iapf_vel_reset(&e);
    /* Constant 0.1 m/s along x sampled at 50 Hz: the filter converges to it. */
    v3_t v = v3(0, 0, 0);
    for (int k = 0; k < 100; k++)
        v = iapf_vel_update(&e, &p, v3(0.1 * k * 0.02, 0, 0), (int64_t)k * 20000, NULL);
    near3(v, v3(0.1, 0, 0), 1e-9);
    /* First step response: exactly lpf * raw. */
    iapf_vel_reset(&e);
    iapf_vel_update(&e, &p, v3(0, 0, 0), 0, NULL);
    v = iapf_vel_update(&e, &p, v3(0.002, 0, 0), 20000, NULL);
    near3(v, v3(0.3 * 0.1, 0, 0), 1e-12);
    /* Same timestamp again: unchanged. Non-finite: unchanged. */
    v3_t w = iapf_vel_update(&e, &p, v3(1, 1, 1), 20000, NULL);
    near3(w, v, 0);
    w = iapf_vel_update(&e, &p, v3(NAN, 0, 0), 40000, NULL);
    near3(w, v, 0);
    /* Reported twist wins. */
    v3_t tw = v3(0.01, -0.02, 0.03);
    w = iapf_vel_update(&e, &p, v3(5, 5, 5), 60000, &tw);
    near3(w, tw, 0);
}

/* Each parameter comes from its own key: every key set to a distinct value shows in
 * its own field. */
static void test_from_config(void **st)
{
    (void)st;
    duet_config_t cfg = *sim_cfg();
    double *keys[] = { &cfg.control.k_att, &cfg.control.k_rep, &cfg.control.k_home, &cfg.control.k_damp,
                       &cfg.control.eta, &cfg.control.s, &cfg.control.d_floor, &cfg.control.apf_d0,
                       &cfg.control.vel_lpf, &cfg.limits.linear, &cfg.limits.linear_accel };
    for (unsigned k = 0; k < sizeof keys / sizeof keys[0]; k++)
        *keys[k] = 0.5 + 0.01 * k;
    cfg.control.mode = CONFIG_MODE_APF;
    iapf_params_t p;
    iapf_from_config(&cfg, &p);
    const double got[] = { p.k_att, p.k_rep, p.k_home, p.k_damp, p.eta, p.s, p.d_floor, p.apf_d0,
                           p.vel_lpf, p.v_max, p.a_max };
    for (unsigned k = 0; k < sizeof got / sizeof got[0]; k++)
        assert_true(got[k] == 0.5 + 0.01 * k);
    assert_true(p.mode == IAPF_MODE_APF);
    /* The shipped configuration is usable; a broken one is refused. */
    iapf_from_config(sim_cfg(), &p);
    assert_int_equal(iapf_params_check(&p), 0);
    assert_true(p.mode == IAPF_MODE_IAPF);
    iapf_params_t bad = p;
    bad.s = 0.0;
    assert_int_equal(iapf_params_check(&bad), -1);
    bad = p;
    bad.apf_d0 = bad.d_floor;
    assert_int_equal(iapf_params_check(&bad), -1);
}

/* Lyapunov (docs/paper.md section 7): the lock holder moves under attraction + damping only;
 * along its closed-loop point-mass trajectory V = V_att must strictly decrease every
 * tick until the goal is reached, for random starts and goals, from rest, with the
 * 0.3 m/s saturation and the 0.4 m/s^2 rate limit in the loop, in both modes. */
static void lyapunov_mode(iapf_mode_t mode)
{
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    p.mode = mode;
    const double dt = 0.01;
    for (int trial = 0; trial < 200; trial++) {
        iapf_input_t in;
        in.r = v3(urand(-0.4, 0.4), urand(-0.4, 0.4), urand(0.02, 0.5));
        in.goal = v3(urand(-0.4, 0.4), urand(-0.4, 0.4), urand(0.02, 0.5));
        in.home = v3(0.165, -0.07, 0.2);
        in.v = v3(0, 0, 0);
        in.d_min = urand(0.05, 0.5);   /* present, but the holder's charge ignores it */
        in.away = v3(1, 0, 0);
        v3_t vcmd = v3(0, 0, 0);
        double V = iapf_potential(&p, &holder, &in).total;
        int reached = 0;
        for (int k = 0; k < 20000 && !reached; k++) {
            vcmd = iapf_command(&p, &holder, &in, NULL, vcmd, dt, NULL, NULL);
            in.r = v3_axpy(dt, vcmd, in.r);
            in.v = vcmd;                       /* an ideal arm tracks the command */
            double Vn = iapf_potential(&p, &holder, &in).total;
            if (v3_dist(in.r, in.goal) < 1e-3) {
                reached = 1;
                break;
            }
            /* Strict decrease, except on the very first tick from rest where the rate
             * limit may keep the step at zero length. */
            if (k > 0)
                assert_true(Vn < V);
            else
                assert_true(Vn <= V);
            V = Vn;
        }
        assert_true(reached);
    }
}

static void test_lyapunov_iapf(void **st) { (void)st; lyapunov_mode(IAPF_MODE_IAPF); }
static void test_lyapunov_apf(void **st) { (void)st; lyapunov_mode(IAPF_MODE_APF); }

/* The non-holder's three-way equilibrium: with goal and home on a line and no
 * repulsion, the arm settles where k_a (e^a - 1) = k_h (e^b - 1), a + b = D. */
static void test_three_way_equilibrium(void **st)
{
    (void)st;
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    iapf_charges_t c = { 0.1, 0.0, 0.01, 1.0, 0 };
    iapf_input_t in = settle(&p, &c, v3(0.0, 0.0, 0.2), v3(0.4, 0.0, 0.2));
    double a = 0.4 - in.r.x, b = in.r.x;
    assert_true(fabs(5000 * expm1(a) - 6000 * expm1(b) - 100 * v3_norm(in.v)) < 1.0);
    assert_true(b > 0.17 && b < 0.2);     /* home slightly stronger: nearer home */
    assert_true(v3_norm(in.v) < 1e-4);
}

/* The braking floor (iapf.h): for the holder only, s min(sqrt(2 a_b d), k_g d) where that
 * exceeds the law, along u(g - r); a closed loop from rest reaches the goal without
 * overshoot, and in less than half the paper law's time. */
static void test_braking_floor(void **st)
{
    (void)st;
    iapf_params_t p, q;
    iapf_from_config(sim_cfg(), &p);
    assert_true(p.braking == 1 && fabs(p.brake_accel - 0.3) < 1e-12 && fabs(p.goal_gain - 8.0) < 1e-12);
    q = p;
    paper_terms(&q);
    iapf_input_t in = input();
    iapf_forces_t f, g;
    const double ds[] = { 0.001, 0.004, 0.01, 0.05, 0.1, 0.4 };
    for (int k = 0; k < 6; k++) {
        in.goal = v3(0.3, ds[k], 0.2);
        iapf_forces(&p, &holder, &in, &f);
        iapf_forces(&q, &holder, &in, &g);
        double law = 5e4 * 0.1 * expm1(ds[k]);
        double floor_ = 4000.0 * fmin(sqrt(2 * 0.3 * ds[k]), 8.0 * ds[k]);
        near3(f.f_att, v3(0, fmax(law, floor_), 0), 1e-9 * fmax(law, floor_));
        near3(g.f_att, v3(0, law, 0), 1e-9 * law);
        /* Not for a waiting arm (brake 0: the paper's equilibria), even one alone. */
        iapf_forces(&p, &all_on, &in, &f);
        near3(f.f_att, v3(0, law, 0), 1e-9 * law);
        iapf_charges_t alone = holder;
        alone.brake = 0;
        iapf_forces(&p, &alone, &in, &f);
        near3(f.f_att, v3(0, law, 0), 1e-9 * law);
    }
    /* Closed loop, an ideal arm, 0.3 m from rest: braking reaches 1 mm sooner. */
    double t_reach[2] = { 0, 0 }, overshoot = 0;
    for (int m = 0; m < 2; m++) {
        const iapf_params_t *pp = m ? &q : &p;
        in.r = v3(0.3, 0.0, 0.2);
        in.goal = v3(0.3, 0.3, 0.2);
        in.v = v3(0, 0, 0);
        v3_t v = v3(0, 0, 0);
        for (int k = 0; k < 3000 && t_reach[m] == 0; k++) {
            v = iapf_command(pp, &holder, &in, NULL, v, 0.01, NULL, NULL);
            in.r = v3_axpy(0.01, v, in.r);
            in.v = v;
            if (m == 0)
                overshoot = fmax(overshoot, in.r.y - in.goal.y);
            if (v3_dist(in.r, in.goal) < 1e-3)
                t_reach[m] = (k + 1) * 0.01;
        }
    }
    assert_true(t_reach[0] > 0 && t_reach[1] > 0);
    assert_true(t_reach[0] < 0.5 * t_reach[1]);
    assert_true(t_reach[0] < 0.3 / 0.3 + 0.3 / 0.3 + 0.5);  /* near rest-to-rest at the limits */
    assert_true(overshoot < 1e-3);
}

/* Horizontal repulsion (iapf.h): the horizontal part of `away`, at the full magnitude;
 * a vertical `away` gives none. */
static void test_horizontal_repulsion(void **st)
{
    (void)st;
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    assert_true(p.rep_horizontal == 1);
    iapf_input_t in = input();
    in.away = v3(0.6, 0.0, 0.8);
    iapf_forces_t f;
    iapf_forces(&p, &all_on, &in, &f);
    near3(f.f_rep, v3(30.0 / pow(0.25, 2.3), 0, 0), 1e-9);
    in.away = v3(0, 0, 1);
    iapf_forces(&p, &all_on, &in, &f);
    near3(f.f_rep, v3(0, 0, 0), 0);
}

/* Rest (iapf.h, rest = hold): exact hysteresis, off when rest = 0. */
static void test_rest_hysteresis(void **st)
{
    (void)st;
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    assert_true(p.rest == 1 && p.rest_speed == sim_cfg()->control.rest_speed &&
                p.rest_release == sim_cfg()->control.rest_release);
    p.rest_speed = 0.02;
    p.rest_release = 0.06;
    int r = 0;
    near3(iapf_rest(&p, &r, v3(0.05, 0, 0)), v3(0.05, 0, 0), 0);
    assert_int_equal(r, 0);
    near3(iapf_rest(&p, &r, v3(0.0, 0.019, 0)), v3(0, 0, 0), 0);       /* under rest_speed: rests */
    assert_int_equal(r, 1);
    near3(iapf_rest(&p, &r, v3(0.05, 0, 0)), v3(0, 0, 0), 0);          /* under the release: still rests */
    assert_int_equal(r, 1);
    near3(iapf_rest(&p, &r, v3(0.0, 0.0, 0.061)), v3(0, 0, 0.061), 0); /* over it: moves */
    assert_int_equal(r, 0);
    near3(iapf_rest(&p, &r, v3(0.03, 0, 0)), v3(0.03, 0, 0), 0);       /* moving: on to rest_speed */
    p.rest = 0;
    r = 1;
    near3(iapf_rest(&p, &r, v3(0.001, 0, 0)), v3(0.001, 0, 0), 0);
    assert_int_equal(r, 0);
    assert_int_equal(iapf_params_check(&p), 0);
    p.rest = 1;
    p.rest_release = p.rest_speed;
    assert_int_equal(iapf_params_check(&p), -1);
}

/* A waiting arm (attraction, home and repulsion on) whose repulsion breathes with the
 * other arm's work (d_min 0.30 +- 0.03 m at 0.5 Hz): under the paper's rule it follows its
 * moving equilibrium to and fro (bench-cell's oscillations); resting, it stands still
 * within rest_speed's reach of the equilibrium and moves again once pushed harder. */
static int waiting_reversals(int rest, double d_amp, double *x_end)
{
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    p.rest = rest;
    iapf_input_t in;
    in.r = v3(0.18, 0.0, 0.2);
    in.home = v3(0.0, 0.0, 0.2);
    in.goal = v3(0.4, 0.0, 0.2);
    in.v = v3(0, 0, 0);
    in.away = v3(-1, 0, 0);
    v3_t vcmd = v3(0, 0, 0);
    int resting = 0, sign = 0, rev = 0;
    for (int k = 0; k < 2000; k++) {
        in.d_min = 0.30 + d_amp * sin(3.14159265358979 * k * 0.01) - (k >= 1500 ? 0.12 : 0.0);
        vcmd = iapf_command(&p, &all_on, &in, NULL, vcmd, 0.01, &resting, NULL);
        in.r = v3_axpy(0.01, vcmd, in.r);
        in.v = vcmd;
        int sg = vcmd.x > 0.005 ? 1 : (vcmd.x < -0.005 ? -1 : 0);
        if (k < 1500 && sg != 0 && sign != 0 && sg != sign)
            rev++;
        if (sg != 0)
            sign = sg;
    }
    *x_end = in.r.x;
    return rev;
}

static void test_rest_in_closed_loop(void **st)
{
    (void)st;
    double x_paper, x_rest;
    int paper = waiting_reversals(0, 0.03, &x_paper), held = waiting_reversals(1, 0.03, &x_rest);
    fprintf(stderr, "  reversals in 15 s: paper %d, rest %d; x after the push %.3f / %.3f m\n", paper, held,
            x_paper, x_rest);
    assert_true(paper >= 10);
    assert_true(held <= paper / 5);
    /* Pushed harder (the other arm 12 cm nearer for the last 5 s): it gives way as before. */
    assert_true(x_rest < 0.15 && fabs(x_rest - x_paper) < 0.02);
}

/* iapf_aim (iapf.h): the aimed goal balances attraction and home at q exactly; a
 * closed loop from home (the field alone, no repulsion) comes to rest at q, where the
 * paper's aim stops short (test_three_way_equilibrium); APF and p->aim = 0 keep q. */
static void test_aim_equilibrium(void **st)
{
    (void)st;
    iapf_params_t p;
    iapf_from_config(sim_cfg(), &p);
    p.aim = 1;
    iapf_charges_t c = { 0.1, 0.0, 0.01, 1.0, 0 };
    v3_t home = v3(0.0, 0.0, 0.2), q = v3(0.16, 0.12, 0.2);   /* 0.2 m from home */
    v3_t g = iapf_aim(&p, &c, home, q);
    double a = v3_dist(g, q);
    assert_true(fabs(0.1 * 50000.0 * expm1(a) - 0.01 * 600000.0 * expm1(0.2)) < 1e-6);
    assert_true(fabs(v3_dot(v3_sub(g, q), v3(0.8, 0.6, 0.0)) - a) < 1e-12);   /* on the ray */
    iapf_input_t in = settle(&p, &c, home, g);
    assert_true(v3_dist(in.r, q) < 1e-4);
    p.aim = 0;
    near3(iapf_aim(&p, &c, home, q), q, 0);
    p.aim = 1;
    p.mode = IAPF_MODE_APF;
    near3(iapf_aim(&p, &c, home, q), q, 0);
    p.mode = IAPF_MODE_IAPF;
    near3(iapf_aim(&p, &c, home, home), home, 0);
    c.home = 0.0;
    near3(iapf_aim(&p, &c, home, q), q, 0);
}

/* The braking ceiling (iapf.h): a waiting arm released at home (goal 0.4 m away, no
 * repulsion) comes to its three-way equilibrium x_eq (bisection on k_a (e^a - 1) =
 * k_h (e^b - 1)) under the 0.4 m/s^2 rate limit. The paper's law overshoots and comes
 * back (a reversal of the commanded velocity); the ceiling stops at x_eq without one and
 * settles no later. It never speeds a command up, and leaves the lock holder's alone. */
static void test_braking_ceiling(void **st)
{
    (void)st;
    iapf_params_t p, q;
    iapf_from_config(sim_cfg(), &p);
    assert_true(p.braking == 1 && fabs(p.a_max - 0.4) < 1e-12);
    q = p;
    q.braking = 0;
    const iapf_charges_t wait = { 0.1, 0.0, 0.01, 1.0, 0 };
    double lo = 0.0, hi = 0.4;
    for (int k = 0; k < 100; k++) {
        double x = 0.5 * (lo + hi);
        if (5000.0 * expm1(0.4 - x) > 6000.0 * expm1(x))
            lo = x;
        else
            hi = x;
    }
    const double x_eq = lo;
    double over[2] = { 0, 0 }, t_in[2] = { 0, 0 };
    int reversals[2] = { 0, 0 };
    for (int m = 0; m < 2; m++) {
        const iapf_params_t *pp = m ? &q : &p;
        iapf_input_t in = input();
        in.r = in.home = v3(0.0, 0.0, 0.2);
        in.goal = v3(0.4, 0.0, 0.2);
        in.v = v3(0, 0, 0);
        in.d_min = -1;
        v3_t v = v3(0, 0, 0);
        int sign = 0;
        for (int k = 0; k < 1000; k++) {
            v3_t w = iapf_command(pp, &wait, &in, NULL, v, 0.01, NULL, NULL);
            /* never faster than the same field without the ceiling, from the same state */
            v3_t u = iapf_command(&q, &wait, &in, NULL, v, 0.01, NULL, NULL);
            assert_true(v3_norm(w) <= v3_norm(u) + 1e-12);
            v = w;
            in.r = v3_axpy(0.01, v, in.r);
            in.v = v;
            over[m] = fmax(over[m], in.r.x - x_eq);
            int sg = v.x > 1e-4 ? 1 : (v.x < -1e-4 ? -1 : 0);
            if (sg && sign && sg != sign)
                reversals[m]++;
            sign = sg ? sg : sign;
            if (fabs(in.r.x - x_eq) >= 1e-3)
                t_in[m] = (k + 1) * 0.01;   /* settled within 1 mm after this */
        }
        assert_true(fabs(in.r.x - x_eq) < 1e-4);
    }
    fprintf(stderr, "  x_eq %.4f m: overshoot %.2f / %.2f mm, reversals %d / %d, settled within 1 mm after %.2f / %.2f s "
            "(ceiling / paper)\n", x_eq, 1e3 * over[0], 1e3 * over[1], reversals[0], reversals[1], t_in[0], t_in[1]);
    assert_true(over[1] > 2e-3 && reversals[1] >= 1);
    assert_true(over[0] < 0.2e-3 && reversals[0] == 0);
    assert_true(t_in[0] < 1.1 * t_in[1]);
    /* The holder keeps the braking floor alone: its command is its forces' v_raw,
     * saturated and rate limited, nothing else. */
    iapf_input_t in = input();
    for (int k = 0; k < 6; k++) {
        in.goal = v3(0.3, 0.002 * (1 << (2 * k)), 0.2);
        iapf_forces_t f;
        v3_t a = iapf_command(&p, &holder, &in, NULL, in.v, 0.01, NULL, &f);
        near3(a, iapf_saturate(&p, f.v_raw, in.v, 0.01), 0);
    }
}

/* The funnel descent (iapf.h) of an ideal arm (the command is its velocity), from a start
 * r moving at v0 towards g. Returns the time (s) to within 1 mm of g, or -1; *low = the
 * lowest height above z_core while farther than r_core + 1 mm from g horizontally,
 * *under = the deepest below z_lo, *past = the furthest beyond g along the start's
 * horizontal way to it, *acc = the largest command change over a_max dt, *speed = the
 * largest |v| over v_max. vector_limit: iapf_saturate's rate limit instead (ablation). */
typedef struct { double low, under, past, acc, speed; } funnel_run_t;
static double funnel_run(const iapf_params_t *p, const iapf_zcon_t *z, v3_t r, v3_t v0, v3_t g, int vector_limit,
                         funnel_run_t *o)
{
    iapf_input_t in = input();
    in.r = r;
    in.goal = g;
    in.v = v0;
    in.d_min = -1.0;   /* alone: no repulsion */
    v3_t v = v0, way = v3(g.x - r.x, g.y - r.y, 0.0);
    double wn = v3_norm(way);
    way = wn > 0.0 ? v3_scale(way, 1.0 / wn) : v3(0, 0, 0);
    o->low = o->under = o->past = o->acc = o->speed = -1e9;
    for (int k = 0; k < 500; k++) {
        v3_t prev = v;
        if (vector_limit)
            v = iapf_saturate(p, iapf_funnel(p, z, &in), v, 0.01);
        else
            v = iapf_command(p, &holder, &in, z, v, 0.01, NULL, NULL);
        o->acc = fmax(o->acc, v3_norm(v3_sub(v, prev)) - p->a_max * 0.01);
        o->speed = fmax(o->speed, v3_norm(v) - p->v_max);
        in.r = v3_axpy(0.01, v, in.r);
        in.v = v;
        double eh = hypot(in.r.x - g.x, in.r.y - g.y);
        if (eh > z->r_core + 1e-3)
            o->low = fmax(o->low, z->z_core - in.r.z);
        o->under = fmax(o->under, z->z_lo - in.r.z);
        o->past = fmax(o->past, (in.r.x - g.x) * way.x + (in.r.y - g.y) * way.y);
        if (v3_dist(in.r, g) < 1e-3)
            return (k + 1) * 0.01;
    }
    return -1.0;
}

/* Funnel descent (iapf.h): from 300 starts around a part (up to the funnel's radius,
 * between approach and carrying height, moving towards it at up to v_max as PICK_LOCK
 * leaves it), an ideal arm reaches the grasp point within the arm's limits, never lower
 * than the funnel's clearance until within its core (the parts around), never below the
 * grasp point, and never overshooting. Oracles: the funnel's geometry, and the paper's
 * descent (stop at the approach point, then down: the braking floor to each point in
 * turn) from the same starts, which takes longer. The rate limit that serves the
 * horizontal change first matters: one vector limit overshoots (the ablation). */
static void test_funnel_descent(void **st)
{
    (void)st;
    const duet_config_t *cfg = sim_cfg();
    iapf_params_t p;
    iapf_from_config(cfg, &p);
    const v3_t g = v3(0.35, 0.05, 0.006);
    const double h = cfg->control.approach_height, clear = cfg->control.funnel_clear;
    iapf_zcon_t z = { IAPF_Z_FUNNEL, g.z, g.z + h, 2.0, 0.05, g.z + clear, cfg->control.funnel_core,
                      cfg->control.funnel_radius };
    double worst_past = 0.0, worst_vector_past = 0.0, saved = 0.0;
    for (int n = 0; n < 300; n++) {
        double ang = urand(-M3D_PI, M3D_PI), eh = urand(0.0, 0.999 * z.r_top);
        v3_t r = v3(g.x + eh * cos(ang), g.y + eh * sin(ang), g.z + h + urand(0.0, 0.1));
        /* PICK_LOCK's holder heads for the approach point at up to its braking floor's
         * speed (and v_max): the velocity it may have when the funnel takes over. */
        v3_t to = v3_sub(v3(g.x, g.y, g.z + h), r);
        double e = v3_norm(to);
        double sp = urand(0.0, 1.0) * fmin(p.v_max, fmin(sqrt(2.0 * p.brake_accel * e), p.goal_gain * e));
        v3_t v0 = e > 1e-9 ? v3_scale(to, sp / e) : v3(0, 0, 0);
        funnel_run_t o;
        double t = funnel_run(&p, &z, r, v0, g, 0, &o);
        assert_true(t > 0.0);
        assert_true(o.acc <= 1e-12 && o.speed <= 1e-12);
        assert_true(o.low <= 1e-3);    /* at most 1 mm under the clearance outside the core */
        assert_true(o.under <= 1e-3);  /* and 1 mm under the grasp point */
        worst_past = fmax(worst_past, o.past);
        funnel_run_t ov;
        if (funnel_run(&p, &z, r, v0, g, 1, &ov) > 0.0)
            worst_vector_past = fmax(worst_vector_past, ov.past);
        /* The paper's: the holder's braking floor to the approach point until at rest
         * within reach (1.5 cm, 3 cm/s), then to the grasp point. */
        iapf_input_t in = input();
        in.r = r;
        in.v = v0;
        in.d_min = -1.0;
        in.goal = v3(g.x, g.y, g.z + h);
        v3_t v = v0;
        double t_paper = -1.0;
        for (int k = 0; k < 1000 && t_paper < 0.0; k++) {
            if (v3_dist(in.r, in.goal) < 0.015 && v3_norm(v) < 0.03)
                in.goal = g;
            v = iapf_command(&p, &holder, &in, NULL, v, 0.01, NULL, NULL);
            in.r = v3_axpy(0.01, v, in.r);
            in.v = v;
            if (v3_dist(in.r, g) < 1e-3)
                t_paper = (k + 1) * 0.01;
        }
        assert_true(t_paper > 0.0);
        saved += t_paper - t;
    }
    fprintf(stderr, "  funnel: overshoot %.2f mm (one vector limit: %.2f mm), %.2f s sooner than stop-then-down\n",
            1e3 * worst_past, 1e3 * worst_vector_past, saved / 300.0);
    assert_true(worst_past <= 1e-3);
    assert_true(worst_vector_past > 2e-3);
    assert_true(saved / 300.0 > 0.3);
    /* z_lo = z_core = z_hi: holds that height, converging horizontally. */
    iapf_zcon_t hold = z;
    hold.z_lo = hold.z_core = hold.z_hi = g.z + h;
    funnel_run_t o;
    assert_true(funnel_run(&p, &hold, v3(g.x + 0.05, g.y, g.z + h), v3(-0.1, 0, 0), v3(g.x, g.y, g.z + h), 0, &o) > 0.0);
    /* Not the holder (c->brake 0): the field as before, the funnel ignored. */
    iapf_input_t in = input();
    in.goal = g;
    near3(iapf_command(&p, &all_on, &in, &z, in.v, 0.01, NULL, NULL),
          iapf_command(&p, &all_on, &in, NULL, in.v, 0.01, NULL, NULL), 0);
    /* Bad geometry or input: no motion. */
    iapf_zcon_t bad = z;
    bad.r_core = bad.r_top;
    near3(iapf_funnel(&p, &bad, &in), v3(0, 0, 0), 0);
    in.r.x = NAN;
    near3(iapf_funnel(&p, &z, &in), v3(0, 0, 0), 0);
}

#define TESTS(X)                  \
    X(test_terms_exact)           \
    X(test_charges_and_holder)    \
    X(test_apf_mode)              \
    X(test_potentials)            \
    X(test_nonfinite_inputs)      \
    X(test_saturation_rate)       \
    X(test_zconstraints)          \
    X(test_velocity_estimator)    \
    X(test_from_config)           \
    X(test_lyapunov_iapf)         \
    X(test_lyapunov_apf)          \
    X(test_three_way_equilibrium) \
    X(test_braking_floor)         \
    X(test_horizontal_repulsion) \
    X(test_rest_hysteresis) \
    X(test_rest_in_closed_loop) \
    X(test_aim_equilibrium) \
    X(test_braking_ceiling) \
    X(test_funnel_descent)
DUET_TEST_MAIN(TESTS)
