/* operator gate: the cell moves only after enable; stop latches until enable; pause
 * holds; old, repeated and invalid commands act never; speed stays within its range.
 * The oracle is the mode table of operator.h, written out case by case. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>

#include "control/operator.h"
#include "harness/test_main.h"

static const op_params_t P = { .max_age_s = 1.0, .clock_skew_s = 0.05, .speed_min = 0.1 };

static op_verdict_t cmd(op_gate_t *g, int64_t seq, int c)
{
    return op_command(g, "duet-ctl@cell:100", seq, c, 0.0, 0.01);
}

static void test_real_cell_starts_disabled(void **st)
{
    (void)st;
    op_gate_t g;
    op_init(&g, &P, 0);
    assert_int_equal(g.mode, OP_DISABLED);
    assert_false(op_moves(&g));
    op_init(&g, &P, 1);   /* the simulated cell may enable itself */
    assert_true(op_moves(&g));
}

static void test_mode_table(void **st)
{
    (void)st;
    op_gate_t g;
    op_init(&g, &P, 0);
    int64_t s = 0;
    assert_int_equal(cmd(&g, s++, OP_CMD_PAUSE), OP_REJ_NOT_NOW);   /* nothing to pause */
    assert_int_equal(cmd(&g, s++, OP_CMD_RESUME), OP_REJ_NOT_NOW);  /* resume is not enable */
    assert_false(op_moves(&g));
    assert_int_equal(cmd(&g, s++, OP_CMD_ENABLE), OP_TAKEN);
    assert_true(op_moves(&g));
    assert_int_equal(cmd(&g, s++, OP_CMD_HOME), OP_REJ_NOT_NOW);    /* pause or stop first */
    assert_int_equal(cmd(&g, s++, OP_CMD_PAUSE), OP_TAKEN);
    assert_int_equal(g.mode, OP_PAUSED);
    assert_false(op_moves(&g));
    assert_int_equal(cmd(&g, s++, OP_CMD_RESUME), OP_TAKEN);
    assert_true(op_moves(&g));
    assert_int_equal(cmd(&g, s++, OP_CMD_STOP), OP_TAKEN);
    assert_int_equal(g.mode, OP_STOPPED);
    /* Latched: resume does not undo a stop, only enable does. */
    assert_int_equal(cmd(&g, s++, OP_CMD_RESUME), OP_REJ_NOT_NOW);
    assert_int_equal(cmd(&g, s++, OP_CMD_PAUSE), OP_REJ_NOT_NOW);
    assert_false(op_moves(&g));
    assert_int_equal(cmd(&g, s++, OP_CMD_HOME), OP_TAKEN);
    assert_int_equal(g.mode, OP_HOMING);
    /* Each taken stop, home and clear-faults goes to the drivers once, a stop first. */
    assert_int_equal(op_take_action(&g), 2);   /* the stop above */
    assert_int_equal(op_take_action(&g), 1);   /* home */
    assert_int_equal(op_take_action(&g), 0);
    assert_false(op_moves(&g));
    assert_int_equal(cmd(&g, s++, OP_CMD_CLEAR_FAULTS), OP_TAKEN);
    assert_int_equal(cmd(&g, s++, OP_CMD_STOP), OP_TAKEN);
    assert_int_equal(op_take_action(&g), 2);
    assert_int_equal(op_take_action(&g), 3);
    assert_int_equal(op_take_action(&g), 0);
    assert_int_equal(g.mode, OP_STOPPED);
    assert_int_equal(cmd(&g, s++, OP_CMD_ENABLE), OP_TAKEN);
    assert_true(op_moves(&g));
    assert_int_equal(g.last_taken_cmd, OP_CMD_ENABLE);
    assert_int_equal(g.last_taken_seq, s - 1);
    assert_string_equal(g.last_taken_sender, "duet-ctl@cell:100");
}

static void test_stale_repeat_invalid_never_act(void **st)
{
    (void)st;
    op_gate_t g;
    op_init(&g, &P, 0);
    /* An enable from a socket's backlog, 2 s old, or stamped in the future. */
    assert_int_equal(op_command(&g, "a", 1, OP_CMD_ENABLE, 0, 2.0), OP_REJ_STALE);
    assert_int_equal(op_command(&g, "a", 2, OP_CMD_ENABLE, 0, -0.5), OP_REJ_STALE);
    assert_int_equal(op_command(&g, "a", 3, OP_CMD_ENABLE, 0, NAN), OP_REJ_STALE);
    assert_false(op_moves(&g));
    assert_int_equal(op_command(&g, "a", 4, OP_CMD_ENABLE, 0, 0.0), OP_TAKEN);
    assert_int_equal(op_command(&g, "a", 5, OP_CMD_STOP, 0, 0.0), OP_TAKEN);
    /* The same enable again (a replay within the age limit) acts once only. */
    assert_int_equal(op_command(&g, "a", 5, OP_CMD_ENABLE, 0, 0.0), OP_REJ_REPEAT);
    assert_int_equal(g.mode, OP_STOPPED);
    /* Another sender's seq is its own. */
    assert_int_equal(op_command(&g, "b", 5, OP_CMD_ENABLE, 0, 0.0), OP_TAKEN);
    /* No sender, a negative seq, an unknown command, speeds out of range. */
    assert_int_equal(op_command(&g, "", 9, OP_CMD_STOP, 0, 0.0), OP_REJ_INVALID);
    assert_int_equal(op_command(&g, "a", -1, OP_CMD_STOP, 0, 0.0), OP_REJ_INVALID);
    assert_int_equal(op_command(&g, "a", 9, 42, 0, 0.0), OP_REJ_INVALID);
    assert_int_equal(op_command(&g, "a", 10, OP_CMD_SPEED, 0.05, 0.0), OP_REJ_INVALID);
    assert_int_equal(op_command(&g, "a", 11, OP_CMD_SPEED, 1.5, 0.0), OP_REJ_INVALID);
    assert_int_equal(op_command(&g, "a", 12, OP_CMD_SPEED, NAN, 0.0), OP_REJ_INVALID);
    assert_true(g.speed_scale == 1.0);
    assert_int_equal(op_command(&g, "a", 13, OP_CMD_SPEED, 0.25, 0.0), OP_TAKEN);
    assert_true(g.speed_scale == 0.25);
    assert_int_equal(g.mode, OP_ENABLED);   /* speed changes nothing else */
    assert_int_equal(g.rejected[OP_REJ_STALE], 3);
    assert_int_equal(g.rejected[OP_REJ_REPEAT], 1);
    assert_int_equal(g.rejected[OP_REJ_INVALID], 6);
}

static void test_many_senders(void **st)
{
    (void)st;
    op_gate_t g;
    op_init(&g, &P, 0);
    char name[16];
    for (int i = 0; i < 3 * OP_MAX_SENDERS; i++) {   /* each duet-ctl run is a sender */
        name[0] = 'a' + (char)(i % 26);
        name[1] = 'A' + (char)(i / 26);
        name[2] = '\0';
        assert_int_equal(op_command(&g, name, 0, OP_CMD_SPEED, 0.5, 0.0), OP_TAKEN);
    }
    assert_int_equal(g.n_senders, OP_MAX_SENDERS);
    /* The latest sender is remembered: its repeat is refused. */
    assert_int_equal(op_command(&g, name, 0, OP_CMD_SPEED, 0.5, 0.0), OP_REJ_REPEAT);
}

#define TESTS(X)                           \
    X(test_real_cell_starts_disabled)      \
    X(test_mode_table)                     \
    X(test_stale_repeat_invalid_never_act) \
    X(test_many_senders)
DUET_TEST_MAIN(TESTS)
