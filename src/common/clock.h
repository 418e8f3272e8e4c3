/* clock: monotonic and wall time in microseconds, and a fixed-rate loop timer. */
#ifndef DUET_CLOCK_H
#define DUET_CLOCK_H

#include <stdint.h>

int64_t clock_mono_us(void);  /* CLOCK_MONOTONIC, us: durations, deadlines, ages */
int64_t clock_wall_us(void);  /* CLOCK_REALTIME, us since the Unix epoch: message utime */
/* Sleeps until the monotonic time t_us (absolute; returns at once if past).
 * Returns early (-1) when interrupted by a signal, else 0. */
int     clock_sleep_until_us(int64_t t_us);

/* A fixed-rate loop: next deadline advances by the period; if the loop fell more
 * than one period behind it skips ahead (counting overruns) instead of bursting. */
typedef struct {
    int64_t period_us;
    int64_t next_us;
    int64_t overruns;
} clock_rate_t;

void    clock_rate_init(clock_rate_t *r, double hz);
/* The same with the period itself (us, >= 1), for a loop whose period is owned elsewhere. */
void    clock_rate_init_us(clock_rate_t *r, int64_t period_us);
/* Microseconds until the next deadline (<= 0: due now). */
int64_t clock_rate_remaining_us(const clock_rate_t *r);
/* Marks the tick done and advances the deadline. */
void    clock_rate_advance(clock_rate_t *r);

#endif
