/* armdist: see armdist.h. All left/right link pairs (paper.md Eq. 5) through the inlined
 * kernel of segdist_polylines(); the closest pair is then solved once more for its points. */
#include "core/armdist.h"

#include <assert.h>
#include <stddef.h>

/* Below this distance (m) the direction between the closest points is not used for
 * repulsion: at contact it is undefined, and just above it it is dominated by rounding. */
#define ARMDIST_TOUCH_M 1e-12

void armdist_compute(const v3_t left[KIN_NPTS], const v3_t right[KIN_NPTS], int first_seg,
                     armdist_t *out)
{
    assert(left != NULL && right != NULL && out != NULL);
    if (first_seg < 0)
        first_seg = 0;
    if (first_seg > KIN_NSEG - 1)
        first_seg = KIN_NSEG - 1;
    for (int i = 0; i < KIN_NSEG; i++)
        for (int j = 0; j < KIN_NSEG; j++)
            if (i < first_seg || j < first_seg)
                out->dist[i][j] = -1.0;

    int bi = first_seg, bj = first_seg;
    out->d_min = segdist_polylines(left, KIN_NSEG, right, KIN_NSEG, first_seg, &out->dist[0][0], KIN_NSEG, &bi, &bj);
    /* The closest points of the closest pair; |cp - cq| equals d_min to rounding. */
    const segdist_t r = segdist(left[bi], left[bi + 1], right[bj], right[bj + 1]);
    out->seg_left = bi;
    out->seg_right = bj;
    out->cp_left = r.cp;
    out->cp_right = r.cq;
    /* Fallbacks: the tool points, then the left base to the right base, then +x. */
    const v3_t fallback = v3_unit_or(v3_sub(left[KIN_NPTS - 1], right[KIN_NPTS - 1]),
                                     v3_unit_or(v3_sub(left[0], right[0]), v3(1, 0, 0)));
    out->away_from_right = r.dist > ARMDIST_TOUCH_M ? v3_unit_or(v3_sub(r.cp, r.cq), fallback) : fallback;
}
