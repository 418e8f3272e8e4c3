/* osc_count: bench-cell's oscillation count for one velocity component. Pure C99.
 *
 * A sign change of the component (dead band +-v_dead, m/s) counts as an oscillation only
 * when the component moved (|v| > v_dead) at most still_max seconds before the reversal.
 * An arm that stood still for longer and then moves the other way (it waited for the
 * lock, or rested, and starts its next task phase) stops and goes: there is no to and fro
 * to count. bench-cell counted those before (their share, `osc_raw` - `oscillations`,
 * was 8-9 per arm and run in both modes, mostly the first move after a wait;
 * bench_cell --osc-log), and still reports the old count as osc_raw.
 */
#ifndef DUET_OSC_COUNT_H
#define DUET_OSC_COUNT_H

typedef struct {
    int    sign;       /* last moving sign: -1, +1, 0 = none yet */
    double still_s;    /* s since the component last moved */
} osc_axis_t;

/* One sample of the component v (m/s) after dt seconds (> 0). Returns 1 when it is an
 * oscillation; *raw (may be NULL) = 1 for any sign change (the old count). */
int osc_axis_step(osc_axis_t *a, double v, double dt, double v_dead, double still_max, int *raw);

#endif
