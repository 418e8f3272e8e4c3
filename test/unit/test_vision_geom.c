/* vision geometry (vgeom.h, detector_box_to_3d): deprojection Eq. 8 against the
 * renderer's projection, size Eq. 9, yaw Eq. 10 + 19 with the symmetry convention,
 * robust depth (zeros and the table rejected), the image measurements of a nut's
 * hexagon and a bolt's axis on rendered parts, and the full 3-D step on a rendered
 * scene against ground truth. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "common/config.h"
#include "vision/detector.h"
#include "render/render.h"
#include "vision/vgeom.h"
#include "harness/test_main.h"

#define W 640
#define H 480
#define DEG (M3D_PI / 180.0)

static duet_config_t cfg;
static uint8_t rgb[W * H * 3], gray[W * H];
static uint16_t depth[W * H], ids[W * H];
static float zbuf[W * H];

static void test_wrap_and_symmetry(void **state)
{
    (void)state;
    assert_true(fabs(vgeom_symmetry(VGEOM_BOLT) - M3D_PI) < 1e-15);
    assert_true(fabs(vgeom_symmetry(VGEOM_NUT) - M3D_PI / 3) < 1e-15);
    const double p = M3D_PI / 3;
    for (double a = -20; a < 20; a += 0.0137) {
        double r = vgeom_wrap_period(a, p);
        assert_true(r > -p / 2 - 1e-12 && r <= p / 2 + 1e-12);
        double k = (a - r) / p;
        assert_true(fabs(k - round(k)) < 1e-9);
    }
    assert_true(vgeom_wrap_period(NAN, p) == 0.0);
    assert_true(vgeom_wrap_period(1.0, 0.0) == 0.0);
}

static void test_deproject_roundtrip(void **state)
{
    (void)state;
    render_camera_t cam;
    render_camera_from_config(&cfg, &cam);
    tf_t cam_from_world = tf_inverse(cam.world_from_camera);
    for (int k = 0; k < 200; k++) {
        v3_t pw = v3(0.15 + 0.6 * (k % 17) / 17.0, -0.05 + 0.5 * (k % 13) / 13.0, 0.03 * (k % 5) / 5.0);
        double u, v, z;
        assert_true(render_project(&cam, pw, &u, &v, &z));
        double xyz[3];
        vgeom_deproject(u, v, z, cam.fx, cam.fy, cam.cx, cam.cy, xyz);
        v3_t pc = tf_apply(cam_from_world, pw);
        assert_true(fabs(xyz[0] - pc.x) < 1e-9 && fabs(xyz[1] - pc.y) < 1e-9 && fabs(xyz[2] - pc.z) < 1e-12);
    }
    /* Eq. 8 at the principal point, and Eq. 9: 60.2063 px at 1 m is 0.1 m. */
    double xyz[3];
    vgeom_deproject(317.316, 243.314, 0.75, 602.063, 602.063, 317.316, 243.314, xyz);
    assert_true(fabs(xyz[0]) < 1e-12 && fabs(xyz[1]) < 1e-12 && xyz[2] == 0.75);
    assert_true(fabs(vgeom_size(60.2063, 602.063, 1.0) - 0.1) < 1e-12);
    assert_true(vgeom_size(10, 0, 1) == 0.0);
}

static void test_yaw_base_frame(void **state)
{
    (void)state;
    detector_params_t p;
    detector_params_from_config(&cfg, &p);
    /* The camera's axes in the left base (paper section 5): x_cam = -x_left,
     * y_cam = +y_left, so an image direction at angle a has yaw pi - a. */
    for (double a = -M3D_PI / 4; a < 3 * M3D_PI / 4; a += 0.01) {
        double yb = vgeom_yaw_base(a, &p.base_left_from_cam, M3D_PI);
        double expect = vgeom_wrap_period(M3D_PI - a, M3D_PI);
        assert_true(fabs(vgeom_wrap_period(yb - expect, M3D_PI)) < 1e-9);
        assert_true(yb > -M3D_PI / 2 - 1e-12 && yb <= M3D_PI / 2 + 1e-12);
        double yn = vgeom_yaw_base(a, &p.base_left_from_cam, M3D_PI / 3);
        assert_true(fabs(vgeom_wrap_period(yn - expect, M3D_PI / 3)) < 1e-9);
    }
    /* A direction that is world x in the image (u decreasing) is yaw 0. */
    assert_true(fabs(vgeom_yaw_base(M3D_PI, &p.base_left_from_cam, M3D_PI)) < 1e-9);
}

static void test_depth_robust(void **state)
{
    (void)state;
    /* Table at 750, a bolt-like strip at 740, a nut ring at 742 with the table seen
     * through the hole, and invalid zeros sprinkled everywhere. */
    for (int j = 0; j < H; j++)
        for (int i = 0; i < W; i++)
            depth[j * W + i] = ((i * 7 + j * 3) % 5 == 0) ? 0 : 750;
    vgeom_obb_t bolt = {100.5, 100.5, 40, 12, 0.0};
    for (int j = 97; j < 104; j++)
        for (int i = 80; i < 121; i++)
            if (depth[j * W + i])
                depth[j * W + i] = 740;
    double z;
    assert_int_equal(vgeom_depth_robust(depth, W, H, W, &bolt, VGEOM_BOLT, 0.001, &z), 0);
    assert_true(fabs(z - 0.740) < 1e-9);
    vgeom_obb_t nut = {300.5, 200.5, 20, 20, 0.3};
    for (int j = 185; j < 216; j++)
        for (int i = 285; i < 316; i++) {
            double r = hypot(i + 0.5 - 300.5, j + 0.5 - 200.5);
            if (r >= 4.5 && r <= 8.8 && depth[j * W + i])
                depth[j * W + i] = 742;
        }
    assert_int_equal(vgeom_depth_robust(depth, W, H, W, &nut, VGEOM_NUT, 0.001, &z), 0);
    assert_true(fabs(z - 0.742) < 1e-9);
    /* All zeros: rejected. Off the image: rejected. Bad box: rejected. */
    static uint16_t zero[W * H];
    assert_int_equal(vgeom_depth_robust(zero, W, H, W, &nut, VGEOM_NUT, 0.001, &z), -1);
    vgeom_obb_t off = {-100, -100, 10, 10, 0};
    assert_int_equal(vgeom_depth_robust(depth, W, H, W, &off, VGEOM_NUT, 0.001, &z), -1);
    vgeom_obb_t nanb = {NAN, 10, 10, 10, 0};
    assert_int_equal(vgeom_depth_robust(depth, W, H, W, &nanb, VGEOM_NUT, 0.001, &z), -1);
    /* A huge box is subsampled, still the median. */
    vgeom_obb_t big = {320, 240, 600, 400, 0.2};
    assert_int_equal(vgeom_depth_robust(depth, W, H, W, &big, VGEOM_BOLT, 0.001, &z), 0);
    assert_true(fabs(z - 0.750) < 1e-9);
}

/* Renders one part on a wood table at a yaw and returns it in gray/depth. */
/* The table under every test scene: a wooden top at z = 0 (2 m square). */
static void table_prim(render_prim_t *p)
{
    p->kind = RENDER_BOX;
    p->world_from_obj = tf_make(m3_identity(), v3(0.4, 0.2, -0.02));
    p->dim[0] = 2; p->dim[1] = 2; p->dim[2] = 0.04;
    p->rgb[0] = 180; p->rgb[1] = 130; p->rgb[2] = 85;
    p->rgb2[0] = 130; p->rgb2[1] = 90; p->rgb2[2] = 55;
    p->texture = RENDER_TEX_WOOD;
}

static void render_part(int cls, int metric, double yaw, v3_t at, render_camera_t *cam_out, tf_t *pose)
{
    render_camera_t cam;
    render_camera_from_config(&cfg, &cam);
    render_light_t L = render_light_default();
    render_prim_t p[4];
    memset(p, 0, sizeof p);
    int n = 1;
    table_prim(&p[0]);
    render_fastener_t f;
    render_fastener_iso(metric, &f);
    uint8_t steel[3] = {185, 187, 192};
    if (cls == VGEOM_NUT) {
        *pose = tf_make(m3_rotz(yaw), v3(at.x, at.y, f.height / 2));
        render_add_nut(p, &n, 4, *pose, &f, steel, 2);
    } else {
        *pose = tf_make(m3_rotz(yaw), v3(at.x, at.y, f.across_flats / 2));
        render_add_bolt(p, &n, 4, *pose, &f, steel, 2);
    }
    render_frame(&cam, &L, p, n, rgb, depth, ids, zbuf);
    for (int k = 0; k < W * H; k++)
        gray[k] = (uint8_t)((rgb[3 * k] * 77 + rgb[3 * k + 1] * 150 + rgb[3 * k + 2] * 29) >> 8);
    *cam_out = cam;
}

static void test_nut_angle_rendered(void **state)
{
    (void)state;
    detector_params_t dp;
    detector_params_from_config(&cfg, &dp);
    /* Measured: M8..M12 mean 1.18 deg, worst 3.72 deg (1.6 and 5 with a hexagon
     * fitted by search, before the sixth-harmonic estimate); an M6 nut (8 px across) is
     * too small for it (errors up to ~14 deg), so it is left out here. */
    double worst = 0, sum = 0;
    int cnt = 0;
    for (int m = 8; m <= 12; m += 2) {
        for (double yaw = -29 * DEG; yaw < 30 * DEG; yaw += 7.3 * DEG) {
            render_camera_t cam;
            tf_t pose;
            v3_t at = v3(0.25 + 0.02 * m, 0.1 + 0.01 * m, 0);
            render_part(VGEOM_NUT, m, yaw, at, &cam, &pose);
            double u, v;
            render_project(&cam, pose.t, &u, &v, NULL);
            render_fastener_t f;
            render_fastener_iso(m, &f);
            double side = 2 * f.across_flats / sqrt(3.0) * cam.fx / 0.75;
            double a;
            assert_int_equal(vgeom_nut_angle(gray, W, H, W, u, v, side, &a), 0);
            /* Image angle -> left base yaw, against the true yaw modulo 60 deg. */
            double yb = vgeom_yaw_base(a, &dp.base_left_from_cam, M3D_PI / 3);
            double e = fabs(vgeom_wrap_period(yb - yaw, M3D_PI / 3));
            if (e > worst)
                worst = e;
            sum += e;
            cnt++;
        }
    }
    print_message("nut yaw, sixth harmonic (M8..M12): mean %.2f deg, worst %.2f deg\n", sum / cnt / DEG, worst / DEG);
    assert_true(worst < 4.5 * DEG);
    assert_true(sum / cnt < 1.6 * DEG);
}

static void test_bolt_axis_rendered(void **state)
{
    (void)state;
    detector_params_t dp;
    detector_params_from_config(&cfg, &dp);
    double worst = 0;
    for (int m = 6; m <= 12; m += 2) {
        for (double yaw = -M3D_PI; yaw < M3D_PI; yaw += 23.7 * DEG) {
            render_camera_t cam;
            tf_t pose;
            render_part(VGEOM_BOLT, m, yaw, v3(0.45, 0.2, 0), &cam, &pose);
            double u, v, ue, ve;
            render_project(&cam, pose.t, &u, &v, NULL);
            render_project(&cam, tf_apply(pose, v3(0.01, 0, 0)), &ue, &ve, NULL);
            double ang = atan2(ve - v, ue - u);
            render_fastener_t f;
            render_fastener_iso(m, &f);
            double L = (f.height * 0.72 + f.shank_length) * cam.fx / 0.74;
            vgeom_obb_t box = {u, v, L, 2 * f.across_flats / sqrt(3.0) * cam.fx / 0.74, ang};
            double a, coh;
            assert_int_equal(vgeom_axis_angle(gray, W, H, W, &box, &a, &coh), 0);
            double yb = vgeom_yaw_base(a, &dp.base_left_from_cam, M3D_PI);
            double e = fabs(vgeom_wrap_period(yb - yaw, M3D_PI));
            if (e > worst)
                worst = e;
        }
    }
    print_message("bolt axis from the structure tensor: worst %.2f deg\n", worst / DEG);
    assert_true(worst < 4.0 * DEG);
}

static void test_end_step_bolt_vs_pin(void **state)
{
    (void)state;
    /* A bolt's head stands above its shank in depth; a pin of the same length does not. */
    for (int m = 6; m <= 12; m += 2) {
        render_camera_t cam;
        tf_t pose;
        render_part(VGEOM_BOLT, m, 0.7, v3(0.4, 0.2, 0), &cam, &pose);
        render_fastener_t f;
        render_fastener_iso(m, &f);
        double u, v, z, ue, ve;
        render_project(&cam, pose.t, &u, &v, &z);
        render_project(&cam, tf_apply(pose, v3(0.01, 0, 0)), &ue, &ve, NULL);
        double L = (f.height * 0.72 + f.shank_length) * cam.fx / z, Wd = 2 * f.across_flats / sqrt(3.0) * cam.fx / z;
        vgeom_obb_t box = {u, v, L, Wd, atan2(ve - v, ue - u)};
        double step;
        assert_int_equal(vgeom_end_step(depth, W, H, W, &box, 0.001, &step), 0);
        assert_true(step >= 0.0019);   /* level here: (across flats - d) / 2 */
        /* The pin: a cylinder of the shank's size lying on the table. */
        render_prim_t p[2];
        memset(p, 0, sizeof p);
        table_prim(&p[0]);
        p[1].kind = RENDER_CYLINDER;
        p[1].world_from_obj = tf_make(m3_mul(m3_rotz(0.7), m3_roty(M3D_PI / 2)), v3(0.4, 0.2, f.hole_or_shank / 2));
        p[1].dim[0] = f.hole_or_shank / 2;
        p[1].dim[1] = f.height * 0.72 + f.shank_length;
        render_light_t Ld = render_light_default();
        render_frame(&cam, &Ld, p, 2, rgb, depth, ids, zbuf);
        double sp;
        assert_int_equal(vgeom_end_step(depth, W, H, W, &box, 0.001, &sp), 0);
        print_message("M%d: bolt head step %.1f mm, pin %.1f mm\n", m, step * 1e3, sp * 1e3);
        assert_true(sp < 0.0015);  /* 1 mm depth steps; the threshold is 1.5 mm */
    }
}

static void test_end_step_tilted_bolts(void **state)
{
    (void)state;
    /* Bolts as the dataset places them (dataset.c place_part): resting on a head flat
     * and the shank tip, over the table at several places, yaws and shank lengths
     * (16 to 50 mm), each on its ideal box (what the labels say). Every head must stand
     * 1.5 mm above. Against the box's middle alone some did not: on a short or
     * oblique bolt the head reaches into the middle (eval: bolts missed at 0 to -6 mm). */
    render_camera_t cam;
    render_camera_from_config(&cfg, &cam);
    render_light_t Ld = render_light_default();
    int n = 0, low = 0;
    double worst = 1.0;
    for (int m = 6; m <= 12; m += 2)
        for (double shank = 0.016; shank <= 0.0501; shank += 0.0085)
            for (int k = 0; k < 6; k++) {
                double x = 0.15 + 0.14 * k, y = -0.05 + 0.06 * (k % 3), yaw = -2.9 + 1.1 * k + 0.3 * m;
                render_fastener_t f;
                render_fastener_iso(m, &f);
                f.shank_length = shank;
                double hh = f.height * 0.72, L = hh + shank;
                double beta = atan2((f.across_flats - f.hole_or_shank) / 2.0, L - hh);
                m3_t R = m3_mul(m3_rotz(yaw), m3_roty(beta));
                v3_t pivot = m3_apply(R, v3(-L / 2 + hh, 0, -f.across_flats / 2));
                tf_t T = tf_make(R, v3(x, y, -pivot.z));
                render_prim_t p[4];
                memset(p, 0, sizeof p);
                int np = 1;
                table_prim(&p[0]);
                uint8_t steel[3] = {185, 187, 192};
                assert_int_equal(render_add_bolt(p, &np, 4, T, &f, steel, 2), 0);
                render_frame(&cam, &Ld, p, np, rgb, depth, ids, zbuf);
                /* The box: the bolt's extent projected (length along its axis, head
                 * across corners wide), centred on its centre. */
                double u, v, z, ue, ve;
                render_project(&cam, T.t, &u, &v, &z);
                render_project(&cam, tf_apply(T, v3(L / 2, 0, 0)), &ue, &ve, NULL);
                double Lpx = 2 * hypot(ue - u, ve - v), Wd = 2 * f.across_flats / sqrt(3.0) * cam.fx / z;
                vgeom_obb_t box = {u, v, Lpx, Wd, atan2(ve - v, ue - u)};
                double step;
                assert_int_equal(vgeom_end_step(depth, W, H, W, &box, 0.001, &step), 0);
                n++;
                low += step < 0.0015;
                worst = fmin(worst, step);
            }
    print_message("%d tilted bolts: %d with a step below 1.5 mm, lowest %.1f mm\n", n, low, worst * 1e3);
    assert_int_equal(low, 0);
}

/* A scene of the table and one round reference part (kind 0 ball of radius r, 1 disc
 * of radius r) at (x, y); returns its box (the part's width, centred on its top). */
static vgeom_obb_t render_round_ref(int kind, double r, double x, double y, render_camera_t *cam)
{
    render_camera_from_config(&cfg, cam);
    render_light_t L = render_light_default();
    render_prim_t p[2];
    memset(p, 0, sizeof p);
    table_prim(&p[0]);
    double top;
    if (kind == 0) {
        p[1].kind = RENDER_SPHERE;
        p[1].world_from_obj = tf_make(m3_identity(), v3(x, y, r));
        p[1].dim[0] = r;
        top = 2 * r;
    } else {
        p[1].kind = RENDER_CYLINDER;
        p[1].world_from_obj = tf_make(m3_identity(), v3(x, y, 0.001));
        p[1].dim[0] = r; p[1].dim[1] = 0.002;
        top = 0.002;
    }
    p[1].rgb[0] = p[1].rgb[1] = p[1].rgb[2] = 190;
    p[1].id = 2;
    render_frame(cam, &L, p, 2, rgb, depth, ids, zbuf);
    for (int k = 0; k < W * H; k++)
        gray[k] = (uint8_t)((rgb[3 * k] * 77 + rgb[3 * k + 1] * 150 + rgb[3 * k + 2] * 29) >> 8);
    double u, v, z;
    render_project(cam, v3(x, y, top), &u, &v, &z);
    vgeom_obb_t b = {u, v, 2 * r * cam->fx / z, 2 * r * cam->fx / z, 0.0};
    return b;
}

static void test_centre_dome(void **state)
{
    (void)state;
    /* Nuts: the hole is 2 mm and more deeper than the top face (on the top face's
     * centre, as duet-detector measures it); balls: the centre stands out by about a
     * sphere's 0.306 R; discs: flat. Over the table, off and on the optical axis. */
    render_camera_t cam;
    tf_t pose;
    double worst_nut = -1.0;
    for (int m = 6; m <= 12; m += 2)
        for (double x = 0.15; x <= 0.75; x += 0.2) {
            render_part(VGEOM_NUT, m, 0.3, v3(x, 0.05 + 0.1 * (m - 6) / 2, 0), &cam, &pose);
            render_fastener_t f;
            render_fastener_iso(m, &f);
            double u, v, z, dome;
            render_project(&cam, tf_apply(pose, v3(0, 0, f.height / 2)), &u, &v, &z);
            double side = 2 * f.across_flats / sqrt(3.0) * cam.fx / z;
            assert_int_equal(vgeom_centre_dome(depth, W, H, W, u, v, side, 0.001, &dome), 0);
            worst_nut = fmax(worst_nut, dome);
        }
    double worst_ball = 1.0, worst_fit = 0.0, worst_disc = 0.0;
    /* Balls from 5 mm (8 px across): on a 4 mm one far off the axis the ring's 2 to 3 px
     * reach the table. */
    for (double r = 0.005; r <= 0.0091; r += 0.001)
        for (double x = 0.15; x <= 0.75; x += 0.3) {
            vgeom_obb_t b = render_round_ref(0, r, x, 0.1, &cam);
            double dome;
            assert_int_equal(vgeom_centre_dome(depth, W, H, W, b.cx, b.cy, b.w, 0.001, &dome), 0);
            worst_ball = fmin(worst_ball, dome);
            worst_fit = fmax(worst_fit, fabs(dome - 0.306 * r));
            b = render_round_ref(1, r + 0.005, x, 0.1, &cam);
            assert_int_equal(vgeom_centre_dome(depth, W, H, W, b.cx, b.cy, b.w, 0.001, &dome), 0);
            worst_disc = fmax(worst_disc, fabs(dome));
        }
    print_message("dome: nuts at most %.1f mm; balls at least %.1f mm, within %.1f mm of 0.306 R; discs within %.1f mm\n",
                  worst_nut * 1e3, worst_ball * 1e3, worst_fit * 1e3, worst_disc * 1e3);
    assert_true(worst_nut <= -0.002);
    assert_true(worst_ball >= 0.001);
    assert_true(worst_fit <= 0.0015);
    assert_true(worst_disc < 0.002);
    double dome;
    assert_int_equal(vgeom_centre_dome(NULL, W, H, W, 100, 100, 10, 0.001, &dome), -1);
    assert_int_equal(vgeom_centre_dome(depth, W, H, W, NAN, 100, 10, 0.001, &dome), -1);
    assert_int_equal(vgeom_centre_dome(depth, W, H, W, 100, 100, 1e9, 0.001, &dome), -1);
}

static void test_box_to_3d_depth_settles_class(void **state)
{
    (void)state;
    /* The network's class corrected by the depth: a "nut" on a ball is a reference, a
     * "reference" on a nut is a nut (with its hexagon yaw), and the right classes stay. */
    detector_params_t dp;
    detector_params_from_config(&cfg, &dp);
    render_camera_t cam;
    detector_det_t d;
    int balls = 0, kept_nut = 0;
    for (double r = 0.004; r <= 0.0091; r += 0.001)
        for (double x = 0.15; x <= 0.75; x += 0.15) {
            render_round_ref(0, r, x, 0.12, &cam);
            double u, v, z; /* the network's box: the silhouette, centred on the ball's centre */
            render_project(&cam, v3(x, 0.12, r), &u, &v, &z);
            detector_box_t b = {VGEOM_NUT, 0.9f, u, v, 2 * r * cam.fx / z, 2 * r * cam.fx / z, 0.0};
            detector_box_to_3d(&dp, &b, gray, W, depth, W, W, H, &d);
            balls++;
            kept_nut += d.box.cls == VGEOM_NUT;
            b.cls = VGEOM_REFERENCE;
            detector_box_to_3d(&dp, &b, gray, W, depth, W, W, H, &d);
            assert_int_equal(d.box.cls, VGEOM_REFERENCE);
        }
    print_message("%d balls boxed as nuts: %d left nuts\n", balls, kept_nut);
    assert_true(kept_nut * 10 <= balls);
    tf_t pose;
    double yaw = 0.2;
    render_part(VGEOM_NUT, 8, yaw, v3(0.35, 0.2, 0), &cam, &pose);
    render_fastener_t f;
    render_fastener_iso(8, &f);
    double u, v, z;
    render_project(&cam, pose.t, &u, &v, &z);
    double side = 2 * f.across_flats / sqrt(3.0) * cam.fx / z;
    for (int cls = VGEOM_NUT; cls <= VGEOM_REFERENCE; cls++) {
        detector_box_t bn = {cls, 0.6f, u, v, side, side, 0.0};
        detector_box_to_3d(&dp, &bn, gray, W, depth, W, W, H, &d);
        assert_int_equal(d.box.cls, VGEOM_NUT);
        assert_true(fabs(vgeom_wrap_period(d.yaw - yaw, vgeom_symmetry(VGEOM_NUT))) < 3 * DEG);
        assert_true(fabs(d.size - f.across_flats) < 0.002);
    }
}

static void test_box_to_3d_rendered(void **state)
{
    (void)state;
    detector_params_t dp;
    detector_params_from_config(&cfg, &dp);
    /* A nut and a bolt with their ideal boxes (what the labels say): the 3-D step
     * recovers centre, size and yaw. */
    for (int cls = 0; cls <= 1; cls++) {
        render_camera_t cam;
        tf_t pose;
        int m = 10;
        double yaw = 0.4;
        render_part(cls, m, yaw, v3(0.4, 0.25, 0), &cam, &pose);
        render_fastener_t f;
        render_fastener_iso(m, &f);
        double u, v, z;
        render_project(&cam, pose.t, &u, &v, &z);
        detector_box_t b;
        memset(&b, 0, sizeof b);
        b.cls = cls;
        b.score = 0.9f;
        b.cx = u;
        b.cy = v;
        double rc = f.across_flats / sqrt(3.0);
        if (cls == VGEOM_NUT) {
            b.w = b.h = 2 * rc * cam.fx / z;
            b.angle = 0.0;
        } else {
            double ue, ve;
            render_project(&cam, tf_apply(pose, v3(0.01, 0, 0)), &ue, &ve, NULL);
            b.angle = atan2(ve - v, ue - u) + 0.05;  /* the network is a bit off */
            b.w = (f.height * 0.72 + f.shank_length) * cam.fx / z;
            b.h = 2 * rc * cam.fx / z;
        }
        detector_det_t d;
        detector_box_to_3d(&dp, &b, gray, W, depth, W, W, H, &d);
        assert_int_equal(d.has_3d, 1);
        v3_t pc = pose.t;
        double e = hypot(hypot(d.xyz_base_left[0] - pc.x, d.xyz_base_left[1] - pc.y), d.xyz_base_left[2] - pc.z);
        double truth_size = cls == VGEOM_NUT ? f.across_flats : f.hole_or_shank;
        double ey = fabs(vgeom_wrap_period(d.yaw - yaw, vgeom_symmetry(cls)));
        print_message("%s: centre error %.2f mm, size %.2f mm (truth %.1f), yaw error %.2f deg\n",
                      cls ? "nut" : "bolt", e * 1e3, d.size * 1e3, truth_size * 1e3, ey / DEG);
        assert_true(e < 0.003);
        assert_true(fabs(d.size - truth_size) < 0.002);
        assert_true(ey < 3 * DEG);
    }
    /* Without depth: no 3-D, yaw still set. */
    detector_box_t b = {1, 0.9f, 300, 200, 20, 20, 0};
    detector_det_t d;
    detector_box_to_3d(&dp, &b, NULL, 0, NULL, 0, W, H, &d);
    assert_int_equal(d.has_3d, 0);
}

static int load_config(void **state)
{
    char err[256];
    (void)state;
    if (config_load("config/sim.conf", &cfg, err, sizeof err) != 0) {
        fprintf(stderr, "%s\n", err);
        return -1;
    }
    return 0;
}

#define TESTS(X)                          \
    X(test_wrap_and_symmetry)             \
    X(test_deproject_roundtrip)           \
    X(test_yaw_base_frame)                \
    X(test_depth_robust)                  \
    X(test_nut_angle_rendered)            \
    X(test_bolt_axis_rendered)            \
    X(test_end_step_bolt_vs_pin)          \
    X(test_end_step_tilted_bolts)         \
    X(test_centre_dome)                   \
    X(test_box_to_3d_depth_settles_class) \
    X(test_box_to_3d_rendered)
DUET_TEST_MAIN_FIXTURES(TESTS, load_config, NULL, NULL, NULL)
