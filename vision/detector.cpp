// detector: see detector.h. C++17 over OpenCV 4.6 DNN; the maths is in vgeom.c.
#include "detector.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/core/utils/logger.hpp>
#include <opencv2/dnn.hpp>
#include <opencv2/imgproc.hpp>

extern "C" {
#include "vgeom.h"
}

namespace {

double ms_since(std::chrono::steady_clock::time_point t0)
{
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
}

void put_err(char *err, int len, const std::string &msg)
{
    if (err && len > 0)
        std::snprintf(err, (size_t)len, "%s", msg.c_str());
}

std::string first_line(const std::string &s)
{
    std::string t = s;
    size_t p = t.find('\n');
    if (p != std::string::npos)
        t = t.substr(0, p);
    return t;
}

} // namespace

// One network pass: a model at its static input size.
struct pass_t {
    cv::dnn::Net net;
    std::string model;
    int in_w = 0, in_h = 0;
    int rows = 0, n = 0;
    cv::Mat canvas;     // letterboxed input (only when the crop is scaled or padded)
    cv::Mat blob;
};

struct detector {
    detector_params_t p;
    pass_t pass[1 + DETECTOR_MAX_COARSE]; // the main pass, then the coarser ones in use
    double min_px[1 + DETECTOR_MAX_COARSE]; // px (source frame): each pass's smallest box kept
    int npass = 1;
    int nc = 0;
    cv::Mat gray;
    std::vector<detector_box_t> boxes;
    std::vector<char> changed;   // per kept result: its class was changed by the depth
};

extern "C" void detector_params_from_config(const duet_config_t *cfg, detector_params_t *p)
{
    std::memset(p, 0, sizeof *p);
    std::snprintf(p->model, sizeof p->model, "%s", cfg->detector.model);
    p->input_w = cfg->detector.input_width;
    p->input_h = cfg->detector.input_height;
    const char *cmodel[DETECTOR_MAX_COARSE] = {cfg->detector.model2, cfg->detector.model3};
    const int cw[DETECTOR_MAX_COARSE] = {cfg->detector.input2_width, cfg->detector.input3_width};
    const int ch[DETECTOR_MAX_COARSE] = {cfg->detector.input2_height, cfg->detector.input3_height};
    const double cmin[DETECTOR_MAX_COARSE] = {cfg->detector.min2_px, cfg->detector.min3_px};
    for (int k = 0; k < DETECTOR_MAX_COARSE; k++) {
        detector_coarse_t &c = p->coarse[k];
        std::snprintf(c.model, sizeof c.model, "%s", cmodel[k]);
        c.input_w = cw[k];
        c.input_h = ch[k];
        c.min_px = cmin[k];
    }
    p->roi_x = cfg->detector.roi_x;
    p->roi_y = cfg->detector.roi_y;
    p->roi_w = cfg->detector.roi_w;
    p->roi_h = cfg->detector.roi_h;
    for (int k = 0; k < DETECTOR_MAX_CLASSES; k++)
        p->score[k] = k < 3 ? (float)cfg->detector.score[k] : 0.5f;
    p->nms_iou = (float)cfg->detector.nms_iou;
    p->max_det = cfg->detector.max_detections;
    p->threads = cfg->detector.threads;
    p->refine = cfg->detector.refine;
    p->fx = cfg->camera.fx;
    p->fy = cfg->camera.fy;
    p->cx = cfg->camera.cx;
    p->cy = cfg->camera.cy;
    p->depth_scale = cfg->camera.depth_scale;
    // Eq. 19: camera -> right base -> left base.
    p->base_left_from_cam = tf_mul(cfg->cell.left_from_right, cfg->cell.right_from_camera);
}

namespace {

// Loads `path` at its static in_w x in_h input into ps; a dry run finds the output
// layout and fails here, not on the first frame, on a graph OpenCV 4.6 cannot run (an
// export without the stride fix). Returns false with a one-line reason in err.
bool load_pass(pass_t &ps, const char *path, int in_w, int in_h, char *err, int err_len)
{
    if (in_w < 32 || in_h < 32 || in_w % 32 || in_h % 32) {
        put_err(err, err_len, std::string("model ") + path + ": input size " + std::to_string(in_w) + "x" +
                                  std::to_string(in_h) + " is not a multiple of 32");
        return false;
    }
    FILE *f = std::fopen(path, "rb");
    if (!f) {
        put_err(err, err_len, std::string("model ") + path + ": cannot read the file (see models/README.md)");
        return false;
    }
    std::fclose(f);
    ps.model = path;
    ps.in_w = in_w;
    ps.in_h = in_h;
    try {
        ps.net = cv::dnn::readNetFromONNX(path);
        ps.net.setPreferableBackend(cv::dnn::DNN_BACKEND_OPENCV);
        ps.net.setPreferableTarget(cv::dnn::DNN_TARGET_CPU);
    } catch (const cv::Exception &e) {
        put_err(err, err_len, std::string("model ") + path + ": OpenCV cannot load it: " + first_line(e.what()));
        return false;
    }
    try {
        cv::Mat zero = cv::Mat::zeros(in_h, in_w, CV_8UC3);
        cv::Mat blob = cv::dnn::blobFromImage(zero, 1.0 / 255.0, cv::Size(in_w, in_h), cv::Scalar(), true, false);
        ps.net.setInput(blob);
        cv::Mat out = ps.net.forward();
        if (out.dims != 3 || out.size[0] != 1 || out.size[1] < 6) {
            put_err(err, err_len, std::string("model ") + path + ": output is not [1, 4 + nc + 1, N] (not a YOLOv8-OBB export)");
            return false;
        }
        ps.rows = out.size[1];
        ps.n = out.size[2];
        if (ps.rows - 5 > DETECTOR_MAX_CLASSES) {
            put_err(err, err_len, std::string("model ") + path + ": too many classes");
            return false;
        }
    } catch (const cv::Exception &e) {
        put_err(err, err_len, std::string("model ") + path +
                                  ": OpenCV cannot run it at " + std::to_string(in_w) + "x" + std::to_string(in_h) +
                                  " (input size not the model's static one, or an export without the graph fix of"
                                  " tools/train_detector.py): " +
                                  first_line(e.what()));
        return false;
    }
    return true;
}

} // namespace

extern "C" detector_t *detector_create(const detector_params_t *p, char *err, int err_len)
{
    if (!p) {
        put_err(err, err_len, "detector: no parameters");
        return nullptr;
    }
    detector *d = new detector();
    d->p = *p;
    if (d->p.max_det <= 0 || d->p.max_det > DETECTOR_MAX_DET)
        d->p.max_det = DETECTOR_MAX_DET;
    cv::setNumThreads(p->threads > 0 ? p->threads : 1);
    // Errors are reported as one line by the caller, not as OpenCV's log dump.
    cv::utils::logging::setLogLevel(cv::utils::logging::LOG_LEVEL_SILENT);
    if (!load_pass(d->pass[0], p->model, p->input_w, p->input_h, err, err_len)) {
        delete d;
        return nullptr;
    }
    d->min_px[0] = 0.0;
    for (int k = 0; k < DETECTOR_MAX_COARSE; k++) {
        const detector_coarse_t &c = p->coarse[k];
        if (!c.model[0])
            continue;
        const std::string key = "detector.model" + std::to_string(k + 2);
        pass_t &ps = d->pass[d->npass];
        if (!load_pass(ps, c.model, c.input_w, c.input_h, err, err_len)) {
            if (err && err_len > 0)
                put_err(err, err_len, std::string(err) + " [" + key + ", a coarser pass: \"\" turns it off]");
            delete d;
            return nullptr;
        }
        if (ps.rows != d->pass[0].rows) {
            put_err(err, err_len, std::string("model ") + c.model + ": its classes differ from " + p->model + "'s (" +
                                      key + " must be the same network at another input size)");
            delete d;
            return nullptr;
        }
        d->min_px[d->npass++] = c.min_px;
    }
    d->nc = d->pass[0].rows - 5;
    d->boxes.reserve(4096);
    return d;
}

extern "C" void detector_destroy(detector_t *d)
{
    delete d;
}

extern "C" int detector_num_classes(const detector_t *d)
{
    return d ? d->nc : 0;
}

extern "C" void detector_set_intrinsics(detector_t *d, double fx, double fy, double cx, double cy,
                                        double depth_scale)
{
    if (!d || !(fx > 0.0) || !(fy > 0.0) || !std::isfinite(cx) || !std::isfinite(cy))
        return;
    d->p.fx = fx;
    d->p.fy = fy;
    d->p.cx = cx;
    d->p.cy = cy;
    if (depth_scale > 0.0)
        d->p.depth_scale = depth_scale;
}

extern "C" const detector_params_t *detector_params(const detector_t *d)
{
    return d ? &d->p : nullptr;
}

extern "C" void detector_letterbox(int roi_x, int roi_y, int roi_w, int roi_h, int in_w, int in_h,
                                   detector_letterbox_t *lb)
{
    double s = std::min((double)in_w / roi_w, (double)in_h / roi_h);
    lb->scale = s;
    lb->new_w = (int)std::lround(roi_w * s);
    lb->new_h = (int)std::lround(roi_h * s);
    // ultralytics LetterBox(center=True): half the padding on each side.
    lb->pad_x = std::lround((in_w - lb->new_w) / 2.0 - 0.1);
    lb->pad_y = std::lround((in_h - lb->new_h) / 2.0 - 0.1);
    lb->roi_x = roi_x;
    lb->roi_y = roi_y;
}

extern "C" int detector_decode(const float *out, int rows, int n, const float *score,
                               const detector_letterbox_t *lb, detector_box_t *boxes, int max)
{
    if (!out || !score || !lb || !boxes || rows < 6 || n <= 0 || max <= 0 || !(lb->scale > 0.0))
        return 0;
    int nc = rows - 5;
    const float *rcx = out, *rcy = out + n, *rw = out + 2 * n, *rh = out + 3 * n;
    const float *rang = out + (size_t)(4 + nc) * n;
    // The smallest threshold: a cheap first test per anchor.
    float tmin = 1.0f;
    for (int c = 0; c < nc; c++)
        tmin = std::min(tmin, score[c]);
    int cnt = 0;
    double inv = 1.0 / lb->scale;
    for (int i = 0; i < n && cnt < max; i++) {
        int best = 0;
        float bs = out[(size_t)4 * n + i];
        for (int c = 1; c < nc; c++) {
            float v = out[(size_t)(4 + c) * n + i];
            if (v > bs) {
                bs = v;
                best = c;
            }
        }
        if (!(bs >= tmin) || bs < score[best])
            continue;
        float w = rw[i], h = rh[i];
        if (!(w > 0.0f) || !(h > 0.0f) || !std::isfinite(rcx[i]) || !std::isfinite(rcy[i]) || !std::isfinite(rang[i]))
            continue;
        detector_box_t &b = boxes[cnt++];
        b.cls = best;
        b.score = bs;
        b.cx = (rcx[i] - lb->pad_x) * inv + lb->roi_x;
        b.cy = (rcy[i] - lb->pad_y) * inv + lb->roi_y;
        b.w = w * inv;
        b.h = h * inv;
        b.angle = rang[i];
    }
    return cnt;
}

extern "C" int detector_nms(detector_box_t *boxes, int n, float iou, int max_keep)
{
    if (!boxes || n <= 0 || max_keep <= 0)
        return 0;
    std::vector<detector_box_t> kept;
    int maxc = 0;
    for (int i = 0; i < n; i++)
        maxc = std::max(maxc, boxes[i].cls);
    std::vector<cv::RotatedRect> rects;
    std::vector<float> scores;
    std::vector<int> idx, map;
    for (int c = 0; c <= maxc; c++) {
        rects.clear();
        scores.clear();
        map.clear();
        for (int i = 0; i < n; i++) {
            if (boxes[i].cls != c)
                continue;
            rects.emplace_back(cv::Point2f((float)boxes[i].cx, (float)boxes[i].cy),
                               cv::Size2f((float)boxes[i].w, (float)boxes[i].h),
                               (float)(boxes[i].angle * 180.0 / M_PI));
            scores.push_back(boxes[i].score);
            map.push_back(i);
        }
        if (rects.empty())
            continue;
        idx.clear();
        cv::dnn::NMSBoxes(rects, scores, 0.0f, iou, idx);
        for (int k : idx)
            kept.push_back(boxes[map[k]]);
    }
    std::stable_sort(kept.begin(), kept.end(),
                     [](const detector_box_t &a, const detector_box_t &b) { return a.score > b.score; });
    int m = std::min((int)kept.size(), max_keep);
    for (int i = 0; i < m; i++)
        boxes[i] = kept[i];
    return m;
}

// Depth profile thresholds of detector_box_to_3d (depth quantised to 1 mm here).
#define NUT_BALL_DOME_MIN_M 0.001   // a ball's centre stands at least this above its ring
#define NUT_BALL_DOME_TOL_M 0.0015  // ... and within this of a sphere's dome
#define NUT_HOLE_MIN_M 0.002        // a nut's hole is at least this deeper than its top
#define BOLT_HEAD_MIN_M 0.0015      // a bolt's head stands at least this above its shank

// The result's image angle and base-frame yaw from an image angle, modulo the class's
// symmetry.
static void set_angle(const detector_params_t *p, double angle_img, int cls, detector_det_t *out)
{
    double period = vgeom_symmetry(cls);
    out->angle_img = vgeom_wrap_period(angle_img, period);
    out->yaw = vgeom_yaw_base(out->angle_img, &p->base_left_from_cam, period);
}

namespace {

// The frame detector_box_to_3d() measures in.
struct Planes {
    const uint8_t *gray;
    int gray_stride;
    const uint16_t *depth;
    int depth_stride, w, h;
};

// The image direction of the object's axis (bolt: long side, refined by the image's
// gradients; nut: the network's angle is not meaningful for a square label, the nut's
// outline is measured later).
double box_axis(const detector_params_t *p, const detector_box_t *box, const Planes &im)
{
    double axis = box->w >= box->h ? box->angle : box->angle + M_PI / 2;
    if (box->cls == VGEOM_NUT)
        axis = box->angle;
    if (p->refine && im.gray && box->cls == VGEOM_BOLT) {
        vgeom_obb_t ob = {box->cx, box->cy, box->w, box->h, box->angle};
        double a, coh;
        if (vgeom_axis_angle(im.gray, im.w, im.h, im.gray_stride, &ob, &a, &coh) == 0 && coh > 0.3 &&
            std::fabs(vgeom_wrap_period(a - axis, M_PI)) < 12.0 * M_PI / 180.0)
            axis = a;
    }
    return axis;
}

// A nut's yaw from its outline centred on (u, v), side px across corners: once, where
// its top face is when the depth tells, else at the box centre.
bool nut_yaw(const detector_params_t *p, const Planes &im, double u, double v, double side, detector_det_t *out)
{
    double a;
    if (!p->refine || !im.gray || vgeom_nut_angle(im.gray, im.w, im.h, im.gray_stride, u, v, side, &a) != 0)
        return false;
    set_angle(p, a, VGEOM_NUT, out);
    return true;
}

void nut_yaw_at_box(const detector_params_t *p, const Planes &im, const detector_box_t *box, int cls,
                    detector_det_t *out)
{
    if (cls == VGEOM_NUT)
        nut_yaw(p, im, box->cx, box->cy, 0.5 * (box->w + box->h), out);
}

// The depth profile of a round part (vgeom_centre_dome) settles nut against
// reference: a nut's centre is its hole, 2 mm and more deeper than the top face
// around it; a ball's centre is nearer than its flanks by what a sphere of the
// box's size gives (0.306 R on that ring); discs and pins have no hole.
// Eval: most nut false positives were balls, and M6 nuts were taken for references.
// Returns the class, with the yaw measured for a nut.
int settle_round(const detector_params_t *p, const Planes &im, const detector_box_t *box, double zs, double axis,
                 int cls, detector_det_t *out)
{
    bool round = std::max(box->w, box->h) <= 1.3 * std::min(box->w, box->h);
    if (!(p->refine && zs > 0.05 && (cls == VGEOM_NUT || (cls == VGEOM_REFERENCE && round)))) {
        nut_yaw_at_box(p, im, box, cls, out);
        return cls;
    }
    // Off the optical axis the camera sees a nut's side faces too: its top face
    // (whose outline gives the yaw) is displaced from the box centre
    // (the whole nut's) radially by the perspective of its height. Measure there.
    double side = 0.5 * (box->w + box->h);
    double zc = zs + vgeom_center_offset(VGEOM_NUT, vgeom_size(vgeom_size_px(VGEOM_NUT, box->w, box->h), p->fx, zs));
    double k = zc / zs;
    double ut = p->cx + (box->cx - p->cx) * k, vt = p->cy + (box->cy - p->cy) * k;
    double dome_m, R = 0.5 * side * zs / p->fx;
    if (vgeom_centre_dome(im.depth, im.w, im.h, im.depth_stride, ut, vt, side * k, p->depth_scale, &dome_m) == 0) {
        if (cls == VGEOM_NUT && dome_m >= NUT_BALL_DOME_MIN_M && std::fabs(dome_m - 0.306 * R) <= NUT_BALL_DOME_TOL_M)
            cls = VGEOM_REFERENCE;
        else if (cls == VGEOM_REFERENCE && dome_m <= -NUT_HOLE_MIN_M)
            cls = VGEOM_NUT;
    }
    out->box.cls = cls;
    set_angle(p, axis, cls, out);
    if (cls == VGEOM_NUT && !nut_yaw(p, im, ut, vt, side * k, out))
        nut_yaw_at_box(p, im, box, cls, out);
    return cls;
}

// No head standing above the shank: not a bolt but a pin (reference class).
// A bolt's head top is (across flats - d) / 2 above its shank's when level
// (2 mm for M6) and ~0.75 (across flats - d) when it rests on its tip (3 mm);
// 1.5 mm splits them from flat pins. Measuring the step against the tip cap
// too keeps short bolts, whose head reaches the middle, from being taken for
// pins (eval: bolt AP50 0.974 without the test, 0.986 against the middle
// alone, 0.993 now). Returns the class.
int check_pin(const detector_params_t *p, const Planes &im, const vgeom_obb_t *ob, double axis, int cls,
              detector_det_t *out)
{
    double step;
    if (cls == VGEOM_BOLT && p->refine &&
        vgeom_end_step(im.depth, im.w, im.h, im.depth_stride, ob, p->depth_scale, &step) == 0 &&
        step < BOLT_HEAD_MIN_M) {
        out->box.cls = VGEOM_REFERENCE;
        cls = VGEOM_REFERENCE;
        set_angle(p, axis, cls, out);
    }
    return cls;
}

// Size and position (camera and left base frame) of a part at depth zs.
void place(const detector_params_t *p, const Planes &im, const detector_box_t *box, const vgeom_obb_t *ob, int cls,
           double zs, detector_det_t *out)
{
    out->has_3d = 1;
    out->depth_m = (float)zs;
    double side_px = vgeom_size_px(cls, box->w, box->h);
    // A bolt's shank measured in the image beats the ISO ratio from the box width,
    // when it agrees with it within 35 %.
    double sw;
    if (cls == VGEOM_BOLT && p->refine && im.gray &&
        vgeom_shank_width(im.gray, im.w, im.h, im.gray_stride, ob, out->angle_img, &sw) == 0 &&
        std::fabs(sw - side_px) < 0.35 * side_px)
        side_px = sw;
    out->size = vgeom_size(side_px, p->fx, zs);
    double zc = zs + vgeom_center_offset(cls, out->size);
    vgeom_deproject(box->cx, box->cy, zc, p->fx, p->fy, p->cx, p->cy, out->xyz_cam);
    v3_t pb = tf_apply(p->base_left_from_cam, v3(out->xyz_cam[0], out->xyz_cam[1], out->xyz_cam[2]));
    out->xyz_base_left[0] = pb.x;
    out->xyz_base_left[1] = pb.y;
    out->xyz_base_left[2] = pb.z;
}

} // namespace

extern "C" void detector_box_to_3d(const detector_params_t *p, const detector_box_t *box,
                                   const uint8_t *gray, int gray_stride, const uint16_t *depth,
                                   int depth_stride, int w, int h, detector_det_t *out)
{
    std::memset(out, 0, sizeof *out);
    out->box = *box;
    const Planes im = {gray, gray_stride, depth, depth_stride, w, h};
    int cls = box->cls;
    double axis = box_axis(p, box, im);
    set_angle(p, axis, cls, out);
    vgeom_obb_t ob = {box->cx, box->cy, box->w, box->h, box->angle};
    double zs;
    if (!depth || vgeom_depth_robust(depth, w, h, depth_stride, &ob, cls, p->depth_scale, &zs) != 0) {
        nut_yaw_at_box(p, im, box, cls, out);
        return;
    }
    cls = settle_round(p, im, box, zs, axis, cls, out);
    cls = check_pin(p, im, &ob, axis, cls, out);
    place(p, im, box, &ob, cls, zs, out);
}

// Below this scale the letterbox averages (INTER_AREA): INTER_LINEAR reads only the 2x2
// source pixels nearest each output pixel, so at under half size it skips pixels and a
// large photo's sensor noise and thread lines come through un-averaged (held-out photos
// at 4x their size with noise: bolt / nut AP50 0.7265 / 0.6603 linear, 0.7824 / 0.7564
// area; models/README.md). Training photos are shrunk by PIL, which averages too.
#define AREA_BELOW_SCALE 0.5

namespace {

// Crop + letterbox + blob + forward of one pass; the output Mat stays valid until the
// pass runs again.
int forward(pass_t &ps, const detector_params_t &p, const uint8_t *bgr, int w, int h, int stride,
            detector_letterbox_t *lb, cv::Mat &o, double *pre_ms = nullptr)
{
    auto t0 = std::chrono::steady_clock::now();
    int rx = p.roi_x, ry = p.roi_y, rw = p.roi_w, rh = p.roi_h;
    if (rw <= 0 || rh <= 0) {
        rx = 0;
        ry = 0;
        rw = w;
        rh = h;
    }
    rx = std::max(0, std::min(rx, w - 1));
    ry = std::max(0, std::min(ry, h - 1));
    rw = std::min(rw, w - rx);
    rh = std::min(rh, h - ry);
    detector_letterbox(rx, ry, rw, rh, ps.in_w, ps.in_h, lb);
    cv::Mat frame(h, w, CV_8UC3, const_cast<uint8_t *>(bgr), (size_t)stride);
    cv::Mat crop = frame(cv::Rect(rx, ry, rw, rh));
    if (lb->new_w == ps.in_w && lb->new_h == ps.in_h && lb->scale == 1.0) {
        cv::dnn::blobFromImage(crop, ps.blob, 1.0 / 255.0, cv::Size(ps.in_w, ps.in_h), cv::Scalar(), true, false);
    } else {
        ps.canvas.create(ps.in_h, ps.in_w, CV_8UC3);
        ps.canvas.setTo(cv::Scalar(114, 114, 114));
        cv::Mat dst = ps.canvas(cv::Rect((int)lb->pad_x, (int)lb->pad_y, lb->new_w, lb->new_h));
        cv::resize(crop, dst, dst.size(), 0, 0, lb->scale < AREA_BELOW_SCALE ? cv::INTER_AREA : cv::INTER_LINEAR);
        cv::dnn::blobFromImage(ps.canvas, ps.blob, 1.0 / 255.0, cv::Size(ps.in_w, ps.in_h), cv::Scalar(), true, false);
    }
    if (pre_ms)
        *pre_ms += ms_since(t0);
    ps.net.setInput(ps.blob);
    o = ps.net.forward();
    if (o.dims != 3 || o.size[1] != ps.rows || !o.isContinuous())
        return -1;
    return 0;
}

} // namespace

extern "C" int detector_forward_raw(detector_t *d, const uint8_t *bgr, int w, int h, int stride, float *out,
                                    int max_floats, int *rows, int *n)
{
    if (!d || !bgr || !out || w <= 0 || h <= 0 || stride < 3 * w)
        return -1;
    try {
        detector_letterbox_t lb;
        cv::Mat o;
        if (forward(d->pass[0], d->p, bgr, w, h, stride, &lb, o) != 0)
            return -1;
        int total = o.size[1] * o.size[2];
        if (total > max_floats)
            return -1;
        std::memcpy(out, o.ptr<float>(), sizeof(float) * (size_t)total);
        if (rows)
            *rows = o.size[1];
        if (n)
            *n = o.size[2];
        return 0;
    } catch (const cv::Exception &) {
        return -1;
    }
}

extern "C" int detector_run(detector_t *d, const uint8_t *bgr, int w, int h, int stride,
                            const uint16_t *depth, int depth_stride, detector_det_t *out, int max,
                            detector_timing_t *timing)
{
    if (!d || !bgr || !out || w <= 0 || h <= 0 || stride < 3 * w || max < 0)
        return -1;
    if (depth && depth_stride < w)
        return -1;
    auto t0 = std::chrono::steady_clock::now();
    const detector_params_t &p = d->p;
    cv::Mat frame(h, w, CV_8UC3, const_cast<uint8_t *>(bgr), (size_t)stride);
    try {
        // Each pass decodes into source-frame pixels; one NMS over all of them keeps the
        // best box of a part that several passes found.
        double pre = 0.0;
        int nb = 0;
        for (int k = 0; k < d->npass; k++) {
            pass_t &ps = d->pass[k];
            detector_letterbox_t lb;
            cv::Mat o;
            if (forward(ps, p, bgr, w, h, stride, &lb, o, &pre) != 0)
                return -1;
            d->boxes.resize((size_t)nb + (size_t)o.size[2]);
            int got = detector_decode(o.ptr<float>(), ps.rows, o.size[2], p.score, &lb, d->boxes.data() + nb, o.size[2]);
            // A coarser pass sees parts smaller: it answers only for those larger than the
            // finer passes were trained on (its small boxes are their parts again, found worse).
            const size_t first = (size_t)nb;
            for (int i = 0; i < got; i++) {
                const detector_box_t b = d->boxes[first + (size_t)i];
                if (std::min(b.w, b.h) >= d->min_px[k])
                    d->boxes[(size_t)nb++] = b;
            }
        }
        auto t2 = std::chrono::steady_clock::now();
        if (timing) {
            timing->pre_ms = pre;
            timing->infer_ms = std::chrono::duration<double, std::milli>(t2 - t0).count() - pre;
        }
        nb = detector_nms(d->boxes.data(), nb, p.nms_iou, std::min(max, p.max_det));
        const uint8_t *gptr = nullptr;
        int gstride = 0;
        if (p.refine && nb > 0) {
            cv::cvtColor(frame, d->gray, cv::COLOR_BGR2GRAY);
            gptr = d->gray.ptr<uint8_t>();
            gstride = (int)d->gray.step[0];
        }
        for (int i = 0; i < nb; i++)
            detector_box_to_3d(&p, &d->boxes[(size_t)i], gptr, gstride, depth, depth_stride, w, h, &out[i]);
        d->changed.assign((size_t)nb, 0);
        // A box whose class the depth changed (a bolt without a head, a nut with a
        // dome, a reference with a hole) may repeat a box the network gave that class
        // at the same place: keep one (the list is sorted by score).
        // Of two such, the better scored stays (NMS already separated the network's own).
        int m = 0;
        for (int i = 0; i < nb; i++) {
            bool changed = out[i].box.cls != d->boxes[(size_t)i].cls, dup = false;
            for (int j = 0; j < m && !dup; j++)
                dup = (changed || d->changed[(size_t)j]) && out[j].box.cls == out[i].box.cls &&
                      std::hypot(out[j].box.cx - out[i].box.cx, out[j].box.cy - out[i].box.cy) <
                          0.5 * std::min(out[i].box.w, out[i].box.h);
            if (!dup) {
                d->changed[(size_t)m] = changed;
                out[m++] = out[i];
            }
        }
        nb = m;
        if (timing)
            timing->post_ms = ms_since(t2);
        return nb;
    } catch (const cv::Exception &) {
        return -1;
    }
}
