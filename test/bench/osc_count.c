/* osc_count: see osc_count.h. */
#include "bench/osc_count.h"

int osc_axis_step(osc_axis_t *a, double v, double dt, double v_dead, double still_max, int phase, int *raw)
{
    int sg = v > v_dead ? 1 : (v < -v_dead ? -1 : 0);
    int rev = 0, osc = 0;
    if (sg == 0) {
        a->still_s += dt;
    } else {
        rev = a->sign != 0 && sg != a->sign;
        /* The dead band's crossing takes a tick or two: still_s is from the last moving
         * sample, so a reversal straight through the dead band has still_s ~ dt. */
        osc = rev && a->still_s <= still_max && phase == a->phase;
        a->sign = sg;
        a->phase = phase;
        a->still_s = 0.0;
    }
    if (raw)
        *raw = rev;
    return osc;
}
