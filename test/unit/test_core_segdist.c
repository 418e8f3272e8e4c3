/* segdist: table-driven edge cases with exact answers, 10^6 random pairs against a
 * long-double oracle (closed form with exhaustive candidates), a true brute force
 * (golden-section search) on a subset, symmetry / rigid-motion / continuity properties,
 * huge inputs, and the fixed-point variant against the double one within its bound. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <float.h>
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include "core/segdist.h"
#include "harness/test_main.h"

/* ---- deterministic random numbers (xorshift64*) */
static uint64_t rng = 0x243F6A8885A308D3ull;
static uint64_t rnext(void)
{
    rng ^= rng >> 12;
    rng ^= rng << 25;
    rng ^= rng >> 27;
    return rng * 0x2545F4914F6CDD1Dull;
}
static double urand(double lo, double hi) { return lo + (hi - lo) * ((double)(rnext() >> 11) * 0x1p-53); }
static v3_t rand_box(double h) { return v3(urand(-h, h), urand(-h, h), urand(-h, h)); }
static v3_t rand_unit(void)
{
    for (;;) {
        v3_t v = rand_box(1);
        double n = v3_norm(v);
        if (n > 0.1 && n <= 1)
            return v3_scale(v, 1 / n);
    }
}
static v3_t lerp(v3_t a, v3_t b, double u) { return v3_add(a, v3_scale(v3_sub(b, a), u)); }

/* ---- the oracle, in long double */
typedef struct { long double x, y, z; } lv_t;
static lv_t L(v3_t v) { lv_t r = { v.x, v.y, v.z }; return r; }
static lv_t lsub(lv_t a, lv_t b) { lv_t r = { a.x - b.x, a.y - b.y, a.z - b.z }; return r; }
static lv_t lax(lv_t a, long double s, lv_t d) { lv_t r = { a.x + s * d.x, a.y + s * d.y, a.z + s * d.z }; return r; }
static long double ldot(lv_t a, lv_t b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static lv_t lcross(lv_t a, lv_t b)
{
    lv_t r = { a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x };
    return r;
}
static long double lclamp01(long double x) { return x < 0 ? 0 : x > 1 ? 1 : x; }

/* Squared distance from point p to segment [a, a + d]. */
static long double pt_seg2(lv_t p, lv_t a, lv_t d)
{
    long double dd = ldot(d, d), u = 0;
    if (dd > 0)
        u = lclamp01(ldot(lsub(p, a), d) / dd);
    lv_t w = lsub(lax(a, u, d), p);
    return ldot(w, w);
}

/* Minimum over the exhaustive candidate set: the four box edges (endpoint to segment)
 * and, when inside the box, the centre lines' critical point. Every candidate is a
 * feasible pair, and the minimum is always among them. */
static long double oracle(v3_t p0, v3_t p1, v3_t q0, v3_t q1)
{
    lv_t P0 = L(p0), P1 = L(p1), Q0 = L(q0), Q1 = L(q1);
    lv_t d1 = lsub(P1, P0), d2 = lsub(Q1, Q0), r = lsub(P0, Q0);
    long double best = pt_seg2(P0, Q0, d2);
    long double c;
    if ((c = pt_seg2(P1, Q0, d2)) < best) best = c;
    if ((c = pt_seg2(Q0, P0, d1)) < best) best = c;
    if ((c = pt_seg2(Q1, P0, d1)) < best) best = c;
    /* The centre lines' critical point: s* from the points (cross-product form), paired
     * with the exact projection of P(s*) onto Q, and symmetrically t* with its projection
     * onto P (a pair (s*, t*) taken independently would be off the valley near parallel). */
    lv_t n = lcross(d1, d2);
    long double nn = ldot(n, n);
    if (nn > 0) {
        long double s = lclamp01(ldot(lcross(d2, r), n) / nn), t = lclamp01(ldot(lcross(d1, r), n) / nn);
        if ((c = pt_seg2(lax(P0, s, d1), Q0, d2)) < best) best = c;
        if ((c = pt_seg2(lax(Q0, t, d2), P0, d1)) < best) best = c;
    }
    return sqrtl(best);
}

/* True brute force: golden-section search over s of the (convex) point-to-segment
 * distance, plus both ends. */
static long double brute(v3_t p0, v3_t p1, v3_t q0, v3_t q1)
{
    lv_t P0 = L(p0), d1 = lsub(L(p1), P0), Q0 = L(q0), d2 = lsub(L(q1), Q0);
    const long double g = 0.61803398874989484820L;
    long double lo = 0, hi = 1;
    long double x1 = hi - g * (hi - lo), x2 = lo + g * (hi - lo);
    long double f1 = pt_seg2(lax(P0, x1, d1), Q0, d2), f2 = pt_seg2(lax(P0, x2, d1), Q0, d2);
    for (int i = 0; i < 160; i++) {
        if (f1 < f2) {
            hi = x2; x2 = x1; f2 = f1;
            x1 = hi - g * (hi - lo);
            f1 = pt_seg2(lax(P0, x1, d1), Q0, d2);
        } else {
            lo = x1; x1 = x2; f1 = f2;
            x2 = lo + g * (hi - lo);
            f2 = pt_seg2(lax(P0, x2, d1), Q0, d2);
        }
    }
    long double best = f1 < f2 ? f1 : f2, c;
    if ((c = pt_seg2(P0, Q0, d2)) < best) best = c;
    if ((c = pt_seg2(lax(P0, 1, d1), Q0, d2)) < best) best = c;
    return sqrtl(best);
}

/* ---- random pairs by category, hard cases overrepresented */
#define NCAT 9
static const char *cat_name[NCAT] = { "uniform", "near-parallel", "crossing", "T-junction", "V-junction",
                                      "collinear", "degenerate", "large-8m", "near-parallel-crossing" };
static void rand_pair(int cat, v3_t *p0, v3_t *p1, v3_t *q0, v3_t *q1)
{
    switch (cat) {
    case 0:
        *p0 = rand_box(1); *p1 = rand_box(1); *q0 = rand_box(1); *q1 = rand_box(1);
        break;
    case 1: { /* direction perturbed by 10^-3 .. 10^-16 rad, random offset */
        v3_t u = rand_unit(), w = rand_unit();
        double ang = pow(10.0, -urand(3, 16));
        v3_t u2 = v3_unit_or(v3_add(u, v3_scale(v3_sub(w, v3_scale(u, v3_dot(w, u))), ang)), u);
        if (rnext() & 1) u2 = v3_scale(u2, -1);
        *p0 = rand_box(1);
        *p1 = v3_axpy(urand(0.01, 1), u, *p0);
        *q0 = v3_add(*p0, v3_add(v3_scale(u, urand(-1, 1)), v3_scale(rand_box(1), pow(10.0, -urand(0, 6)))));
        *q1 = v3_axpy(urand(0.01, 1), u2, *q0);
        break;
    }
    case 2: { /* Q through a point of P's line, crossing or just missing */
        *p0 = rand_box(1); *p1 = rand_box(1);
        v3_t x = lerp(*p0, *p1, urand(-0.1, 1.1)), d = rand_unit();
        *q0 = v3_axpy(-urand(-0.1, 1), d, x);
        *q1 = v3_axpy(urand(-0.1, 1), d, x);
        break;
    }
    case 3: /* T: an endpoint of Q on P */
        *p0 = rand_box(1); *p1 = rand_box(1);
        *q0 = lerp(*p0, *p1, urand(0, 1)); *q1 = rand_box(1);
        break;
    case 4: { /* V: shared endpoint */
        *p0 = rand_box(1); *p1 = rand_box(1); *q1 = rand_box(1);
        *q0 = (rnext() & 1) ? *p0 : *p1;
        if (rnext() & 1) { v3_t tmp = *q0; *q0 = *q1; *q1 = tmp; }
        break;
    }
    case 5: { /* collinear, overlapping or not, sometimes with a tiny offset */
        *p0 = rand_box(1); *p1 = rand_box(1);
        *q0 = lerp(*p0, *p1, urand(-1, 2)); *q1 = lerp(*p0, *p1, urand(-1, 2));
        if (rnext() & 1) {
            v3_t o = v3_scale(rand_unit(), pow(10.0, -urand(6, 16)));
            *q0 = v3_add(*q0, o); *q1 = v3_add(*q1, o);
        }
        break;
    }
    case 6: { /* zero, subnormal and tiny lengths */
        static const double len[] = { 0.0, 4.9e-324, 1e-310, 1e-300, 1e-200, 1e-100, 1e-20, 1e-9 };
        *p0 = rand_box(1); *q0 = rand_box(1);
        *p1 = v3_axpy(len[rnext() % 8], rand_unit(), *p0);
        *q1 = (rnext() & 1) ? v3_axpy(len[rnext() % 8], rand_unit(), *q0) : rand_box(1);
        if (rnext() & 1) { v3_t t0 = *p0, t1 = *p1; *p0 = *q0; *p1 = *q1; *q0 = t0; *q1 = t1; }
        break;
    }
    case 7:
        *p0 = rand_box(8); *p1 = rand_box(8); *q0 = rand_box(8); *q1 = rand_box(8);
        break;
    default: { /* near-parallel, crossing inside both segments */
        v3_t u = rand_unit(), w = rand_unit();
        double ang = pow(10.0, -urand(4, 16));
        v3_t u2 = v3_unit_or(v3_add(u, v3_scale(v3_sub(w, v3_scale(u, v3_dot(w, u))), ang)), u);
        v3_t x = rand_box(1);
        double la = urand(0.01, 1), lb = urand(0.01, 1);
        *p0 = v3_axpy(-la * urand(0, 1), u, x); *p1 = v3_axpy(la, u, *p0);
        *q0 = v3_axpy(-lb * urand(0, 1), u2, x); *q1 = v3_axpy(lb, u2, *q0);
        break;
    }
    }
}

static int finite_result(segdist_t r)
{
    return isfinite(r.dist) && v3_isfinite(r.cp) && v3_isfinite(r.cq) && isfinite(r.s) && isfinite(r.t);
}

/* The result is self-consistent: parameters in [0, 1], points on the segments, dist. */
static double consistency_err(segdist_t r, v3_t p0, v3_t p1, v3_t q0, v3_t q1)
{
    if (!(r.s >= 0 && r.s <= 1 && r.t >= 0 && r.t <= 1 && r.dist >= 0))
        return INFINITY;
    double e = v3_dist(r.cp, v3_axpy(r.s, v3_sub(p1, p0), p0));
    e = fmax(e, v3_dist(r.cq, v3_axpy(r.t, v3_sub(q1, q0), q0)));
    e = fmax(e, fabs(v3_dist(r.cp, r.cq) - r.dist));
    return e;
}

/* ---- edge cases with exact answers */
typedef struct {
    const char *name;
    v3_t p0, p1, q0, q1;
    double dist, s, t; /* s or t < 0: not unique, not checked */
    int kind;          /* -1: not checked */
} edge_case_t;

#define V(x, y, z) { x, y, z }
static const edge_case_t edges[] = {
    { "skew perpendicular", V(-1, 0, 0), V(1, 0, 0), V(0, -1, 1), V(0, 1, 1), 1, 0.5, 0.5, SEGDIST_SKEW },
    { "crossing X", V(-1, 0, 0), V(1, 0, 0), V(0, -1, 0), V(0, 1, 0), 0, 0.5, 0.5, SEGDIST_INTERSECTING },
    { "crossing oblique", V(0, 0, 0), V(2, 2, 2), V(2, 0, 0), V(0, 2, 2), 0, 0.5, 0.5, SEGDIST_INTERSECTING },
    { "T junction", V(-1, 0, 0), V(1, 0, 0), V(0.5, 0, 0), V(0.5, 1, 0), 0, 0.75, 0, SEGDIST_INTERSECTING },
    { "T junction reversed", V(-1, 0, 0), V(1, 0, 0), V(0.5, 1, 0), V(0.5, 0, 0), 0, 0.75, 1, SEGDIST_INTERSECTING },
    { "V junction", V(-1, 0, 0), V(1, 0, 0), V(-1, 0, 0), V(-1, 1, 0), 0, 0, 0, SEGDIST_INTERSECTING },
    { "V junction far ends", V(-1, 0, 0), V(1, 0, 0), V(0, 5, 3), V(1, 0, 0), 0, 1, 1, SEGDIST_INTERSECTING },
    { "lines cross outside", V(0, 0, 0), V(1, 0, 0), V(2, -1, 0), V(2, 1, 0), 1, 1, 0.5, SEGDIST_SKEW },
    { "skew endpoint-endpoint", V(0, 0, 0), V(1, 0, 0), V(2, 1, 0), V(2, 2, 5), 1.4142135623730951, 1, 0, SEGDIST_SKEW },
    { "parallel overlap", V(-1, 0, 0), V(1, 0, 0), V(0, 1, 0), V(2, 1, 0), 1, -1, -1, SEGDIST_PARALLEL },
    { "parallel disjoint", V(-1, 0, 0), V(1, 0, 0), V(2, 1, 0), V(3, 1, 0), 1.4142135623730951, 1, 0, SEGDIST_PARALLEL },
    { "antiparallel disjoint", V(-1, 0, 0), V(1, 0, 0), V(3, 1, 0), V(2, 1, 0), 1.4142135623730951, 1, 1, SEGDIST_PARALLEL },
    { "parallel contained", V(-1, 0, 0), V(1, 0, 0), V(-0.5, 0, 3), V(0.5, 0, 3), 3, -1, -1, SEGDIST_PARALLEL },
    { "collinear overlap", V(-1, 0, 0), V(1, 0, 0), V(0, 0, 0), V(3, 0, 0), 0, -1, -1, SEGDIST_PARALLEL },
    { "collinear disjoint", V(-1, 0, 0), V(1, 0, 0), V(2, 0, 0), V(3, 0, 0), 1, 1, 0, SEGDIST_PARALLEL },
    { "collinear touching", V(-1, 0, 0), V(1, 0, 0), V(1, 0, 0), V(3, 0, 0), 0, 1, 0, SEGDIST_PARALLEL },
    { "identical", V(1, 2, 3), V(4, 5, 6), V(1, 2, 3), V(4, 5, 6), 0, -1, -1, SEGDIST_PARALLEL },
    { "point point same", V(1, 2, 3), V(1, 2, 3), V(1, 2, 3), V(1, 2, 3), 0, -1, -1, SEGDIST_PARALLEL },
    { "point point", V(0, 0, 0), V(0, 0, 0), V(3, 4, 0), V(3, 4, 0), 5, -1, -1, SEGDIST_PARALLEL },
    { "point on segment", V(0, 0, 1), V(0, 0, 1), V(-1, 0, 0), V(1, 0, 0), 1, -1, 0.5, SEGDIST_PARALLEL },
    { "segment to point", V(-1, 0, 0), V(1, 0, 0), V(0.25, 2, 0), V(0.25, 2, 0), 2, 0.625, -1, SEGDIST_PARALLEL },
    { "point beyond end", V(0, 0, 0), V(1, 0, 0), V(4, 4, 0), V(4, 4, 0), 5, 1, -1, SEGDIST_PARALLEL },
    { "subnormal segment", V(0, 0, 0), V(1e-310, 0, 0), V(0, 1, 0), V(0, 2, 0), 1, -1, 0, SEGDIST_PARALLEL },
    { "min subnormal both", V(0, 0, 0), V(4.9e-324, 0, 0), V(0, 4.9e-324, 1), V(0, 0, 1), 1, -1, -1, SEGDIST_PARALLEL },
    { "near parallel 1e-12", V(0, 0, 0), V(1, 0, 0), V(0, 1, 0), V(1, 1 + 1e-12, 0), 1, 0, 0, SEGDIST_PARALLEL },
    { "near parallel crossing", V(0, 0, 0), V(1, 0, 0), V(0, -1e-12, 0), V(1, 1e-12, 0), 0, -1, -1, -1 },
    { "near parallel 1e-9 offset", V(0, 0, 0), V(1, 0, 0), V(0.5, 1, 1e-9), V(1.5, 1, -1e-9), 1, -1, -1, SEGDIST_SKEW },
    { "tiny far from origin", V(7, 7, 7), V(7 + 1e-9, 7, 7), V(7, 7 + 1e-9, 7 + 2e-9), V(7, 7 + 1e-9, 7 + 4e-9), 2.2360679774997897e-9, 0, 0, -1 },
};

static void test_edge_cases(void **state)
{
    (void)state;
    int fails = 0;
    for (size_t i = 0; i < sizeof edges / sizeof edges[0]; i++) {
        const edge_case_t *c = &edges[i];
        for (int variant = 0; variant < 4; variant++) {
            /* the case, with P and Q swapped, with P reversed, with both */
            v3_t p0 = c->p0, p1 = c->p1, q0 = c->q0, q1 = c->q1;
            double s = c->s, t = c->t;
            if (variant & 1) { v3_t a = p0, b = p1; p0 = q0; p1 = q1; q0 = a; q1 = b; double x = s; s = t; t = x; }
            if (variant & 2) { v3_t a = p0; p0 = p1; p1 = a; if (s >= 0) s = 1 - s; }
            segdist_t r = segdist(p0, p1, q0, q1);
            double tol = 1e-15 * (1 + c->dist) + 1e-16 * 8;
            int ok = finite_result(r) && fabs(r.dist - c->dist) <= tol && consistency_err(r, p0, p1, q0, q1) < 1e-15;
            if (s >= 0) ok = ok && fabs(r.s - s) < 1e-12;
            if (t >= 0) ok = ok && fabs(r.t - t) < 1e-12;
            if (c->kind >= 0) ok = ok && (int)r.kind == c->kind;
            if (!ok) {
                fails++;
                print_error("edge '%s' variant %d: dist %.17g (want %.17g) s %.17g t %.17g kind %d (want %d)\n", c->name,
                            variant, r.dist, c->dist, r.s, r.t, r.kind, c->kind);
            }
        }
    }
    assert_int_equal(fails, 0);
}

static void test_random_vs_oracle(void **state)
{
    (void)state;
    const int N = 1000000;
    double max_err[NCAT] = { 0 }, max_cons = 0;
    long nonfinite = 0, count[NCAT] = { 0 };
    for (int i = 0; i < N; i++) {
        int cat = i % 4 == 0 ? 0 : (int)(rnext() % NCAT); /* 25% uniform + the mix */
        v3_t p0, p1, q0, q1;
        rand_pair(cat, &p0, &p1, &q0, &q1);
        segdist_t r = segdist(p0, p1, q0, q1);
        if (!finite_result(r)) {
            nonfinite++;
            continue;
        }
        double err = fabs((double)((long double)r.dist - oracle(p0, p1, q0, q1)));
        if (err > max_err[cat]) max_err[cat] = err;
        count[cat]++;
        double ce = consistency_err(r, p0, p1, q0, q1);
        if (ce > max_cons) max_cons = ce;
    }
    double worst = 0;
    for (int c = 0; c < NCAT; c++) {
        print_message("  %-24s n=%7ld max |dist - oracle| = %.3g m\n", cat_name[c], count[c], max_err[c]);
        worst = fmax(worst, max_err[c]);
    }
    print_message("10^6 pairs: max error %.3g m, non-finite %ld, max self-inconsistency %.3g m\n", worst, nonfinite,
                  max_cons);
    assert_int_equal(nonfinite, 0);
    assert_true(worst <= 1e-12);
    assert_true(max_cons <= 1e-14);
}

static void test_oracle_vs_brute_force(void **state)
{
    (void)state;
    double max_oracle_vs_brute = 0, max_duet_vs_brute = 0;
    for (int i = 0; i < 20000; i++) {
        int cat = (int)(rnext() % NCAT);
        v3_t p0, p1, q0, q1;
        rand_pair(cat, &p0, &p1, &q0, &q1);
        long double bf = brute(p0, p1, q0, q1);
        double eo = fabs((double)(oracle(p0, p1, q0, q1) - bf));
        double ed = fabs((double)((long double)segdist(p0, p1, q0, q1).dist - bf));
        if (eo > max_oracle_vs_brute) max_oracle_vs_brute = eo;
        if (ed > max_duet_vs_brute) max_duet_vs_brute = ed;
    }
    print_message("2*10^4 pairs vs golden-section brute force: oracle %.3g m, segdist %.3g m\n", max_oracle_vs_brute,
                  max_duet_vs_brute);
    assert_true(max_oracle_vs_brute <= 1e-13);
    assert_true(max_duet_vs_brute <= 1e-12);
}

static v3_t rot_apply(m3_t R, v3_t t, v3_t p) { return v3_add(m3_apply(R, p), t); }

static void test_properties(void **state)
{
    (void)state;
    double e_swap = 0, e_rev = 0, e_rigid = 0, e_cont = 0;
    for (int i = 0; i < 100000; i++) {
        int cat = (int)(rnext() % NCAT);
        v3_t p0, p1, q0, q1;
        rand_pair(cat, &p0, &p1, &q0, &q1);
        double d = segdist(p0, p1, q0, q1).dist;
        e_swap = fmax(e_swap, fabs(segdist(q0, q1, p0, p1).dist - d));
        e_rev = fmax(e_rev, fabs(segdist(p1, p0, q0, q1).dist - d));
        e_rev = fmax(e_rev, fabs(segdist(p0, p1, q1, q0).dist - d));
        e_rev = fmax(e_rev, fabs(segdist(p1, p0, q1, q0).dist - d));
        m3_t R = m3_from_axis_angle(rand_unit(), urand(-M3D_PI, M3D_PI));
        v3_t t = rand_box(1);
        double dr = segdist(rot_apply(R, t, p0), rot_apply(R, t, p1), rot_apply(R, t, q0), rot_apply(R, t, q1)).dist;
        e_rigid = fmax(e_rigid, fabs(dr - d));
        /* Moving each endpoint by at most delta moves every segment point by at most delta:
         * the distance changes by at most 2 delta. */
        const double delta = 1e-9;
        double dc = segdist(v3_axpy(delta, rand_unit(), p0), v3_axpy(delta, rand_unit(), p1),
                            v3_axpy(delta, rand_unit(), q0), v3_axpy(delta, rand_unit(), q1)).dist;
        e_cont = fmax(e_cont, fabs(dc - d) - 2 * delta);
    }
    print_message("properties over 10^5 pairs: swap %.3g, reverse %.3g, rigid motion %.3g, continuity excess %.3g m\n",
                  e_swap, e_rev, e_rigid, e_cont);
    assert_true(e_swap <= 1e-14);
    assert_true(e_rev <= 1e-14);
    assert_true(e_rigid <= 1e-13);
    assert_true(e_cont <= 1e-13);
}

static void test_huge_and_extreme_inputs(void **state)
{
    (void)state;
    const double scales[] = { 1e-300, 1e-150, 1e80, 1e150, 1e200, 1e300 };
    for (size_t k = 0; k < sizeof scales / sizeof scales[0]; k++) {
        for (int i = 0; i < 2000; i++) {
            v3_t p0, p1, q0, q1;
            rand_pair((int)(rnext() % NCAT), &p0, &p1, &q0, &q1);
            double sc = scales[k];
            p0 = v3_scale(p0, sc); p1 = v3_scale(p1, sc); q0 = v3_scale(q0, sc); q1 = v3_scale(q1, sc);
            segdist_t r = segdist(p0, p1, q0, q1);
            assert_true(finite_result(r));
            assert_true(r.s >= 0 && r.s <= 1 && r.t >= 0 && r.t <= 1);
            /* Relative to the scale: the oracle in long double has the range for these. */
            long double o = oracle(p0, p1, q0, q1);
            if (!(fabsl((long double)r.dist - o) <= 1e-12L * sc + 1e-300L))
                print_error("scale %g: dist %.17g oracle %.17Lg\n", sc, r.dist, o);
            assert_true(fabsl((long double)r.dist - o) <= 1e-12L * sc + 1e-300L);
        }
    }
    /* Largest finite coordinates: the distance saturates instead of becoming inf. */
    segdist_t r = segdist(v3(-DBL_MAX, 0, 0), v3(-DBL_MAX, 1, 0), v3(DBL_MAX, 0, 0), v3(DBL_MAX, 0, 1));
    assert_true(finite_result(r) && r.dist == DBL_MAX);
    r = segdist(v3(-DBL_MAX, -DBL_MAX, 0), v3(DBL_MAX, DBL_MAX, 0), v3(DBL_MAX, -DBL_MAX, 1), v3(-DBL_MAX, DBL_MAX, 1));
    assert_true(finite_result(r) && r.dist <= 1e-12 * DBL_MAX && fabs(r.s - 0.5) < 1e-12);
}


/* segdist_polylines (the vectorised branch-free kernel) against segdist() and the oracle. */
static void test_polylines(void **state)
{
    (void)state;
    double max_vs_segdist = 0, max_vs_oracle = 0;
    for (int k = 0; k < 20000; k++) {
        enum { NA = 7, NB = 11 };
        v3_t A[NA + 1], B[NB + 1];
        int mode = k % 5;
        double sc = k % 7 == 0 ? 1e200 : k % 11 == 0 ? 1e-200 : 1.0;
        for (int i = 0; i <= NA; i++) A[i] = v3_scale(rand_box(1), sc);
        for (int i = 0; i <= NB; i++) B[i] = v3_scale(rand_box(1), sc);
        if (mode == 1) /* parallel chains: B = A shifted */
            for (int i = 0; i <= NA; i++) B[i] = v3_add(A[i], v3_scale(v3(0.1, 0, 0), sc));
        if (mode == 2) /* repeated points: zero-length segments */
            for (int i = 0; i < NA; i += 2) A[i + 1] = A[i];
        if (mode == 3) /* shared points: V and T junctions, crossing */
            for (int i = 0; i <= NA; i++) B[i] = (i & 1) ? A[i] : lerp(A[i], A[(i + 1) % (NA + 1)], 0.5);
        if (mode == 4) { /* pairs from the hard categories */
            for (int i = 0; i < NA; i += 2) {
                v3_t p0, p1, q0, q1;
                rand_pair((int)(rnext() % NCAT), &p0, &p1, &q0, &q1);
                A[i] = v3_scale(p0, sc); A[i + 1] = v3_scale(p1, sc); B[i] = v3_scale(q0, sc); B[i + 1] = v3_scale(q1, sc);
            }
        }
        int first = k % 3 == 0 ? 3 : 0;
        double dm[NA * NB];
        for (int i = 0; i < NA * NB; i++) dm[i] = -7;
        int bi, bj;
        double best = segdist_polylines(A, NA, B, NB, first, dm, NB, &bi, &bj);
        double m = INFINITY;
        int mi = -1, mj = -1;
        for (int i = 0; i < NA; i++)
            for (int j = 0; j < NB; j++) {
                if (i < first || j < first) {
                    assert_true(dm[i * NB + j] == -7); /* untouched */
                    continue;
                }
                double d = dm[i * NB + j];
                assert_true(isfinite(d) && d >= 0);
                double ref = segdist(A[i], A[i + 1], B[j], B[j + 1]).dist;
                double o = (double)oracle(A[i], A[i + 1], B[j], B[j + 1]);
                max_vs_segdist = fmax(max_vs_segdist, fabs(d - ref) / sc);
                max_vs_oracle = fmax(max_vs_oracle, fabs(d - o) / sc);
                if (d < m) { m = d; mi = i; mj = j; }
            }
        assert_true(best == m && bi == mi && bj == mj);
    }
    print_message("segdist_polylines over 20000 polyline pairs (7 x 11, hard cases, 1e-200..1e200 m): "
                  "vs segdist %.3g, vs oracle %.3g (relative to scale)\n", max_vs_segdist, max_vs_oracle);
    assert_true(max_vs_segdist <= 1e-13);
    assert_true(max_vs_oracle <= 1e-12);
    /* segdist_batch: the same kernel over independent pairs (n not a multiple of 8). */
    enum { NBATCH = 1003 };
    static v3_t pts[4 * NBATCH];
    static double bd[NBATCH];
    double max_batch = 0;
    for (int rep = 0; rep < 100; rep++) {
        for (int k = 0; k < NBATCH; k++) {
            double sc = k % 13 == 0 ? 1e300 : k % 17 == 0 ? 1e-300 : 1.0;
            rand_pair((int)(rnext() % NCAT), &pts[4 * k], &pts[4 * k + 1], &pts[4 * k + 2], &pts[4 * k + 3]);
            for (int q = 0; q < 4; q++) pts[4 * k + q] = v3_scale(pts[4 * k + q], sc);
        }
        segdist_batch(pts, NBATCH, bd);
        for (int k = 0; k < NBATCH; k++) {
            double sc = k % 13 == 0 ? 1e300 : k % 17 == 0 ? 1e-300 : 1.0;
            assert_true(isfinite(bd[k]) && bd[k] >= 0);
            double o = (double)oracle(pts[4 * k], pts[4 * k + 1], pts[4 * k + 2], pts[4 * k + 3]);
            max_batch = fmax(max_batch, fabs(bd[k] - o) / sc);
        }
    }
    print_message("segdist_batch over 10^5 pairs (hard cases, 1e-300..1e300 m): vs oracle %.3g (relative to scale)\n",
                  max_batch);
    assert_true(max_batch <= 1e-12);
    /* n = 0 (and negative): nothing written. */
    for (int k = 0; k < NBATCH; k++) bd[k] = -7.0;
    segdist_batch(pts, 0, bd);
    segdist_batch(pts, -1, bd);
    for (int k = 0; k < NBATCH; k++) assert_true(bd[k] == -7.0);

    int bi = 5, bj = 5;
    v3_t P[2] = { v3(0, 0, 0), v3(1, 0, 0) };
    assert_true(segdist_polylines(P, 1, P, 1, 1, NULL, 1, &bi, &bj) == -1.0 && bi == -1 && bj == -1);
}

/* ---- fixed point */
static v3fx_t fx_of(v3_t p) { return v3fx_from_m(p); }

static void test_fx_vs_double(void **state)
{
    (void)state;
    const int N = 1000000;
    const double U = 1.0 / (1 << SEGDIST_FX_SHIFT);
    double max_err_u[NCAT] = { 0 }, max_cons_u = 0;
    long kind_mismatch = 0;
    for (int i = 0; i < N; i++) {
        int cat = i % 4 == 0 ? 0 : (int)(rnext() % NCAT);
        v3_t p0, p1, q0, q1;
        rand_pair(cat, &p0, &p1, &q0, &q1);
        /* Scale the +-1 m categories to +-4 m; clamp the 8 m one to +-8 m (the contract). */
        double sc = cat == 7 ? 1.0 : 4.0;
        v3fx_t a0 = fx_of(v3_scale(p0, sc)), a1 = fx_of(v3_scale(p1, sc)), b0 = fx_of(v3_scale(q0, sc)),
               b1 = fx_of(v3_scale(q1, sc));
        segdist_fx_t f = segdist_fx(a0, a1, b0, b1);
        segdist_t d = segdist(v3fx_to_m(a0), v3fx_to_m(a1), v3fx_to_m(b0), v3fx_to_m(b1));
        double err = fabs((double)f.dist * U - d.dist) / U;
        if (err > max_err_u[cat]) max_err_u[cat] = err;
        assert_true(f.s >= 0 && f.s <= (1 << 30) && f.t >= 0 && f.t <= (1 << 30) && f.dist >= 0);
        double cons = fabs(v3_dist(v3fx_to_m(f.cp), v3fx_to_m(f.cq)) - (double)f.dist * U) / U;
        if (cons > max_cons_u) max_cons_u = cons;
        if (d.dist > 8 * U && (f.kind == SEGDIST_INTERSECTING || d.kind == SEGDIST_INTERSECTING))
            kind_mismatch++;
        if (f.kind == SEGDIST_PARALLEL && d.kind == SEGDIST_SKEW && d.dist > 8 * U)
            kind_mismatch++;
    }
    double worst = 0;
    for (int c = 0; c < NCAT; c++) {
        print_message("  %-24s max |fx - double| = %.3f U\n", cat_name[c], max_err_u[c]);
        worst = fmax(worst, max_err_u[c]);
    }
    print_message("fixed vs double over 10^6 pairs within +-8 m: max %.3f U = %.3g m (bound %d U), "
                  "|cp-cq| vs dist %.3f U, kind mismatches %ld\n",
                  worst, worst * U, SEGDIST_FX_ERR_BOUND_U, max_cons_u, kind_mismatch);
    assert_true(worst <= SEGDIST_FX_ERR_BOUND_U);
    assert_int_equal(kind_mismatch, 0);
}

static void test_fx_edges_and_extremes(void **state)
{
    (void)state;
    const double U = 1.0 / (1 << SEGDIST_FX_SHIFT);
    /* The exact edge table, in fixed point (the cases within the grid's resolution). */
    for (size_t i = 0; i < sizeof edges / sizeof edges[0]; i++) {
        const edge_case_t *c = &edges[i];
        segdist_fx_t f = segdist_fx(fx_of(c->p0), fx_of(c->p1), fx_of(c->q0), fx_of(c->q1));
        segdist_t d = segdist(v3fx_to_m(fx_of(c->p0)), v3fx_to_m(fx_of(c->p1)), v3fx_to_m(fx_of(c->q0)),
                              v3fx_to_m(fx_of(c->q1)));
        if (fabs((double)f.dist * U - d.dist) > 2 * U)
            print_error("fx edge '%s': %lld U vs %.9g m\n", c->name, (long long)f.dist, d.dist);
        assert_true(fabs((double)f.dist * U - d.dist) <= 2 * U);
    }
    /* Exact answers on the grid. */
    segdist_fx_t f = segdist_fx(fx_of(v3(-1, 0, 0)), fx_of(v3(1, 0, 0)), fx_of(v3(0, -1, 1)), fx_of(v3(0, 1, 1)));
    assert_true(f.dist == (1 << 20) && f.s == (1 << 29) && f.t == (1 << 29) && f.kind == SEGDIST_SKEW);
    f = segdist_fx(fx_of(v3(-1, 0, 0)), fx_of(v3(1, 0, 0)), fx_of(v3(0.5, 0, 0)), fx_of(v3(0.5, 1, 0)));
    assert_true(f.dist == 0 && f.kind == SEGDIST_INTERSECTING && f.t == 0);
    f = segdist_fx(fx_of(v3(-1, 0, 0)), fx_of(v3(1, 0, 0)), fx_of(v3(2, 1, 0)), fx_of(v3(3, 1, 0)));
    assert_true(llabs(f.dist - (int64_t)llround(1.4142135623730951 * (1 << 20))) <= 1 && f.kind == SEGDIST_PARALLEL);
    v3fx_t z = { 0, 0, 0 };
    f = segdist_fx(z, z, z, z);
    assert_true(f.dist == 0 && f.kind == SEGDIST_PARALLEL);
    /* Extreme int32 inputs: no overflow (checked under -fsanitize=undefined too), sane result. */
    const int32_t M = INT32_MAX, m = INT32_MIN;
    v3fx_t A = { m, m, m }, B = { M, M, M }, C = { M, m, 0 }, D = { m, M, 0 };
    f = segdist_fx(A, B, C, D);
    assert_true(f.dist >= 0 && f.dist <= (INT64_C(1) << 26));
    f = segdist_fx(A, A, B, B);
    double want = sqrt(3.0) * ((double)M - (double)m);
    assert_true(fabs((double)f.dist - want) <= 1e-6 * want);
    for (int i = 0; i < 100000; i++) {
        v3fx_t P[4];
        for (int k = 0; k < 4; k++) {
            P[k].x = (int32_t)(uint32_t)rnext(); P[k].y = (int32_t)(uint32_t)rnext(); P[k].z = (int32_t)(uint32_t)rnext();
        }
        f = segdist_fx(P[0], P[1], P[2], P[3]);
        segdist_t d = segdist(v3fx_to_m(P[0]), v3fx_to_m(P[1]), v3fx_to_m(P[2]), v3fx_to_m(P[3]));
        assert_true(f.dist >= 0 && f.s >= 0 && f.s <= (1 << 30) && f.t >= 0 && f.t <= (1 << 30));
        /* Beyond +-16 m precision degrades to 2^k0 U (k0 <= 8): a loose check. */
        assert_true(fabs((double)f.dist * U - d.dist) <= 2e-3 + 1e-6 * d.dist);
    }
    /* Conversions round and saturate. */
    v3fx_t c = v3fx_from_m(v3(1.0, -0.5 / (1 << 20) * 0.999, 1e9));
    assert_true(c.x == (1 << 20) && c.y == 0 && c.z == INT32_MAX);
    c = v3fx_from_m(v3(-1e9, NAN, -INFINITY));
    assert_true(c.x == -INT32_MAX && c.y == 0 && c.z == -INT32_MAX);
}

/* Near-parallel and parallel long segments at the ends of the int32 range (and just inside
 * +-16 m, where no pre-shift happens): the parallel label's a e product is then ~9*2^60,
 * beyond int64 (it overflowed before the split product; UBSan aborts on it in core-ubsan,
 * and in the -O2 build the wrapped product mislabelled exactly parallel pairs as SKEW).
 * Oracle: the long-double closed form on the same grid points. Bound: inputs beyond
 * 2^25 U are shifted right by k0 bits (segdist.c), which perturbs R, D1, D2 by < sqrt(3)
 * units of 2^k0 U each, so the distance moves by < 3 sqrt(3) units twice (the parameters
 * found on the perturbed pair, the distance taken on the true one), plus the 4 U bound
 * and the final shift and rounding: < 17 units of 2^k0 U; asserted as 20. */
static int fx_k0(v3fx_t p0, v3fx_t p1, v3fx_t q0, v3fx_t q1)
{
    int64_t d[9] = { (int64_t)p1.x - p0.x, (int64_t)p1.y - p0.y, (int64_t)p1.z - p0.z,
                     (int64_t)q1.x - q0.x, (int64_t)q1.y - q0.y, (int64_t)q1.z - q0.z,
                     (int64_t)p0.x - q0.x, (int64_t)p0.y - q0.y, (int64_t)p0.z - q0.z };
    int k0 = 0;
    for (int i = 0; i < 9; i++) {
        uint64_t v = (uint64_t)llabs(d[i]);
        int bits = 0;
        while (v) { v >>= 1; bits++; }
        if (bits - 25 > k0) k0 = bits - 25;
    }
    return k0;
}

static void test_fx_near_parallel_extremes(void **state)
{
    (void)state;
    const double U = 1.0 / (1 << SEGDIST_FX_SHIFT);
    const int32_t M = INT32_MAX, m = INT32_MIN, H = (1 << 24) - 1; /* H: 16 m - 1 U */
    /* Exactly parallel along (1, 1, 1) (offset K), and anti-parallel: the label must be
     * PARALLEL and the distance the oracle's. */
    const int32_t lims[2][2] = { { m, M }, { -H, H } };
    const int32_t offs[5] = { 0, 1, 1000, 1 << 20, 1 << 28 };
    int exact_cases = 0;
    for (int l = 0; l < 2; l++) {
        const int32_t lo = lims[l][0], hi = lims[l][1];
        for (int o = 0; o < 5; o++) {
            const int32_t K = l == 1 && offs[o] > (1 << 20) ? 1 << 12 : offs[o];
            for (int rev = 0; rev < 2; rev++) {
                v3fx_t p0 = { lo, lo, lo }, p1 = { hi, hi, hi };
                v3fx_t q0 = { lo + K, lo, lo }, q1 = { hi, hi - K, hi - K };
                if (rev) { v3fx_t t = q0; q0 = q1; q1 = t; }
                segdist_fx_t f = segdist_fx(p0, p1, q0, q1);
                double want = (double)oracle(v3fx_to_m(p0), v3fx_to_m(p1), v3fx_to_m(q0), v3fx_to_m(q1));
                double tol = 20.0 * (double)(1 << fx_k0(p0, p1, q0, q1)) * U;
                if (f.kind != SEGDIST_PARALLEL || fabs((double)f.dist * U - want) > tol)
                    print_error("fx parallel [%d, %d] K %d rev %d: kind %d dist %lld U, oracle %.9g m\n", lo, hi, K,
                                rev, f.kind, (long long)f.dist, want);
                assert_int_equal(f.kind, SEGDIST_PARALLEL);
                assert_true(fabs((double)f.dist * U - want) <= tol);
                exact_cases++;
            }
        }
    }
    /* Random near-parallel long diagonals (each axis's sign random), Q offset and its far
     * end perturbed by 2^0 .. 2^20 U, within [-lim, lim] for lim = INT32_MAX or 16 m. */
    double worst = 0;
    const int N = 20000;
    for (int i = 0; i < N; i++) {
        const int64_t lim = (i & 1) ? M : H;
        const int64_t pert = INT64_C(1) << (rnext() % 21);
        const int64_t c = lim - 2 * pert - 2;
        v3fx_t p0, p1, q0, q1;
        int32_t a0[3], a1[3], b0[3], b1[3];
        for (int k = 0; k < 3; k++) {
            const int64_t sg = (rnext() & 1) ? 1 : -1;
            const int64_t off = (int64_t)(rnext() % (uint64_t)(2 * pert + 1)) - pert;
            const int64_t dq = (int64_t)(rnext() % (uint64_t)(2 * pert + 1)) - pert;
            a0[k] = (int32_t)(-sg * c);
            a1[k] = (int32_t)(sg * c);
            b0[k] = (int32_t)(-sg * c + off);
            b1[k] = (int32_t)(sg * c + off + dq);
        }
        p0.x = a0[0]; p0.y = a0[1]; p0.z = a0[2];
        p1.x = a1[0]; p1.y = a1[1]; p1.z = a1[2];
        q0.x = b0[0]; q0.y = b0[1]; q0.z = b0[2];
        q1.x = b1[0]; q1.y = b1[1]; q1.z = b1[2];
        if (rnext() & 1) { v3fx_t t = q0; q0 = q1; q1 = t; }
        segdist_fx_t f = segdist_fx(p0, p1, q0, q1);
        double want = (double)oracle(v3fx_to_m(p0), v3fx_to_m(p1), v3fx_to_m(q0), v3fx_to_m(q1));
        const double unit = (double)(1 << fx_k0(p0, p1, q0, q1)) * U;
        const double err = fabs((double)f.dist * U - want) / unit;
        if (err > worst) worst = err;
        assert_true(f.dist >= 0 && f.s >= 0 && f.s <= (1 << 30) && f.t >= 0 && f.t <= (1 << 30));
        if (err > 20.0)
            print_error("fx near-parallel %d: dist %lld U, oracle %.9g m, err %.2f units of %.3g m\n", i,
                        (long long)f.dist, want, err, unit);
        assert_true(err <= 20.0);
    }
    print_message("fx near-parallel extremes: %d exactly parallel, %d near-parallel pairs up to INT32 and 16 m: "
                  "max |fx - oracle| = %.2f units of 2^k0 U (bound 20)\n", exact_cases, N, worst);
}

/* The asserts on the headers' invariants are compiled in (Makefile: NDEBUG is never
 * defined): segdist_polylines() with NULL point arrays, which segdist.h rules out, must
 * abort on its assert (SIGABRT) in a child, not fault on the NULL (SIGSEGV) or return. */
static void test_asserts_active(void **state)
{
    (void)state;
#ifdef NDEBUG
    skip();
#else
    pid_t pid = fork();
    assert_true(pid >= 0);
    if (pid == 0) {
        if (!freopen("/dev/null", "w", stderr)) /* the assert's message */
            _exit(3);
        int bi, bj;
        segdist_polylines(NULL, 1, NULL, 1, 0, NULL, 1, &bi, &bj);
        _exit(0);
    }
    int st = 0;
    assert_true(waitpid(pid, &st, 0) == pid);
    assert_true(WIFSIGNALED(st));
    assert_int_equal(WTERMSIG(st), SIGABRT);
#endif
}

#define TESTS(X)                      \
    X(test_edge_cases)                \
    X(test_random_vs_oracle)          \
    X(test_oracle_vs_brute_force)     \
    X(test_properties)                \
    X(test_huge_and_extreme_inputs)   \
    X(test_polylines)                 \
    X(test_fx_vs_double)              \
    X(test_fx_edges_and_extremes)     \
    X(test_fx_near_parallel_extremes) \
    X(test_asserts_active)
DUET_TEST_MAIN(TESTS)
