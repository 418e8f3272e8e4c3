/* test_main: see test_main.h. */
#include "harness/test_main.h"

#include <fnmatch.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

/* The binary's own name (argv[0] without its folder): the group's name in CMocka's
 * XML and subunit output. */
static const char *base_name(const char *path)
{
    const char *s = strrchr(path, '/');
    return s ? s + 1 : path;
}

/* 1 if name matches one of the patterns (the arguments not starting with '-'), or
 * there are none. */
static int matches(const char *name, int argc, char **argv)
{
    int npat = 0;
    for (int i = 1; i < argc; i++) {
        if (argv[i][0] == '-')
            continue;
        npat++;
        if (fnmatch(argv[i], name, 0) == 0)
            return 1;
    }
    return npat == 0;
}

static void usage(FILE *f, const char *me)
{
    fprintf(f, "usage: %s [--list] [PATTERN...]: runs the tests whose names match a PATTERN "
               "(a glob, e.g. 'test_home*'; none: every test)\n", me);
}

int duet_test_main(int argc, char **argv, const struct CMUnitTest *tests, size_t n,
                   const duet_test_fixtures_t *fx)
{
    const char *me = base_name(argc > 0 ? argv[0] : "test");
    int list = 0;
    for (int i = 1; i < argc; i++) {
        if (strcmp(argv[i], "--list") == 0) {
            list = 1;
        } else if (strcmp(argv[i], "-h") == 0 || strcmp(argv[i], "--help") == 0) {
            usage(stdout, me);
            return 0;
        } else if (argv[i][0] == '-') {
            fprintf(stderr, "%s: unknown option %s: ", me, argv[i]);
            usage(stderr, me);
            return 2;
        }
    }
    struct CMUnitTest *run = malloc((n ? n : 1) * sizeof *run);
    if (run == NULL) {
        fprintf(stderr, "%s: out of memory for %zu tests\n", me, n);
        return 2;
    }
    size_t k = 0;
    for (size_t i = 0; i < n; i++) {
        if (!matches(tests[i].name, argc, argv))
            continue;
        if (list)
            printf("%s\n", tests[i].name);
        run[k] = tests[i];
        if (fx->setup)
            run[k].setup_func = fx->setup;
        if (fx->teardown)
            run[k].teardown_func = fx->teardown;
        k++;
    }
    int rc = 0;
    if (k == 0) {
        fprintf(stderr, "%s: no test matches the pattern(s) given; %s --list names them\n", me, me);
        rc = 2;
    } else if (!list) {
        rc = _cmocka_run_group_tests(me, run, k, fx->group_setup, fx->group_teardown);
    }
    free(run);
    return rc;
}
