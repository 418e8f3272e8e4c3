/* osc_count (test/bench): bench-cell's oscillation count. A to-and-fro motion counts
 * every reversal, as the old count did; an arm that stops, stands still (a wait for the
 * lock, a rest) and then moves the other way does not oscillate, and no longer counts,
 * nor does a corner from one task phase to the next; the old count (raw) still sees them. Oracle: the reversals of the sampled signals,
 * worked out by hand. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>

#include "bench/osc_count.h"
#include "harness/test_main.h"

#define DT 0.01      /* s, bench-cell's control period */
#define DEAD 0.005   /* m/s */
#define STILL 1.0    /* s */
#define PI 3.14159265358979323846

/* The task phase of each sample: one phase throughout, or a new one from t = 2.2 s. */
static int one_phase(double t) { (void)t; return 3; }
static int new_phase_at_2_2(double t) { return t < 2.2 ? 3 : 4; }

/* Feeds v(t) for t in [0, T) in phase(t) and returns the oscillations; *raw the old count. */
static int count_in(double (*v)(double), int (*phase)(double), double T, int *raw)
{
    osc_axis_t a = { 0, 0.0, 0 };
    int n = 0, r = 0;
    for (int k = 0; k * DT < T; k++) {
        int rk = 0;
        n += osc_axis_step(&a, v(k * DT), DT, DEAD, STILL, phase(k * DT), &rk);
        r += rk;
    }
    *raw = r;
    return n;
}

static int count(double (*v)(double), double T, int *raw) { return count_in(v, one_phase, T, raw); }

/* 2 cm/s to and fro at 0.5 Hz: a reversal every second (zero crossings at t = k - 0.096,
 * k = 1..10, each seen 0.08 s later, out of the dead band). */
static double sine(double t) { return 0.02 * sin(PI * t + 0.3); }
/* Slow and small: 8 mm/s at 0.25 Hz, 0.86 s under the dead band at each crossing: still
 * an oscillation (crossings at t = 2k - 0.19; the one at 9.81 is seen after 10 s). */
static double slow(double t) { return 0.008 * sin(0.5 * PI * t + 0.3); }
/* Out at 0.1 m/s for 2 s, 3 s still, back at 0.1 m/s: a stop and a new move. */
static double stop_go(double t) { return t < 2.0 ? 0.1 : (t < 5.0 ? 0.0 : -0.1); }
/* The same with only 0.5 s still: too short for a stop, counts. */
static double brief(double t) { return t < 2.0 ? 0.1 : (t < 2.5 ? 0.0 : -0.1); }
/* Under the dead band throughout: nothing. */
static double creep(double t) { return 0.004 * sin(4.0 * t); }

static void test_to_and_fro_counts(void **state)
{
    (void)state;
    int raw;
    assert_int_equal(count(sine, 10.0, &raw), 10);
    assert_int_equal(raw, 10);
    assert_int_equal(count(slow, 10.0, &raw), 4);
    assert_int_equal(raw, 4);
}

static void test_stop_and_go_is_not_an_oscillation(void **state)
{
    (void)state;
    int raw;
    assert_int_equal(count(stop_go, 8.0, &raw), 0);
    assert_int_equal(raw, 1);          /* the old count took it for one */
    assert_int_equal(count(brief, 5.0, &raw), 1);
    assert_int_equal(raw, 1);
    assert_int_equal(count(creep, 10.0, &raw), 0);
    assert_int_equal(raw, 0);
}

/* A corner between two task phases: down at 0.1 m/s to 2 s, 0.5 s under the dead band
 * (the close), up from 2.5 s, the new phase from 2.2 s: not an oscillation, though too
 * brief for a stop. The same reversal inside one phase counts (`brief` above), and so
 * does a to and fro that goes on across the change (the sine: the phase changes while
 * it moves, so each reversal's last motion the other way was in the phase it is in). */
static void test_corner_between_phases_is_not_an_oscillation(void **state)
{
    (void)state;
    int raw;
    assert_int_equal(count_in(brief, new_phase_at_2_2, 5.0, &raw), 0);
    assert_int_equal(raw, 1);
    assert_int_equal(count_in(sine, new_phase_at_2_2, 10.0, &raw), 10);
    assert_int_equal(raw, 10);
}

#define TESTS(X)                  \
    X(test_to_and_fro_counts)     \
    X(test_stop_and_go_is_not_an_oscillation) \
    X(test_corner_between_phases_is_not_an_oscillation)
DUET_TEST_MAIN(TESTS)
