/* detector decoding and NMS on crafted head outputs: layout [4 + nc + 1][N], per-class
 * thresholds, angles across [-pi/4, 3pi/4), letterbox and crop mapping, rotated NMS
 * of overlapping boxes (same class merged, other classes and crossing thin boxes
 * kept), non-finite values rejected. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "vision/detector.h"
#include "harness/test_main.h"

#define NC 3
#define ROWS (4 + NC + 1)
#define N 64

static float out[ROWS * N];

static void set_anchor(int i, float cx, float cy, float w, float h, int cls, float score, float ang)
{
    out[0 * N + i] = cx;
    out[1 * N + i] = cy;
    out[2 * N + i] = w;
    out[3 * N + i] = h;
    for (int c = 0; c < NC; c++)
        out[(4 + c) * N + i] = c == cls ? score : 0.01f;
    out[(4 + NC) * N + i] = ang;
}

static void clear(void)
{
    memset(out, 0, sizeof out);
    for (int i = 0; i < N; i++)
        set_anchor(i, 10, 10, 5, 5, 0, 0.0f, 0.0f);
}

static void test_letterbox(void **state)
{
    (void)state;
    detector_letterbox_t lb;
    detector_letterbox(0, 0, 640, 480, 640, 480, &lb);
    assert_true(lb.scale == 1.0 && lb.pad_x == 0 && lb.pad_y == 0 && lb.new_w == 640 && lb.new_h == 480);
    /* 640x480 into 320x320: scale 0.5, 40 px of padding above and below. */
    detector_letterbox(0, 0, 640, 480, 320, 320, &lb);
    assert_true(lb.scale == 0.5 && lb.new_w == 320 && lb.new_h == 240 && lb.pad_x == 0 && lb.pad_y == 40);
    /* A crop: offsets carried. */
    detector_letterbox(64, 48, 512, 384, 512, 384, &lb);
    assert_true(lb.scale == 1.0 && lb.roi_x == 64 && lb.roi_y == 48);
}

static void test_decode_thresholds_and_mapping(void **state)
{
    (void)state;
    clear();
    set_anchor(3, 100, 50, 40, 12, 0, 0.9f, 0.3f);   /* bolt */
    set_anchor(7, 200, 150, 14, 14, 1, 0.55f, 0.0f); /* nut, below its 0.6 threshold */
    set_anchor(9, 300, 40, 14, 14, 1, 0.65f, 0.1f);  /* nut, above */
    set_anchor(11, 30, 30, 10, 10, 2, 0.35f, 0.0f);  /* reference, above 0.3 */
    float thr[NC] = {0.5f, 0.6f, 0.3f};
    detector_letterbox_t lb;
    detector_letterbox(0, 0, 640, 480, 320, 320, &lb);   /* scale 0.5, pad_y 40 */
    detector_box_t b[N];
    int n = detector_decode(out, ROWS, N, thr, &lb, b, N);
    assert_int_equal(n, 3);
    assert_int_equal(b[0].cls, 0);
    assert_true(fabs(b[0].cx - 200.0) < 1e-9 && fabs(b[0].cy - 20.0) < 1e-9);
    assert_true(fabs(b[0].w - 80.0) < 1e-9 && fabs(b[0].h - 24.0) < 1e-9);
    assert_true(fabs(b[0].angle - 0.3) < 1e-6);
    assert_true(fabs(b[0].score - 0.9f) < 1e-6);
    assert_int_equal(b[1].cls, 1);
    assert_true(fabs(b[1].cx - 600.0) < 1e-9 && fabs(b[1].cy - 0.0) < 1e-9);
    assert_int_equal(b[2].cls, 2);
    /* With a crop, boxes shift by its origin. */
    detector_letterbox(64, 48, 512, 384, 512, 384, &lb);
    n = detector_decode(out, ROWS, N, thr, &lb, b, N);
    assert_true(fabs(b[0].cx - 164.0) < 1e-9 && fabs(b[0].cy - 98.0) < 1e-9);
    /* max bounds the output. */
    assert_int_equal(detector_decode(out, ROWS, N, thr, &lb, b, 1), 1);
    /* Bad arguments. */
    assert_int_equal(detector_decode(NULL, ROWS, N, thr, &lb, b, N), 0);
    assert_int_equal(detector_decode(out, 5, N, thr, &lb, b, N), 0);
}

static void test_decode_angles_full_range(void **state)
{
    (void)state;
    clear();
    float thr[NC] = {0.5f, 0.5f, 0.5f};
    /* N angles spread over [-pi/4, 3pi/4): each comes back unchanged and maps to the
     * RotatedRect the NMS uses (tested below through overlaps). */
    for (int i = 0; i < N; i++) {
        float a = (float)(-M3D_PI / 4 + M3D_PI * i / N);
        set_anchor(i, 20.0f + 9.0f * i, 100, 30, 8, 0, 0.8f, a);
    }
    detector_letterbox_t lb;
    detector_letterbox(0, 0, 640, 480, 640, 480, &lb);
    detector_box_t b[N];
    int n = detector_decode(out, ROWS, N, thr, &lb, b, N);
    assert_int_equal(n, N);
    for (int i = 0; i < N; i++) {
        float a = (float)(-M3D_PI / 4 + M3D_PI * i / N);
        assert_true(fabs(b[i].angle - a) < 1e-6);
        assert_true(b[i].angle >= -M3D_PI / 4 - 1e-6 && b[i].angle < 3 * M3D_PI / 4);
    }
}

static void test_decode_rejects_nonfinite(void **state)
{
    (void)state;
    clear();
    float thr[NC] = {0.5f, 0.5f, 0.5f};
    set_anchor(0, NAN, 10, 10, 10, 0, 0.9f, 0);
    set_anchor(1, 10, 10, -3, 10, 0, 0.9f, 0);
    set_anchor(2, 10, 10, 10, 10, 0, 0.9f, INFINITY);
    set_anchor(3, 10, 10, 10, 10, 0, NAN, 0);
    set_anchor(4, 10, 10, 10, 10, 0, 0.9f, 0);
    detector_letterbox_t lb;
    detector_letterbox(0, 0, 640, 480, 640, 480, &lb);
    detector_box_t b[N];
    assert_int_equal(detector_decode(out, ROWS, N, thr, &lb, b, N), 1);
}

static detector_box_t mk(int cls, float score, double cx, double cy, double w, double h, double ang)
{
    detector_box_t b;
    b.cls = cls;
    b.score = score;
    b.cx = cx;
    b.cy = cy;
    b.w = w;
    b.h = h;
    b.angle = ang;
    return b;
}

static void test_rotated_nms(void **state)
{
    (void)state;
    detector_box_t b[8];
    /* Two overlapping bolts (same place, 5 deg apart): one kept, the better. */
    b[0] = mk(0, 0.7f, 100, 100, 40, 10, 0.50);
    b[1] = mk(0, 0.9f, 101, 100, 40, 10, 0.50 + 5 * M3D_PI / 180);
    /* The same box seen with w and h swapped and the angle turned 90 deg is the same
     * rectangle: suppressed too. */
    b[2] = mk(0, 0.8f, 100, 100, 10, 40, 0.50 + M3D_PI / 2);
    /* A nut on top of the bolt: another class, kept. */
    b[3] = mk(1, 0.6f, 100, 100, 14, 14, 0);
    /* Two thin bolts crossing at 90 deg: IoU small, both kept. */
    b[4] = mk(0, 0.85f, 300, 300, 50, 8, 0.0);
    b[5] = mk(0, 0.84f, 300, 300, 50, 8, M3D_PI / 2 - 0.01);
    /* Far away nuts: kept. */
    b[6] = mk(1, 0.95f, 500, 50, 14, 14, 0);
    b[7] = mk(1, 0.5f, 530, 50, 14, 14, 0);
    int n = detector_nms(b, 8, 0.3f, 16);
    assert_int_equal(n, 6);
    /* Sorted by score. */
    for (int i = 1; i < n; i++)
        assert_true(b[i - 1].score >= b[i].score);
    int saw_best_bolt = 0, saw_07 = 0, saw_08 = 0;
    for (int i = 0; i < n; i++) {
        if (b[i].cls == 0 && fabs(b[i].score - 0.9f) < 1e-6) saw_best_bolt = 1;
        if (fabs(b[i].score - 0.7f) < 1e-6) saw_07 = 1;
        if (fabs(b[i].score - 0.8f) < 1e-6) saw_08 = 1;
    }
    assert_true(saw_best_bolt && !saw_07 && !saw_08);
    /* max_keep. */
    detector_box_t c[3] = {mk(1, 0.9f, 10, 10, 5, 5, 0), mk(1, 0.8f, 50, 10, 5, 5, 0), mk(1, 0.7f, 90, 10, 5, 5, 0)};
    assert_int_equal(detector_nms(c, 3, 0.3f, 2), 2);
    assert_true(c[0].score > c[1].score);
    assert_int_equal(detector_nms(c, 0, 0.3f, 2), 0);
}

#define TESTS(X)                          \
    X(test_letterbox)                     \
    X(test_decode_thresholds_and_mapping) \
    X(test_decode_angles_full_range)      \
    X(test_decode_rejects_nonfinite)      \
    X(test_rotated_nms)
DUET_TEST_MAIN(TESTS)
