/* The committed model end to end: OpenCV 4.6 loads and runs models/duet-obb-640x480.onnx
 * (the graph fix applied), its raw output matches onnxruntime's on a committed frame,
 * and on committed rendered frames (test/data/vision, seeds never used in training)
 * every clearly visible nut and bolt is found with its class, centre, size and yaw
 * within tolerances, with few false positives. A missing model is a clear error. */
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
#include "vision/imgcodec.h"
#include "vision/vgeom.h"
#include "harness/harness.h"
#include "harness/test_main.h"

#define W 640
#define H 480
#define DATA "test/data/vision"
#define MAX_TRUTH 64

static duet_config_t cfg;
static detector_t *det;
static uint8_t bgr[W * H * 3];
static uint16_t depth[W * H];

typedef struct {
    int cls, metric;
    double u, v, x, y, z, yaw, size, vis;
} truth_t;

/* Reads a file into a malloc'ed buffer. */
static uint8_t *slurp(const char *path, int *len)
{
    size_t n = 0;
    uint8_t *b = (uint8_t *)harness_read_file(path, &n);
    *len = (int)n;
    return b;
}

/* Loads frame NNNNNN (JPEG colour + PNG depth) through the CAMERA decoder. */
static int load_frame(int idx)
{
    char p[256];
    int jl = 0, dl = 0;
    snprintf(p, sizeof p, DATA "/images/%06d.jpg", idx);
    uint8_t *jpg = slurp(p, &jl);
    snprintf(p, sizeof p, DATA "/depth/%06d.png", idx);
    uint8_t *png = slurp(p, &dl);
    if (!jpg || !png) {
        free(jpg);
        free(png);
        return -1;
    }
    duet_image_t m;
    memset(&m, 0, sizeof m);
    m.width = W;
    m.height = H;
    m.color_encoding = DUET_IMAGE_T_COLOR_JPEG;
    m.color_size = jl;
    m.color = jpg;
    m.depth_encoding = DUET_IMAGE_T_DEPTH_Z16_PNG;
    m.depth_size = dl;
    m.depth = png;
    char why[128];
    int r = imgcodec_decode(&m, bgr, depth, why, sizeof why);
    free(jpg);
    free(png);
    return r;
}

static int load_truth(int idx, truth_t *t, int max)
{
    char p[256], line[512];
    snprintf(p, sizeof p, DATA "/truth/%06d.txt", idx);
    FILE *f = fopen(p, "r");
    if (!f)
        return -1;
    int n = 0;
    while (n < max && fgets(line, sizeof line, f)) {
        if (line[0] == '#')
            continue;
        truth_t *q = &t[n];
        if (sscanf(line, "%d %d %lf %lf %lf %lf %lf %lf %lf %lf", &q->cls, &q->metric, &q->u, &q->v, &q->x, &q->y,
                   &q->z, &q->yaw, &q->size, &q->vis) == 10)
            n++;
    }
    fclose(f);
    return n;
}

/* Test frame idx and its truth (into t, MAX_TRUTH): the truth's count, -1 past the last. */
static int load_case(int idx, truth_t *t)
{
    int nt = load_truth(idx, t, MAX_TRUTH);
    if (nt >= 0)
        assert_int_equal(load_frame(idx), 0);
    return nt;
}

static int setup(void **state)
{
    (void)state;
    char err[512];
    if (config_load("config/sim.conf", &cfg, err, sizeof err) != 0) {
        fprintf(stderr, "%s\n", err);
        return -1;
    }
    detector_params_t p;
    detector_params_from_config(&cfg, &p);
    det = detector_create(&p, err, sizeof err);
    if (!det) {
        fprintf(stderr, "%s\n", err);
        return -1;
    }
    return 0;
}

static int teardown(void **state)
{
    (void)state;
    detector_destroy(det);
    return 0;
}

static void test_missing_model_is_one_line(void **state)
{
    (void)state;
    detector_params_t p;
    detector_params_from_config(&cfg, &p);
    snprintf(p.model, sizeof p.model, "models/no-such-model.onnx");
    char err[512];
    assert_null(detector_create(&p, err, sizeof err));
    assert_non_null(strstr(err, "no-such-model.onnx: cannot read the file"));
    assert_null(strchr(err, '\n'));
    /* A file that is not a model. */
    snprintf(p.model, sizeof p.model, "config/sim.conf");
    assert_null(detector_create(&p, err, sizeof err));
    assert_non_null(strstr(err, "OpenCV cannot"));
}

static float raw[8 * 8400];

static void test_matches_onnxruntime(void **state)
{
    (void)state;
    /* ort_ref.txt (test/data/vision/make_testdata.py): onnxruntime's raw output on
     * frame 0 for every anchor whose best class score >= 0.25: index, then its 8 rows.
     * OpenCV 4.6 runs the fixed graph on the same decoded pixels; the rows must agree
     * (the JPEG decoders may differ by a grey level here and there: 0.05 px, 0.01). */
    FILE *f = fopen(DATA "/ort_ref.txt", "r");
    assert_non_null(f);
    assert_int_equal(load_frame(0), 0);
    int rows = 0, n = 0;
    assert_int_equal(detector_forward_raw(det, bgr, W, H, W * 3, raw, (int)(sizeof raw / sizeof raw[0]), &rows, &n), 0);
    assert_int_equal(rows, 8);
    assert_int_equal(n, 6300);
    int idx, checked = 0;
    double worst_box = 0, worst_score = 0, worst_angle = 0;
    float v[8];
    while (fscanf(f, "%d %f %f %f %f %f %f %f %f", &idx, &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6], &v[7]) == 9) {
        assert_true(idx >= 0 && idx < n);
        for (int r = 0; r < 4; r++)
            worst_box = fmax(worst_box, fabs(raw[r * n + idx] - v[r]));
        for (int r = 4; r < 7; r++)
            worst_score = fmax(worst_score, fabs(raw[r * n + idx] - v[r]));
        worst_angle = fmax(worst_angle, fabs(raw[7 * n + idx] - v[7]));
        checked++;
    }
    fclose(f);
    print_message("%d anchors vs onnxruntime: box %.2g px, score %.2g, angle %.2g rad\n", checked, worst_box,
                  worst_score, worst_angle);
    assert_true(checked > 10);
    assert_true(worst_box < 0.05);
    assert_true(worst_score < 0.01);
    assert_true(worst_angle < 0.01);
}

static void test_rendered_frames(void **state)
{
    (void)state;
    int frames = 0, objects = 0, found = 0, false_pos = 0;
    double worst_c = 0, worst_s = 0, worst_yb = 0, sum_c = 0;
    for (int idx = 0; idx < 16; idx++) {
        truth_t t[MAX_TRUTH];
        int nt = load_case(idx, t);
        if (nt < 0)
            break;
        detector_det_t d[DETECTOR_MAX_DET];
        detector_timing_t tm;
        int n = detector_run(det, bgr, W, H, W * 3, depth, W, d, DETECTOR_MAX_DET, &tm);
        assert_true(n >= 0);
        frames++;
        int used[DETECTOR_MAX_DET] = {0};
        for (int k = 0; k < nt; k++) {
            if (t[k].cls == VGEOM_REFERENCE || t[k].vis < 0.95)
                continue;
            objects++;
            int best = -1;
            double bd = 4.0;
            for (int i = 0; i < n; i++) {
                double e = hypot(d[i].box.cx - t[k].u, d[i].box.cy - t[k].v);
                if (!used[i] && d[i].box.cls == t[k].cls && e < bd) {
                    bd = e;
                    best = i;
                }
            }
            if (best < 0) {
                print_message("frame %d: %s M%d at (%.0f, %.0f) not found\n", idx, t[k].cls ? "nut" : "bolt",
                              t[k].metric, t[k].u, t[k].v);
                continue;
            }
            used[best] = 1;
            found++;
            const detector_det_t *q = &d[best];
            assert_int_equal(q->has_3d, 1);
            double ec = sqrt(pow(q->xyz_base_left[0] - t[k].x, 2) + pow(q->xyz_base_left[1] - t[k].y, 2) +
                             pow(q->xyz_base_left[2] - t[k].z, 2));
            double es = fabs(q->size - t[k].size);
            sum_c += ec;
            worst_c = fmax(worst_c, ec);
            worst_s = fmax(worst_s, es);
            if (t[k].cls == VGEOM_BOLT)
                worst_yb = fmax(worst_yb, fabs(vgeom_wrap_period(q->yaw - t[k].yaw, M3D_PI)));
        }
        for (int i = 0; i < n; i++)
            if (!used[i] && d[i].box.cls != VGEOM_REFERENCE) {
                /* Unmatched: a part partly hidden (vis < 0.95) is fine, else a false positive. */
                int near_truth = 0;
                for (int k = 0; k < nt; k++)
                    if (hypot(d[i].box.cx - t[k].u, d[i].box.cy - t[k].v) < 6.0)
                        near_truth = 1;
                false_pos += !near_truth;
            }
    }
    print_message("%d frames, %d parts, %d found, %d false positives; centroid mean %.2f worst %.2f mm, size worst "
                  "%.2f mm, bolt yaw worst %.2f deg\n",
                  frames, objects, found, false_pos, found ? sum_c / found * 1e3 : 0.0, worst_c * 1e3, worst_s * 1e3,
                  worst_yb * 180 / M3D_PI);
    /* Regression guards for the committed model on 4 frames (the accuracy figures are
     * make eval-vision's, on 200 frames): >= 90 % found, few false positives, every
     * match within loose bounds. */
    assert_true(frames >= 3);
    assert_true(found * 100 >= objects * 90);
    assert_true(false_pos <= 3);
    assert_true(sum_c / found < 0.002);
    assert_true(worst_c < 0.006);
    assert_true(worst_s < 0.005);
    assert_true(worst_yb < 6.0 * M3D_PI / 180);
}

/* Frames closer than the cell's: overlapping crops of each test frame scaled up to
 * 640x480 (nearest neighbour), the truth with them. The coarser passes (detector.model2
 * and model3, the same network at 384x288 and 256x192) each find more of the parts than
 * the passes before them alone: the second at 2.5 times the trained size, the third at
 * 4 times; and at the cell's own scale the three find the same parts as the first
 * pass, box for box (boxes narrower than a pass's min_px are dropped). A coarser model
 * missing, or of a size that is not a multiple of 32, is a one-line error. */
static uint8_t zoomed[W * H * 3];

/* Whether one of d[0..n-1] not yet used is of class cls within tol px of (u, v); marks
 * the first such used. */
static int take_match(const detector_det_t *d, int n, int *used, int cls, double u, double v, double tol)
{
    for (int i = 0; i < n; i++)
        if (!used[i] && d[i].box.cls == cls && hypot(d[i].box.cx - u, d[i].box.cy - v) < tol) {
            used[i] = 1;
            return 1;
        }
    return 0;
}

/* Parts of t[] wholly in the crop at (ox, oy) zoomed by zoom (centre 40 px inside),
 * found with their class within 4 px x zoom; their count is added to *objects. */
static int count_found(detector_t *dt, const truth_t *t, int nt, double ox, double oy, double zoom, int *objects)
{
    detector_det_t d[DETECTOR_MAX_DET];
    int n = detector_run(dt, zoomed, W, H, W * 3, NULL, 0, d, DETECTOR_MAX_DET, NULL);
    assert_true(n >= 0);
    int found = 0, used[DETECTOR_MAX_DET] = {0};
    for (int k = 0; k < nt; k++) {
        double u = (t[k].u - ox) * zoom, v = (t[k].v - oy) * zoom;
        if (t[k].cls == VGEOM_REFERENCE || t[k].vis < 0.95 || u < 40 || v < 40 || u > W - 40 || v > H - 40)
            continue;
        (*objects)++;
        found += take_match(d, n, used, t[k].cls, u, v, 4.0 * zoom);
    }
    return found;
}

/* Keeps the nuts and bolts of d[0..n-1] in order; returns their count. */
static int parts_only(detector_det_t *d, int n)
{
    int m = 0;
    for (int i = 0; i < n; i++)
        if (d[i].box.cls != VGEOM_REFERENCE)
            d[m++] = d[i];
    return m;
}

/* Boxes of the parts `first` finds on the test frame that `other` does not find alike. */
static int same_scale_diff(detector_t *first, detector_t *other)
{
    detector_det_t a[DETECTOR_MAX_DET], b[DETECTOR_MAX_DET];
    int na = parts_only(a, detector_run(first, bgr, W, H, W * 3, NULL, 0, a, DETECTOR_MAX_DET, NULL));
    int nb = parts_only(b, detector_run(other, bgr, W, H, W * 3, NULL, 0, b, DETECTOR_MAX_DET, NULL));
    int diff = na != nb;
    for (int i = 0; i < na && i < nb; i++)
        diff += a[i].box.cls != b[i].box.cls || fabs(a[i].box.cx - b[i].box.cx) > 1e-9 ||
                fabs(a[i].box.cy - b[i].box.cy) > 1e-9;
    return diff;
}

/* found[k] for det[0..2] over a 3x3 grid of crops of the test frame at zoom. */
static void zoom_found(detector_t *const det[3], const truth_t *t, int nt, double zoom, int found[3], int *objects)
{
    const double cw = W / zoom, ch = H / zoom;
    for (int gy = 0; gy < 3; gy++)
        for (int gx = 0; gx < 3; gx++) {
            double ox = gx * (W - cw) / 2.0, oy = gy * (H - ch) / 2.0;
            for (int y = 0; y < H; y++)
                for (int x = 0; x < W; x++) {
                    int sx = (int)(ox + (x + 0.5) / zoom), sy = (int)(oy + (y + 0.5) / zoom);
                    memcpy(&zoomed[(y * W + x) * 3], &bgr[(sy * W + sx) * 3], 3);
                }
            int again = 0;   /* the same parts, counted once */
            for (int k = 0; k < 3; k++)
                found[k] += count_found(det[k], t, nt, ox, oy, zoom, k == 0 ? objects : &again);
        }
}

static void test_coarse_passes(void **state)
{
    (void)state;
    detector_params_t p;
    detector_params_from_config(&cfg, &p);
    /* On by default. */
    assert_string_equal(p.coarse[0].model, "models/duet-obb-384x288.onnx");
    assert_true(p.coarse[0].input_w == 384 && p.coarse[0].input_h == 288 && p.coarse[0].min_px == 28.0);
    assert_string_equal(p.coarse[1].model, "models/duet-obb-256x192.onnx");
    assert_true(p.coarse[1].input_w == 256 && p.coarse[1].input_h == 192 && p.coarse[1].min_px == 42.0);
    char err[512];
    detector_params_t pk[3] = {p, p, p};   /* the first pass alone, with the second, all three */
    pk[0].coarse[0].model[0] = '\0';
    pk[0].coarse[1].model[0] = '\0';
    pk[1].coarse[1].model[0] = '\0';
    detector_t *det[3];
    for (int k = 0; k < 3; k++) {
        det[k] = detector_create(&pk[k], err, sizeof err);
        assert_non_null(det[k]);
    }
    int objects25 = 0, objects4 = 0, found25[3] = {0}, found4[3] = {0}, diff = 0;
    for (int idx = 0; idx < 16; idx++) {
        truth_t t[MAX_TRUTH];
        int nt = load_case(idx, t);
        if (nt < 0)
            break;
        /* At the cell's scale (a coarser pass may add a reference: discs and balls are up
         * to 35 px across). */
        diff += same_scale_diff(det[0], det[1]) + same_scale_diff(det[0], det[2]);
        zoom_found(det, t, nt, 2.5, found25, &objects25);
        zoom_found(det, t, nt, 4.0, found4, &objects4);
    }
    print_message("parts found by 1 / 2 / 3 passes: at 2.5 times the trained size %d / %d / %d of %d, "
                  "at 4 times %d / %d / %d of %d\n",
                  found25[0], found25[1], found25[2], objects25, found4[0], found4[1], found4[2], objects4);
    assert_true(objects25 >= 30 && objects4 >= 15);
    assert_true(found25[1] > found25[0] && found25[1] * 100 >= objects25 * 85);
    assert_true(found25[2] >= found25[1]);
    assert_true(found4[2] > found4[1] && found4[2] * 100 >= objects4 * 85);
    assert_int_equal(diff, 0);
    for (int k = 0; k < 3; k++)
        detector_destroy(det[k]);

    for (int k = 0; k < 2; k++) {
        detector_params_t q = p;
        snprintf(q.coarse[k].model, sizeof q.coarse[k].model, "models/no-such-model.onnx");
        assert_null(detector_create(&q, err, sizeof err));
        assert_non_null(strstr(err, "no-such-model.onnx: cannot read the file"));
        assert_non_null(strstr(err, k == 0 ? "detector.model2" : "detector.model3"));   /* the key, the way out */
        q = p;
        q.coarse[k].input_w = 300;
        assert_null(detector_create(&q, err, sizeof err));
        assert_non_null(strstr(err, "not a multiple of 32"));
        assert_null(strchr(err, '\n'));
    }
}

/* A large noisy photo: each test frame at 4 times its size (2560x1920, each pixel a
 * 4x4 block) with independent noise on every pixel, uniform in +-NOISE, as a phone
 * camera's sensor adds it at its own resolution. The letterbox shrinks it to a quarter;
 * averaging there (INTER_AREA) leaves a quarter of the noise, where sampling the nearest
 * 2x2 pixels (INTER_LINEAR) would leave half, and most parts are still found. */
#define BIG 4
#define NOISE 32
static uint8_t big[W * BIG * H * BIG * 3];

static void test_large_noisy_frames(void **state)
{
    (void)state;
    uint32_t rng = 12345u;
    int objects = 0, found = 0;
    for (int idx = 0; idx < 16; idx++) {
        truth_t t[MAX_TRUTH];
        int nt = load_case(idx, t);
        if (nt < 0)
            break;
        for (int y = 0; y < H * BIG; y++)
            for (int x = 0; x < W * BIG; x++)
                for (int c = 0; c < 3; c++) {
                    rng = rng * 1664525u + 1013904223u;   /* Numerical Recipes' LCG */
                    int v = bgr[((y / BIG) * W + x / BIG) * 3 + c] + (int)(rng >> 24) * 2 * NOISE / 255 - NOISE;
                    big[((size_t)y * W * BIG + (size_t)x) * 3 + (size_t)c] = (uint8_t)(v < 0 ? 0 : v > 255 ? 255 : v);
                }
        detector_det_t d[DETECTOR_MAX_DET];
        int n = detector_run(det, big, W * BIG, H * BIG, W * BIG * 3, NULL, 0, d, DETECTOR_MAX_DET, NULL);
        assert_true(n >= 0);
        int used[DETECTOR_MAX_DET] = {0};
        for (int k = 0; k < nt; k++) {
            if (t[k].cls == VGEOM_REFERENCE || t[k].vis < 0.95)
                continue;
            objects++;
            found += take_match(d, n, used, t[k].cls, t[k].u * BIG, t[k].v * BIG, 4.0 * BIG);
        }
    }
    /* 45 of 45 here (run 16; 44 with run 15's model); 27 with INTER_LINEAR (28). */
    print_message("at %dx%d with noise +-%d: %d of %d parts found\n", W * BIG, H * BIG, NOISE, found, objects);
    assert_true(objects >= 30);
    assert_true(found * 100 >= objects * 90);
}

#define TESTS(X)                      \
    X(test_missing_model_is_one_line) \
    X(test_matches_onnxruntime)       \
    X(test_rendered_frames)           \
    X(test_coarse_passes)             \
    X(test_large_noisy_frames)
DUET_TEST_MAIN_FIXTURES(TESTS, setup, teardown, NULL, NULL)
