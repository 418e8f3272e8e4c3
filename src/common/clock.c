/* clock: see clock.h. */
#include "common/clock.h"

#include <errno.h>
#include <time.h>

static int64_t ts_us(clockid_t id)
{
    struct timespec ts;
    clock_gettime(id, &ts);
    return (int64_t)ts.tv_sec * 1000000 + ts.tv_nsec / 1000;
}

int64_t clock_mono_us(void) { return ts_us(CLOCK_MONOTONIC); }
int64_t clock_wall_us(void) { return ts_us(CLOCK_REALTIME); }

int clock_sleep_until_us(int64_t t_us)
{
    if (t_us <= clock_mono_us())
        return 0;
    struct timespec ts;
    ts.tv_sec = (time_t)(t_us / 1000000);
    ts.tv_nsec = (long)(t_us % 1000000) * 1000;
    int rc = clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, NULL);
    return rc == EINTR ? -1 : 0;
}

void clock_rate_init(clock_rate_t *r, double hz)
{
    clock_rate_init_us(r, (hz > 0.0) ? (int64_t)(1e6 / hz + 0.5) : 1000000);
}

void clock_rate_init_us(clock_rate_t *r, int64_t period_us)
{
    r->period_us = period_us < 1 ? 1 : period_us;
    r->next_us = clock_mono_us() + r->period_us;
    r->overruns = 0;
}

int64_t clock_rate_remaining_us(const clock_rate_t *r) { return r->next_us - clock_mono_us(); }

void clock_rate_advance(clock_rate_t *r)
{
    int64_t now = clock_mono_us();
    r->next_us += r->period_us;
    if (now - r->next_us > r->period_us) {
        /* Fell behind by more than a period: skip ahead rather than burst. */
        r->overruns++;
        r->next_us = now + r->period_us;
    }
}
