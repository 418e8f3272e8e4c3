/* config: the shipped files load; each kind of broken file gives one line naming the
 * file, the line and the problem; duet-probe --check-config exits 2 on them. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/wait.h>

#include "common/config.h"
#include "harness/harness.h"
#include "harness/test_main.h"

static char *slurp(const char *path)
{
    char *s = harness_read_file(path, NULL);
    assert_non_null(s);
    return s;
}

static void spit(const char *path, const char *text)
{
    FILE *f = fopen(path, "wb");
    assert_non_null(f);
    fputs(text, f);
    fclose(f);
}

/* Writes tmp/common.conf with `from` replaced by `to` (must occur) and tmp/sim.conf. */
static const char *mutated(const char *from, const char *to)
{
    static char sim_path[512];
    const char *dir = harness_tmpdir();
    char *common = slurp("config/common.conf");
    char *hit = strstr(common, from);
    assert_non_null(hit);
    size_t n = strlen(common) + strlen(to) + 1;
    char *out = calloc(1, n);
    memcpy(out, common, (size_t)(hit - common));
    strcat(out, to);
    strcat(out, hit + strlen(from));
    char p[512];
    snprintf(p, sizeof p, "%s/common.conf", dir);
    spit(p, out);
    char *sim = slurp("config/sim.conf");
    snprintf(sim_path, sizeof sim_path, "%s/sim.conf", dir);
    spit(sim_path, sim);
    free(common); free(out); free(sim);
    return sim_path;
}

static void test_shipped_files_load(void **state)
{
    (void)state;
    static duet_config_t cfg;
    char err[512];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    assert_true(fabs(cfg.camera.fx - 602.063) < 1e-9);
    assert_true(fabs(cfg.cell.left_from_right.t.x - 0.761) < 1e-12);
    /* Right base rotated 180 deg about z: its x axis points along -x of the left base. */
    assert_true(fabs(cfg.cell.left_from_right.R.m[0][0] + 1.0) < 1e-12);
    /* Camera looks down: its z axis is -z of the right base. */
    assert_true(fabs(cfg.cell.right_from_camera.R.m[2][2] + 1.0) < 1e-12);
    assert_true(fabs(cfg.arm[1].drop.y - 0.15) < 1e-12);
    /* cell.conf carries duet-camera's realsense group: the C processes accept it. */
    assert_int_equal(config_load("config/cell.conf", &cfg, err, sizeof err), 0);
    assert_string_equal(cfg.arm[0].host, "192.168.1.10");
}

typedef struct {
    const char *from, *to;   /* mutation of common.conf */
    const char *expect;      /* text the error must contain */
    int line;                /* line the error must name, 0 = any */
} broken_case_t;

static const broken_case_t k_broken[] = {
    {"  fx = 602.063; ", "  ", "missing key camera.fx", 0},
    {"rate_hz = 30.0;", "rate_hz = \"fast\";", "camera.rate_hz: wrong type", 0},
    {"deadman_s = 0.1;", "deadman_s = 7.0;", "kortex.deadman_s: 7 is out of range", 0},
    {"table_z = 0.0;", "table_z = 0.0; tabel_height = 1.0;", "unknown key cell.tabel_height", 0},
    {"rate_hz = 30.0;", "rate_hz = 30.0 30;", "syntax error", 0},
    {"level = \"info\"", "level = \"loud\"", "log.level: \"loud\" is not allowed", 0},
    {"workspace_min = [-0.30, -0.45, 0.002];", "workspace_min = [-0.30, -0.45];", "limits.workspace_min: wrong type", 0},
    /* libconfig keeps the low 32 bits of 4294967936 (= 2^32 + 640): read as 640, "ok". */
    {"width = 640;", "width = 4294967936;", "camera.width: 4294967936 is out of range", 0},
    {"width = 640;", "width = 0x100000280;", "camera.width: 4294967936 is out of range", 0},
    {"width = 640;", "width = -4294966656;", "camera.width: -4294966656 is out of range", 0},
    /* Safety-critical ages have tight upper bounds. */
    {"state_max_age_s = 0.1;", "state_max_age_s = 2.0;", "safety.state_max_age_s: 2 is out of range", 0},
    {"det_max_age_s = 1.0;", "det_max_age_s = 30.0;", "safety.det_max_age_s: 30 is out of range", 0},
    /* realsense (duet-camera's, checked by src/camera/camconfig.py) is skipped only as a
     * top-level group: nested, or not a group, it is an unknown key as any other. */
    {"table_z = 0.0;", "table_z = 0.0; realsense = { serial = \"\"; };", "unknown key cell.realsense", 0},
    {"lcm = {", "realsense = 1;\nlcm = {", "unknown key realsense", 0},
    /* Every element of a vector key is range-checked, the last (z) too. */
    {"workspace_min = [-0.30, -0.45, 0.002];", "workspace_min = [-0.30, -0.45, 5.0];",
     "limits.workspace_min[2]: 5 is out of range", 0},
    {"home = [0.165, -0.07, 0.20];", "home = [0.165, -0.07, 3.0];", "poses.left.home[2]: 3 is out of range", 0},
    {"left_from_right = [0.761, 0.0, 0.0,", "left_from_right = [0.761, 0.0, 12.0,",
     "cell.left_from_right[2]: 12 m is out of range", 0},
    {"square_m = 0.03;", "square_m = 0.5;", "calibrate.square_m: 0.5 is out of range", 0},
};

static int line_of(const char *text, const char *needle)
{
    int line = 1;
    const char *hit = strstr(text, needle);
    for (const char *p = text; hit && p < hit; p++)
        line += *p == '\n';
    return hit ? line : 0;
}

static void test_broken_files_are_rejected(void **state)
{
    (void)state;
    static duet_config_t cfg;
    for (size_t i = 0; i < sizeof k_broken / sizeof k_broken[0]; i++) {
        const broken_case_t *c = &k_broken[i];
        const char *path = mutated(c->from, c->to);
        char err[512] = "";
        int rc = config_load(path, &cfg, err, sizeof err);
        fprintf(stderr, "  case %zu: %s\n", i, err);
        assert_int_equal(rc, -1);
        assert_non_null(strstr(err, c->expect));
        assert_null(strchr(err, '\n'));
        /* The message names the file that holds the problem (common.conf) and its line. */
        assert_non_null(strstr(err, "common.conf:"));
        char common_path[512];
        snprintf(common_path, sizeof common_path, "%s/common.conf", harness_tmpdir());
        char *text = slurp(common_path);
        const char *anchor = c->to[0] && strcmp(c->to, "  ") != 0 ? c->to : NULL;
        if (anchor && strstr(c->expect, "syntax") == NULL) {
            char want[32];
            snprintf(want, sizeof want, ":%d:", line_of(text, anchor));
            assert_non_null(strstr(err, want));
        }
        free(text);
    }
}

static void test_missing_file(void **state)
{
    (void)state;
    static duet_config_t cfg;
    char err[512];
    assert_int_equal(config_load("/nonexistent/duet.conf", &cfg, err, sizeof err), -1);
    assert_non_null(strstr(err, "/nonexistent/duet.conf: cannot read"));
}

static void test_probe_exits_2(void **state)
{
    (void)state;
    const char *path = mutated("deadman_s = 0.1;", "deadman_s = -1;");
    const char *argv[] = {harness_bin("duet-probe"), "--check-config", path, NULL};
    harness_proc_t *p = harness_spawn(argv, NULL, 0);
    assert_non_null(p);
    assert_int_equal(harness_wait_exit(p, 10000000), 2);
    assert_true(harness_saw_line(p, "kortex.deadman_s: -1 is out of range"));
    const char *ok[] = {harness_bin("duet-probe"), "--check-config", "config/sim.conf", NULL};
    p = harness_spawn(ok, NULL, 0);
    assert_int_equal(harness_wait_exit(p, 10000000), 0);
}

static void test_world_from_base(void **state)
{
    (void)state;
    static duet_config_t cfg;
    char err[512];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    /* A point 0.1 m in front of the right base is at x = 0.661 in world. */
    v3_t p = tf_apply(config_world_from_base(&cfg, 1), v3(0.1, 0, 0));
    assert_true(v3_dist(p, v3(0.661, 0, 0)) < 1e-12);
    p = tf_apply(config_world_from_base(&cfg, 0), v3(0.1, 0, 0));
    assert_true(v3_dist(p, v3(0.1, 0, 0)) < 1e-12);
}

/* calibration.conf's calibration.* replaces common.conf's nominal cell.* transforms;
 * without it the nominal ones stay (sim.conf includes none). */
static void test_calibration_overrides_nominal(void **state)
{
    (void)state;
    static duet_config_t nominal, cal;
    char err[512], p[512];
    assert_int_equal(config_load("config/sim.conf", &nominal, err, sizeof err), 0);
    const char *sim = mutated("table_z = 0.0;", "table_z = 0.0;");
    FILE *f = fopen(sim, "a");
    assert_non_null(f);
    fputs("@include \"calibration.conf\"\n", f);
    fclose(f);
    snprintf(p, sizeof p, "%s/calibration.conf", harness_tmpdir());
    spit(p, "calibration = {\n  left_from_right = [0.75, 0.01, 0.002, 0.0, 0.0, 179.0];\n"
            "  right_from_camera = [0.25, -0.2, 0.76, 180.0, 1.0, 0.0];\n};\n");
    assert_int_equal(config_load(sim, &cal, err, sizeof err), 0);
    assert_true(fabs(cal.cell.left_from_right.t.x - 0.75) < 1e-12);
    assert_true(fabs(cal.cell.right_from_camera.t.z - 0.76) < 1e-12);
    assert_true(fabs(nominal.cell.left_from_right.t.x - 0.761) < 1e-12);
    /* The shipped calibration.conf (cell.conf) holds the nominal values until measured. */
    assert_int_equal(config_load("config/cell.conf", &cal, err, sizeof err), 0);
    assert_true(v3_dist(cal.cell.right_from_camera.t, nominal.cell.right_from_camera.t) < 1e-12);
    /* A value out of range in it is refused, naming the file. */
    spit(p, "calibration = { left_from_right = [9.5, 0.0, 30.0, 0.0, 0.0, 180.0]; };\n");
    assert_int_equal(config_load(sim, &cal, err, sizeof err), -1);
    assert_non_null(strstr(err, "calibration.conf"));
    assert_non_null(strstr(err, "calibration.left_from_right[2]"));
}

/* Values as text (duet-config, the launcher): each type as the file wrote it. The
 * oracle is config/common.conf and config/sim.conf's text. */
static void test_value_text(void **state)
{
    (void)state;
    static duet_config_t cfg;
    char err[512], v[600];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    assert_int_equal(config_value_text(&cfg, "camera.fx", v, sizeof v), 0);
    assert_true(strtod(v, NULL) == 602.063);
    assert_int_equal(config_value_text(&cfg, "camera.width", v, sizeof v), 0);
    assert_string_equal(v, "640");
    assert_int_equal(config_value_text(&cfg, "log.level", v, sizeof v), 0);
    assert_string_equal(v, "info");
    assert_int_equal(config_value_text(&cfg, "operator.start_enabled", v, sizeof v), 0);
    assert_string_equal(v, "true");
    assert_int_equal(config_value_text(&cfg, "bus.key_file", v, sizeof v), 0);
    assert_string_equal(v, "build/run/bus.key");
    assert_int_equal(config_value_text(&cfg, "poses.left.home", v, sizeof v), 0);
    double x, y, z;
    assert_int_equal(sscanf(v, "[%lf, %lf, %lf]", &x, &y, &z), 3);
    assert_true(x == 0.165 && y == -0.07 && z == 0.20);
    assert_int_equal(config_value_text(&cfg, "cell.left_from_right", v, sizeof v), 0);
    double p[6];
    assert_int_equal(sscanf(v, "[%lf, %lf, %lf, %lf, %lf, %lf]", &p[0], &p[1], &p[2], &p[3], &p[4], &p[5]), 6);
    assert_true(p[0] == 0.761 && fabs(p[3]) < 1e-9 && fabs(p[4]) < 1e-9 && fabs(fabs(p[5]) - 180.0) < 1e-9);
    assert_int_equal(config_value_text(&cfg, "camera.nope", v, sizeof v), -1);
    assert_string_equal(v, "");
    /* A group is not a key. */
    assert_int_equal(config_value_text(&cfg, "camera", v, sizeof v), -1);
}

/* An enum key set by its choice's name (duet-control's --mode .. --lift): the value a
 * file saying it would load (the oracle: config_load of a file with that line); a name
 * that is not a choice, or a key that is not an enum, changes nothing. */
static void test_set_enum(void **state)
{
    (void)state;
    static duet_config_t cfg, want;
    char err[512];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    assert_int_equal(cfg.control.lift, CONFIG_LIFT_AUTO);
    assert_int_equal(config_set_enum(&cfg, "control.lift", "locked"), 0);
    assert_int_equal(config_load(mutated("lift = \"auto\";", "lift = \"locked\";"), &want, err, sizeof err), 0);
    assert_int_equal(want.control.lift, CONFIG_LIFT_LOCKED);
    assert_int_equal(cfg.control.lift, want.control.lift);
    assert_int_equal(config_set_enum(&cfg, "control.mode", "apf"), 0);
    assert_int_equal(cfg.control.mode, CONFIG_MODE_APF);
    assert_int_equal(config_set_enum(&cfg, "control.lift", "lockd"), -1);
    assert_int_equal(config_set_enum(&cfg, "control.rate_hz", "paper"), -1);
    assert_int_equal(config_set_enum(&cfg, "control.nope", "free"), -1);
    assert_int_equal(cfg.control.lift, CONFIG_LIFT_LOCKED);
}

#define TESTS(X)                          \
    X(test_calibration_overrides_nominal) \
    X(test_shipped_files_load)            \
    X(test_broken_files_are_rejected)     \
    X(test_missing_file)                  \
    X(test_probe_exits_2)                 \
    X(test_world_from_base)               \
    X(test_value_text)                    \
    X(test_set_enum)
DUET_TEST_MAIN(TESTS)
