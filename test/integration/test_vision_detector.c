/* duet-detector over LCM: after "ready duet-detector" it decodes CAMERA frames (JPEG
 * colour + 16-bit PNG depth, as duet-sim sends them) and publishes DETECTIONS
 * stamped with the source frame's utime and seq; a corrupt frame is rejected without
 * harm; a missing model or a broken source is one line and exit status 2. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
#include <stdint.h>
#include <cmocka.h>

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <lcm/lcm.h>

#include "duet_detection_list_t.h"
#include "duet_heartbeat_t.h"
#include "duet_image_t.h"
#include "harness/harness.h"
#include "harness/test_main.h"

#define DATA "test/data/vision"

static uint8_t *slurp(const char *path, int *len)
{
    size_t n = 0;
    uint8_t *b = (uint8_t *)harness_read_file(path, &n);
    *len = (int)n;
    return b;
}

typedef struct {
    int got;
    int64_t want_utime, want_seq;
    int num, bolts, nuts;
    int64_t other;   /* lists for other frames */
    double z_min, z_max;
    int hb_ok;
} ctx_t;

static void on_det(const lcm_recv_buf_t *rb, const char *ch, const duet_detection_list_t *m, void *user)
{
    (void)rb;
    (void)ch;
    ctx_t *c = user;
    if (m->frame_utime != c->want_utime || m->frame_seq != c->want_seq) {
        c->other++;
        return;
    }
    c->got = 1;
    c->num = m->num;
    c->bolts = c->nuts = 0;
    c->z_min = 1e9;
    c->z_max = -1e9;
    for (int i = 0; i < m->num; i++) {
        c->bolts += m->detections[i].cls == DUET_DETECTION_T_CLASS_BOLT;
        c->nuts += m->detections[i].cls == DUET_DETECTION_T_CLASS_NUT;
        if (m->detections[i].cls != DUET_DETECTION_T_CLASS_REFERENCE) {
            c->z_min = fmin(c->z_min, m->detections[i].xyz_base_left[2]);
            c->z_max = fmax(c->z_max, m->detections[i].xyz_base_left[2]);
        }
    }
}

static void on_hb(const lcm_recv_buf_t *rb, const char *ch, const duet_heartbeat_t *m, void *user)
{
    (void)rb;
    (void)ch;
    ctx_t *c = user;
    if (!strcmp(m->process, "duet-detector") && m->state == DUET_HEARTBEAT_T_OK)
        c->hb_ok = 1;
}

static int done_got(void *p) { return ((ctx_t *)p)->got; }
static int done_hb(void *p) { return ((ctx_t *)p)->hb_ok; }

static void publish_frame(lcm_t *lcm, uint8_t *jpg, int jl, uint8_t *png, int dl, int64_t utime, int64_t seq)
{
    duet_image_t m;
    memset(&m, 0, sizeof m);
    m.utime = utime;
    m.seq = seq;
    m.width = 640;
    m.height = 480;
    m.fx = m.fy = 602.063;
    m.cx = 317.316;
    m.cy = 243.314;
    m.color_encoding = DUET_IMAGE_T_COLOR_JPEG;
    m.color_size = jl;
    m.color = jpg;
    m.depth_encoding = DUET_IMAGE_T_DEPTH_Z16_PNG;
    m.depth_scale = 0.001;
    m.depth_size = dl;
    m.depth = png;
    duet_image_t_publish(lcm, "CAMERA", &m);
}

static void test_camera_to_detections(void **state)
{
    (void)state;
    int jl = 0, dl = 0;
    uint8_t *jpg = slurp(DATA "/images/000000.jpg", &jl);
    uint8_t *png = slurp(DATA "/depth/000000.png", &dl);
    assert_non_null(jpg);
    assert_non_null(png);
    /* How many nuts and bolts the frame clearly holds. */
    FILE *f = fopen(DATA "/truth/000000.txt", "r");
    assert_non_null(f);
    char line[256];
    int want_parts = 0;
    while (fgets(line, sizeof line, f)) {
        int cls, metric;
        double u, v, x, y, z, yaw, size, vis;
        if (line[0] != '#' && sscanf(line, "%d %d %lf %lf %lf %lf %lf %lf %lf %lf", &cls, &metric, &u, &v, &x, &y, &z,
                                     &yaw, &size, &vis) == 10 && cls != 2 && vis >= 0.95)
            want_parts++;
    }
    fclose(f);

    lcm_t *lcm = lcm_create(NULL);
    assert_non_null(lcm);
    ctx_t c;
    memset(&c, 0, sizeof c);
    duet_detection_list_t_subscribe(lcm, "DETECTIONS", on_det, &c);
    duet_heartbeat_t_subscribe(lcm, "HEARTBEAT", on_hb, &c);
    const char *argv[] = {harness_bin("duet-detector"), "--config", "config/sim.conf", NULL};
    harness_proc_t *p = harness_spawn(argv, "ready duet-detector", 20000000);
    assert_non_null(p);

    /* A corrupt frame first: rejected, the process lives on. */
    uint8_t junk[100];
    memset(junk, 0xAB, sizeof junk);
    publish_frame(lcm, junk, sizeof junk, png, dl, 1, 1);
    harness_pump(lcm, NULL, NULL, 300000);

    /* The real frame, re-sent until its detections come back (udpm may drop a big
     * datagram while the receiver starts). */
    c.want_utime = 1234567890123LL;
    c.want_seq = 42;
    for (int tries = 0; tries < 10 && !c.got; tries++) {
        publish_frame(lcm, jpg, jl, png, dl, c.want_utime, c.want_seq);
        harness_pump(lcm, done_got, &c, 1000000);
    }
    assert_true(c.got);
    print_message("DETECTIONS for seq 42: %d (bolts %d, nuts %d; %d clear parts in the frame); z %.3f..%.3f m\n", c.num,
                  c.bolts, c.nuts, want_parts, c.z_min, c.z_max);
    assert_true(c.bolts + c.nuts >= want_parts - 1);
    /* Parts lie on the table (z = 0 in the left base): centres a few mm above it. */
    assert_true(c.z_min > -0.005 && c.z_max < 0.02);
    assert_true(harness_pump(lcm, done_hb, &c, 3000000) == 0);
    assert_true(harness_saw_line(p, "rejected"));

    harness_signal(p, 15);
    assert_int_equal(harness_wait_exit(p, 5000000), 0);
    lcm_destroy(lcm);
    free(jpg);
    free(png);
}

/* duet-detector with the shipped config and `option value`: exits 2, saying `line`. */
static void exits_2(const char *option, const char *value, const char *option2, const char *value2,
                    const char *line)
{
    const char *argv[] = {harness_bin("duet-detector"), "--config", "config/sim.conf", option, value,
                          option2, value2, NULL};
    harness_proc_t *p = harness_spawn(argv, NULL, 0);
    assert_non_null(p);
    assert_int_equal(harness_wait_exit(p, 10000000), 2);
    assert_true(harness_saw_line(p, line));
}

static void test_bad_model_and_source(void **state)
{
    (void)state;
    exits_2("--model", "models/none.onnx", NULL, NULL, "models/none.onnx: cannot read the file");
    exits_2("--source", "images", "--source-path", "/nonexistent/dir", "/nonexistent/dir");
    exits_2("--source", "video", "--source-path", "config/sim.conf", "cannot open it as a video file");
}

static void test_images_folder_source(void **state)
{
    (void)state;
    /* The committed frames as a folder source with their depth: one list per frame. */
    lcm_t *lcm = lcm_create(NULL);
    assert_non_null(lcm);
    const char *argv[] = {harness_bin("duet-detector"), "--config", "config/sim.conf", "--source", "images",
                          "--source-path", DATA "/images", "--depth-path", DATA "/depth", "--print", NULL};
    harness_proc_t *p = harness_spawn(argv, "ready duet-detector", 20000000);
    assert_non_null(p);
    assert_int_equal(harness_wait_exit(p, 30000000), 0);
    assert_true(harness_saw_line(p, "frame 0:"));
    assert_true(harness_saw_line(p, "bolt") || harness_saw_line(p, "nut"));
    lcm_destroy(lcm);
}

#define TESTS(X)                 \
    X(test_bad_model_and_source) \
    X(test_camera_to_detections) \
    X(test_images_folder_source)
DUET_TEST_MAIN(TESTS) /* the harness stops what it started at exit */
