/* render and dataset: projection and depth of known points, occlusion, clipping, bad
 * input, nut/bolt helpers, labels of a rendered scene, determinism, frame time; the
 * D415 depth error model against its formula; realistic scenes; washers, shadows. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "common/config.h"
#include "render/dataset.h"
#include "render/render.h"
#include "harness/test_main.h"

#define W 640
#define H 480

typedef struct {
    uint8_t rgb[W * H * 3];
    uint16_t depth[W * H], id[W * H], id2[W * H];
    float zbuf[W * H];
} bufs_t;

static bufs_t *B;

/* A camera 0.75 m above the world origin looking straight down, D415 intrinsics. */
static render_camera_t down_camera(void)
{
    render_camera_t c;
    memset(&c, 0, sizeof c);
    c.width = W;
    c.height = H;
    c.fx = c.fy = 602.063;
    c.cx = 317.316;
    c.cy = 243.314;
    c.depth_scale = 0.001;
    c.z_near = 0.05;
    c.z_far = 5.0;
    c.world_from_camera = tf_make(m3_rotx(M3D_PI), v3(0, 0, 0.75));
    return c;
}

static render_prim_t box_at(v3_t c, double sx, double sy, double sz, int id)
{
    render_prim_t p;
    memset(&p, 0, sizeof p);
    p.kind = RENDER_BOX;
    p.world_from_obj = tf_make(m3_identity(), c);
    p.dim[0] = sx; p.dim[1] = sy; p.dim[2] = sz;
    p.rgb[0] = 200; p.rgb[1] = 150; p.rgb[2] = 100;
    p.id = id;
    return p;
}

static void test_projection_and_depth(void **state)
{
    (void)state;
    render_camera_t cam = down_camera();
    render_light_t L = render_light_default();
    /* Table top at z = 0 (box centred at -0.02, 0.04 thick). */
    render_prim_t p[2];
    p[0] = box_at(v3(0, 0, -0.02), 2, 2, 0.04, 1);
    /* A 2 cm cube whose top is at z = 0.03. */
    p[1] = box_at(v3(0.1, -0.05, 0.02), 0.02, 0.02, 0.02, 2);
    assert_int_equal(render_frame(&cam, &L, p, 2, B->rgb, B->depth, B->id, B->zbuf), 2);
    /* The principal point looks at the table: depth 750 mm. */
    int u0 = (int)cam.cx, v0 = (int)cam.cy;
    assert_int_equal(B->depth[v0 * W + u0], 750);
    assert_int_equal(B->id[v0 * W + u0], 1);
    /* The cube's top centre lands where render_project says, 720 mm deep. */
    double u, v, z;
    assert_true(render_project(&cam, v3(0.1, -0.05, 0.03), &u, &v, &z));
    assert_true(fabs(z - 0.72) < 1e-12);
    /* Camera x = world x, camera y = -world y (rotated 180 deg about x). */
    assert_true(fabs(u - (cam.cx + cam.fx * 0.1 / 0.72)) < 1e-9);
    assert_true(fabs(v - (cam.cy + cam.fy * 0.05 / 0.72)) < 1e-9);
    int iu = (int)floor(u), iv = (int)floor(v);
    assert_int_equal(B->depth[iv * W + iu], 720);
    assert_int_equal(B->id[iv * W + iu], 2);
    /* Its projected width: 0.02 m at 0.72 m = 16.7 px; count id pixels on the row. */
    int cnt = 0;
    for (int i = 0; i < W; i++)
        cnt += B->id[iv * W + i] == 2;
    assert_true(abs(cnt - (int)lround(0.02 * cam.fx / 0.72)) <= 1);
}

static void test_occlusion_and_background(void **state)
{
    (void)state;
    render_camera_t cam = down_camera();
    render_light_t L = render_light_default();
    render_prim_t p[2];
    p[0] = box_at(v3(0, 0, 0.0), 0.05, 0.05, 0.02, 1);     /* lower */
    p[1] = box_at(v3(0, 0, 0.2), 0.03, 0.03, 0.02, 2);     /* higher, in front */
    /* Drawn in both orders, the nearer box wins at the centre. */
    for (int order = 0; order < 2; order++) {
        render_prim_t q[2] = {p[order], p[1 - order]};
        assert_int_equal(render_frame(&cam, &L, q, 2, B->rgb, B->depth, B->id, B->zbuf), 2);
        int k = (int)cam.cy * W + (int)cam.cx;
        assert_int_equal(B->id[k], 2);
        assert_int_equal(B->depth[k], 540);
        /* Far from both: background, no depth, id 0, background colour. */
        assert_int_equal(B->id[5 * W + 5], 0);
        assert_int_equal(B->depth[5 * W + 5], 0);
        assert_int_equal(B->rgb[(5 * W + 5) * 3], L.background_rgb[0]);
    }
}

static void test_near_clipping_and_behind(void **state)
{
    (void)state;
    render_camera_t cam = down_camera();
    render_light_t L = render_light_default();
    /* A long capsule from below the camera through its centre of projection and
     * behind it: drawn without crash, depth never below z_near. */
    render_prim_t p;
    memset(&p, 0, sizeof p);
    p.kind = RENDER_CAPSULE;
    p.world_from_obj = tf_make(m3_roty(0.3), v3(0, 0, 0.7));
    p.dim[0] = 0.03;
    p.dim[1] = 0.5;
    p.id = 3;
    assert_true(render_frame(&cam, &L, &p, 1, B->rgb, B->depth, B->id, B->zbuf) >= 0);
    for (int k = 0; k < W * H; k++)
        assert_true(B->depth[k] == 0 || B->depth[k] >= 50);
    /* Entirely behind the camera: nothing drawn. */
    p.world_from_obj = tf_make(m3_identity(), v3(0, 0, 2.0));
    assert_int_equal(render_frame(&cam, &L, &p, 1, B->rgb, B->depth, B->id, B->zbuf), 0);
}

static void test_bad_input(void **state)
{
    (void)state;
    render_camera_t cam = down_camera();
    render_light_t L = render_light_default();
    render_prim_t p = box_at(v3(0, 0, 0), 0.1, 0.1, 0.1, 1);
    assert_int_equal(render_frame(NULL, &L, &p, 1, B->rgb, B->depth, B->id, B->zbuf), -1);
    assert_int_equal(render_frame(&cam, &L, &p, 1, NULL, B->depth, B->id, B->zbuf), -1);
    assert_int_equal(render_frame(&cam, &L, &p, 1, B->rgb, B->depth, B->id, NULL), -1);
    assert_int_equal(render_frame(&cam, &L, &p, -1, B->rgb, B->depth, B->id, B->zbuf), -1);
    assert_int_equal(render_frame(&cam, &L, &p, RENDER_MAX_PRIMS + 1, B->rgb, B->depth, B->id, B->zbuf), -1);
    render_camera_t bad = cam;
    bad.fx = 0;
    assert_int_equal(render_frame(&bad, &L, &p, 1, B->rgb, B->depth, B->id, B->zbuf), -1);
    /* Non-finite pose, negative size, unknown kind, hole wider than the hexagon:
     * skipped, not drawn. */
    render_prim_t q[4] = {p, p, p, p};
    q[0].world_from_obj.t.x = NAN;
    q[1].dim[0] = -1;
    q[2].kind = 99;
    q[3].kind = RENDER_HEX;
    q[3].dim[0] = 0.01; q[3].dim[1] = 0.005; q[3].dim[2] = 0.02;
    assert_int_equal(render_frame(&cam, &L, q, 4, B->rgb, B->depth, B->id, B->zbuf), 0);
    /* render_frame_over needs its base layer. */
    assert_int_equal(render_frame_over(&cam, &L, &p, 1, NULL, B->zbuf, NULL, B->rgb, B->depth, B->id, B->zbuf), -1);
}

static void test_nut_hole_and_bolt(void **state)
{
    (void)state;
    render_camera_t cam = down_camera();
    render_light_t L = render_light_default();
    render_prim_t p[4];
    int n = 0;
    p[n++] = box_at(v3(0, 0, -0.02), 2, 2, 0.04, 1);
    render_fastener_t f;
    assert_int_equal(render_fastener_iso(12, &f), 0);
    assert_int_equal(render_fastener_iso(7, &f), -1);
    render_fastener_iso(12, &f);
    uint8_t steel[3] = {180, 180, 185};
    assert_int_equal(render_add_nut(p, &n, 4, tf_make(m3_identity(), v3(0, 0, f.height / 2)), &f, steel, 5), 0);
    assert_int_equal(render_add_bolt(p, &n, 4, tf_make(m3_identity(), v3(0.1, 0.1, f.across_flats / 2)), &f, steel, 6), 0);
    assert_int_equal(render_add_nut(p, &n, 4, tf_identity(), &f, steel, 7), -1);  /* full */
    assert_int_equal(n, 4);
    assert_int_equal(render_frame(&cam, &L, p, n, B->rgb, B->depth, B->id, B->zbuf), 4);
    /* Through the hole at the centre the table is seen; on the face, the nut top. */
    int kc = (int)cam.cy * W + (int)cam.cx;
    assert_int_equal(B->id[kc], 1);
    assert_int_equal(B->depth[kc], 750);
    double u, v;
    render_project(&cam, v3(0.0075, 0, f.height), &u, &v, NULL);
    int kf = (int)v * W + (int)u;
    assert_int_equal(B->id[kf], 5);
    assert_int_equal(B->depth[kf], (int)lround((0.75 - f.height) * 1000));
    /* The bolt's top is its head corner / shank: nearer than the table. */
    render_project(&cam, v3(0.1, 0.1, f.across_flats), &u, &v, NULL);
    assert_int_equal(B->id[(int)v * W + (int)u], 6);
}

static void test_frame_over_matches_full(void **state)
{
    (void)state;
    render_camera_t cam = down_camera();
    render_light_t L = render_light_default();
    render_prim_t table = box_at(v3(0, 0, -0.02), 2, 2, 0.04, 1);
    table.texture = RENDER_TEX_WOOD;
    table.rgb2[0] = 120; table.rgb2[1] = 80; table.rgb2[2] = 40;
    render_prim_t part = box_at(v3(0.05, 0.05, 0.01), 0.02, 0.03, 0.02, 2);
    render_prim_t all[2] = {table, part};
    static uint8_t rgb_full[W * H * 3], base_rgb[W * H * 3];
    static uint16_t depth_full[W * H];
    static float base_z[W * H];
    render_frame(&cam, &L, all, 2, rgb_full, depth_full, NULL, B->zbuf);
    render_frame(&cam, &L, &table, 1, base_rgb, NULL, NULL, base_z);
    assert_int_equal(render_frame_over(&cam, &L, &part, 1, base_rgb, base_z, NULL, B->rgb, B->depth, NULL, B->zbuf), 1);
    assert_memory_equal(rgb_full, B->rgb, sizeof rgb_full);
    assert_memory_equal(depth_full, B->depth, sizeof depth_full);
}

static double now_s(void)
{
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return t.tv_sec + t.tv_nsec * 1e-9;
}

static void test_dataset_scene_labels(void **state)
{
    (void)state;
    duet_config_t cfg;
    char err[256];
    assert_int_equal(config_load("config/sim.conf", &cfg, err, sizeof err), 0);
    static dataset_scene_t s, s2;
    assert_int_equal(dataset_scene_random(&cfg, 42, &s), 0);
    assert_int_equal(dataset_scene_random(&cfg, 42, &s2), 0);
    assert_memory_equal(&s, &s2, sizeof s);  /* deterministic */
    assert_true(s.nobj >= 3);
    double t0 = now_s();
    assert_int_equal(dataset_render(&s, B->rgb, B->depth, B->id, B->id2, B->zbuf), 0);
    double dt = now_s() - t0;
    dataset_label_t lab[DATASET_MAX_OBJECTS];
    int nl = dataset_labels(&s, B->id, B->id2, lab, DATASET_MAX_OBJECTS);
    assert_true(nl >= 1);
    for (int k = 0; k < nl; k++) {
        const dataset_object_t *o = &s.obj[lab[k].obj];
        /* The label's centre is the projected 3-D centre, inside the image, and the
         * quadrilateral's centroid coincides with it. */
        double u, v;
        assert_true(render_project(&s.cam, o->center, &u, &v, NULL));
        assert_true(fabs(u - lab[k].u) < 1e-9 && fabs(v - lab[k].v) < 1e-9);
        double mu = 0, mv = 0;
        for (int c = 0; c < 4; c++) {
            mu += lab[k].corners[c][0] / 4;
            mv += lab[k].corners[c][1] / 4;
        }
        assert_true(fabs(mu - u) < 1e-6 && fabs(mv - v) < 1e-6);
        assert_true(lab[k].visible >= 0.45);
        /* The object's own pixels are around the centre. */
        int iu = (int)u, iv = (int)v, seen = 0;
        for (int dj = -8; dj <= 8; dj++)
            for (int di = -8; di <= 8; di++) {
                int x = iu + di, y = iv + dj;
                if (x >= 0 && y >= 0 && x < W && y < H && B->id[y * W + x] == o->id)
                    seen++;
            }
        assert_true(seen > 0);
        if (o->cls == DATASET_NUT)
            assert_true(o->yaw > -M3D_PI / 6 - 1e-12 && o->yaw <= M3D_PI / 6 + 1e-12);
    }
    /* A full scene with two renders (with and without occluders) in well under a
     * frame period of a 10x real-time sim on this machine; the bound is loose. */
    print_message("dataset scene: %d objects, %d labels, render %.1f ms\n", s.nobj, nl, dt * 1e3);
    assert_true(dt < 0.5);
}

/* The D415 model's noise on a flat plane: RMS against z^2 s / (f B) (Intel's white
 * papers, render.h) with 1 mm rounding (+1/12 mm^2), no bias, and quadratic growth. */
static double plane_rms(double z_m, double *mean_err)
{
    render_camera_t cam = down_camera();
    render_depth_model_t m = { 0.055, 1005.0, 0.08, 0.0, 0.0, 7 };
    for (int k = 0; k < W * H; k++)
        B->depth[k] = (uint16_t)lround(z_m * 1000.0);
    assert_int_equal(render_depth_d415(&cam, &m, NULL, B->depth), 0);
    double s = 0, s2 = 0;
    for (int k = 0; k < W * H; k++) {
        assert_true(B->depth[k] > 0);
        double e = B->depth[k] - z_m * 1000.0;
        s += e;
        s2 += e * e;
    }
    *mean_err = s / (W * H);
    return sqrt(s2 / (W * H));
}

static void test_depth_d415_noise(void **state)
{
    (void)state;
    double bias, expect[2], z[2] = { 0.75, 1.5 };
    for (int i = 0; i < 2; i++) {
        double sig = z[i] * z[i] * 1e3 * 0.08 / (1005.0 * 0.055);   /* mm: 0.81 at 0.75 m */
        expect[i] = sqrt(sig * sig + 1.0 / 12.0);
        double rms = plane_rms(z[i], &bias);
        print_message("D415 model at %.2f m: RMS %.3f mm (formula %.3f, +rounding %.3f), mean %+.3f mm\n", z[i],
                      rms, sig, expect[i], bias);
        assert_true(fabs(rms - expect[i]) < 0.06 * expect[i]);
        assert_true(fabs(bias) < 0.05);
    }
    /* Off (subpixel 0, no holes): the depth is untouched. */
    render_camera_t cam = down_camera();
    render_depth_model_t off = { 0.055, 1005.0, 0.0, 0.0, 0.0, 1 };
    for (int k = 0; k < W * H; k++)
        B->depth[k] = (uint16_t)(700 + k % 97);
    assert_int_equal(render_depth_d415(&cam, &off, NULL, B->depth), 0);
    for (int k = 0; k < W * H; k++)
        assert_int_equal(B->depth[k], 700 + k % 97);
    off.focal_px = 0;
    assert_int_equal(render_depth_d415(&cam, &off, NULL, B->depth), -1);
}

/* Occlusion holes: a near surface (0.70 m) right of u = 320 over a far one (0.75 m):
 * the far pixels within fx B (1/0.70 - 1/0.75) = 3.15 px left of the edge are not
 * seen by the right imager; highlights (255) are holes; nothing else is. */
static void test_depth_d415_holes(void **state)
{
    (void)state;
    render_camera_t cam = down_camera();
    render_depth_model_t m = { 0.055, 1005.0, 0.0, 1.0, 1.0, 3 };
    memset(B->rgb, 100, sizeof B->rgb);
    for (int y = 0; y < H; y++)
        for (int u = 0; u < W; u++)
            B->depth[y * W + u] = u >= 320 ? 700 : 750;
    for (int u = 100; u < 110; u++)
        B->rgb[3 * (200 * W + u) + 1] = 255;
    assert_int_equal(render_depth_d415(&cam, &m, B->rgb, B->depth), 0);
    for (int y = 0; y < H; y++)
        for (int u = 0; u < W; u++) {
            int hole = (u >= 317 && u < 320) || (y == 200 && u >= 100 && u < 110);
            if ((B->depth[y * W + u] == 0) != hole)
                fail_msg("pixel (%d, %d): depth %d, expected %s", u, y, B->depth[y * W + u], hole ? "a hole" : "kept");
        }
}

/* Realistic scenes: deterministic, a camera between 0.4 and 1.2 m, parts labelled,
 * and the default scene of the same seed unchanged by their existence. */
static void test_dataset_realistic(void **state)
{
    (void)state;
    duet_config_t cfg;
    config_load_or_exit("config/sim.conf", &cfg);
    static dataset_scene_t a, b;
    int labelled = 0;
    for (uint64_t seed = 1; seed <= 6; seed++) {
        assert_int_equal(dataset_scene_realistic(&cfg, seed, &a), 0);
        assert_int_equal(dataset_scene_realistic(&cfg, seed, &b), 0);
        assert_memory_equal(&a, &b, sizeof a);
        double h = a.cam.world_from_camera.t.z - cfg.cell.table_z;
        assert_true(h >= 0.4 && h <= 1.2);
        assert_true(a.look.on && a.look.exposure >= 0.6 && a.look.exposure <= 1.5);
        assert_int_equal(dataset_render(&a, B->rgb, B->depth, B->id, B->id2, B->zbuf), 0);
        dataset_label_t lab[DATASET_MAX_OBJECTS];
        labelled += dataset_labels(&a, B->id, B->id2, lab, DATASET_MAX_OBJECTS);
    }
    assert_true(labelled > 12);
    assert_int_equal(dataset_scene_random(&cfg, 3, &a), 0);
    assert_false(a.look.on);
    assert_true(fabs(a.cam.fx - cfg.camera.fx) < 1e-12);
}

/* The realistic scenes' nuts on their sides (labelled as an oblong across the nut's
 * axis) and bolts standing on their heads (a square), which the scenes must contain,
 * against their masks rendered alone (the oracle): every pixel of one lies
 * inside its label's rectangle (within 1.5 px), and the mask spans at least 70 % of the
 * rectangle along each of its sides. */
static void test_dataset_realistic_label_masks(void **state)
{
    (void)state;
    duet_config_t cfg;
    config_load_or_exit("config/sim.conf", &cfg);
    static dataset_scene_t s, alone;
    int side_nuts = 0, standing_bolts = 0, checked = 0;
    for (uint64_t seed = 1; seed <= 40; seed++) {
        assert_int_equal(dataset_scene_realistic(&cfg, seed, &s), 0);
        assert_int_equal(dataset_render(&s, B->rgb, B->depth, B->id, B->id2, B->zbuf), 0);
        dataset_label_t lab[DATASET_MAX_OBJECTS];
        int nl = dataset_labels(&s, B->id, B->id2, lab, DATASET_MAX_OBJECTS);
        for (int k = 0; k < nl; k++) {
            const dataset_object_t *o = &s.obj[lab[k].obj];
            int side_nut = o->cls == DATASET_NUT && m3_col(o->world_from_obj.R, 2).z < 0.5;
            int standing_bolt = o->cls == DATASET_BOLT && m3_col(o->world_from_obj.R, 0).z > 0.5;
            if (!(side_nut || standing_bolt))
                continue;
            /* The oracle's mask: the part rendered alone. */
            alone = s;
            memmove(alone.prims, &s.prims[o->prim_first], (size_t)o->prim_count * sizeof s.prims[0]);
            alone.nprims = alone.first_occluder = o->prim_count;
            assert_int_equal(dataset_render(&alone, B->rgb, B->depth, B->id, B->id2, B->zbuf), 0);
            double (*c)[2] = lab[k].corners;
            double ax[2] = {c[1][0] - c[0][0], c[1][1] - c[0][1]};
            double ay[2] = {c[3][0] - c[0][0], c[3][1] - c[0][1]};
            double lx = hypot(ax[0], ax[1]), ly = hypot(ay[0], ay[1]);
            double lo[2] = {1e9, 1e9}, hi[2] = {-1e9, -1e9};
            int n = 0, outside = 0;
            for (int y = 0; y < H; y++)
                for (int x = 0; x < W; x++) {
                    if (B->id2[y * W + x] != o->id)
                        continue;
                    double du = x + 0.5 - c[0][0], dv = y + 0.5 - c[0][1];
                    double e[2] = {(du * ax[0] + dv * ax[1]) / lx, (du * ay[0] + dv * ay[1]) / ly};
                    for (int a = 0; a < 2; a++) {
                        lo[a] = fmin(lo[a], e[a]);
                        hi[a] = fmax(hi[a], e[a]);
                    }
                    outside += e[0] < -1.5 || e[0] > lx + 1.5 || e[1] < -1.5 || e[1] > ly + 1.5;
                    n++;
                }
            if (n < 30)
                continue;
            if (outside || hi[0] - lo[0] < 0.7 * lx - 1 || hi[1] - lo[1] < 0.7 * ly - 1)
                fail_msg("seed %d object %d (cls %d): %d of %d pixels outside its %.1f x %.1f px label, "
                         "mask %.1f x %.1f px", (int)seed, lab[k].obj, o->cls, outside, n, lx, ly,
                         hi[0] - lo[0], hi[1] - lo[1]);
            checked++;
            side_nuts += side_nut;
            standing_bolts += standing_bolt;
        }
    }
    print_message("realistic labels: %d parts checked, %d nuts on their sides, %d bolts standing\n",
                  checked, side_nuts, standing_bolts);
    assert_true(side_nuts >= 5 && standing_bolts >= 2);
}

/* A washer (a cylinder with a hole) shows the table through its hole; a shadow falls
 * on the table beside a box lit from the side, and only with light.shadow set. */
static void test_washer_and_shadow(void **state)
{
    (void)state;
    render_camera_t cam = down_camera();
    render_light_t L = render_light_default();
    render_prim_t p[2];
    p[0] = box_at(v3(0, 0, -0.01), 1.0, 1.0, 0.02, 1);
    memset(&p[1], 0, sizeof p[1]);
    p[1].kind = RENDER_CYLINDER;
    p[1].world_from_obj = tf_make(m3_identity(), v3(0.05, 0, 0.001));
    p[1].dim[0] = 0.012; p[1].dim[1] = 0.002; p[1].dim[2] = 0.0065;
    p[1].id = 2;
    assert_int_equal(render_frame(&cam, &L, p, 2, B->rgb, B->depth, B->id, B->zbuf), 2);
    double u, v;
    assert_true(render_project(&cam, v3(0.05, 0, 0), &u, &v, NULL));
    assert_int_equal(B->id[(int)v * W + (int)u], 1);              /* the hole: table */
    assert_true(render_project(&cam, v3(0.05 + 0.009, 0, 0), &u, &v, NULL));
    assert_int_equal(B->id[(int)v * W + (int)u], 2);              /* the ring */
    /* Shadow: a 4 cm box lit from +x at 45 deg darkens the table at -x of it. */
    p[1] = box_at(v3(0, 0, 0.02), 0.04, 0.04, 0.04, 3);
    L.to_light_world = v3(1, 0, 1);
    assert_true(render_project(&cam, v3(-0.03, 0, 0), &u, &v, NULL));
    int k = (int)v * W + (int)u;
    assert_true(render_project(&cam, v3(0.0, 0.1, 0), &u, &v, NULL));
    int lit = (int)v * W + (int)u;
    render_frame(&cam, &L, p, 2, B->rgb, B->depth, B->id, B->zbuf);
    int plain = B->rgb[3 * k], plain_lit = B->rgb[3 * lit];
    L.shadow = 0.5;
    render_frame(&cam, &L, p, 2, B->rgb, B->depth, B->id, B->zbuf);
    assert_int_equal(plain, plain_lit);
    assert_true(abs(B->rgb[3 * k] - (int)lround(plain * 0.5)) <= 1);
    assert_int_equal(B->rgb[3 * lit], plain_lit);
}

static int alloc_bufs(void **state)
{
    (void)state;
    B = malloc(sizeof *B);
    return B ? 0 : -1;
}

static int free_bufs(void **state)
{
    (void)state;
    free(B);
    return 0;
}

#define TESTS(X)                     \
    X(test_projection_and_depth)     \
    X(test_occlusion_and_background) \
    X(test_near_clipping_and_behind) \
    X(test_bad_input)                \
    X(test_nut_hole_and_bolt)        \
    X(test_frame_over_matches_full)  \
    X(test_dataset_scene_labels)     \
    X(test_depth_d415_noise)         \
    X(test_depth_d415_holes)         \
    X(test_dataset_realistic)        \
    X(test_dataset_realistic_label_masks) \
    X(test_washer_and_shadow)
DUET_TEST_MAIN_FIXTURES(TESTS, alloc_bufs, free_bufs, NULL, NULL)
