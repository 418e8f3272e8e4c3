/* sim camera: a known 3-D point lands on the expected pixel with the expected depth
 * (pinhole model of paper Eq. 6 with the config's camera pose), the rendered part is
 * where the projection says, the CAMERA encodings round-trip (PNG depth exactly,
 * JPEG colour closely) and a frame is small enough for LCM at 30 Hz. Also: a seeded
 * scenario and the simulation on it are deterministic. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sim/simloop.h"
#include "harness/test_main.h"

static duet_config_t cfg;

static int setup(void **state)
{
    (void)state;
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    return 0;
}

/* The camera pose composes world_from_left * left_from_right * right_from_camera:
 * for the paper's cell the camera sits at (0.761 - 0.251, 0.211, 0.75) in the left
 * base, looking straight down. A point on the table below it at offset (dx, dy)
 * projects to u = cx + fx * X / Z with X, Y in the optical frame. */
static void test_projection(void **state)
{
    (void)state;
    sim_camera_t *c = sim_camera_create(&cfg, 90);
    assert_non_null(c);
    const render_camera_t *cam = sim_camera_model(c);
    v3_t cam_pos = cam->world_from_camera.t;
    assert_true(fabs(cam_pos.x - (0.761 - 0.251)) < 1e-9);
    assert_true(fabs(cam_pos.y - 0.211) < 1e-9);
    assert_true(fabs(cam_pos.z - 0.75) < 1e-9);
    /* Right base is rotated 180 deg about z and the camera 180 deg about x in it:
     * camera x = world -x... compute by hand: R = Rz(pi) Rx(pi) = diag(-1, 1, -1). */
    v3_t p = v3(0.40, 0.15, 0.0); /* on the table */
    double dxw = p.x - cam_pos.x, dyw = p.y - cam_pos.y;
    double X = -dxw, Y = dyw, Z = cam_pos.z - p.z;
    double u_exp = cfg.camera.fx * X / Z + cfg.camera.cx;
    double v_exp = cfg.camera.fy * Y / Z + cfg.camera.cy;
    double u, v, z;
    assert_int_equal(render_project(cam, p, &u, &v, &z), 1);
    fprintf(stderr, "point (0.40, 0.15, 0) -> pixel (%.2f, %.2f), depth %.4f m\n", u, v, z);
    assert_true(fabs(u - u_exp) < 1e-6 && fabs(v - v_exp) < 1e-6 && fabs(z - Z) < 1e-9);

    /* Render the world with one M12 nut there: the pixel under its top face shows the
     * nut's depth (0.75 - 0.0108 m, in mm), the table around it 750 mm. */
    world_params_t wp;
    world_params_default(&wp);
    world_t *w = world_create(&wp);
    world_object_spec_t s = { WORLD_CLASS_NUT, 12, 0, p.x, p.y, 0.0, 0 };
    world_add_object(w, &s);
    world_settle(w, 0.2);
    assert_int_equal(sim_camera_render(c, w), 0);
    world_object_t o;
    world_object(w, 0, &o);
    /* A point on the nut's top face, between the hole and the flats. */
    v3_t top = v3(p.x + 0.0075, p.y, o.height);
    assert_int_equal(render_project(cam, top, &u, &v, &z), 1);
    const uint16_t *d = sim_camera_depth(c);
    int iu = (int)floor(u), iv = (int)floor(v);
    uint16_t dn = d[iv * cam->width + iu];
    fprintf(stderr, "nut top at pixel (%d, %d): depth %u mm, expected %.1f mm\n", iu, iv, dn, z * 1000);
    assert_true(fabs(dn - z * 1000) <= 1.0);
    /* 4 cm away: bare table at 750 mm. */
    assert_int_equal(render_project(cam, v3(p.x + 0.04, p.y, 0), &u, &v, &z), 1);
    dn = d[(int)floor(v) * cam->width + (int)floor(u)];
    assert_true(abs((int)dn - 750) <= 1);
    world_destroy(w);
    sim_camera_destroy(c);
}

static void test_encodings(void **state)
{
    (void)state;
    sim_camera_t *c = sim_camera_create(&cfg, 85);
    world_params_t wp;
    world_params_default(&wp);
    world_t *w = world_create(&wp);
    scenario_t sc;
    scenario_region_t r;
    scenario_region_default(&r);
    assert_int_equal(scenario_random(7, 10, &r, &sc), 0);
    scenario_apply(&sc, w);
    world_settle(w, 0.2);
    assert_int_equal(sim_camera_render(c, w), 0);
    duet_image_t img;
    assert_int_equal(sim_camera_encode(c, 123, 4, &img), 0);
    assert_int_equal(img.width, 640);
    assert_int_equal(img.color_encoding, DUET_IMAGE_T_COLOR_JPEG);
    assert_int_equal(img.depth_encoding, DUET_IMAGE_T_DEPTH_Z16_PNG);
    int total = duet_image_t_encoded_size(&img);
    fprintf(stderr, "frame: jpeg %d B, png %d B, message %d B\n", img.color_size, img.depth_size, total);
    /* 30 Hz with default buffers: keep a frame well under the 212992-byte default
     * rmem (platform-notes.md): a few UDP fragments. */
    assert_true(total < 150000);
    static uint16_t dd[640 * 480];
    static uint8_t rgb[640 * 480 * 3];
    assert_int_equal(codec_png16_decode(img.depth, (size_t)img.depth_size, 640, 480, dd), 0);
    assert_memory_equal(dd, sim_camera_depth(c), sizeof dd);
    assert_int_equal(codec_jpeg_decode(img.color, (size_t)img.color_size, 640, 480, rgb), 0);
    double se = 0;
    const uint8_t *ref = sim_camera_rgb(c);
    for (int i = 0; i < 640 * 480 * 3; i++)
        se += (double)(rgb[i] - ref[i]) * (rgb[i] - ref[i]);
    double psnr = 10 * log10(255.0 * 255.0 / (se / (640 * 480 * 3) + 1e-12));
    fprintf(stderr, "jpeg PSNR %.1f dB\n", psnr);
    assert_true(psnr > 30);
    /* Corrupt input is refused, not crashed on. */
    assert_int_equal(codec_png16_decode(img.depth, 20, 640, 480, dd), -1);
    assert_int_equal(codec_jpeg_decode(img.color, 10, 640, 480, rgb), -1);
    world_destroy(w);
    sim_camera_destroy(c);
}

/* Runs a seeded scenario with both arms moving for 3 s; returns a digest of the
 * final state (object poses and joints). */
static void run_seeded_with(uint64_t seed, double out[WORLD_MAX_OBJECTS * 3 + 12], int interleave);

static void run_seeded(uint64_t seed, double out[WORLD_MAX_OBJECTS * 3 + 12])
{
    run_seeded_with(seed, out, 0);
}

/* interleave: a second, different world steps between this world's steps (as when
 * a benchmark runs two planners in lockstep). */
static void run_seeded_with(uint64_t seed, double out[WORLD_MAX_OBJECTS * 3 + 12], int interleave)
{
    scenario_t sc;
    scenario_region_t r;
    scenario_region_default(&r);
    assert_int_equal(scenario_random(seed, 12, &r, &sc), 0);
    simloop_t s;
    char err[256];
    assert_int_equal(simloop_init(&s, &cfg, &sc, 0, err, sizeof err), 0);
    arm_fw_twist(&s.fw[0], v3(0.06, 0.08, -0.05), v3(0, 0, 0.2));
    arm_fw_twist(&s.fw[1], v3(0.05, -0.06, -0.06), v3(0, 0, -0.2));
    arm_fw_gripper(&s.fw[1], 1.0, 1.0);
    simloop_t other;
    scenario_t sc2;
    if (interleave) {
        assert_int_equal(scenario_random(seed + 1, 8, &r, &sc2), 0);
        assert_int_equal(simloop_init(&other, &cfg, &sc2, 0, err, sizeof err), 0);
        arm_fw_twist(&other.fw[0], v3(0.05, 0.05, -0.05), v3(0, 0, 0));
    }
    for (int i = 0; i < 3000; i++) {
        simloop_step(&s);
        if (interleave)
            simloop_step(&other);
    }
    if (interleave)
        simloop_free(&other);
    memset(out, 0, sizeof(double) * (WORLD_MAX_OBJECTS * 3 + 12));
    for (int i = 0; i < world_object_count(s.world); i++) {
        world_object_t o;
        world_object(s.world, i, &o);
        out[3 * i] = o.pose.t.x;
        out[3 * i + 1] = o.pose.t.y;
        out[3 * i + 2] = o.pose.t.z;
    }
    for (int a = 0; a < 2; a++)
        world_joint_state(s.world, a, out + WORLD_MAX_OBJECTS * 3 + 6 * a, NULL);
    simloop_free(&s);
}

static void test_determinism(void **state)
{
    (void)state;
    scenario_t a, b, c;
    scenario_region_t r;
    scenario_region_default(&r);
    assert_int_equal(scenario_random(42, 16, &r, &a), 0);
    assert_int_equal(scenario_random(42, 16, &r, &b), 0);
    assert_int_equal(scenario_random(43, 16, &r, &c), 0);
    assert_memory_equal(&a, &b, sizeof a);
    assert_true(memcmp(a.obj, c.obj, sizeof a.obj) != 0);
    /* Conflict pairs: at least one nut-bolt pair in the middle within 2 cm of touching. */
    int close_pairs = 0;
    for (int i = 0; i < a.n; i++)
        for (int j = i + 1; j < a.n; j++) {
            double d = hypot(a.obj[i].x - a.obj[j].x, a.obj[i].y - a.obj[j].y) - scenario_footprint(&a.obj[i]) -
                       scenario_footprint(&a.obj[j]);
            int mid = a.obj[i].x >= r.mid_xmin && a.obj[i].x <= r.mid_xmax;
            if (d < 0.02 && mid && a.obj[i].cls != a.obj[j].cls)
                close_pairs++;
            assert_true(d > 0); /* never overlapping */
        }
    /* Every part within reach of the arm its class goes to. */
    for (int i = 0; i < a.n; i++) {
        double bx = a.obj[i].cls == WORLD_CLASS_NUT ? r.nut_base_x : r.bolt_base_x;
        assert_true(hypot(a.obj[i].x - bx, a.obj[i].y) <= r.reach);
    }
    assert_true(close_pairs >= 1);
    static double d1[WORLD_MAX_OBJECTS * 3 + 12], d2[WORLD_MAX_OBJECTS * 3 + 12];
    run_seeded(5, d1);
    run_seeded(5, d2);
    assert_memory_equal(d1, d2, sizeof d1);
    run_seeded_with(5, d2, 1);
    assert_memory_equal(d1, d2, sizeof d1);
}

static void test_scenario_files(void **state)
{
    (void)state;
    const char *files[] = { "config/scenarios/mixed6.conf", "config/scenarios/conflict2.conf",
                            "config/scenarios/single_nut.conf" };
    for (size_t i = 0; i < sizeof files / sizeof files[0]; i++) {
        scenario_t s;
        char err[256];
        assert_int_equal(scenario_load(files[i], &s, err, sizeof err), 0);
        assert_true(s.n > 0);
    }
    /* Bad files are rejected with the line. */
    FILE *f = fopen("build/test_sim_bad_scenario.cfg", "w");
    assert_non_null(f);
    fprintf(f, "objects = (\n { class = \"nut\"; size = 7; pose = [0.3, 0.1, 0]; }\n);\n");
    fclose(f);
    scenario_t s;
    char err[256];
    assert_int_equal(scenario_load("build/test_sim_bad_scenario.cfg", &s, err, sizeof err), -1);
    assert_non_null(strstr(err, ":2:"));
    remove("build/test_sim_bad_scenario.cfg");
}

static void test_jpeg_keeps_small_colours(void **state)
{
    (void)state;
    /* A 3x3 px spot of colour on grey, placed across 2x2 chroma cells: with 4:4:4 its
     * colour stays on it (measured red-green 144 of 170; 4:2:0 kept 36, and with it an
     * 8-pixel nut's colour bled into the table and the detector missed small nuts);
     * two pixels away only the 8x8 DCT's ringing remains (39). */
    enum { N = 32 };
    static uint8_t img[N * N * 3], back[N * N * 3];
    memset(img, 128, sizeof img);
    for (int j = 15; j < 18; j++)
        for (int i = 15; i < 18; i++) {
            uint8_t *p = img + 3 * (j * N + i);
            p[0] = 230; p[1] = 60; p[2] = 40;
        }
    uint8_t *buf = NULL;
    size_t cap = 0, len = 0;
    assert_int_equal(codec_jpeg_encode(img, N, N, 90, &buf, &cap, &len), 0);
    assert_int_equal(codec_jpeg_decode(buf, len, N, N, back), 0);
    free(buf);
    int worst_in = 255, worst_out = 0;
    for (int j = 13; j < 20; j++)
        for (int i = 13; i < 20; i++) {
            const uint8_t *p = back + 3 * (j * N + i);
            int redness = (int)p[0] - (int)p[1];
            if (j >= 15 && j < 18 && i >= 15 && i < 18)
                worst_in = redness < worst_in ? redness : worst_in;
            else if (j < 14 || j > 18 || i < 14 || i > 18)
                worst_out = abs(redness) > worst_out ? abs(redness) : worst_out;
        }
    print_message("spot red-green: at least %d on it, at most %d two pixels away\n", worst_in, worst_out);
    assert_true(worst_in >= 120);
    assert_true(worst_out <= 50);
}

#define TESTS(X)                     \
    X(test_projection)               \
    X(test_encodings)                \
    X(test_jpeg_keeps_small_colours) \
    X(test_determinism)              \
    X(test_scenario_files)
DUET_TEST_MAIN_FIXTURES(TESTS, setup, NULL, NULL, NULL)
