/* armdist: the inter-arm link distance matrix. Pure C99: no allocation, no I/O.
 *
 * Both chains are given as KIN_NPTS points in one common frame (kin_chain_points).
 * Segment i of an arm runs from pts[i] to pts[i+1].
 */
#ifndef DUET_ARMDIST_H
#define DUET_ARMDIST_H

#include "core/kin.h"
#include "core/segdist.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    double dist[KIN_NSEG][KIN_NSEG]; /* m, [left segment][right segment] */
    double d_min;                    /* m, minimum over the pairs considered */
    int    seg_left, seg_right;      /* the closest pair */
    v3_t   cp_left, cp_right;        /* its closest points, common frame; |cp_left -
                                      * cp_right| = d_min to rounding (1e-15 m) */
    /* Unit vector from cp_right to cp_left: repulsion pushes the left arm along
     * +away_from_right and the right arm along -away_from_right. When the arms
     * touch (d_min <= 1e-12 m) it falls back to the direction between the two tool
     * points (right tool -> left tool), then right base -> left base, then +x. */
    v3_t   away_from_right;
} armdist_t;

/* Fills out for all segment pairs with index >= first_seg on both arms (0 = all links,
 * the default; the authors' code used 3, frame 3 to tool). Pairs not considered get
 * dist = -1. first_seg is clamped to 0 .. KIN_NSEG - 1 (at least one pair). Ties keep
 * the first pair in row-major order. Finite input gives finite output. */
void armdist_compute(const v3_t left[KIN_NPTS], const v3_t right[KIN_NPTS], int first_seg,
                     armdist_t *out);

#ifdef __cplusplus
}
#endif

#endif
