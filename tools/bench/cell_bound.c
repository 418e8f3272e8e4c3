/* cell_bound: see cell_bound.h. */
#include "cell_bound.h"

#include <math.h>

double bound_move_time(const bound_params_t *p, double L)
{
    if (!(L > 0.0))
        return 0.0;
    /* Accelerate at a_max, cruise at v_max, brake at a_max: the cruise needs
     * L >= v_max^2 / a_max, otherwise a triangle of peak sqrt(L a_max). */
    if (L * p->a_max >= p->v_max * p->v_max)
        return L / p->v_max + p->v_max / p->a_max;
    return 2.0 * sqrt(L / p->a_max);
}

static double pick_time(const bound_params_t *p, v3_t from, const bound_part_t *q)
{
    v3_t approach = v3(q->grasp.x, q->grasp.y, q->grasp.z + p->approach_height);
    return bound_move_time(p, v3_dist(from, approach) + p->approach_height);
}

/* Close, lift, carry to the drop pose and open: the same from wherever the pick began. */
static double place_time(const bound_params_t *p, v3_t drop, const bound_part_t *q)
{
    v3_t lift = v3(q->grasp.x, q->grasp.y, q->grasp.z + p->lift_height);
    double gap = q->size + p->pregrasp_margin;
    if (gap > p->stroke)
        gap = p->stroke;
    double t_finger = gap > q->size ? (gap - q->size) / p->gap_speed : 0.0;
    return t_finger + bound_move_time(p, p->lift_height + v3_dist(lift, drop)) + t_finger;
}

double bound_arm_time(const bound_params_t *p, v3_t start, v3_t drop, const bound_part_t *parts,
                      const int *idx, int n)
{
    if (n <= 0)
        return 0.0;
    double sum = 0.0, best_first = INFINITY;
    for (int k = 0; k < n; k++) {
        const bound_part_t *q = &parts[idx[k]];
        double from_drop = pick_time(p, drop, q);
        sum += from_drop + place_time(p, drop, q);
        double extra = pick_time(p, start, q) - from_drop;   /* this part first */
        if (extra < best_first)
            best_first = extra;
    }
    return sum + best_first;
}

static int reaches(const bound_params_t *p, v3_t base, v3_t x)
{
    double r = hypot(x.x - base.x, x.y - base.y);
    return r >= p->reach_min && r <= p->reach_max;
}

double bound_scene(const bound_params_t *p, const bound_arms_t *arms, const bound_part_t *parts, int n,
                   int *excluded)
{
    int ok[BOUND_MAX_PARTS][2], use[BOUND_MAX_PARTS], m = 0, left_out = 0;
    if (n > BOUND_MAX_PARTS)
        n = BOUND_MAX_PARTS;
    for (int i = 0; i < n; i++) {
        int any = 0;
        for (int a = 0; a < 2; a++) {
            ok[i][a] = reaches(p, arms->base[a], parts[i].grasp) &&
                       (!p->by_class || parts[i].cls == p->arm_class[a]);
            any |= ok[i][a];
        }
        if (any)
            use[m++] = i;
        else
            left_out++;
    }
    if (excluded)
        *excluded = left_out;
    int idx[2][BOUND_MAX_PARTS], cnt[2];
    if (p->by_class || m <= BOUND_EXACT_MAX) {
        /* by class each part has one arm; otherwise every split the reach allows */
        double best = INFINITY;
        unsigned long splits = p->by_class ? 1ul : 1ul << m;
        for (unsigned long s = 0; s < splits; s++) {
            cnt[0] = cnt[1] = 0;
            int feasible = 1;
            for (int k = 0; k < m && feasible; k++) {
                int i = use[k];
                int a = p->by_class ? (ok[i][0] ? 0 : 1) : (int)((s >> k) & 1ul);
                if (!ok[i][a])
                    feasible = 0;
                else
                    idx[a][cnt[a]++] = i;
            }
            if (!feasible)
                continue;
            double t0 = bound_arm_time(p, arms->start[0], arms->drop[0], parts, idx[0], cnt[0]);
            double t1 = bound_arm_time(p, arms->start[1], arms->drop[1], parts, idx[1], cnt[1]);
            double t = t0 > t1 ? t0 : t1;
            if (t < best)
                best = t;
        }
        return m ? best : 0.0;
    }
    /* Too many for every split: the longer arm takes at least half of the work, and
     * each part at least its cheaper arm's cycle from that arm's drop pose. */
    double half = 0.0;
    for (int k = 0; k < m; k++) {
        int i = use[k];
        double c = INFINITY;
        for (int a = 0; a < 2; a++)
            if (ok[i][a]) {
                double t = pick_time(p, arms->drop[a], &parts[i]) + place_time(p, arms->drop[a], &parts[i]);
                double t_start = pick_time(p, arms->start[a], &parts[i]) + place_time(p, arms->drop[a], &parts[i]);
                t = t < t_start ? t : t_start;
                if (t < c)
                    c = t;
            }
        half += c;
    }
    return 0.5 * half;
}
