/* iapf: see iapf.h. Force laws of docs/paper.md section 3 (paper Eq. 12-17). */
#include "plan/iapf.h"

#include <assert.h>
#include <stddef.h>
#include <math.h>

void iapf_from_config(const duet_config_t *cfg, iapf_params_t *p)
{
    /* The per-state charges (control.charge_*) are applied by the caller. */
    p->mode = cfg->control.mode == CONFIG_MODE_APF ? IAPF_MODE_APF : IAPF_MODE_IAPF;
    p->k_att = cfg->control.k_att;
    p->k_rep = cfg->control.k_rep;
    p->k_home = cfg->control.k_home;
    p->k_damp = cfg->control.k_damp;
    p->eta = cfg->control.eta;
    p->s = cfg->control.s;
    p->d_floor = cfg->control.d_floor;
    p->apf_d0 = cfg->control.apf_d0;
    p->exp_arg_max = 3.0;  /* m, not a config key: larger than any reach of the cell */
    p->v_max = cfg->limits.linear;
    p->a_max = cfg->limits.linear_accel;
    p->vel_lpf = cfg->control.vel_lpf;
    p->braking = cfg->control.attraction == CONFIG_ATTRACTION_BRAKING;
    p->rep_horizontal = cfg->control.repulsion == CONFIG_REPULSION_HORIZONTAL;
    p->brake_accel = cfg->control.brake_accel;
    p->goal_gain = cfg->control.goal_gain;
    p->rest = cfg->control.rest == CONFIG_REST_HOLD;
    p->aim = cfg->control.wait_aim == CONFIG_AIM_EQUILIBRIUM;
    p->rest_speed = cfg->control.rest_speed;
    p->rest_release = cfg->control.rest_release;
}

static int fin(double x) { return isfinite(x); }

/* A distance (m) as the exponentials take it: clamped at exp_arg_max (no inf). */
static double exp_arg(const iapf_params_t *p, double x) { return x < p->exp_arg_max ? x : p->exp_arg_max; }

int iapf_params_check(const iapf_params_t *p)
{
    if (!p)
        return -1;
    if (p->mode != IAPF_MODE_IAPF && p->mode != IAPF_MODE_APF)
        return -1;
    double vals[] = { p->k_att, p->k_rep, p->k_home, p->k_damp, p->eta, p->s, p->d_floor,
                      p->apf_d0, p->exp_arg_max, p->v_max, p->a_max, p->vel_lpf,
                      p->brake_accel, p->goal_gain, p->rest_speed, p->rest_release };
    for (unsigned i = 0; i < sizeof vals / sizeof vals[0]; i++)
        if (!fin(vals[i]) || vals[i] < 0.0)
            return -1;
    if (!(p->s > 0.0) || !(p->d_floor > 0.0) || !(p->apf_d0 > p->d_floor) || p->vel_lpf > 1.0 ||
        !(p->exp_arg_max > 0.0) || p->eta > 8.0 || (p->braking != 0 && p->braking != 1) ||
        (p->rep_horizontal != 0 && p->rep_horizontal != 1))
        return -1;
    if (!(p->brake_accel > 0.0 && p->goal_gain > 0.0))   /* the braking floor's and the funnel's */
        return -1;
    if ((p->rest != 0 && p->rest != 1) || (p->rest && !(p->rest_release > p->rest_speed)))
        return -1;
    return 0;
}

static const v3_t zero3 = { 0.0, 0.0, 0.0 };

static int input_ok(const iapf_input_t *in)
{
    return v3_isfinite(in->r) && v3_isfinite(in->goal) && v3_isfinite(in->home) &&
           v3_isfinite(in->v) && fin(in->d_min) && v3_isfinite(in->away);
}

/* k (exp(|x|) - 1) u(x): exponential attraction toward x (Eq. 12, 14). */
static v3_t exp_pull(double k, v3_t x, double arg_max)
{
    double n = v3_norm(x);
    if (!(n > 0.0))
        return zero3;
    double a = n < arg_max ? n : arg_max;
    /* expm1 keeps precision near the goal, where the Lyapunov test looks. */
    return v3_scale(x, k * expm1(a) / n);
}

/* m/s, the speed that stops within e (m) braking at a_b, linear (k_g e) near 0. */
static double brake_speed(const iapf_params_t *p, double e)
{
    double vb = sqrt(2.0 * p->brake_accel * e);
    double vl = p->goal_gain * e;
    return vb < vl ? vb : vl;
}

/* The braking floor (iapf.h): f_att along x = g - r, at least s min(sqrt(2 a_b |x|), k_g |x|). */
static v3_t brake_floor(const iapf_params_t *p, v3_t f_att, v3_t x)
{
    double n = v3_norm(x);
    if (!(n > 0.0))
        return f_att;
    double m = p->s * brake_speed(p, n);
    return m > v3_norm(f_att) ? v3_scale(x, m / n) : f_att;
}

static double rep_magnitude(const iapf_params_t *p, double d)
{
    double df = d > p->d_floor ? d : p->d_floor;
    if (p->mode == IAPF_MODE_APF) {
        if (df >= p->apf_d0)
            return 0.0;
        return p->k_rep * (1.0 / df - 1.0 / p->apf_d0) / (df * df);
    }
    return p->k_rep / pow(df, p->eta);
}

void iapf_forces(const iapf_params_t *p, const iapf_charges_t *c, const iapf_input_t *in,
                 iapf_forces_t *out)
{
    assert(p != NULL && c != NULL && in != NULL && out != NULL);
    /* iapf.h: charges >= 0 (the caller's per-state constants) */
    assert(!(c->att < 0.0) && !(c->rep < 0.0) && !(c->home < 0.0) && !(c->damp < 0.0));
    out->f_att = out->f_rep = out->f_home = out->f_damp = out->f_total = out->v_raw = zero3;
    if (!input_ok(in))
        return;
    v3_t to_goal = v3_sub(in->goal, in->r);
    if (p->mode == IAPF_MODE_APF)
        out->f_att = v3_scale(to_goal, c->att * p->k_att);
    else
        out->f_att = exp_pull(c->att * p->k_att, to_goal, p->exp_arg_max);
    /* Only for the lock holder (c->brake): a waiting arm keeps the paper's equilibria
     * between goal, home and the other arm. */
    if (p->braking && c->brake && c->att > 0.0)
        out->f_att = brake_floor(p, out->f_att, to_goal);
    if (c->rep > 0.0 && in->d_min >= 0.0) {
        /* Horizontal (iapf.h): the vertical part flips with the other arm's links. */
        v3_t dir = p->rep_horizontal ? v3(in->away.x, in->away.y, 0.0) : in->away;
        v3_t away = v3_unit_or(dir, zero3);
        out->f_rep = v3_scale(away, c->rep * rep_magnitude(p, in->d_min));
    }
    if (p->mode == IAPF_MODE_IAPF && c->home > 0.0)
        out->f_home = exp_pull(c->home * p->k_home, v3_sub(in->home, in->r), p->exp_arg_max);
    out->f_damp = v3_scale(in->v, -c->damp * p->k_damp);
    out->f_total = v3_add(v3_add(out->f_att, out->f_rep), v3_add(out->f_home, out->f_damp));
    out->v_raw = v3_scale(out->f_total, 1.0 / p->s);
}

iapf_potential_t iapf_potential(const iapf_params_t *p, const iapf_charges_t *c,
                                const iapf_input_t *in)
{
    assert(p != NULL && c != NULL && in != NULL);
    iapf_potential_t V = { 0.0, 0.0, 0.0, 0.0 };
    if (!input_ok(in))
        return V;
    double dg = v3_dist(in->r, in->goal);
    double dh = v3_dist(in->r, in->home);
    if (p->mode == IAPF_MODE_APF) {
        V.att = 0.5 * c->att * p->k_att * dg * dg;
        if (c->rep > 0.0 && in->d_min >= 0.0) {
            double d = in->d_min > p->d_floor ? in->d_min : p->d_floor;
            double e = d < p->apf_d0 ? 1.0 / d - 1.0 / p->apf_d0 : 0.0;
            V.rep = 0.5 * c->rep * p->k_rep * e * e;
        }
    } else {
        V.att = c->att * p->k_att * expm1(exp_arg(p, dg));
        if (c->rep > 0.0 && in->d_min >= 0.0) {
            double d = in->d_min > p->d_floor ? in->d_min : p->d_floor;
            V.rep = c->rep * p->k_rep / pow(d, p->eta);
        }
        V.home = c->home * p->k_home * expm1(exp_arg(p, dh));
    }
    V.total = V.att + V.rep + V.home;
    return V;
}

static double clampd(double x, double lo, double hi) { return x < lo ? lo : (x > hi ? hi : x); }

v3_t iapf_zconstrain(const iapf_zcon_t *zc, double z, v3_t v)
{
    assert(zc != NULL);
    if (!zc || !fin(z) || !v3_isfinite(v))
        return v3_isfinite(v) ? v : zero3;
    switch (zc->kind) {
    case IAPF_Z_FLOOR:
        /* Below the approach height: never descend, climb back proportionally. */
        if (z <= zc->z_lo) {
            double up = zc->k_z * (zc->z_lo - z);
            if (v.z < up)
                v.z = up;
        }
        break;
    case IAPF_Z_BAND: {
        double mid = 0.5 * (zc->z_lo + zc->z_hi);
        if (z < zc->z_lo || z > zc->z_hi)
            v.z = zc->k_z * (mid - z); /* outside: straight back in */
        else if ((z <= zc->z_lo + 1e-9 && v.z < 0.0) || (z >= zc->z_hi - 1e-9 && v.z > 0.0))
            v.z = 0.0;                 /* on an edge: do not leave */
        break;
    }
    case IAPF_Z_LIFT:
        if (z < zc->z_hi) {
            /* Rise first: horizontal motion fades in with height, so a grasped part
             * does not drag across the table or its neighbours. */
            double span = zc->z_hi - zc->z_lo;
            double frac = span > 1e-6 ? clampd((z - zc->z_lo) / span, 0.0, 1.0) : 1.0;
            v.x *= frac;
            v.y *= frac;
            double up = zc->k_z * (zc->z_hi - z);
            double vz = (v.z > 0.0 ? v.z : 0.0) + zc->v_lift;
            v.z = vz > up ? vz : up;
        }
        break;
    case IAPF_Z_NONE:
    default:
        break;
    }
    return v;
}

v3_t iapf_saturate(const iapf_params_t *p, v3_t v, v3_t v_prev, double dt)
{
    assert(p != NULL);
    if (!v3_isfinite(v))
        return zero3;
    v = v3_clamp_norm(v, p->v_max);
    if (dt > 0.0 && v3_isfinite(v_prev)) {
        v3_t dv = v3_clamp_norm(v3_sub(v, v_prev), p->a_max * dt);
        v = v3_clamp_norm(v3_add(v_prev, dv), p->v_max);
    }
    return v;
}

v3_t iapf_funnel(const iapf_params_t *p, const iapf_zcon_t *zc, const iapf_input_t *in)
{
    assert(p != NULL && zc != NULL && in != NULL && zc->kind == IAPF_Z_FUNNEL);
    if (!v3_isfinite(in->r) || !v3_isfinite(in->goal) || !fin(zc->z_lo) || !fin(zc->z_core) || !fin(zc->z_hi) ||
        !(zc->r_core > 0.0) || !(zc->r_top > zc->r_core) || !fin(zc->r_top))
        return zero3;
    double ex = in->goal.x - in->r.x, ey = in->goal.y - in->r.y, eh = hypot(ex, ey);
    v3_t v = zero3;
    if (eh > 0.0) {
        double k = fmin(brake_speed(p, eh), p->v_max) / eh;
        v.x = k * ex;
        v.y = k * ey;
    }
    double floor_z = zc->z_lo + (zc->z_core - zc->z_lo) * clampd(eh / zc->r_core, 0.0, 1.0) +
                     (zc->z_hi - zc->z_core) * clampd((eh - zc->r_core) / (zc->r_top - zc->r_core), 0.0, 1.0);
    double above = in->r.z - floor_z;
    v.z = above > 0.0 ? -fmin(brake_speed(p, above), p->v_max) : -zc->k_z * above;
    return v;
}

/* iapf_saturate's rate limit, braking first (the funnel): of the horizontal change and
 * the vertical one, the one that slows its axis down is served first and the other gets
 * what remains of a_max dt; both or neither: one vector, as iapf_saturate. A braking
 * that falls short overshoots (past the part, into the table), a start that falls short
 * only waits. */
static v3_t saturate_braking_first(const iapf_params_t *p, v3_t v, v3_t v_prev, double dt)
{
    if (!v3_isfinite(v) || !(dt > 0.0) || !v3_isfinite(v_prev))
        return iapf_saturate(p, v, v_prev, dt);
    v = v3_clamp_norm(v, p->v_max);
    double hx = v.x - v_prev.x, hy = v.y - v_prev.y, dz = v.z - v_prev.z;
    int h_brakes = hx * v_prev.x + hy * v_prev.y < 0.0, z_brakes = dz * v_prev.z < 0.0;
    if (h_brakes == z_brakes)
        return iapf_saturate(p, v, v_prev, dt);
    const double a = p->a_max * dt;
    double h = hypot(hx, hy);
    if (h_brakes) {
        if (h > a) {
            hx *= a / h;
            hy *= a / h;
            h = a;
        }
        double room = sqrt(fmax(0.0, a * a - h * h));
        dz = clampd(dz, -room, room);
    } else {
        dz = clampd(dz, -a, a);
        double room = sqrt(fmax(0.0, a * a - dz * dz));
        if (h > room) {
            hx *= room / h;
            hy *= room / h;
        }
    }
    return v3_clamp_norm(v3(v_prev.x + hx, v_prev.y + hy, v_prev.z + dz), p->v_max);
}

v3_t iapf_aim(const iapf_params_t *p, const iapf_charges_t *c, v3_t home, v3_t q)
{
    assert(p != NULL && c != NULL);
    v3_t hq = v3_sub(q, home);
    double d = v3_norm(hq);
    if (!p->aim || p->mode != IAPF_MODE_IAPF || !(c->att > 0.0) || !(c->home > 0.0) || !(d > 1e-9) ||
        !v3_isfinite(hq))
        return q;
    double x = log1p(c->home * p->k_home / (c->att * p->k_att) * expm1(exp_arg(p, d)));
    x = exp_arg(p, x);
    return v3_add(q, v3_scale(hq, x / d));
}

v3_t iapf_rest(const iapf_params_t *p, int *resting, v3_t v)
{
    assert(p != NULL && resting != NULL);
    if (!p->rest || !v3_isfinite(v)) {
        *resting = 0;
        return v;
    }
    double n = v3_norm(v);
    *resting = *resting ? !(n > p->rest_release) : n < p->rest_speed;
    return *resting ? zero3 : v;
}

/* The braking ceiling (iapf.h): |v| <= sqrt(a_max |v| / k), k the well's stiffness. */
static v3_t brake_ceiling(const iapf_params_t *p, const iapf_charges_t *c, const iapf_input_t *in, v3_t v)
{
    double k = c->att * p->k_att;
    if (p->mode == IAPF_MODE_IAPF) {
        double dg = v3_dist(in->goal, in->r), dh = v3_dist(in->home, in->r);
        k = c->att * p->k_att * exp(exp_arg(p, dg)) +
            c->home * p->k_home * exp(exp_arg(p, dh));
    }
    k /= p->s;
    double n = v3_norm(v);
    if (!(k > 0.0) || !(n > 0.0))
        return v;
    double cap = sqrt(p->a_max * n / k);
    return cap < n ? v3_scale(v, cap / n) : v;
}

v3_t iapf_command(const iapf_params_t *p, const iapf_charges_t *c, const iapf_input_t *in,
                  const iapf_zcon_t *zc, v3_t v_prev, double dt, int *resting, iapf_forces_t *out)
{
    assert(p != NULL && c != NULL && in != NULL);
    iapf_forces_t f;
    iapf_forces(p, c, in, &f);
    if (zc && zc->kind == IAPF_Z_FUNNEL && c->brake) {
        v3_t v = iapf_funnel(p, zc, in);
        f.f_att = v3_scale(v, p->s);
        f.f_damp = zero3;
        f.f_total = v3_add(f.f_att, f.f_rep);
        f.v_raw = v3_scale(f.f_total, 1.0 / p->s);
        if (out)
            *out = f;
        return saturate_braking_first(p, f.v_raw, v_prev, dt);
    }
    if (out)
        *out = f;
    v3_t v = f.v_raw;
    if (p->braking && !c->brake)
        v = brake_ceiling(p, c, in, v);
    if (zc)
        v = iapf_zconstrain(zc, in->r.z, v);
    if (resting)
        v = iapf_rest(p, resting, v);
    return iapf_saturate(p, v, v_prev, dt);
}

void iapf_vel_reset(iapf_vel_t *e)
{
    e->init = 0;
    e->t_us = 0;
    e->r = e->v = zero3;
}

v3_t iapf_vel_update(iapf_vel_t *e, const iapf_params_t *p, v3_t r, int64_t t_us,
                     const v3_t *twist)
{
    assert(e != NULL && p != NULL);
    if (!v3_isfinite(r))
        return e->v;
    if (twist && v3_isfinite(*twist)) {
        e->v = *twist;
    } else if (e->init && t_us > e->t_us) {
        double dt = (double)(t_us - e->t_us) * 1e-6;
        v3_t raw = v3_scale(v3_sub(r, e->r), 1.0 / dt);
        if (v3_isfinite(raw))
            e->v = v3_add(v3_scale(raw, p->vel_lpf), v3_scale(e->v, 1.0 - p->vel_lpf));
    } else if (e->init) {
        return e->v; /* time did not advance: keep the estimate and the old sample */
    }
    e->init = 1;
    e->t_us = t_us;
    e->r = r;
    return e->v;
}
