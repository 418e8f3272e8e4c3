/* plan_fixture: what the plan unit tests share. Included by test/unit/test_plan_*.c
 * only (after cmocka.h): static functions, one copy per test binary.
 *   sim_cfg()  the parameters as duet-control gets them: from config/sim.conf (which
 *              includes config/common.conf), the only place their values live.
 *   urand()    a seeded xorshift64* in [lo, hi); a test that wants its own sequence
 *              defines PLAN_FIXTURE_SEED before including this. */
#ifndef DUET_TEST_PLAN_FIXTURE_H
#define DUET_TEST_PLAN_FIXTURE_H

#include <stdint.h>

#include "common/config.h"

static const duet_config_t *sim_cfg(void)
{
    static duet_config_t cfg;
    static int loaded;
    char err[512];
    if (!loaded) {
        assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
        loaded = 1;
    }
    return &cfg;
}

#ifndef PLAN_FIXTURE_SEED
#define PLAN_FIXTURE_SEED 0x9E3779B97F4A7C15ull
#endif
static uint64_t rng = PLAN_FIXTURE_SEED;

static double urand(double lo, double hi) __attribute__((unused));
static double urand(double lo, double hi)
{
    rng ^= rng >> 12;
    rng ^= rng << 25;
    rng ^= rng >> 27;
    return lo + (hi - lo) * ((double)((rng * 0x2545F4914F6CDD1Dull) >> 11) * (1.0 / 9007199254740992.0));
}

#endif
