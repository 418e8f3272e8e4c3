/* segdist: see segdist.h. Closest points of two 3-D segments (paper.md section 1).
 *
 * Notation: d1 = p1 - p0, d2 = q1 - q0, r = p0 - q0, n = d1 x d2, nn = |n|^2,
 * a = d1.d1, e = d2.d2, b = d1.d2, c = d1.r, f = d2.r. The squared distance
 * F(s, t) = |r + s d1 - t d2|^2 is a convex quadratic on the box [0,1]^2.
 *
 * Cases
 * - Skew (n != 0): the centre lines' closest points are
 *       s* = (d2 x r).n / nn,   t* = (d1 x r).n / nn.
 *   These are the textbook (b f - c e)/(a e - b^2) and (a f - b c)/(a e - b^2) rewritten
 *   with Lagrange's identity. The Gram form cancels catastrophically near parallel (its
 *   numerator error is ~eps |d1||d2|^2|r|, relative error ~eps/sin^2(angle)); the cross
 *   form is evaluated from the points and its error is ~eps/sin(angle). Moreover, where s*
 *   is inaccurate the valley of F is flat: F(s, t_opt(s)) = F* + (nn/e)(s - s*)^2, so a
 *   parameter error ds costs at most nn/e ds^2 in F, which stays at rounding level for
 *   every angle (nn/e ~ a sin^2, ds ~ eps/sin). Hence no parallel threshold is needed to
 *   keep the answer accurate; the threshold below only labels the pair.
 *   The box is handled by clamping (Ericson, Real-Time Collision Detection 5.1.9):
 *   s = clamp(s*), t = clamp(t_opt(s)), and if t was clamped s = clamp(s_opt(t)), where
 *   t_opt(s) = (b s + f)/e and s_opt(t) = (b t - c)/a are exact 1-D projections. If
 *   (s*, t*) is in the box this returns it; otherwise the result satisfies the KKT
 *   conditions of the convex problem, hence is the minimum. t is always t_opt(s) (never
 *   t* computed on its own), which keeps (s, t) in the valley where s* is inaccurate.
 * - Parallel or degenerate (n == 0: parallel, or a zero-length segment): the same
 *   clamping from s = 0 is exact (1-D interval distance: project p0 onto Q, project that
 *   point back onto P).
 * - Intersecting: the pair touches; found by either path with distance 0 (to rounding).
 *
 * Division: every quotient is num/den evaluated only once 0 < num < den and den > 0 are
 * established by comparison, so the quotient is in (0, 1); nothing is ever divided by a
 * quantity that is not known to exceed the numerator. Comparisons are written so that a
 * NaN (only possible after overflow, coordinates beyond ~1e150 m) falls to a clamp value;
 * such inputs are then recomputed after an exact power-of-two rescaling.
 */
#include "core/segdist.h"

#include <float.h>
#include <math.h>

/* sin^2 of the angle below which a pair is labelled parallel: 2^-66, sin <= 1.16e-10
 * (a power of two so that the fixed-point variant applies exactly the same test). */
#define SEGDIST_PARALLEL_SIN2 (1.0 / 73786976294838206464.0) /* 2^-66 */
/* Touch tolerance for the label: dist^2 <= 2^-96 (a + e + |r|^2), i.e. dist below about
 * 3.6e-15 times the size of the configuration (rounding level). */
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

static segdist_t segdist_core(v3_t p0, v3_t p1, v3_t q0, v3_t q1, int *overflow)
{
    const double d1x = p1.x - p0.x, d1y = p1.y - p0.y, d1z = p1.z - p0.z;
    const double d2x = q1.x - q0.x, d2y = q1.y - q0.y, d2z = q1.z - q0.z;
    const double rx = p0.x - q0.x, ry = p0.y - q0.y, rz = p0.z - q0.z;
    const double nx = d1y * d2z - d1z * d2y;
    const double ny = d1z * d2x - d1x * d2z;
    const double nz = d1x * d2y - d1y * d2x;
    const double nn = dot3(nx, ny, nz, nx, ny, nz);
    const double a = dot3(d1x, d1y, d1z, d1x, d1y, d1z);
    const double e = dot3(d2x, d2y, d2z, d2x, d2y, d2z);
    double s, t;

    /* s* = (d2 x r).n / nn, clamped; the lines' t* is not needed: t is always taken as
     * the optimum for the chosen s, which keeps (s, t) in the valley of F even where s*
     * is inaccurate (computing s* and t* independently does not). */
    const double sn = dot3(d2y * rz - d2z * ry, d2z * rx - d2x * rz, d2x * ry - d2y * rx, nx, ny, nz);
    const double b = dot3(d1x, d1y, d1z, d2x, d2y, d2z);
    const double f = dot3(d2x, d2y, d2z, rx, ry, rz);
    /* nn == 0 (parallel or degenerate): sn == 0 too, and s = 0 starts the 1-D case. */
    s = clamp_ratio(sn, nn);
    /* t_opt(s) = (b s + f) / e */
    const double tnum = b * s + f;
    if (tnum > 0.0 && tnum < e) {
        t = tnum / e;
    } else {
        const double c = dot3(d1x, d1y, d1z, rx, ry, rz);
        if (!(tnum > 0.0)) {
            t = 0.0;
            s = clamp_ratio(-c, a);             /* s_opt(0) = -c / a */
        } else {
            t = 1.0;
            s = clamp_ratio(b - c, a);          /* s_opt(1) = (b - c) / a */
        }
    }

    segdist_t out;
    out.s = s;
    out.t = t;
    out.cp = v3(p0.x + s * d1x, p0.y + s * d1y, p0.z + s * d1z);
    out.cq = v3(q0.x + t * d2x, q0.y + t * d2y, q0.z + t * d2z);
    const double wx = out.cp.x - out.cq.x, wy = out.cp.y - out.cq.y, wz = out.cp.z - out.cq.z;
    const double d2sq = dot3(wx, wy, wz, wx, wy, wz);
    const double size2 = a + e + dot3(rx, ry, rz, rx, ry, rz);
    out.dist = sqrt(d2sq);
    /* Every product above is bounded by these; a sum that overflows flags the input. A
     * whole configuration below ~1e-120 m (squares underflowing) is flagged as well. */
    *overflow = !(size2 + nn + fabs(sn) + d2sq <= DBL_MAX) || size2 < 0x1p-800;
    if (nn <= SEGDIST_PARALLEL_SIN2 * (a * e))
        out.kind = SEGDIST_PARALLEL;
    else if (d2sq <= SEGDIST_TOUCH_REL2 * size2)
        out.kind = SEGDIST_INTERSECTING;
    else
        out.kind = SEGDIST_SKEW;
    return out;
}

/* Slow path for coordinates so large that products overflow (|x| beyond ~1e75 m), or a
 * configuration so small that they underflow: the
 * problem is solved on inputs scaled by an exact power of two that brings the largest
 * coordinate to [0.5, 1), and the result mapped back; a distance beyond DBL_MAX saturates. */
static segdist_t segdist_rescaled(v3_t p0, v3_t p1, v3_t q0, v3_t q1)
{
    const v3_t v[4] = { p0, p1, q0, q1 };
    double m = 0.0;
    for (int i = 0; i < 4; i++)
        m = fmax(m, fmax(fabs(v[i].x), fmax(fabs(v[i].y), fabs(v[i].z))));
    int ex = 0;
    (void)frexp(m, &ex);
    const double k = ldexp(1.0, -ex);
    int overflow = 0;
    segdist_t r = segdist_core(v3_scale(p0, k), v3_scale(p1, k), v3_scale(q0, k), v3_scale(q1, k), &overflow);
    /* Closest points from the original coordinates: (1 - s) p0 + s p1 cannot overflow. */
    r.cp = v3((1 - r.s) * p0.x + r.s * p1.x, (1 - r.s) * p0.y + r.s * p1.y, (1 - r.s) * p0.z + r.s * p1.z);
    r.cq = v3((1 - r.t) * q0.x + r.t * q1.x, (1 - r.t) * q0.y + r.t * q1.y, (1 - r.t) * q0.z + r.t * q1.z);
    r.dist = r.dist <= ldexp(DBL_MAX, -ex) ? ldexp(r.dist, ex) : DBL_MAX;
    return r;
}

segdist_t segdist(v3_t p0, v3_t p1, v3_t q0, v3_t q1)
{
    int overflow;
    segdist_t r = segdist_core(p0, p1, q0, q1, &overflow);
    if (overflow) /* only for coordinates beyond ~1e75 m or configurations below 1e-120 m */
        r = segdist_rescaled(p0, p1, q0, q1);
    return r;
}
