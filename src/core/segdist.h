/* segdist: minimum distance between two 3-D line segments, closed form per case
 * (paper.md section 1). Pure C99: no allocation, no I/O, no globals.
 *
 * Segment P runs from p0 (s = 0) to p1 (s = 1), Q from q0 (t = 0) to q1 (t = 1).
 * Fixed-point safe: no NaN or inf for any finite input; no division by a quantity
 * that can approach zero (segdist() and segdist_fx() divide only once 0 < num < den is
 * established; the vectorised kernel multiplies by reciprocals of max(x, DBL_MIN) and
 * clamps); intermediates bounded for coordinates within +-8 m. Accuracy (tests, 10^6
 * random and hard pairs against a long-double oracle): <= 4e-15 m within +-8 m.
 */
#ifndef DUET_SEGDIST_H
#define DUET_SEGDIST_H

#include <stdint.h>
#include "core/math3d.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    SEGDIST_SKEW = 0,          /* not parallel, and the segments do not touch */
    SEGDIST_PARALLEL = 1,      /* parallel: sin(angle) <= 2^-33 (1.2e-10), or a
                                * zero-length segment; takes precedence */
    SEGDIST_INTERSECTING = 2   /* not parallel, and the segments touch: distance 0, to
                                * rounding (dist^2 <= 2^-96 (|P|^2 + |Q|^2)) */
} segdist_case_t;

typedef struct {
    double dist;          /* m, >= 0 */
    v3_t   cp;            /* closest point on P */
    v3_t   cq;            /* closest point on Q */
    double s, t;          /* parameters of cp on P and cq on Q, in [0, 1] */
    segdist_case_t kind;
} segdist_t;

/* Closest points of segments P = [p0, p1] and Q = [q0, q1]. */
segdist_t segdist(v3_t p0, v3_t p1, v3_t q0, v3_t q1);

/* All segment pairs of two polylines: segment i of A runs from a[i] to a[i + 1]
 * (0 <= i < na, so a holds na + 1 points), likewise B. For i >= first and j >= first,
 * writes dist[i * ld + j] = segdist(...).dist (m; dist may be NULL) and returns the
 * minimum, its pair in *best_i, *best_j (may be NULL; the first in row-major order on
 * ties). Returns -1 with *best_i = *best_j = -1 when no pair is considered. The
 * distances agree with segdist() to rounding (1e-14 relative); a branch-free kernel over
 * 8 segments of B at a time, vectorised (SSE2, AVX2 where the CPU has it). */
double segdist_polylines(const v3_t *a, int na, const v3_t *b, int nb, int first, double *dist, int ld,
                         int *best_i, int *best_j);

/* Distances only, for n independent pairs: pts holds 4 n points, pair k being
 * P = [pts[4k], pts[4k+1]], Q = [pts[4k+2], pts[4k+3]]; dist[k] = segdist(...).dist to
 * rounding (m). The vectorised kernel of segdist_polylines(), 8 pairs at a time. */
void segdist_batch(const v3_t *pts, int n, double *dist);

/* Fixed-point variant: coordinates in Q-format, int32 units of 2^-SEGDIST_FX_SHIFT m
 * (about 0.95 um), int64 intermediates. Same case logic as segdist(). */
#define SEGDIST_FX_SHIFT 20
typedef struct { int32_t x, y, z; } v3fx_t;
typedef struct {
    int64_t dist;         /* 2^-SEGDIST_FX_SHIFT m */
    v3fx_t  cp, cq;
    int32_t s, t;         /* parameters in Q1.30: 0 .. 1 << 30 */
    segdist_case_t kind;
} segdist_fx_t;

/* Stated bound, for points within +-8 m: |dist_fx * 2^-20 - segdist().dist| <=
 * SEGDIST_FX_ERR_BOUND_U units of 2^-20 m on the same (grid) points. No int64 overflow for
 * any int32 input (tested under UBSan with parallel and near-parallel segments out to
 * INT32_MIN .. INT32_MAX); beyond +-16 m precision degrades to 2^k units (see segdist.c).
 * kind: PARALLEL by the same angle test as segdist(), INTERSECTING when dist rounds to 0. */
#define SEGDIST_FX_ERR_BOUND_U 4
segdist_fx_t segdist_fx(v3fx_t p0, v3fx_t p1, v3fx_t q0, v3fx_t q1);
v3fx_t       v3fx_from_m(v3_t p);   /* rounds; saturates outside +-2048 m */
v3_t         v3fx_to_m(v3fx_t p);

#ifdef __cplusplus
}
#endif

#endif
