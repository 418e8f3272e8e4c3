/* iapf: the improved artificial potential field of docs/paper.md section 3 (paper Eq. 12-17)
 * and the classic APF baseline (Khatib 1986). Pure C99: no allocation, no I/O, no globals.
 *
 * Everything is in one common frame (the world = left base frame in duet): positions in
 * m, velocities in m/s. Forces are "N-equivalent" in the paper's units: the command is
 * v = f / s (Eq. 17), so a force of s corresponds to 1 m/s before saturation.
 *
 * iAPF (three-way equilibrium, paper Eq. 12-16), with u(x) = x / |x|:
 *   f_att  = c_att  k_att  (exp(|g - r|) - 1) u(g - r)
 *   f_rep  = c_rep  k_rep / max(d_min, d_floor)^eta * away
 *   f_home = c_home k_home (exp(|h - r|) - 1) u(h - r)
 *   f_damp = -c_damp k_damp v
 * APF (Khatib: quadratic attractive well, FIRAS inverse-square repulsion, no home term):
 *   f_att  = c_att k_att (g - r)
 *   f_rep  = c_rep k_rep (1/d - 1/d0) / d^2 * away   for d < d0, else 0
 *   f_damp as above, f_home = 0.
 * The APF attraction uses the same k_att so that both laws have the same slope at the
 * goal (exp(x) - 1 ~ x): the comparison then isolates the home term and the far-field
 * shape, as in the paper's Fig. 10 / 11 comparison.
 *
 * Braking floor (attraction = braking, both modes; only where the charges say brake: the
 * caller's lock holder, alone with its goal, so that a waiting arm keeps the paper's
 * equilibria and two arms never press for one goal): the attraction's magnitude is
 * raised to
 *   s min(sqrt(2 a_b |g - r|), k_g |g - r|)   where that is larger than the law's,
 * the speed that stops at the goal with the deceleration a_b (< a_max, so the rate limit
 * follows it), ending in the linear gain k_g within 2 a_b / k_g^2 of the goal. The paper's
 * law near the goal is 1.25 |g - r| m/s (0.8 s time constant, 3 s from 95 mm to 3 mm);
 * far away both saturate at v_max. The direction stays u(g - r), so V_att below (the
 * law's potential) still decreases strictly along the holder's motion: a Lyapunov
 * function, though no longer the field's exact potential.
 *
 * Braking ceiling (attraction = braking, both modes; only where c->brake is 0: a waiting
 * or idle arm, which keeps the paper's equilibria): the field's velocity v = f / s (before
 * the z constraint, whose lift is not the field's) is scaled down to at most
 *   sqrt(a_max |v| / k),   k = (c_att k_att e^|g - r| + c_home k_home e^|h - r|) / s
 * (APF: k = c_att k_att / s), the well's stiffness (1/s) without the repulsion's part.
 * Near an equilibrium |v| = k e (e its distance): the cap is sqrt(2 (a_max / 2) e), the
 * speed that stops there decelerating at a_max / 2, whose linear tail k e then asks at
 * most a_max. iAPF's well (attraction and home, k ~ 2.75/s) is stiffer than the rate
 * limit follows (k v_max > a_max): without the cap the arm ran at v_max into the
 * equilibrium, overshot it by ~1 cm and came back, a reversal (bench-cell: iAPF's extra
 * oscillations were the waiting arm's). APF's well (1.25/s) hardly reaches the cap. Far
 * from an equilibrium |v| is large and the cap is above v_max; a push by the other arm
 * raises |v| and the cap with it.
 *
 * Horizontal repulsion (repulsion = horizontal, both modes): f_rep acts along the
 * horizontal part of `away` (unit; none when `away` is vertical). The closest points of
 * the two arms' links move up and down as the other arm descends to a part and lifts,
 * and the vertical part of `away` flips with them: a waiting arm bounced in z at
 * +-2 cm/s about its transition height (bench-cell's osc_goal, README "iAPF against
 * classic APF"). The arms face each other across the table: it is horizontally that the
 * waiting arm gets out of the way, and never down towards the parts.
 *
 * Rest (rest = hold, both modes; only where the caller asks: an arm that neither holds
 * the lock nor works): once the field's velocity (after the z constraint) falls under
 * rest_speed the arm rests (command 0, reached through the rate limit), and it moves
 * again only when the field asks more than rest_release. iAPF's repulsion never
 * vanishes, so a waiting arm's equilibrium between its goal, home and the other arm
 * moves with every motion of the other arm, and without a dead band the arm followed it
 * to and fro at a few mm/s. The hysteresis leaves the equilibria where they are: a
 * resting arm is within rest_speed s / |grad f| of one.
 *
 * Funnel descent (zc->kind = IAPF_Z_FUNNEL; control.descent = funnel: the lock holder's
 * GRIP, src/plan/fsm.h): a planned descent to the grasp point g takes the place of the
 * attraction and the damping (the repulsion, the holder's yield to a lifter, still
 * adds). With e_h the horizontal distance to g and b(e) = min(v_max, sqrt(2 a_b e), k_g e)
 * the braking floor's speed:
 *   horizontal: b(e_h) towards g;
 *   vertical:   -b(z - z_f) down to the funnel's floor z_f(e_h), k_z (z_f - z) up below it,
 *   z_f = z_lo + (z_core - z_lo) min(1, e_h / r_core)
 *              + (z_hi - z_core) clamp((e_h - r_core) / (r_top - r_core), 0, 1),
 * a floor that falls from z_hi at r_top to z_core at r_core (the fingers clear of the
 * parts around) and to z_lo (the grasp) at g. Each axis brakes at a_b to its own goal,
 * so the descent begins while the travel is still braking and no corner stops the arm.
 * The rate limit serves the braking first: of the horizontal change and the vertical
 * one, the one that slows its axis is served first and the other gets what remains of
 * a_max dt (one vector when both or neither brake). As one vector always, the
 * descent's start starved the horizontal braking (1-2 cm past the part); with the
 * horizontal always first, its braking starved the vertical's near the table (the
 * fingertips 8.7 mm under the grasp point, on the table, as the arm lags its command).
 * z_lo = z_core = z_hi holds a height while the axes converge.
 *
 * Charges (c_*) are chosen per FSM state by the caller (the lock holder drops repulsion
 * and home: c_rep = c_home = 0, docs/paper.md section 3).
 */
#ifndef DUET_IAPF_H
#define DUET_IAPF_H

#include <stdint.h>

#include "common/config.h"
#include "core/math3d.h"

typedef enum { IAPF_MODE_IAPF = 0, IAPF_MODE_APF = 1 } iapf_mode_t;

typedef struct {
    iapf_mode_t mode;
    double k_att;      /* attraction gain (paper code 5e4) */
    double k_rep;      /* repulsion gain (paper code 3000) */
    double k_home;     /* home gain (paper code 6e5) */
    double k_damp;     /* damping gain, N-equiv per m/s (paper code 100) */
    double eta;        /* repulsion exponent (paper 2.3) */
    double s;          /* force-to-velocity scale, N-equiv per m/s (paper code 4000) */
    double d_floor;    /* m, d_min is floored here so that repulsion stays finite (> 0) */
    double apf_d0;     /* m, Khatib influence distance (APF mode only, > d_floor) */
    double exp_arg_max;/* m, distances in the exponentials are clamped here (no inf) */
    double v_max;      /* m/s, linear speed saturation (the arm's Cartesian limit) */
    double a_max;      /* m/s^2, rate limit on the commanded velocity */
    double vel_lpf;    /* 0..1, weight of the newest FK-difference sample (paper code 0.3) */
    int    braking;    /* 1: the braking floor on the attraction (see the top) */
    int    rep_horizontal; /* 1: repulsion along the horizontal part of `away` (see the top) */
    double brake_accel;/* m/s^2, a_b (> 0) */
    double goal_gain;  /* 1/s, k_g (> 0) */
    int    rest;       /* 1: rest near an equilibrium (see the top) */
    int    aim;        /* 1: iapf_aim aims a waiting arm beyond its point (see there) */
    double rest_speed; /* m/s, rests under this ... */
    double rest_release; /* m/s, ... moves again over this (> rest_speed) */
} iapf_params_t;

/* Per-state charges, each >= 0 (0 switches a term off); brake 1: the braking floor
 * applies (with attraction = braking; the caller sets it for the lock holder alone). */
typedef struct { double att, rep, home, damp; int brake; } iapf_charges_t;

/* Inputs of one arm for one tick. */
typedef struct {
    v3_t   r;          /* m, own tool position */
    v3_t   goal;       /* m */
    v3_t   home;       /* m */
    v3_t   v;          /* m/s, current tool velocity (iapf_vel_update) */
    double d_min;      /* m, inter-arm minimum link distance (armdist); < 0: unknown (no repulsion) */
    v3_t   away;       /* unit vector pushing this arm away from the other (armdist) */
} iapf_input_t;

typedef struct {
    v3_t f_att, f_rep, f_home, f_damp, f_total; /* N-equiv */
    v3_t v_raw;        /* m/s, f_total / s before saturation */
} iapf_forces_t;

/* Potentials (docs/paper.md section 3 and 7), same charges as the forces. */
typedef struct { double att, rep, home, total; } iapf_potential_t;

/* State-conditional z constraint applied after the force law. */
typedef enum {
    IAPF_Z_NONE = 0,
    IAPF_Z_FLOOR = 1,  /* approach: never go below z_lo (approach height) */
    IAPF_Z_BAND = 2,   /* grasp: hold z within [z_lo, z_hi] */
    IAPF_Z_LIFT = 3,   /* after a grasp: extra +z until z >= z_hi; horizontal motion
                          fades in from z_lo (grasp height) to z_hi */
    IAPF_Z_FUNNEL = 4  /* the lock holder's descent to the goal (see the top): z_lo the
                          goal's height, z_core, z_hi; r_core, r_top */
} iapf_zkind_t;

typedef struct {
    iapf_zkind_t kind;
    double z_lo, z_hi; /* m */
    double k_z;        /* 1/s, proportional gain pulling z back into range */
    double v_lift;     /* m/s, extra upward speed while lifting */
    double z_core;     /* m, FUNNEL: the floor's height at r_core (z_lo <= z_core <= z_hi) */
    double r_core, r_top; /* m, FUNNEL: horizontal radii of the floor's core and top (0 < r_core < r_top) */
} iapf_zcon_t;

/* Tool velocity estimator: FK differences with a first-order low-pass filter, or the
 * arm's reported twist when present. Caller-owned state; zero it with iapf_vel_reset. */
typedef struct {
    int     init;
    int64_t t_us;
    v3_t    r;
    v3_t    v;         /* m/s, the current estimate */
} iapf_vel_t;

/* The parameters from the config (its control and limits sections; values, units and
 * reasons live in config/common.conf, ranges in the schema, common/config.c). Check the
 * result with iapf_params_check. */
void iapf_from_config(const duet_config_t *cfg, iapf_params_t *p);
/* 0 when every parameter is finite and in range, else -1. */
int  iapf_params_check(const iapf_params_t *p);

/* Force terms for one arm. Any non-finite input yields zero forces (never NaN). */
void iapf_forces(const iapf_params_t *p, const iapf_charges_t *c, const iapf_input_t *in,
                 iapf_forces_t *out);
/* Potentials V (for the Lyapunov check). Non-finite inputs give 0. */
iapf_potential_t iapf_potential(const iapf_params_t *p, const iapf_charges_t *c,
                                const iapf_input_t *in);

/* Applies the z constraint to a raw velocity v (m/s) at tool height z (m); FUNNEL is
 * not a constraint on the field but its replacement (iapf_command) and leaves v as is. */
v3_t iapf_zconstrain(const iapf_zcon_t *zc, double z, v3_t v);

/* Saturates |v| to v_max and limits the change from v_prev to a_max * dt (dt in s, > 0;
 * dt <= 0 skips the rate limit). Returns the command. */
v3_t iapf_saturate(const iapf_params_t *p, v3_t v, v3_t v_prev, double dt);

/* Where to attract an arm (charges c, attraction and home on) that should come to rest at
 * q (m, the waiting arm's transition point): with iAPF and p->aim, the point g beyond q
 * on the ray home -> q where attraction and home balance at q,
 *   c_att k_att (exp(|g - q|) - 1) = c_home k_home (exp(|q - h|) - 1),
 * so the paper's three-way equilibrium (repulsion on top) sits at q, not short of it
 * nearer home. Otherwise (APF, no home charge, q at home, p->aim = 0) q itself. */
v3_t iapf_aim(const iapf_params_t *p, const iapf_charges_t *c, v3_t home, v3_t q);

/* Rest (see the top) of a field velocity v (m/s): *resting (caller-owned, per arm; 1 at
 * the start for an arm found standing, as duet-control's) is updated; returns v, or zero while resting. With p->rest == 0 it returns
 * v and clears *resting. */
v3_t iapf_rest(const iapf_params_t *p, int *resting, v3_t v);

/* The funnel descent's velocity (m/s, see the top) at in->r towards in->goal, before
 * the repulsion and the rate limit. zc->kind must be IAPF_Z_FUNNEL. */
v3_t iapf_funnel(const iapf_params_t *p, const iapf_zcon_t *zc, const iapf_input_t *in);

/* The whole chain of one tick: forces, v = f/s, the braking ceiling (see the top), z
 * constraint (zc may be NULL), rest (resting may be NULL: never rests), saturation and
 * rate limit; with a FUNNEL zc and c->brake (the lock holder) the funnel descent plus the
 * repulsion instead, its rate limit braking first. Writes the forces to out (may be
 * NULL; under the funnel f_att is s times the descent's velocity and f_damp zero). */
v3_t iapf_command(const iapf_params_t *p, const iapf_charges_t *c, const iapf_input_t *in,
                  const iapf_zcon_t *zc, v3_t v_prev, double dt, int *resting, iapf_forces_t *out);

void iapf_vel_reset(iapf_vel_t *e);
/* Updates the estimate with a tool position r (m) at t_us (monotonic us). When twist is
 * non-NULL (the arm's reported linear velocity, same frame) it is taken as is. Samples
 * that do not advance time, or non-finite ones, leave the estimate unchanged.
 * Returns the estimate. */
v3_t iapf_vel_update(iapf_vel_t *e, const iapf_params_t *p, v3_t r, int64_t t_us,
                     const v3_t *twist);

#endif
