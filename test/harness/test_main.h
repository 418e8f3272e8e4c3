/* test_main: the one main() of every CMocka binary (test/unit, test/integration).
 *
 * A test file lists its tests once, as an X-macro, and names the runner:
 *
 *     #define TESTS(X) X(test_a) X(test_b)
 *     DUET_TEST_MAIN(TESTS)
 *
 * or, with fixtures (any may be NULL; setup and teardown run around every test):
 *
 *     DUET_TEST_MAIN_FIXTURES(TESTS, group_setup, group_teardown, setup, teardown)
 *
 * The binary then runs every test, as cmocka_run_group_tests() does (same output,
 * docs/platform-notes.md; the group is named after the binary), or only some:
 *
 *     build/test/test_x [PATTERN...]   the tests whose names match a PATTERN
 *                                      (fnmatch(3) glob: test_home*); none matched: exit 2
 *     build/test/test_x --list         the test names, one a line
 */
#ifndef DUET_HARNESS_TEST_MAIN_H
#define DUET_HARNESS_TEST_MAIN_H

#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <cmocka.h>

/* Fixtures of a test binary; NULL members are left out. */
typedef struct {
    CMFixtureFunction group_setup;    /* once, before the first test */
    CMFixtureFunction group_teardown; /* once, after the last */
    CMFixtureFunction setup;          /* before each test */
    CMFixtureFunction teardown;       /* after each test */
} duet_test_fixtures_t;

/* Runs the n tests (or those argv selects, see above) as one CMocka group; returns the
 * exit status: 0 all passed, the number failed (CMocka's), 2 for a bad argument. */
int duet_test_main(int argc, char **argv, const struct CMUnitTest *tests, size_t n,
                   const duet_test_fixtures_t *fx);

#define DUET_TEST_ENTRY_(f) cmocka_unit_test(f),

#define DUET_TEST_MAIN_FIXTURES(LIST, group_setup, group_teardown, setup, teardown)          \
    int main(int argc, char **argv)                                                           \
    {                                                                                         \
        static const struct CMUnitTest tests_[] = {LIST(DUET_TEST_ENTRY_)};                   \
        const duet_test_fixtures_t fx_ = {group_setup, group_teardown, setup, teardown};      \
        return duet_test_main(argc, argv, tests_, sizeof tests_ / sizeof tests_[0], &fx_);    \
    }

#define DUET_TEST_MAIN(LIST) DUET_TEST_MAIN_FIXTURES(LIST, NULL, NULL, NULL, NULL)

#endif
