/* args: the one command-line parser. Every kind stores what was given, defaults stay
 * when an option is absent, --help prints the usage and every option (status 0), and
 * each kind of bad input (unknown option, missing value, not a number, out of range,
 * not a choice, a stray positional) is exactly one line on stderr naming the option and
 * the problem, with status 2. Positionals, "N DIR" options and options-first programs
 * (duet-ctl COMMAND ARG) are covered too. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <unistd.h>

#include "common/args.h"
#include "harness/test_main.h"

typedef struct {
    const char *cfg, *mode, *dir, *pos[2];
    int flag, n, npos;
    double speed;
} vals_t;

static vals_t g;

static const args_opt_t k_opts[] = {
    { "--config", ARGS_STRING, &g.cfg, "PATH", "configuration file", 0, 0, NULL, NULL },
    { "--mode", ARGS_CHOICE, &g.mode, "iapf|apf", "planner", 0, 0, "iapf|apf", NULL },
    { "--print", ARGS_FLAG, &g.flag, NULL, "print", 0, 0, NULL, NULL },
    { "--objects", ARGS_INT, &g.n, "N", "objects", 0, 64, NULL, NULL },
    { "--speed", ARGS_DOUBLE, &g.speed, "X", "speed", 0.01, 1000, NULL, NULL },
    { "--export", ARGS_INT, &g.n, "N DIR", "export", 1, 1e7, NULL, &g.dir },
    ARGS_END
};

static args_spec_t spec(int max_pos, int options_first)
{
    args_spec_t s = { "duet-test", "usage: duet-test [options]\n", k_opts, max_pos, g.pos, &g.npos, options_first };
    return s;
}

/* Runs the parser with stderr and stdout captured into err/out (each up to 4 KiB). */
static int parse(const args_spec_t *s, int *status, char *out, char *err, ...)
{
    char *argv[16] = { "duet-test" };
    int argc = 1;
    va_list ap;
    va_start(ap, err);
    for (char *a; argc < 15 && (a = va_arg(ap, char *)) != NULL;)
        argv[argc++] = a;
    va_end(ap);
    memset(&g, 0, sizeof g);
    g.speed = 1.5;
    g.n = -1;
    fflush(stdout);
    fflush(stderr);
    FILE *fo = tmpfile(), *fe = tmpfile();
    int so = dup(1), se = dup(2);
    dup2(fileno(fo), 1);
    dup2(fileno(fe), 2);
    int rc = args_parse(s, argc, argv, status);
    fflush(stdout);
    fflush(stderr);
    dup2(so, 1);
    dup2(se, 2);
    close(so);
    close(se);
    size_t n;
    rewind(fo);
    n = fread(out, 1, 4095, fo);
    out[n] = '\0';
    rewind(fe);
    n = fread(err, 1, 4095, fe);
    err[n] = '\0';
    fclose(fo);
    fclose(fe);
    return rc;
}

static int lines(const char *s)
{
    int n = 0;
    for (; *s; s++)
        n += *s == '\n';
    return n;
}

static void test_values(void **st)
{
    (void)st;
    char out[4096], err[4096];
    int status = -1;
    args_spec_t s = spec(0, 0);
    assert_int_equal(parse(&s, &status, out, err, "--config", "a.conf", "--mode", "apf", "--print", "--objects",
                           "12", "--speed", "2.5", NULL), 0);
    assert_int_equal(status, 0);
    assert_string_equal(g.cfg, "a.conf");
    assert_string_equal(g.mode, "apf");
    assert_int_equal(g.flag, 1);
    assert_int_equal(g.n, 12);
    assert_true(g.speed == 2.5);
    assert_string_equal(err, "");
    assert_string_equal(out, "");
    /* Absent options keep their defaults; range ends are inclusive. */
    assert_int_equal(parse(&s, &status, out, err, "--objects", "64", "--speed", "0.01", NULL), 0);
    assert_null(g.cfg);
    assert_null(g.mode);
    assert_int_equal(g.flag, 0);
    assert_int_equal(g.n, 64);
    assert_true(g.speed == 0.01);
    assert_int_equal(parse(&s, &status, out, err, NULL), 0);
    assert_true(g.speed == 1.5);
    assert_int_equal(g.n, -1);
    /* An option with a second value. */
    assert_int_equal(parse(&s, &status, out, err, "--export", "20", "/tmp/ds", NULL), 0);
    assert_int_equal(g.n, 20);
    assert_string_equal(g.dir, "/tmp/ds");
}

static void test_help(void **st)
{
    (void)st;
    char out[4096], err[4096];
    int status = -1;
    args_spec_t s = spec(0, 0);
    const char *help[] = { "--help", "-h" };
    for (int k = 0; k < 2; k++) {
        assert_int_equal(parse(&s, &status, out, err, help[k], NULL), 1);
        assert_int_equal(status, 0);
        assert_string_equal(err, "");
        assert_true(strncmp(out, "usage: duet-test [options]\n", 27) == 0);
        for (const args_opt_t *o = k_opts; o->name; o++)
            assert_non_null(strstr(out, o->name));
        assert_non_null(strstr(out, "--objects N"));
        assert_non_null(strstr(out, "configuration file"));
    }
}

/* One bad argument: exactly one stderr line holding every word in want[], status 2. */
static void bad(const args_spec_t *s, const char *const *want, const char *a, const char *b, const char *c)
{
    char out[4096], err[4096];
    int status = -1;
    assert_int_equal(parse(s, &status, out, err, a, b, c, NULL), 1);
    assert_int_equal(status, 2);
    assert_int_equal(lines(err), 1);
    assert_string_equal(out, "");
    assert_true(strncmp(err, "duet-test: ", 11) == 0);
    assert_non_null(strstr(err, "--help"));
    for (; *want; want++)
        if (!strstr(err, *want))
            fail_msg("'%s' not in: %s", *want, err);
}

static void test_errors(void **st)
{
    (void)st;
    args_spec_t s = spec(0, 0);
    bad(&s, (const char *const[]){ "unknown option --bogus", NULL }, "--bogus", NULL, NULL);
    bad(&s, (const char *const[]){ "--config", "needs PATH", NULL }, "--config", NULL, NULL);
    bad(&s, (const char *const[]){ "--objects", "'x'", "whole number", NULL }, "--objects", "x", NULL);
    bad(&s, (const char *const[]){ "--objects", "1.5", "whole number", NULL }, "--objects", "1.5", NULL);
    bad(&s, (const char *const[]){ "--objects 65", "out of range", "0 to 64", NULL }, "--objects", "65", NULL);
    bad(&s, (const char *const[]){ "--objects -1", "out of range", NULL }, "--objects", "-1", NULL);
    bad(&s, (const char *const[]){ "--speed", "'fast'", "a number", NULL }, "--speed", "fast", NULL);
    bad(&s, (const char *const[]){ "--speed", "not a number", NULL }, "--speed", "nan", NULL);
    bad(&s, (const char *const[]){ "--speed 0", "out of range", NULL }, "--speed", "0", NULL);
    bad(&s, (const char *const[]){ "--speed", "out of range", NULL }, "--speed", "1e9", NULL);
    bad(&s, (const char *const[]){ "--mode rrt", "iapf|apf", NULL }, "--mode", "rrt", NULL);
    bad(&s, (const char *const[]){ "--export", "needs N DIR", NULL }, "--export", "3", NULL);
    bad(&s, (const char *const[]){ "--export 0", "out of range", NULL }, "--export", "0", "/tmp/x");
    bad(&s, (const char *const[]){ "unexpected argument 'extra'", NULL }, "extra", NULL, NULL);
    /* args_error: the same one-line shape for checks made after parsing. */
    char out[4096], err[4096];
    int status;
    parse(&s, &status, out, err, NULL);
    fflush(stderr);
    FILE *fe = tmpfile();
    int se = dup(2);
    dup2(fileno(fe), 2);
    int rc = args_error(&s, "--arm %s: expected left or right", "middle");
    fflush(stderr);
    dup2(se, 2);
    close(se);
    rewind(fe);
    size_t n = fread(err, 1, sizeof err - 1, fe);
    err[n] = '\0';
    fclose(fe);
    assert_int_equal(rc, 2);
    assert_string_equal(err, "duet-test: --arm middle: expected left or right (duet-test --help lists the options)\n");
}

static void test_positionals(void **st)
{
    (void)st;
    char out[4096], err[4096];
    int status = -1;
    /* Interleaved (duet-export-dataset N DIR). */
    args_spec_t s = spec(2, 0);
    assert_int_equal(parse(&s, &status, out, err, "12", "--config", "c", "/tmp/d", NULL), 0);
    assert_int_equal(g.npos, 2);
    assert_string_equal(g.pos[0], "12");
    assert_string_equal(g.pos[1], "/tmp/d");
    assert_string_equal(g.cfg, "c");
    assert_int_equal(parse(&s, &status, out, err, "--print", NULL), 0);
    assert_int_equal(g.npos, 0);
    bad(&s, (const char *const[]){ "unexpected argument 'c'", NULL }, "a", "b", "c");
    /* Options first (duet-ctl [options] COMMAND ARG): after the command, "-5" is its
     * argument, not an option. */
    args_spec_t f = spec(2, 1);
    assert_int_equal(parse(&f, &status, out, err, "--config", "c", "speed", "-5", NULL), 0);
    assert_int_equal(g.npos, 2);
    assert_string_equal(g.pos[0], "speed");
    assert_string_equal(g.pos[1], "-5");
    assert_string_equal(g.cfg, "c");
    assert_int_equal(parse(&f, &status, out, err, "stop", "--print", NULL), 0);
    assert_int_equal(g.flag, 0);
    assert_string_equal(g.pos[1], "--print");
}

#define TESTS(X)        \
    X(test_values)      \
    X(test_help)        \
    X(test_errors)      \
    X(test_positionals)
DUET_TEST_MAIN(TESTS)
