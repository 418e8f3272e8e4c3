/* control: a golden journal (test/data/control-golden.journal, recorded from the
 * simulated cell; how, and when to re-record it: test/data/README.md) replayed by the
 * current duet-control must reproduce every recorded command byte for byte. The replay
 * test (test_control_replay) records and replays with one binary; this one compares
 * with commands an earlier build sent, so a change of behaviour shows. The replay opens
 * no bus. It was recorded under the paper's planner (the paper's lock and force law),
 * so it replays with --fsm paper --attraction paper --repulsion paper --rest paper; the
 * defaults (scoped lock, braking attraction, horizontal repulsion, resting waiter) send other commands, and the
 * replay says so. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "harness/harness.h"
#include "harness/test_main.h"

#define GOLDEN "test/data/control-golden.journal"
#define GOLDEN_SCOPED "test/data/control-golden-scoped.journal"

/* Runs duet-control with argv (a --replay) and asserts its exit status. */
static harness_proc_t *replay(const char *const argv[], int want_exit)
{
    harness_proc_t *p = harness_spawn(argv, NULL, 0);
    assert_non_null(p);
    assert_int_equal(harness_wait_exit(p, 60000000), want_exit);
    return p;
}

/* p's "replay journal" line (into line[0..n)) reports no mismatch over at least
 * min_compared commands: not vacuous, the recorded commands were there and compared. */
static void assert_replayed_clean(harness_proc_t *p, long min_compared, char *line, size_t n)
{
    assert_int_equal(harness_line_with(p, "replay journal", line, n), 0);
    fprintf(stderr, "  %s\n", line);
    assert_non_null(strstr(line, " mismatches=0 "));
    const char *c = strstr(line, " compared=");
    assert_non_null(c);
    assert_true(atol(c + 10) >= min_compared);
}

/* A replay under other settings fails (exit 1) and says so with `why`. */
static void assert_replay_differs(const char *const argv[], const char *why)
{
    harness_proc_t *p = replay(argv, 1);
    assert_true(harness_saw_line(p, why));
}

static void test_golden_journal_replays(void **state)
{
    (void)state;
    const char *argv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--fsm", "paper",
                          "--attraction", "paper", "--repulsion", "paper", "--rest", "paper", "--descent", "vertical", "--replay", GOLDEN, NULL};
    harness_proc_t *p = replay(argv, 0);
    char line[256];
    /* 718 commands compared when recorded. */
    assert_replayed_clean(p, 700, line, sizeof line);
    const char *t = strstr(line, "ticks=");
    assert_non_null(t);
    assert_true(atol(t + 6) >= 350);
}

/* The same journal under the classic APF: other commands, and the replay says so. */
static void test_golden_differs_under_apf(void **state)
{
    (void)state;
    const char *argv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--mode", "apf",
                          "--fsm", "paper", "--attraction", "paper", "--repulsion", "paper", "--rest", "paper", "--descent", "vertical", "--replay", GOLDEN, NULL};
    assert_replay_differs(argv, "replay differs from the recorded ARM_TWIST");
}

/* The same journal under the default planner (scoped lock, braking attraction): the
 * holder's commands differ once it nears its goal. */
static void test_golden_differs_under_defaults(void **state)
{
    (void)state;
    const char *argv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--replay", GOLDEN, NULL};
    assert_replay_differs(argv, "replay differs from the recorded");
}

/* The second golden, recorded under the defaults (scoped lock, braking attraction and
 * ceiling, horizontal repulsion, resting waiter, free lift, funnel descent; 7 s, 672
 * ticks, 1406 commands when recorded: the left arm's grasp at 3.67 s, its lift without
 * the lock while the right takes it): replays byte for byte with them, and not under the
 * paper's planner, with the lift locked or with the vertical descent (nor without the
 * holder's repulsion from the lifter, tried). */
static void test_golden_scoped_replays(void **state)
{
    (void)state;
    const char *argv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--replay", GOLDEN_SCOPED, NULL};
    char line[256];
    assert_replayed_clean(replay(argv, 0), 1300, line, sizeof line);
    const char *argv_paper[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--fsm", "paper",
                                "--attraction", "paper", "--repulsion", "paper", "--rest", "paper", "--descent", "vertical", "--replay", GOLDEN_SCOPED, NULL};
    assert_replay_differs(argv_paper, "replay differs from the recorded");
    const char *argv_locked[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--lift", "locked",
                                 "--replay", GOLDEN_SCOPED, NULL};
    assert_replay_differs(argv_locked, "replay differs from the recorded");
    const char *argv_vertical[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--descent", "vertical",
                                   "--replay", GOLDEN_SCOPED, NULL};
    assert_replay_differs(argv_vertical, "replay differs from the recorded");
}

#define TESTS(X)                          \
    X(test_golden_journal_replays)        \
    X(test_golden_differs_under_apf)      \
    X(test_golden_differs_under_defaults) \
    X(test_golden_scoped_replays)
DUET_TEST_MAIN(TESTS)
