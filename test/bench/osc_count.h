/* osc_count: bench-cell's oscillation count for one velocity component. Pure C99.
 *
 * A sign change of the component (dead band +-v_dead, m/s) counts as an oscillation only
 * when the component moved (|v| > v_dead) at most still_max seconds before the reversal.
 * An arm that stood still for longer and then moves the other way (it waited for the
 * lock, or rested, and starts its next task phase) stops and goes: there is no to and fro
 * to count. bench-cell counted those before (their share, `osc_raw` - `oscillations`,
 * was 8-9 per arm and run in both modes, mostly the first move after a wait;
 * bench_cell --osc-log), and still reports the old count as osc_raw.
 *
 * Nor does a reversal whose last motion the other way was in another task phase (the
 * caller's phase tag: bench-cell gives the FSM state): down to a part in GRIP and up
 * with it in PLACE, a last centring move in GRIP and the lift's first drift towards
 * home. Every pick has such a corner; the one-second rule let them through whenever the
 * arm went on without a pause, so that the count rose as stops were taken out
 * (bench-cell, funnel descent: 6.4 -> 8.9 an arm and run from them alone). A to and fro
 * within one phase (an overshoot at a goal, a waiting arm pushed back and forth) counts.
 */
#ifndef DUET_OSC_COUNT_H
#define DUET_OSC_COUNT_H

typedef struct {
    int    sign;       /* last moving sign: -1, +1, 0 = none yet */
    double still_s;    /* s since the component last moved */
    int    phase;      /* the caller's phase tag at the last moving sample */
} osc_axis_t;

/* One sample of the component v (m/s) after dt seconds (> 0), in task phase `phase`.
 * Returns 1 when it is an oscillation; *raw (may be NULL) = 1 for any sign change (the
 * old count). */
int osc_axis_step(osc_axis_t *a, double v, double dt, double v_dead, double still_max, int phase, int *raw);

#endif
