/* armdist: see armdist.h. All left/right link pairs through segdist() (paper.md Eq. 5). */
#include "core/armdist.h"

/* Below this distance (m) the direction between the closest points is not used for
 * repulsion: at contact it is undefined, and just above it it is dominated by rounding. */
#define ARMDIST_TOUCH_M 1e-12

void armdist_compute(const v3_t left[KIN_NPTS], const v3_t right[KIN_NPTS], int first_seg,
                     armdist_t *out)
{
    if (first_seg < 0)
        first_seg = 0;
    if (first_seg > KIN_NSEG - 1)
        first_seg = KIN_NSEG - 1;

    double best = -1.0;
    segdist_t best_r = { 0 };
    int bi = first_seg, bj = first_seg;
    for (int i = 0; i < KIN_NSEG; i++) {
        for (int j = 0; j < KIN_NSEG; j++) {
            if (i < first_seg || j < first_seg) {
                out->dist[i][j] = -1.0;
                continue;
            }
            segdist_t r = segdist(left[i], left[i + 1], right[j], right[j + 1]);
            out->dist[i][j] = r.dist;
            if (best < 0.0 || r.dist < best) {
                best = r.dist;
                best_r = r;
                bi = i;
                bj = j;
            }
        }
    }
    out->d_min = best;
    out->seg_left = bi;
    out->seg_right = bj;
    out->cp_left = best_r.cp;
    out->cp_right = best_r.cq;
    /* Fallbacks: the tool points, then the left base to the right base, then +x. */
    v3_t tools = v3_unit_or(v3_sub(left[KIN_NPTS - 1], right[KIN_NPTS - 1]),
                            v3_unit_or(v3_sub(left[0], right[0]), v3(1, 0, 0)));
    if (best > ARMDIST_TOUCH_M)
        out->away_from_right = v3_unit_or(v3_sub(best_r.cp, best_r.cq), tools);
    else
        out->away_from_right = tools;
}
