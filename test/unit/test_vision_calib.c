/* duet-calibrate's maths (vision/calib.h, calib_plan.h) against known ground truth:
 * the solver recovers camera_from_base and tool_from_board from corners projected
 * through known transforms with pixel noise; the board drawn by render/target.h is
 * found by calib_detect where the geometry puts its corners (texture orientation and
 * the half-pixel convention); the planned poses are reachable and inside the limits,
 * a far one is refused; the twist law respects its caps. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "vision/calib.h"
#include "vision/calib_plan.h"
#include "common/config.h"
#include "render/render.h"
#include "render/target.h"
#include "harness/test_main.h"

#define W 640
#define H 480
#define DEG (M3D_PI / 180.0)

static duet_config_t cfg;
static const double k_home[KIN_NJ] = { 0.0, -0.28, 1.309, 0.0, -1.047, 0.0 }; /* sim/world.c */

static uint64_t rng = 88172645463325252ull;
static double urand(void)
{
    rng ^= rng >> 12; rng ^= rng << 25; rng ^= rng >> 27;
    return (double)((rng * 2685821657736338717ull) >> 11) / 9007199254740992.0;
}
static double gauss(void)
{
    double u = urand() + 1e-12, v = urand();
    return sqrt(-2.0 * log(u)) * cos(2 * M3D_PI * v);
}

static calib_board_t board_of(int arm)
{
    calib_board_t b = { cfg.calibrate.squares_x, cfg.calibrate.squares_y, cfg.calibrate.square_m,
                        cfg.calibrate.marker_m, 0 };
    b.first_id = arm * calib_board_markers(&b);
    return b;
}

/* tool_from_board (corner origin) of the nominal centre pose. */
static tf_t tool_from_corner(void)
{
    v3_t half = v3(0.5 * cfg.calibrate.squares_x * cfg.calibrate.square_m,
                   0.5 * cfg.calibrate.squares_y * cfg.calibrate.square_m, 0);
    return tf_mul(cfg.calibrate.tool_from_board, tf_make(m3_identity(), v3_scale(half, -1)));
}

static int setup(void **state)
{
    (void)state;
    char err[512];
    return config_load("config/sim.conf", &cfg, err, sizeof err);
}

static void test_solver_recovers_truth(void **state)
{
    (void)state;
    render_camera_t cam;
    assert_int_equal(render_camera_from_config(&cfg, &cam), 0);
    calib_intr_t k = { cam.fx, cam.fy, cam.cx, cam.cy };
    static calib_view_t views[CALIB_MAX_VIEWS];
    for (int arm = 0; arm < 2; arm++) {
        calib_board_t b = board_of(arm);
        tf_t cam_from_base = tf_mul(tf_inverse(cam.world_from_camera), config_world_from_base(&cfg, arm));
        /* The true mount differs from the nominal one by 4 mm and 2 deg. */
        tf_t y_true = tf_mul(tool_from_corner(), tf_from_xyz_euler(v3(0.004, -0.003, 0.002), v3(2 * DEG, -1 * DEG, 1.5 * DEG)));
        tf_t poses[CALIB_PLAN_MAX];
        int n = calib_plan_poses(&cfg, arm, 10, poses, CALIB_PLAN_MAX);
        assert_int_equal(n, 10);
        int used = 0;
        for (int i = 0; i < n; i++) {
            calib_view_t *v = &views[used];
            v->base_from_tool = poses[i];
            v->n = 0;
            for (int c = 0; c < calib_board_corners(&b); c++) {
                double uv[2];
                if (!calib_project(&b, &k, cam_from_base, poses[i], y_true, c, uv))
                    continue;
                if (uv[0] < 0 || uv[0] > W || uv[1] < 0 || uv[1] > H)
                    continue;
                v->id[v->n] = c;
                v->uv[v->n][0] = uv[0] + 0.2 * gauss();
                v->uv[v->n][1] = uv[1] + 0.2 * gauss();
                v->n++;
            }
            assert_int_equal(v->n, calib_board_corners(&b)); /* the plan keeps the board in view */
            used++;
        }
        calib_result_t r;
        char err[256] = "";
        assert_int_equal(calib_solve(&b, &k, views, used, &r, err, sizeof err), 0);
        double dp, dr;
        calib_plan_error(r.camera_from_base, cam_from_base, &dp, &dr);
        printf("arm %d: camera_from_base off %.3f mm %.4f deg, rms %.3f px\n", arm, dp * 1e3, dr / DEG, r.rms_px);
        assert_true(dp < 0.0015);
        assert_true(dr < 0.2 * DEG);
        calib_plan_error(r.tool_from_board, y_true, &dp, &dr);
        assert_true(dp < 0.002);
        assert_true(dr < 0.2 * DEG);
        /* 0.2 px per axis: the 2-D residual's RMS is about 0.28 px, less the fit's dof. */
        assert_true(r.rms_px > 0.15 && r.rms_px < 0.35);
        assert_int_equal(calib_solve(&b, &k, views, 2, &r, err, sizeof err), -1);
        assert_non_null(strstr(err, "too few views"));
    }
}

static void test_rendered_board_is_found_where_it_is(void **state)
{
    (void)state;
    render_camera_t cam;
    assert_int_equal(render_camera_from_config(&cfg, &cam), 0);
    render_light_t light = render_light_default();
    calib_intr_t k = { cam.fx, cam.fy, cam.cx, cam.cy };
    calib_board_t b = board_of(1);
    int pps = 80, tw = b.squares_x * pps, th = b.squares_y * pps;
    uint8_t *tex = malloc((size_t)tw * th), *rgb = malloc(W * H * 3), *bgr = malloc(W * H * 3);
    float *zbuf = malloc(W * H * sizeof(float));
    assert_int_equal(calib_board_image(&b, pps, tex, tw, th), 0);
    tf_t poses[CALIB_PLAN_MAX];
    int n = calib_plan_poses(&cfg, 1, 4, poses, CALIB_PLAN_MAX);
    for (int i = 0; i < n; i++) {
        assert_true(render_frame(&cam, &light, NULL, 0, rgb, NULL, NULL, zbuf) >= 0);
        tf_t world_from_tool = tf_mul(config_world_from_base(&cfg, 1), poses[i]);
        render_target_t t = { tf_mul(world_from_tool, tool_from_corner()), b.squares_x * b.square_m,
                              b.squares_y * b.square_m, tex, tw, th };
        assert_true(render_target_over(&cam, &light, &t, rgb, NULL, zbuf) > 1000);
        for (int p = 0; p < W * H; p++)
            for (int c = 0; c < 3; c++)
                bgr[3 * p + c] = rgb[3 * p + 2 - c];
        calib_view_t v;
        assert_int_equal(calib_detect(&b, &k, bgr, W, H, &v), calib_board_corners(&b));
        /* The left arm's board (ids 0..9) is not this one. */
        calib_board_t other = board_of(0);
        calib_view_t v2;
        assert_int_equal(calib_detect(&other, &k, bgr, W, H, &v2), 0);
        tf_t cam_from_base = tf_mul(tf_inverse(cam.world_from_camera), config_world_from_base(&cfg, 1));
        double worst = 0;
        for (int c = 0; c < v.n; c++) {
            double uv[2];
            assert_true(calib_project(&b, &k, cam_from_base, poses[i], tool_from_corner(), v.id[c], uv));
            worst = fmax(worst, hypot(uv[0] - v.uv[c][0], uv[1] - v.uv[c][1]));
            if (getenv("CALIB_DEBUG"))
                printf("id %d det %.1f %.1f proj %.1f %.1f\n", v.id[c], v.uv[c][0], v.uv[c][1], uv[0], uv[1]);
        }
        printf("pose %d: %d corners, worst %.3f px\n", i, v.n, worst);
        assert_true(worst < 0.3);
    }
    free(tex); free(rgb); free(bgr); free(zbuf);
}

static void test_plan_is_reachable_and_far_is_refused(void **state)
{
    (void)state;
    char why[256];
    for (int arm = 0; arm < 2; arm++) {
        tf_t poses[CALIB_PLAN_MAX];
        int n = calib_plan_poses(&cfg, arm, cfg.calibrate.poses, poses, CALIB_PLAN_MAX);
        double q[KIN_NJ];
        memcpy(q, k_home, sizeof q);
        for (int i = 0; i < n; i++) {
            int rc = calib_plan_check(&cfg, arm, poses[i], q, q, why, sizeof why);
            if (rc != 0)
                printf("arm %d pose %d: %s\n", arm, i, why);
            assert_int_equal(rc, 0);
            /* The IK's answer is the pose (an independent check through kin_fk). */
            double dp, dr;
            calib_plan_error(kin_fk(q, KIN_TOOL_GRIPPER, NULL), poses[i], &dp, &dr);
            assert_true(dp < 2e-4 && dr < 0.02 * DEG);
        }
    }
    tf_t far = tf_from_xyz_euler(v3(0.70, 0.0, 0.2), v3(0, M3D_PI, 0));
    assert_int_equal(calib_plan_check(&cfg, 0, far, k_home, NULL, why, sizeof why), -1);
    assert_non_null(strstr(why, "out of reach"));
    tf_t high = tf_from_xyz_euler(v3(0.30, 0.0, 0.9), v3(0, M3D_PI, 0));
    assert_int_equal(calib_plan_check(&cfg, 0, high, k_home, NULL, why, sizeof why), -1);
    assert_non_null(strstr(why, "workspace"));
}

static void test_twist_respects_caps(void **state)
{
    (void)state;
    tf_t cur = tf_from_xyz_euler(v3(0.3, 0, 0.2), v3(0, M3D_PI, 0));
    tf_t goal = tf_from_xyz_euler(v3(0.4, 0.1, 0.25), v3(0.3, M3D_PI - 0.2, 0.5));
    calib_twist_t prev = { v3(0, 0, 0), v3(0, 0, 0) }, t;
    double dt = 0.01;
    for (int i = 0; i < 400; i++) {
        t = calib_plan_twist(cur, goal, prev, 3.0, 0.15, 0.4, 0.2, 0.2, dt, 1);
        assert_true(v3_norm(t.lin) <= 0.15 + 1e-12 && v3_norm(t.ang) <= 0.4 + 1e-12);
        assert_true(v3_dist(t.lin, prev.lin) <= 0.2 * dt + 1e-12);
        /* Integrate the commanded twist (base frame) as an ideal arm would. */
        cur.t = v3_axpy(dt, t.lin, cur.t);
        double a = v3_norm(t.ang) * dt;
        if (a > 0)
            cur.R = m3_mul(m3_from_axis_angle(v3_scale(t.ang, 1.0 / v3_norm(t.ang)), a), cur.R);
        prev = t;
    }
    double dp, dr;
    calib_plan_error(cur, goal, &dp, &dr);
    assert_true(dp < 1e-3 && dr < 0.3 * DEG);
}

#define TESTS(X)                                 \
    X(test_solver_recovers_truth)                \
    X(test_rendered_board_is_found_where_it_is)  \
    X(test_plan_is_reachable_and_far_is_refused) \
    X(test_twist_respects_caps)
DUET_TEST_MAIN_FIXTURES(TESTS, setup, NULL, NULL, NULL)
