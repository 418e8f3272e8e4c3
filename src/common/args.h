/* One small command-line parser for every duet program.
 *
 * A program describes its options in a table (args_opt_t: name, kind, where the value
 * goes, placeholder, help) and calls args_parse(). Options are "--name VALUE" (or a
 * bare "--name" for a flag); "--help" and "-h" print the usage and the option table on
 * stdout (exit status 0). An unknown option, a missing value or a malformed one (not a
 * number, out of range, not one of the choices) is one line on stderr naming the
 * problem and pointing at --help, and exit status 2. Nothing is allocated; the values
 * point into argv.
 *
 *   static const char *cfg = NULL; static double speed = 1.0;
 *   const args_opt_t opts[] = {
 *       { "--config", ARGS_STRING, &cfg, "PATH", "configuration file", 0, 0, NULL, NULL },
 *       { "--speed", ARGS_DOUBLE, &speed, "X", "sim speed", 0.01, 1000, NULL, NULL },
 *       ARGS_END };
 *   const args_spec_t spec = { "duet-x", "usage: duet-x [--config PATH] [--speed X]\n", opts, 0, NULL, NULL, 0 };
 *   int status;
 *   if (args_parse(&spec, argc, argv, &status)) return status;
 */
#ifndef DUET_COMMON_ARGS_H
#define DUET_COMMON_ARGS_H

#include <stdio.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    ARGS_FLAG,    /* no value; ptr: int *, set to 1 */
    ARGS_STRING,  /* ptr: const char **; with `then`, a second string value follows */
    ARGS_INT,     /* ptr: int *; in [lo, hi] unless lo == hi == 0 */
    ARGS_DOUBLE,  /* ptr: double *, finite; in [lo, hi] unless lo == hi == 0 */
    ARGS_CHOICE   /* ptr: const char **; one of `choices` ("a|b|c") */
} args_kind_t;

typedef struct {
    const char *name;      /* "--config" */
    args_kind_t kind;
    void *ptr;             /* where the value goes (see args_kind_t) */
    const char *meta;      /* the value's placeholder in the help, e.g. "PATH" */
    const char *help;      /* one line */
    double lo, hi;         /* ARGS_INT, ARGS_DOUBLE: accepted range, inclusive */
    const char *choices;   /* ARGS_CHOICE: "lcm|images|video" */
    const char **then;     /* ARGS_STRING or ARGS_INT: a second, string value (e.g. "N DIR") */
} args_opt_t;

#define ARGS_END { NULL, ARGS_FLAG, NULL, NULL, NULL, 0, 0, NULL, NULL }

typedef struct {
    const char *prog;          /* the program's name, first word of every error line */
    const char *usage;         /* the usage text, printed as it is by --help */
    const args_opt_t *opts;    /* ended by ARGS_END */
    int max_pos;               /* positional arguments accepted (0: none) */
    const char **pos;          /* where they go (max_pos entries) */
    int *npos;                 /* how many were given (may be NULL when max_pos is 0) */
    int options_first;         /* 1: options end at the first positional argument */
} args_spec_t;

/* Parses argv[1..argc-1] into the table's pointers (and positionals into spec->pos,
 * their count into *spec->npos). Returns 0 to go on, or 1 when the program should exit
 * now with *exit_status (0 after --help, 2 after an error line). */
int args_parse(const args_spec_t *spec, int argc, char **argv, int *exit_status);

/* Prints the usage text and one line per option to f. */
void args_usage(const args_spec_t *spec, FILE *f);

/* For checks a program makes after parsing: prints "PROG: <message> (PROG --help lists
 * the options)" as one line on stderr and returns 2, the exit status. */
int args_error(const args_spec_t *spec, const char *fmt, ...)
#ifdef __GNUC__
    __attribute__((format(printf, 2, 3)))
#endif
    ;

#ifdef __cplusplus
}
#endif

#endif
