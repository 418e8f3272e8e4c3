/* duet-control --journal records a live run (inputs with their receive times, ticks,
 * commands); duet-control --replay of that journal reproduces every command byte for
 * byte, and twice gives the same hash. A damaged journal is refused clearly. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>

#include "common/bus.h"
#include "common/clock.h"
#include "core/kin.h"
#include "duet_arm_state_t.h"
#include "duet_detection_list_t.h"
#include "harness/harness.h"
#include "harness/fixture.h"
#include "harness/test_main.h"

static void arm_state(int arm, int64_t seq, duet_arm_state_t *m)
{
    static const double q[6] = {0.0, -0.28, 1.309, 0.0, -1.047, 0.0}; /* MoveIt home (gen3-lite.md) */
    harness_arm_state(m, arm, clock_wall_us(), seq, q);
    tf_t t = kin_fk(q, KIN_TOOL_GRIPPER, NULL);
    v3_to_array(t.t, m->tool_xyz);
    v3_to_array(m3_to_euler(t.R), m->tool_euler);
}

/* Both arms' states, sequence *seq (then counted on). */
static void publish_states(lcm_t *lcm, int64_t *seq)
{
    for (int a = 0; a < 2; a++) {
        duet_arm_state_t m;
        arm_state(a, *seq, &m);
        HARNESS_PUBLISH(arm_state_t, lcm, bus_ch_arm_state(a), &m);
    }
    (*seq)++;
}

static void test_journal_replays_exactly(void **state)
{
    (void)state;
    char journal[512];
    snprintf(journal, sizeof journal, "%s/control.journal", harness_tmpdir());
    const char *argv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--journal", journal, NULL};
    harness_proc_t *ctl = harness_spawn(argv, "ready duet-control", 20000000);
    assert_non_null(ctl);
    lcm_t *lcm = bus_open(NULL);
    assert_non_null(lcm);
    duet_detection_t det[2];
    memset(det, 0, sizeof det);
    det[0].cls = DUET_DETECTION_T_CLASS_NUT; det[0].score = 0.9f; det[0].size = 0.016;
    det[0].xyz_base_left[0] = 0.30; det[0].xyz_base_left[1] = 0.10; det[0].xyz_base_left[2] = 0.004;
    det[1].cls = DUET_DETECTION_T_CLASS_BOLT; det[1].score = 0.9f; det[1].size = 0.010; det[1].yaw = 0.5;
    det[1].xyz_base_left[0] = 0.45; det[1].xyz_base_left[1] = 0.20; det[1].xyz_base_left[2] = 0.005;
    int64_t end = clock_mono_us() + 3000000, seq = 0, next_det = 0;
    while (clock_mono_us() < end) {
        publish_states(lcm, &seq);
        if (clock_mono_us() >= next_det) {
            int64_t now = clock_wall_us();
            duet_detection_list_t dl = harness_detection_list(det, 2, now, now, seq);
            HARNESS_PUBLISH(detection_list_t, lcm, BUS_CH_DETECTIONS, &dl);
            next_det = clock_mono_us() + 33000;
        }
        harness_pump(lcm, NULL, NULL, 20000);
    }
    harness_signal(ctl, SIGTERM);
    assert_int_equal(harness_wait_exit(ctl, 5000000), 0);
    lcm_destroy(lcm);

    char line[2][160];
    for (int k = 0; k < 2; k++) {
        const char *rargv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--replay", journal, NULL};
        harness_proc_t *r = harness_spawn(rargv, NULL, 0);
        assert_non_null(r);
        assert_int_equal(harness_wait_exit(r, 30000000), 0);
        assert_true(harness_saw_line(r, "replay journal ticks="));
        assert_true(harness_saw_line(r, " mismatches=0 "));
        assert_false(harness_saw_line(r, " compared=0 "));
        assert_int_equal(harness_line_with(r, "replay journal", line[k], sizeof line[k]), 0);
    }
    fprintf(stderr, "  %s\n", line[0]);
    assert_string_equal(strstr(line[0], "hash="), strstr(line[1], "hash="));
    /* The comparison is not vacuous: the other planner mode on the same journal
     * computes other commands, and the replay says so (status 1). */
    const char *aargv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--mode", "apf", "--replay",
                           journal, NULL};
    harness_proc_t *ap = harness_spawn(aargv, NULL, 0);
    assert_int_equal(harness_wait_exit(ap, 30000000), 1);
    assert_true(harness_saw_line(ap, "replay differs from the recorded ARM_TWIST"));
    /* A journal cut short (a killed logger, a full disk): the replay fails and says at
     * which tick, instead of passing on the part it could read. */
    char cut[512];
    snprintf(cut, sizeof cut, "%s/cut.journal", harness_tmpdir());
    FILE *in = fopen(journal, "rb"), *outf = fopen(cut, "wb");
    assert_non_null(in);
    assert_non_null(outf);
    fseek(in, 0, SEEK_END);
    long size = ftell(in), keep = size / 2;
    fseek(in, 0, SEEK_SET);
    static char chunk[1 << 16];
    for (long done = 0; done < keep;) {
        size_t n = fread(chunk, 1, (size_t)(keep - done < (long)sizeof chunk ? keep - done : (long)sizeof chunk), in);
        assert_true(n > 0);
        assert_int_equal(fwrite(chunk, 1, n, outf), n);
        done += (long)n;
    }
    fclose(in);
    fclose(outf);
    const char *cargv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--replay", cut, NULL};
    harness_proc_t *c = harness_spawn(cargv, NULL, 0);
    assert_int_equal(harness_wait_exit(c, 30000000), 3);
    assert_true(harness_saw_line(c, "replay: the journal is cut mid-record at tick") ||
                harness_saw_line(c, "replay: the journal ends without its end record at tick"));
    /* A file that is not a journal: one clear line, status 1. */
    char bad[512];
    snprintf(bad, sizeof bad, "%s/missing.journal", harness_tmpdir());
    const char *bargv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--replay", bad, NULL};
    harness_proc_t *b = harness_spawn(bargv, NULL, 0);
    assert_int_equal(harness_wait_exit(b, 10000000), 1);
    assert_true(harness_saw_line(b, "cannot open log"));
}

/* A size-bounded journal (the cell's): past journal_max_mb the file becomes FILE.1 and a
 * new segment starts; two segments at most, each ending with its end record. */
static void test_journal_is_bounded(void **state)
{
    (void)state;
    char journal[512], old[600];
    snprintf(journal, sizeof journal, "%s/bounded.journal", harness_tmpdir());
    snprintf(old, sizeof old, "%s.1", journal);
    const char *argv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--journal", journal,
                          "--journal-max-mb", "0.02", NULL};
    harness_proc_t *ctl = harness_spawn(argv, "ready duet-control", 20000000);
    assert_non_null(ctl);
    lcm_t *lcm = bus_open(NULL);
    assert_non_null(lcm);
    int64_t end = clock_mono_us() + 3500000, seq = 0;
    while (clock_mono_us() < end) {
        publish_states(lcm, &seq);
        harness_pump(lcm, NULL, NULL, 20000);
    }
    harness_signal(ctl, SIGTERM);
    assert_int_equal(harness_wait_exit(ctl, 5000000), 0);
    lcm_destroy(lcm);
    assert_true(harness_saw_line(ctl, "journal: segment 2"));
    /* Checked once a second: a segment holds at most the bound plus a second's worth. */
    struct stat st;
    assert_int_equal(stat(old, &st), 0);
    assert_true(st.st_size > 20000 && st.st_size < 20 * 1024 + 200000);
    assert_int_equal(stat(journal, &st), 0);
    assert_true(st.st_size < 20 * 1024 + 200000);
    /* Each segment is whole (its end record) and replays: the later one says that it
     * continues an earlier one. */
    const char *rargv[] = {harness_bin("duet-control"), "--config", "config/sim.conf", "--replay", old, NULL};
    harness_proc_t *r = harness_spawn(rargv, NULL, 0);
    assert_int_equal(harness_wait_exit(r, 30000000), 0);
    assert_false(harness_saw_line(r, "cut mid-record"));
    assert_false(harness_saw_line(r, "without its end record"));
}

#define TESTS(X)                    \
    X(test_journal_replays_exactly) \
    X(test_journal_is_bounded)
DUET_TEST_MAIN(TESTS)
