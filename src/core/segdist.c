/* segdist: see segdist.h. Closest points of two 3-D segments (paper.md section 1).
 *
 * Notation: d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0, n = d1 x d2, nn = |n|^2,
 * a = d1.d1, e = d2.d2, b = d1.d2, c = d1.r, f = d2.r. The squared distance
 * F(s, t) = |r + s d1 - t d2|^2 is a convex quadratic on the box [0,1]^2.
 *
 * Cases
 * - Skew, well conditioned (a e - b^2 > a e / 16, the angle above 14.5 deg; the common
 *   case): the centre lines' closest point s* = (b f - c e) / (a e - b^2). The Gram
 *   form's rounding error is ~eps |d1||d2|^2 |r| against a denominator >= a e / 16, i.e.
 *   ~16 eps relative: accurate, and the cheapest.
 * - Near parallel (below 14.5 deg), parallel and degenerate: the Gram form cancels
 *   catastrophically (relative error ~eps / sin^2(angle), which is how Gram-form codes end
 *   up 1e-8 m off at 1e-8 rad), so s* is taken in the equivalent cross-product form
 *       s* = (d2 x r).n / nn     (Lagrange's identity),
 *   evaluated from the points, whose error is ~eps / sin(angle). Where s* is still
 *   inaccurate, the valley of F is flat: F(s, t_opt(s)) = F* + (nn/e)(s - s*)^2, so a
 *   parameter error ds costs at most (nn/e) ds^2 in F, which stays at rounding level
 *   for every angle (nn/e ~ a sin^2, ds ~ eps/sin). So no parallel threshold is needed
 *   for accuracy; SEGDIST_PARALLEL_SIN2 only labels the pair. Exactly parallel or
 *   degenerate (nn == 0, hence sn == 0): s starts at 0, and the clamping below is then
 *   the exact 1-D interval distance (project p0 onto Q, project that point back onto P).
 * - In both cases the box is handled by clamping (Ericson, Real-Time Collision Detection
 *   5.1.9): s = clamp(s*), t = clamp(t_opt(s)), and if t was clamped s = clamp(s_opt(t)),
 *   where t_opt(s) = (b s + f)/e and s_opt(t) = (b t - c)/a are exact 1-D projections.
 *   If (s*, t*) is in the box this returns it; otherwise the result satisfies the KKT
 *   conditions of the convex problem, hence is the minimum. t is always t_opt(s) (never
 *   t* computed on its own), which keeps (s, t) in the valley where s* is inaccurate.
 * - Intersecting: the pair touches; found by either path with distance 0 (to rounding),
 *   and labelled when dist^2 <= 2^-96 (a + e).
 * Division: every quotient is num/den evaluated only once 0 < num < den and den > 0 are
 * established by comparison, so the quotient is in (0, 1); nothing is ever divided by a
 * quantity that is not known to exceed the numerator. Comparisons are written so that a
 * NaN (only possible after overflow, coordinates beyond ~1e75 m) falls to a clamp value;
 * such inputs, and configurations below ~1e-120 m, are recomputed after an exact
 * power-of-two rescaling (the range check at the end of segdist_core()).
 *
 * Speed: the fast path is branch-light (one predictable conditioning test, the clamps),
 * writes its result in place, and keeps the rare rescaling out of line (cold).
 */
#include "core/segdist.h"

#include <assert.h>
#include <stddef.h>
#include <float.h>
#include <math.h>

/* sin^2 of the angle below which a pair is labelled parallel: 2^-66, sin <= 1.16e-10
 * (a power of two so that the fixed-point variant applies exactly the same test). */
#define SEGDIST_PARALLEL_SIN2 (1.0 / 73786976294838206464.0) /* 2^-66 */
/* Touch tolerance for the label: dist^2 <= 2^-96 (a + e), i.e. dist below about 3.6e-15
 * times the segments' length (rounding level). */
/* sin^2 of the angle above which the Gram form is used: 1/16 (14.5 deg). */
#define SEGDIST_GRAM_MIN_SIN2 0.0625
#define SEGDIST_TOUCH_REL2 (1.0 / 79228162514264337593543950336.0) /* 2^-96 */

static inline double dot3(double ax, double ay, double az, double bx, double by, double bz)
{
    return ax * bx + ay * by + az * bz;
}

/* Clamped quotient in [0, 1]: num/den if 0 < num < den, else 0 or 1; NaN -> 0. */
static inline double clamp_ratio(double num, double den)
{
    if (!(num > 0.0))
        return 0.0;
    if (num >= den)
        return 1.0;
    return num / den;
}

#if defined(__GNUC__)
#define SEGDIST_ALWAYS_INLINE static inline __attribute__((always_inline))
#else
#define SEGDIST_ALWAYS_INLINE static inline
#endif

/* The result, or dist = -1 when the input needs the rescaled slow path. */
SEGDIST_ALWAYS_INLINE segdist_t segdist_core(v3_t p0, v3_t p1, v3_t q0, v3_t q1)
{
    segdist_t out;
    const double d1x = p1.x - p0.x, d1y = p1.y - p0.y, d1z = p1.z - p0.z;
    const double d2x = q1.x - q0.x, d2y = q1.y - q0.y, d2z = q1.z - q0.z;
    const double rx = p0.x - q0.x, ry = p0.y - q0.y, rz = p0.z - q0.z;
    const double a = dot3(d1x, d1y, d1z, d1x, d1y, d1z);
    const double e = dot3(d2x, d2y, d2z, d2x, d2y, d2z);
    const double b = dot3(d1x, d1y, d1z, d2x, d2y, d2z);
    const double c = dot3(d1x, d1y, d1z, rx, ry, rz);
    const double f = dot3(d2x, d2y, d2z, rx, ry, rz);
    const double ae = a * e;
    double den = ae - b * b, sn;
    int parallel = 0;
    if (den > SEGDIST_GRAM_MIN_SIN2 * ae) {
        /* Well conditioned (angle above 14.5 deg): the Gram form is accurate to ~16 eps. */
        sn = b * f - c * e;
    } else {
        /* Near parallel or degenerate: the cross-product form, from the points. */
        const double nx = d1y * d2z - d1z * d2y;
        const double ny = d1z * d2x - d1x * d2z;
        const double nz = d1x * d2y - d1y * d2x;
        den = dot3(nx, ny, nz, nx, ny, nz);
        sn = dot3(d2y * rz - d2z * ry, d2z * rx - d2x * rz, d2x * ry - d2y * rx, nx, ny, nz);
        parallel = den <= SEGDIST_PARALLEL_SIN2 * ae;
    }
    /* den == 0 (parallel or degenerate): sn == 0 too, and s = 0 starts the 1-D case. */
    double s = clamp_ratio(sn, den), t;
    /* t_opt(s) = (b s + f) / e */
    const double tnum = b * s + f;
    if (tnum > 0.0 && tnum < e) {
        t = tnum / e;
    } else if (!(tnum > 0.0)) {
        t = 0.0;
        s = clamp_ratio(-c, a);                 /* s_opt(0) = -c / a */
    } else {
        t = 1.0;
        s = clamp_ratio(b - c, a);              /* s_opt(1) = (b - c) / a */
    }

    out.s = s;
    out.t = t;
    out.cp.x = p0.x + s * d1x;
    out.cp.y = p0.y + s * d1y;
    out.cp.z = p0.z + s * d1z;
    out.cq.x = q0.x + t * d2x;
    out.cq.y = q0.y + t * d2y;
    out.cq.z = q0.z + t * d2z;
    const double wx = out.cp.x - out.cq.x, wy = out.cp.y - out.cq.y, wz = out.cp.z - out.cq.z;
    const double d2sq = dot3(wx, wy, wz, wx, wy, wz);
    const double len2 = a + e;
    out.dist = sqrt(d2sq);
    out.kind = parallel ? SEGDIST_PARALLEL : d2sq <= SEGDIST_TOUCH_REL2 * len2 ? SEGDIST_INTERSECTING : SEGDIST_SKEW;
    /* Range: |r| <= |w| + |d1| + |d2|, so with hi <= 2^500 every coordinate difference
     * is below 2^251 and every product above (degree 4 at most) below 2^1005: nothing
     * overflowed. Below 2^-800 the configuration is so small that squares underflow.
     * Outside (or NaN, after an overflow): the rescaled slow path. */
    const double hi = len2 + d2sq;
    if (!(hi <= 0x1p500 && hi >= 0x1p-800))
        out.dist = -1.0;
    return out;
}

#if defined(__GNUC__)
__attribute__((noinline, cold))
#endif
static segdist_t segdist_rescaled(v3_t p0, v3_t p1, v3_t q0, v3_t q1)
{
    const v3_t v[4] = { p0, p1, q0, q1 };
    double m = 0.0;
    for (int i = 0; i < 4; i++)
        m = fmax(m, fmax(fabs(v[i].x), fmax(fabs(v[i].y), fabs(v[i].z))));
    int ex = 0;
    (void)frexp(m, &ex);
    const double k = ldexp(1.0, -ex);
    segdist_t r = segdist_core(v3_scale(p0, k), v3_scale(p1, k), v3_scale(q0, k), v3_scale(q1, k));
    if (r.dist < 0.0) /* all four points coincide at 0 */
        r.dist = 0.0;
    /* Closest points from the original coordinates: (1 - s) p0 + s p1 cannot overflow. */
    r.cp = v3((1 - r.s) * p0.x + r.s * p1.x, (1 - r.s) * p0.y + r.s * p1.y, (1 - r.s) * p0.z + r.s * p1.z);
    r.cq = v3((1 - r.t) * q0.x + r.t * q1.x, (1 - r.t) * q0.y + r.t * q1.y, (1 - r.t) * q0.z + r.t * q1.z);
    r.dist = r.dist <= ldexp(DBL_MAX, -ex) ? ldexp(r.dist, ex) : DBL_MAX;
    return r;
}

segdist_t segdist(v3_t p0, v3_t p1, v3_t q0, v3_t q1)
{
    segdist_t r = segdist_core(p0, p1, q0, q1);
    if (r.dist < 0.0) /* only for coordinates beyond ~1e75 m or configurations below 1e-120 m */
        r = segdist_rescaled(p0, p1, q0, q1);
    return r;
}

/* Polylines: a branch-free form of the same method, over SEGDIST_LANES segments of B at a
 * time, written so that the compiler vectorises it (2 or 4 pairs per instruction):
 * - s* always in the cross-product form (no conditioning branch);
 * - the clamping without branches: s = clamp(s*), t = clamp(t_opt(s)), s = clamp(s_opt(t)).
 *   The last step is Ericson's "recompute s if t was clamped" done unconditionally: when t
 *   was not clamped it returns s again (s_opt(t_opt(s)) = s at the constrained optimum,
 *   by the KKT conditions), and in general it can only lower F, so the result is the same
 *   minimum as segdist_core();
 * - quotients as products with reciprocals of max(x, DBL_MIN): the divisors never go below
 *   DBL_MIN, and in the checked range (hi, as in segdist_core()) every numerator times its
 *   reciprocal is finite before it is clamped to [0, 1]. Where x < DBL_MIN the segment is a
 *   point (or the pair parallel to 1e-154) and any parameter in [0, 1] is exact to 1e-154 m.
 * Pairs outside the range check are recomputed with segdist(). */
#define SEGDIST_LANES 8

static inline double clamp01(double x)
{
    x = x > 0.0 ? x : 0.0;
    return x < 1.0 ? x : 1.0;
}

static inline double recip_floor(double x) { return 1.0 / (x > DBL_MIN ? x : DBL_MIN); }

/* One segment of a lane group, structure of arrays: start point and direction. */
typedef struct {
    double x[SEGDIST_LANES], y[SEGDIST_LANES], z[SEGDIST_LANES];
    double ux[SEGDIST_LANES], uy[SEGDIST_LANES], uz[SEGDIST_LANES];
} seg_lanes_t;

static inline void lanes_set(seg_lanes_t *L, int l, v3_t p0, v3_t p1)
{
    L->x[l] = p0.x; L->y[l] = p0.y; L->z[l] = p0.z;
    L->ux[l] = p1.x - p0.x; L->uy[l] = p1.y - p0.y; L->uz[l] = p1.z - p0.z;
}

/* Distances of the lane pairs (P[l], Q[l]), in d2[], and their range values hi[l]
 * (accept the lane when 2^-800 <= hi <= 2^500, as segdist_core()). Branch-free, so the
 * compiler vectorises the loop. */
#if defined(__GNUC__) && defined(__x86_64__) && defined(__linux__) && !defined(SEGDIST_NO_CLONES)
/* Also an AVX2 build of the kernel (4 lanes per instruction), chosen at load time on CPUs
 * that have it; no FMA contraction in ISO C mode, so both give the same bits. */
__attribute__((target_clones("avx2", "default")))
#endif
static void lanes_dist2(const seg_lanes_t *P, const seg_lanes_t *Q, double d2[SEGDIST_LANES],
                        double hi[SEGDIST_LANES])
{
    for (int l = 0; l < SEGDIST_LANES; l++) {
        const double vx = P->ux[l], vy = P->uy[l], vz = P->uz[l];
        const double ux = Q->ux[l], uy = Q->uy[l], uz = Q->uz[l];
        const double rx = P->x[l] - Q->x[l], ry = P->y[l] - Q->y[l], rz = P->z[l] - Q->z[l];
        const double aa = vx * vx + vy * vy + vz * vz, ee = ux * ux + uy * uy + uz * uz;
        const double bb = vx * ux + vy * uy + vz * uz;
        const double c = vx * rx + vy * ry + vz * rz;
        const double f = ux * rx + uy * ry + uz * rz;
        const double nx = vy * uz - vz * uy, ny = vz * ux - vx * uz, nz = vx * uy - vy * ux;
        const double nn = nx * nx + ny * ny + nz * nz;
        const double sn = (uy * rz - uz * ry) * nx + (uz * rx - ux * rz) * ny + (ux * ry - uy * rx) * nz;
        double s = clamp01(sn * recip_floor(nn));
        const double t = clamp01((bb * s + f) * recip_floor(ee));
        s = clamp01((bb * t - c) * recip_floor(aa));
        const double wx = rx + s * vx - t * ux, wy = ry + s * vy - t * uy, wz = rz + s * vz - t * uz;
        const double w2 = wx * wx + wy * wy + wz * wz;
        d2[l] = sqrt(w2); /* vectorised too (no errno): the distance */
        hi[l] = aa + ee + w2;
    }
}

static inline int lane_ok(double hi) { return hi <= 0x1p500 && hi >= 0x1p-800; }

double segdist_polylines(const v3_t *a, int na, const v3_t *b, int nb, int first, double *dist, int ld,
                         int *best_i, int *best_j)
{
    assert(a != NULL && b != NULL); /* segdist.h: a holds na + 1 points, b nb + 1 */
    double best = -1.0;
    int bi = -1, bj = -1;
    if (first < 0)
        first = 0;
    for (int j0 = first; j0 < nb; j0 += SEGDIST_LANES) {
        /* B's segments j0 .. j0 + 7 in lanes, padded with the last one. */
        seg_lanes_t Q, P;
        const int nl = nb - j0 < SEGDIST_LANES ? nb - j0 : SEGDIST_LANES;
        for (int l = 0; l < SEGDIST_LANES; l++) {
            const int j = j0 + (l < nl ? l : nl - 1);
            lanes_set(&Q, l, b[j], b[j + 1]);
        }
        for (int i = first; i < na; i++) {
            lanes_set(&P, 0, a[i], a[i + 1]);
            for (int l = 1; l < SEGDIST_LANES; l++) { /* broadcast A's segment i */
                P.x[l] = P.x[0]; P.y[l] = P.y[0]; P.z[l] = P.z[0];
                P.ux[l] = P.ux[0]; P.uy[l] = P.uy[0]; P.uz[l] = P.uz[0];
            }
            double d2[SEGDIST_LANES], hi[SEGDIST_LANES];
            lanes_dist2(&P, &Q, d2, hi);
            for (int l = 0; l < nl; l++) {
                const int j = j0 + l;
                const double d = lane_ok(hi[l]) ? d2[l] : segdist(a[i], a[i + 1], b[j], b[j + 1]).dist;
                if (dist)
                    dist[i * ld + j] = d;
                if (best < 0.0 || d < best) {
                    best = d;
                    bi = i;
                    bj = j;
                }
            }
        }
    }
    if (best_i)
        *best_i = bi;
    if (best_j)
        *best_j = bj;
    return best;
}

void segdist_batch(const v3_t *pts, int n, double *dist)
{
    assert(n <= 0 || (pts != NULL && dist != NULL));
    for (int k0 = 0; k0 < n; k0 += SEGDIST_LANES) {
        seg_lanes_t P, Q;
        const int nl = n - k0 < SEGDIST_LANES ? n - k0 : SEGDIST_LANES;
        for (int l = 0; l < SEGDIST_LANES; l++) {
            const v3_t *q = &pts[4 * (k0 + (l < nl ? l : nl - 1))];
            lanes_set(&P, l, q[0], q[1]);
            lanes_set(&Q, l, q[2], q[3]);
        }
        double d2[SEGDIST_LANES], hi[SEGDIST_LANES];
        lanes_dist2(&P, &Q, d2, hi);
        for (int l = 0; l < nl; l++) {
            const v3_t *q = &pts[4 * (k0 + l)];
            dist[k0 + l] = lane_ok(hi[l]) ? d2[l] : segdist(q[0], q[1], q[2], q[3]).dist;
        }
    }
}

/* ---------------------------------------------------------------------------------
 * Fixed point. Coordinates are int32 in U = 2^-20 m; all arithmetic is int64, the same
 * case logic as segdist_core(): s* clamped, t = t_opt(s), and s = s_opt(t) when t is
 * clamped; the same parallel label. s* is always taken in the cross-product form (the
 * double version's Gram shortcut for well-conditioned pairs would need products of four
 * coordinates, beyond int64 without normalisation, and buys nothing here).
 *
 * Overflow bounds. With |coordinates| < 2^24 U (16 m), every component of
 * D1 = p1 - p0, D2 = q1 - q0, R = p0 - q0 is below B = 2^25 (inputs further out are first
 * shifted right by k0 bits, see below). Then: a, e, b, c, f <= 3 B^2 = 3*2^50;
 * n = D1 x D2 and m = D2 x R have components <= 2 B^2 = 2^51 and are normalised to
 * below 2^30 (shifts kn, km) before any product, so n'.n' and m'.n' are < 3*2^60;
 * w = R + s D1 < 2^26, so tnum = w.D2 < 3*2^51; b - c < 3*2^51; the quotients are
 * taken with the denominator reduced below 2^33 so num << 30 < 2^63; the parallel
 * test needs a e < 9*2^100, beyond int64 (for long near-parallel diagonals a and e are
 * both near 3*2^50), so it takes the exact 128-bit product's high word from 32-bit
 * halves (mul_hi_u64); the squared distance < 3*2^52 (closest points
 * lie on the segments, so |cp - cq| components < 2^25). int64 never overflows, and
 * coordinates within +-8 m (the contract; 2^23 U) are far inside this.
 *
 * Error bound against segdist() on the same points (inputs within +-8 m):
 *   |dist_fx * 2^-20 - dist| <= SEGDIST_FX_ERR_BOUND_U units (4 U = 3.8 um):
 * - s* from n, m truncated to 30 bits, and the Q30 parameters: a parameter error ds
 *   moves the distance by at most |n|/|D2| ds (the valley argument above), which
 *   for these truncations is below 0.2 U;
 * - P(s) is rounded to the U grid before it is projected onto Q, which moves the
 *   projection by <= sqrt(3)/2 U; cp and cq are rounded to the grid, <= sqrt(3)/2 U each;
 * - the distance is rounded to the nearest unit, <= 0.5 U.
 * Sum: 0.2 + 3 * 0.866 + 0.5 = 3.3 U <= 4 U. Measured by test_fx_vs_double over 10^6
 * pairs (hard cases included): 1.84 U.
 * Where the two versions take different branches (near a threshold) both branches give
 * the same minimum to within the same perturbation, since the minimum is continuous.
 */
#define SEGDIST_FX_ONE (INT64_C(1) << 30)

static inline uint64_t mag64(int64_t x) { return x < 0 ? (uint64_t)0 - (uint64_t)x : (uint64_t)x; }

static inline int bitlen64(uint64_t x)
{
#if defined(__GNUC__)
    return x ? 64 - __builtin_clzll(x) : 0;
#else
    int n = 0;
    while (x) {
        x >>= 1;
        n++;
    }
    return n;
#endif
}

/* x / 2^k truncated toward zero (C99 leaves >> of negative values implementation-defined). */
static inline int64_t shr_tz(int64_t x, int k)
{
    return x < 0 ? -(int64_t)(mag64(x) >> k) : (int64_t)((uint64_t)x >> k);
}

/* round(s x / 2^30), s in [0, 2^30], |x| <= 2^32. */
static inline int64_t mul_q30(int64_t s, int64_t x)
{
    uint64_t p = (uint64_t)s * mag64(x);
    int64_t r = (int64_t)((p + (UINT64_C(1) << 29)) >> 30);
    return x < 0 ? -r : r;
}

/* num/den in Q30 for 0 < num < den: in [0, 2^30]. */
static inline int64_t div_q30(int64_t num, int64_t den)
{
    int sh = bitlen64((uint64_t)den) - 33;
    if (sh > 0) {
        num >>= sh; /* both positive */
        den >>= sh;
    }
    return (int64_t)(((uint64_t)num << 30) / (uint64_t)den); /* unsigned: cheaper, same value */
}

/* Clamped Q30 ratio, as clamp_ratio(). */
static inline int64_t clamp_q30(int64_t num, int64_t den)
{
    if (num <= 0)
        return 0;
    if (num >= den)
        return SEGDIST_FX_ONE;
    return div_q30(num, den);
}

/* floor(sqrt(x)) rounded to nearest: digit by digit, x < 2^62. */
static uint64_t isqrt_round(uint64_t x)
{
    if (x == 0)
        return 0;
    uint64_t r = 0, bit = UINT64_C(1) << ((bitlen64(x) - 1) & ~1);
    uint64_t v = x;
    while (bit) { /* branch-free step: the comparison is unpredictable */
        const uint64_t trial = r + bit;
        const uint64_t take = (uint64_t)0 - (uint64_t)(v >= trial);
        v -= trial & take;
        r = (r >> 1) + (bit & take);
        bit >>= 2;
    }
    /* v = x - r^2; round up when x >= r^2 + r + 1, i.e. x > (r + 1/2)^2 */
    return v > r ? r + 1 : r;
}

/* High 64 bits of the 128-bit product x y, from 32-bit halves (C99 has no 128-bit type):
 * x y = p11 2^64 + (p01 + p10) 2^32 + p00, each partial product below 2^64; mid collects
 * the carries into bit 64 (three terms below 2^32 each: no overflow). */
static inline uint64_t mul_hi_u64(uint64_t x, uint64_t y)
{
    const uint64_t lo32 = UINT64_C(0xffffffff);
    const uint64_t x0 = x & lo32, x1 = x >> 32, y0 = y & lo32, y1 = y >> 32;
    const uint64_t p00 = x0 * y0, p01 = x0 * y1, p10 = x1 * y0, p11 = x1 * y1;
    const uint64_t mid = (p00 >> 32) + (p01 & lo32) + (p10 & lo32);
    return p11 + (p01 >> 32) + (p10 >> 32) + (mid >> 32);
}

typedef struct { int64_t x, y, z; } v3i_t;

static inline int64_t dot_i(v3i_t a, v3i_t b) { return a.x * b.x + a.y * b.y + a.z * b.z; }
static inline v3i_t cross_i(v3i_t a, v3i_t b)
{
    v3i_t r = { a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x };
    return r;
}
static inline v3i_t shr_v(v3i_t a, int k)
{
    v3i_t r = { shr_tz(a.x, k), shr_tz(a.y, k), shr_tz(a.z, k) };
    return r;
}
static inline uint64_t or_mag(v3i_t a) { return mag64(a.x) | mag64(a.y) | mag64(a.z); }
static inline v3i_t sub_fx(v3fx_t a, v3fx_t b)
{
    v3i_t r = { (int64_t)a.x - b.x, (int64_t)a.y - b.y, (int64_t)a.z - b.z };
    return r;
}
static inline v3fx_t axpy_fx(int64_t s, v3i_t d, v3fx_t p)
{
    /* p + round(s d): a point of the segment, hence inside int32. */
    v3fx_t r = { (int32_t)(p.x + mul_q30(s, d.x)), (int32_t)(p.y + mul_q30(s, d.y)), (int32_t)(p.z + mul_q30(s, d.z)) };
    return r;
}

segdist_fx_t segdist_fx(v3fx_t p0, v3fx_t p1, v3fx_t q0, v3fx_t q1)
{
    const v3i_t D1f = sub_fx(p1, p0), D2f = sub_fx(q1, q0), Rf = sub_fx(p0, q0);
    /* Inputs beyond +-16 m: shift so that every component is below 2^25 (precision then
     * degrades gracefully to 2^k0 U; no overflow for any int32 input). */
    int k0 = bitlen64(or_mag(D1f) | or_mag(D2f) | or_mag(Rf)) - 25;
    if (k0 < 0)
        k0 = 0;
    const v3i_t D1 = k0 ? shr_v(D1f, k0) : D1f, D2 = k0 ? shr_v(D2f, k0) : D2f, R = k0 ? shr_v(Rf, k0) : Rf;

    const v3i_t n = cross_i(D1, D2);
    const v3i_t m = cross_i(D2, R);
    const int64_t a = dot_i(D1, D1), e = dot_i(D2, D2), b = dot_i(D1, D2);

    /* s* = m.n / n.n with n and m normalised to 30 bits (km >= kn, j = km - kn). */
    int kn = bitlen64(or_mag(n)) - 30, km = bitlen64(or_mag(m)) - 30;
    if (kn < 0)
        kn = 0;
    if (km < kn)
        km = kn;
    const v3i_t n1 = shr_v(n, kn), m1 = shr_v(m, km);
    const int64_t nn1 = dot_i(n1, n1), sn1 = dot_i(m1, n1);
    const int j = km - kn;
    const int64_t den = j < 62 ? nn1 >> j : 0; /* nn1 >= 0 */
    int64_t s = den > 0 ? clamp_q30(sn1, den) : (sn1 > 0 ? SEGDIST_FX_ONE : 0);
    if (nn1 == 0)
        s = 0; /* parallel or degenerate: the 1-D case from s = 0 */

    /* t_opt(s) = (P(s) - q0).D2 / e with P(s) rounded to the grid. */
    v3i_t w = { R.x + mul_q30(s, D1.x), R.y + mul_q30(s, D1.y), R.z + mul_q30(s, D1.z) };
    const int64_t tnum = dot_i(w, D2);
    int64_t t;
    if (tnum > 0 && tnum < e) {
        t = div_q30(tnum, e);
    } else {
        const int64_t c = dot_i(D1, R);
        if (tnum <= 0) {
            t = 0;
            s = clamp_q30(-c, a);
        } else {
            t = SEGDIST_FX_ONE;
            s = clamp_q30(b - c, a);
        }
    }

    segdist_fx_t out;
    out.s = (int32_t)s;
    out.t = (int32_t)t;
    out.cp = axpy_fx(s, D1f, p0);
    out.cq = axpy_fx(t, D2f, q0);
    v3i_t dw = sub_fx(out.cp, out.cq);
    if (k0)
        dw = shr_v(dw, k0);
    out.dist = (int64_t)isqrt_round((uint64_t)dot_i(dw, dw)) << k0;

    /* Label, as segdist(): parallel when nn <= 2^-66 a e, compared exactly: nn is an
     * integer, so nn <= a e / 2^66 iff nn <= floor(a e / 2^66) = (high word of a e) >> 2. */
    int parallel;
    if (or_mag(n) >= (UINT64_C(1) << 24))
        parallel = 0; /* nn >= 2^48 > 2^-66 * 9 * 2^100 */
    else
        parallel = (uint64_t)dot_i(n, n) <= (mul_hi_u64((uint64_t)a, (uint64_t)e) >> 2);
    out.kind = parallel ? SEGDIST_PARALLEL : out.dist == 0 ? SEGDIST_INTERSECTING : SEGDIST_SKEW;
    return out;
}

v3fx_t v3fx_from_m(v3_t p)
{
    const double lim = 2147483647.0;
    double c[3] = { p.x, p.y, p.z };
    int32_t o[3];
    for (int i = 0; i < 3; i++) {
        double u = c[i] * (double)(1 << SEGDIST_FX_SHIFT);
        u = u < 0 ? -floor(-u + 0.5) : floor(u + 0.5); /* round half away from zero */
        if (!(u > -lim)) /* also NaN */
            u = isnan(u) ? 0.0 : -lim;
        if (u > lim)
            u = lim;
        o[i] = (int32_t)u;
    }
    v3fx_t r = { o[0], o[1], o[2] };
    return r;
}

v3_t v3fx_to_m(v3fx_t p)
{
    const double k = 1.0 / (double)(1 << SEGDIST_FX_SHIFT);
    return v3(p.x * k, p.y * k, p.z * k);
}
