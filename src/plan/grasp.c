/* grasp: see grasp.h. */
#include "plan/grasp.h"

#include <assert.h>
#include <stddef.h>
#include <math.h>

v3_t grasp_point(v3_t part, double z_offset, double z_floor)
{
    double z = part.z + z_offset;
    return v3(part.x, part.y, z > z_floor ? z : z_floor);
}

double grasp_pregrasp(double size, double margin, double stroke)
{
    assert(stroke > 0.0); /* grasp.h: stroke (m) > 0 */
    double pos = 1.0 - (size + margin) / stroke;
    return pos < 0.0 ? 0.0 : (pos > GRASP_PREGRASP_MAX ? GRASP_PREGRASP_MAX : pos);
}

int grasp_neighbours(const alloc_t *a, const alloc_track_t *t, double nb[GRASP_NB_MAX][2])
{
    assert(a != NULL && t != NULL && nb != NULL);
    int n = 0;
    for (int k = 0; k < ALLOC_MAX_TRACKS; k++) {
        const alloc_track_t *o = &a->tracks[k];
        if (!o->used || o->id == t->id || o->held)
            continue;
        double dx = o->xyz.x - t->xyz.x, dy = o->xyz.y - t->xyz.y;
        if (!(dx * dx + dy * dy < GRASP_NEIGHBOUR_R2))
            continue;
        int bolt = o->cls == ALLOC_CLASS_BOLT && isfinite(o->yaw);
        for (int j = 0; j < (bolt ? GRASP_NB_PER_PART : 1); j++) {
            double s = bolt ? GRASP_BOLT_HALF_M * (2.0 * j / (GRASP_NB_PER_PART - 1) - 1.0) : 0.0;
            nb[n][0] = dx + s * cos(o->yaw);
            nb[n][1] = dy + s * sin(o->yaw);
            n++;
        }
    }
    return n;
}

double grasp_wrist_yaw(double hold_yaw, double yaw_cur, double q6_at_goal, double q6_per_yaw,
                       double q6_max)
{
    assert(q6_per_yaw == 1.0 || q6_per_yaw == -1.0); /* grasp.h: +-1 */
    double q6_hold = q6_at_goal + q6_per_yaw * ang_wrap(hold_yaw - yaw_cur);
    double lim = q6_max - GRASP_WRIST_MARGIN;
    if (!(fabs(q6_hold) > lim))
        return hold_yaw;
    double want = q6_hold > 0.0 ? lim - GRASP_WRIST_RECENTRE : -(lim - GRASP_WRIST_RECENTRE);
    double turn = q6_per_yaw * (want - q6_at_goal);
    if (turn > GRASP_WRIST_TURN_MAX)
        turn = GRASP_WRIST_TURN_MAX;
    if (turn < -GRASP_WRIST_TURN_MAX)
        turn = -GRASP_WRIST_TURN_MAX;
    return ang_wrap(yaw_cur + turn);
}
