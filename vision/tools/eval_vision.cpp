// duet-eval-vision: accuracy of the detector on a rendered held-out set
// (duet-export-dataset output: images/, depth/, labels/, truth/).
//
//   duet-eval-vision [--config PATH] [--model PATH] [--limit N] [--jpeg Q] [--depth-noise] DIR
//   duet-eval-vision --yolo [--config PATH] [--model PATH] [--limit N] [--zoom Z] DIR
//
// --yolo: DIR is a folder in ultralytics' layout (images/ with sub-folders allowed,
// labels/ with the same relative names, data.yaml naming the classes), e.g. real
// photographs, evaluated without depth at their own scale (duet-detector letterboxes a
// larger frame into its input). Classes are matched by name (bolt or screw, nut);
// labels are OBB corners (`cls x1 y1 .. x4 y4`) or plain boxes (`cls cx cy w h`),
// normalised. A label whose box is axis-aligned (a plain box, or corners of one) is
// matched against the bounding box of a detection's oriented box: a diagonal bolt's
// axis-aligned label holds its oriented box with an IoU well under 0.5. Last line:
// EVAL vision_photos map50_bolt=... map50_nut=... precision_bolt=... recall_bolt=...
// precision_nut=... recall_nut=... images=... (and zoom=Z with --zoom).
// --zoom Z (--yolo): each photo's central 1/Z by 1/Z is evaluated instead, as the
// photo taken Z times closer (the detector's letterbox scales it up; parts Z times the
// size): how the detector holds up to a camera nearer the table than the photos' one.
// A label cut by the crop is kept clipped when axis-aligned and 60 % of it remains,
// else it becomes a difficult part (below).
//
// --jpeg Q first passes each colour frame through duet-sim's CAMERA encoder
// (src/render/codec.h) at quality Q and decodes it as duet-detector does: the accuracy the
// detector has in the simulated cell. The EVAL line says input=jpegQ then, else png or
// jpg (the files as they are).
// --depth-noise passes each depth frame through the D415 error model with the config's
// sim.depth_* figures (render.h: render_depth_d415; frame i's noise seed is i): the
// depth rules under realistic depth. The EVAL line says depth=d415 then (else ideal).
//
// mAP50 per class: rotated-box IoU >= 0.5 against the labels (cv::rotatedRectangle-
// Intersection), every detection with score >= 0.01 ranked by score over the whole
// set (ultralytics' val ranks from 0.001), AP as the area under
// the all-point interpolated precision-recall curve (VOC 2010+ / COCO style).
// 3-D errors over the true positives of bolts and nuts at the config's operating
// thresholds (detector.score_*): centroid (3-D distance in the
// left base frame to the object's true centre), yaw (modulo the class symmetry),
// size (nut across flats, bolt shank diameter).
// Parts in view that carry no label (under 45% visible, or cut by the frame's border)
// are "difficult" (difficult/, as in PASCAL VOC): a detection that matches no label
// but lies on one is ignored, neither a true nor a false positive.
// Last line: EVAL vision map50_bolt=... map50_nut=... centroid_mm=... yaw_deg=... size_mm=...
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <fstream>
#include <map>
#include <sstream>
#include <sys/stat.h>
#include <string>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "detector.h"

extern "C" {
#include "common/args.h"
#include "common/config.h"
#include "common/log.h"
#include "render/codec.h"
#include "render/render.h"
#include "vgeom.h"
}

namespace {

struct Truth {
    int cls = 0, metric = 0;
    double u = 0, v = 0, x = 0, y = 0, z = 0, yaw = 0, size = 0, vis = 0;
    cv::RotatedRect rect;
    bool used = false;
    bool axis_aligned = false;   // --yolo: an axis-aligned label (see the top of this file)
};

struct Scored {
    float score;
    bool tp;
};

double iou(const cv::RotatedRect &a, const cv::RotatedRect &b)
{
    std::vector<cv::Point2f> pts;
    int r = cv::rotatedRectangleIntersection(a, b, pts);
    if (r == cv::INTERSECT_NONE || pts.size() < 3)
        return 0.0;
    std::vector<cv::Point2f> hull;
    cv::convexHull(pts, hull);
    double inter = cv::contourArea(hull);
    double uni = (double)a.size.area() + (double)b.size.area() - inter;
    return uni > 0 ? inter / uni : 0.0;
}

double average_precision(std::vector<Scored> &d, int npos)
{
    if (npos == 0)
        return std::nan("");
    std::sort(d.begin(), d.end(), [](const Scored &a, const Scored &b) { return a.score > b.score; });
    std::vector<double> prec, rec;
    int tp = 0, fp = 0;
    for (const Scored &s : d) {
        (s.tp ? tp : fp)++;
        prec.push_back((double)tp / (tp + fp));
        rec.push_back((double)tp / npos);
    }
    // All-point interpolation: precision envelope, area under it.
    double ap = 0, prev_r = 0;
    for (size_t i = 0; i < prec.size(); i++) {
        double pmax = 0;
        for (size_t j = i; j < prec.size(); j++)
            pmax = std::max(pmax, prec[j]);
        ap += (rec[i] - prev_r) * pmax;
        prev_r = rec[i];
    }
    return ap;
}

struct Stat {
    std::vector<double> v;
    double mean() const
    {
        double s = 0;
        for (double x : v)
            s += x;
        return v.empty() ? std::nan("") : s / v.size();
    }
    double pct(double p) const
    {
        if (v.empty())
            return std::nan("");
        std::vector<double> t = v;
        std::sort(t.begin(), t.end());
        return t[std::min(t.size() - 1, (size_t)(p * (t.size() - 1) + 0.5))];
    }
    double max() const { return v.empty() ? std::nan("") : *std::max_element(v.begin(), v.end()); }
};

// The whole evaluation: what every frame adds.
struct Eval {
    std::vector<Scored> scored[3];
    int npos[3] = { 0, 0, 0 };
    Stat centroid, yaw_bolt, yaw_nut, size_bolt, size_nut, size_all, infer;
    int images = 0, ignored = 0;
    bool depth_noise = false;
    float op_thr[DETECTOR_MAX_CLASSES];
    bool debug = std::getenv("EVAL_DEBUG") != nullptr;
};

// One frame of the set: its pixels, depth, labels, truth and difficult parts.
struct Sample {
    char name[256];
    cv::Mat bgr, depth;
    std::vector<Truth> truth;
    std::vector<cv::Vec3d> difficult;   // u, v, radius px
};

struct Options {
    const char *cfg_path = nullptr, *model = nullptr, *dir = nullptr;
    int limit = 0, jpeg_q = 0;   // --jpeg Q: each frame through duet-sim's CAMERA encoder first
    int yolo = 0;                // --yolo: DIR in ultralytics' layout, no depth
    int depth_noise = 0;         // --depth-noise: depth through render_depth_d415 first
    double zoom = 1.0;           // --zoom Z: the central 1/Z of each photo (--yolo)
    const duet_config_t *cfg = nullptr;
};

// The command line (common/args.h). Returns true with status set when main should exit.
bool parse_options(int argc, char **argv, Options &o, int &status)
{
    int npos = 0;
    const args_opt_t opts[] = {
        { "--config", ARGS_STRING, &o.cfg_path, "PATH", "configuration file", 0, 0, nullptr, nullptr },
        { "--model", ARGS_STRING, &o.model, "PATH", "ONNX model (detector.model)", 0, 0, nullptr, nullptr },
        { "--limit", ARGS_INT, &o.limit, "N", "only the first N images (0: all)", 0, 2147483647.0, nullptr, nullptr },
        { "--jpeg", ARGS_INT, &o.jpeg_q, "Q", "pass each frame through CAMERA's JPEG at quality Q first", 0, 100,
          nullptr, nullptr },
        { "--depth-noise", ARGS_FLAG, &o.depth_noise, nullptr, "depth through the D415 error model (sim.depth_*)",
          0, 0, nullptr, nullptr },
        { "--yolo", ARGS_FLAG, &o.yolo, nullptr, "DIR is an ultralytics folder (images/, labels/, data.yaml), no depth",
          0, 0, nullptr, nullptr },
        { "--zoom", ARGS_DOUBLE, &o.zoom, "Z", "--yolo: the central 1/Z of each photo, as if taken Z times closer",
          1.0, 8.0, nullptr, nullptr },
        ARGS_END
    };
    const args_spec_t spec = { "duet-eval-vision",
                               "usage: duet-eval-vision [--config PATH] [--model PATH] [--limit N] [--jpeg Q] "
                               "[--depth-noise] DIR\n"
                               "       duet-eval-vision --yolo [--config PATH] [--model PATH] [--limit N] [--zoom Z] "
                               "DIR\n",
                               opts, 1, &o.dir, &npos, 0 };
    if (args_parse(&spec, argc, argv, &status))
        return true;
    if (!o.dir) {
        status = args_error(&spec, o.yolo ? "no DIR given (a folder with images/, labels/ and data.yaml)"
                                          : "no DIR given (a duet-export-dataset folder)");
        return true;
    }
    if (o.zoom > 1.0 && !o.yolo) {
        status = args_error(&spec, "--zoom applies to photos: add --yolo (a rendered set has its own camera)");
        return true;
    }
    return false;
}

// What duet-detector gets from duet-sim: the frame as CAMERA's JPEG, decoded as
// imgcodec does (cv::imdecode). False when the encoder fails.
bool through_jpeg(cv::Mat &bgr, int q, uint8_t **jpg, size_t *cap)
{
    cv::Mat rgb;
    size_t len = 0;
    cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
    if (!rgb.isContinuous() || codec_jpeg_encode(rgb.ptr<uint8_t>(), rgb.cols, rgb.rows, q, jpg, cap, &len) != 0)
        return false;
    bgr = cv::imdecode(cv::Mat(1, (int)len, CV_8UC1, *jpg), cv::IMREAD_COLOR);
    return true;
}

// Labels (oriented boxes, normalised corners) and truth lines; false when they disagree.
bool read_truth(const std::string &base, Sample &s)
{
    std::ifstream lf(base + "labels/" + s.name + ".txt"), tf(base + "truth/" + s.name + ".txt");
    std::string line;
    std::vector<cv::RotatedRect> rects;
    while (std::getline(lf, line)) {
        std::istringstream ss(line);
        int c;
        std::vector<cv::Point2f> p(4);
        if (!(ss >> c))
            continue;
        for (int k = 0; k < 4; k++) {
            ss >> p[k].x >> p[k].y;
            p[k].x *= s.bgr.cols;
            p[k].y *= s.bgr.rows;
        }
        rects.push_back(cv::minAreaRect(p));
    }
    while (std::getline(tf, line)) {
        if (line.empty() || line[0] == '#')
            continue;
        Truth t;
        std::istringstream ss(line);
        ss >> t.cls >> t.metric >> t.u >> t.v >> t.x >> t.y >> t.z >> t.yaw >> t.size >> t.vis;
        s.truth.push_back(t);
    }
    if (s.truth.size() != rects.size()) {
        log_error("%s: labels and truth disagree (%zu vs %zu lines)", s.name, rects.size(), s.truth.size());
        return false;
    }
    for (size_t k = 0; k < s.truth.size(); k++)
        s.truth[k].rect = rects[k];
    // Unlabelled parts in view ("difficult"): a detection on one is ignored.
    std::ifstream df(base + "difficult/" + s.name + ".txt");
    while (std::getline(df, line)) {
        if (line.empty() || line[0] == '#')
            continue;
        std::istringstream ss(line);
        int dc;
        double du, dv, dr;
        if (ss >> dc >> du >> dv >> dr)
            s.difficult.push_back(cv::Vec3d(du, dv, dr));
    }
    return true;
}

// The D415 error model on a frame's depth (--depth-noise), seed idx. False when the
// depth is not a continuous 16-bit image of the config camera's size.
bool add_depth_noise(const Options &o, int idx, Sample &s)
{
    render_camera_t cam;
    render_camera_from_config(o.cfg, &cam);
    if (s.depth.type() != CV_16UC1 || !s.depth.isContinuous() || s.depth.cols != cam.width ||
        s.depth.rows != cam.height || !s.bgr.isContinuous() || s.bgr.cols != cam.width || s.bgr.rows != cam.height)
        return false;
    render_depth_model_t m;
    m.subpixel = o.cfg->sim.depth_subpixel;
    m.baseline = o.cfg->sim.depth_baseline;
    m.focal_px = o.cfg->sim.depth_focal_px;
    m.hole_edge = o.cfg->sim.depth_hole_edge;
    m.hole_shiny = o.cfg->sim.depth_hole_shiny;
    m.seed = (uint32_t)idx;
    return render_depth_d415(&cam, &m, s.bgr.ptr<uint8_t>(), s.depth.ptr<uint16_t>()) == 0;
}

// Frame idx of the set: 1 read, 0 past the last one, -1 failed (logged).
int load_sample(const Options &o, int idx, Sample &s, std::string &input, uint8_t **jpg, size_t *jpg_cap)
{
    std::snprintf(s.name, sizeof s.name, "%06d", idx);
    std::string base = std::string(o.dir) + "/";
    s.bgr = cv::imread(base + "images/" + s.name + ".png", cv::IMREAD_COLOR);
    if (s.bgr.empty()) {
        s.bgr = cv::imread(base + "images/" + s.name + ".jpg", cv::IMREAD_COLOR);
        if (o.jpeg_q <= 0 && !s.bgr.empty())
            input = "jpg";
    }
    if (s.bgr.empty())
        return 0;
    if (o.jpeg_q > 0 && !through_jpeg(s.bgr, o.jpeg_q, jpg, jpg_cap)) {
        log_error("%s: JPEG encoding failed", s.name);
        return -1;
    }
    s.depth = cv::imread(base + "depth/" + s.name + ".png", cv::IMREAD_UNCHANGED);
    if (o.depth_noise && !s.depth.empty() && !add_depth_noise(o, idx, s)) {
        log_error("%s: the depth (%dx%d) does not fit the config's camera", s.name, s.depth.cols, s.depth.rows);
        return -1;
    }
    return read_truth(base, s) ? 1 : -1;
}

// The unmatched truth with the best IoU >= 0.5 of the same class, or -1. An
// axis-aligned label is compared with the detection's bounding box.
int best_match(const cv::RotatedRect &r, int cls, const std::vector<Truth> &truth)
{
    int best = -1;
    double bi = 0.5;
    cv::Rect2f bb = r.boundingRect2f();
    cv::RotatedRect rb(cv::Point2f(bb.x + bb.width / 2, bb.y + bb.height / 2), bb.size(), 0.0f);
    for (size_t k = 0; k < truth.size(); k++) {
        if (truth[k].used || truth[k].cls != cls)
            continue;
        double o = iou(truth[k].axis_aligned ? rb : r, truth[k].rect);
        if (o >= bi) {
            bi = o;
            best = (int)k;
        }
    }
    return best;
}

bool on_difficult(const detector_det_t &d, const std::vector<cv::Vec3d> &difficult)
{
    bool on = false;
    for (const cv::Vec3d &q : difficult)
        if (std::hypot(q[0] - d.box.cx, q[1] - d.box.cy) < q[2] + 0.5 * std::max(d.box.w, d.box.h))
            on = true;
    return on;
}

// EVAL_DEBUG: what a false positive is next to.
void debug_false_positive(const Eval &ev, const Sample &s, const detector_det_t &d, const cv::RotatedRect &r)
{
    int c = d.box.cls;
    if (!ev.debug || d.box.score < (std::getenv("EVAL_FP_MIN") ? std::atof(std::getenv("EVAL_FP_MIN")) : ev.op_thr[c]))
        return;
    const std::vector<Truth> &truth = s.truth;
    int nk = -1;
    double nd = 1e9, niou = 0;
    for (size_t k = 0; k < truth.size(); k++) {
        double dd = std::hypot(truth[k].u - d.box.cx, truth[k].v - d.box.cy);
        if (dd < nd) {
            nd = dd;
            nk = (int)k;
            niou = iou(r, truth[k].rect);
        }
    }
    std::printf("%s FP %s score %.2f at (%.0f, %.0f) %.0fx%.0f: nearest truth %s M%d at %.1f px, IoU %.2f, vis %.2f%s\n",
                s.name, c == 0 ? "bolt" : c == 1 ? "nut" : "reference", d.box.score, d.box.cx, d.box.cy, d.box.w,
                d.box.h, nk >= 0 ? (truth[(size_t)nk].cls == 0 ? "bolt" : truth[(size_t)nk].cls == 1 ? "nut" : "ref") : "-",
                nk >= 0 ? truth[(size_t)nk].metric : 0, nd, niou, nk >= 0 ? truth[(size_t)nk].vis : 0,
                nk >= 0 && truth[(size_t)nk].used ? " (already matched)" : "");
}

// A true positive at the operating threshold: its 3-D errors.
void record_3d(Eval &ev, const Sample &s, const detector_det_t &d, const Truth &t)
{
    int c = d.box.cls;
    double e = std::sqrt((d.xyz_base_left[0] - t.x) * (d.xyz_base_left[0] - t.x) +
                         (d.xyz_base_left[1] - t.y) * (d.xyz_base_left[1] - t.y) +
                         (d.xyz_base_left[2] - t.z) * (d.xyz_base_left[2] - t.z));
    ev.centroid.v.push_back(e * 1e3);
    double ey = std::fabs(vgeom_wrap_period(d.yaw - t.yaw, vgeom_symmetry(c))) * 180.0 / M_PI;
    double es = std::fabs(d.size - t.size) * 1e3;
    if (ev.debug)
        std::printf("%s %s M%d vis %.2f score %.2f box %.1fx%.1f: centre %.2f mm, yaw %.2f deg, size %.2f vs %.2f mm\n",
                    s.name, c ? "nut" : "bolt", t.metric, t.vis, d.box.score, d.box.w, d.box.h, e * 1e3, ey,
                    d.size * 1e3, t.size * 1e3);
    (c == VGEOM_BOLT ? ev.yaw_bolt : ev.yaw_nut).v.push_back(ey);
    (c == VGEOM_BOLT ? ev.size_bolt : ev.size_nut).v.push_back(es);
    ev.size_all.v.push_back(es);
}

// Greedy matching of one frame's detections (sorted by score) to its truth.
void score_sample(Eval &ev, Sample &s, const detector_det_t *dets, int n)
{
    for (int i = 0; i < n; i++) {
        const detector_det_t &d = dets[i];
        cv::RotatedRect r(cv::Point2f((float)d.box.cx, (float)d.box.cy), cv::Size2f((float)d.box.w, (float)d.box.h),
                          (float)(d.box.angle * 180.0 / M_PI));
        int best = best_match(r, d.box.cls, s.truth);
        int c = d.box.cls;
        if (c < 0 || c > 2)
            continue;
        if (best < 0 && on_difficult(d, s.difficult)) {
            ev.ignored++;
            continue;
        }
        ev.scored[c].push_back({ d.box.score, best >= 0 });
        if (best < 0) {
            debug_false_positive(ev, s, d, r);
            continue;
        }
        Truth &t = s.truth[(size_t)best];
        t.used = true;
        if (c == VGEOM_REFERENCE || !d.has_3d || d.box.score < ev.op_thr[c])
            continue;
        record_3d(ev, s, d, t);
    }
    if (ev.debug)
        for (const Truth &t : s.truth)
            if (!t.used && t.cls <= 1)
                std::printf("%s MISSED %s M%d at (%.0f, %.0f) vis %.2f\n", s.name, t.cls ? "nut" : "bolt", t.metric,
                            t.u, t.v, t.vis);
}

// Every frame of the set through the detector; 0, or the exit status.
int evaluate(const Options &o, detector_t *det, Eval &ev, std::string &input)
{
    std::vector<detector_det_t> dets(DETECTOR_MAX_DET);
    uint8_t *jpg = nullptr;
    size_t jpg_cap = 0;
    int rc = 0;
    for (int idx = 0; !o.limit || idx < o.limit; idx++) {
        Sample s;
        int got = load_sample(o, idx, s, input, &jpg, &jpg_cap);
        if (got <= 0) {
            rc = got < 0 ? 1 : 0;
            break;
        }
        for (const Truth &t : s.truth)
            if (t.cls >= 0 && t.cls < 3)
                ev.npos[t.cls]++;
        detector_timing_t tm;
        int n = detector_run(det, s.bgr.ptr<uint8_t>(), s.bgr.cols, s.bgr.rows, (int)s.bgr.step[0],
                             s.depth.empty() ? nullptr : s.depth.ptr<uint16_t>(),
                             s.depth.empty() ? 0 : (int)(s.depth.step[0] / 2), dets.data(), (int)dets.size(), &tm);
        if (n < 0) {
            log_error("%s: detector failed", s.name);
            rc = 1;
            break;
        }
        ev.infer.v.push_back(tm.pre_ms + tm.infer_ms + tm.post_ms);
        ev.images++;
        score_sample(ev, s, dets.data(), n);
    }
    std::free(jpg);
    return rc;
}

// Precision and recall at the operating thresholds, AP50, the 3-D errors, the EVAL line.
void report(Eval &ev, const std::string &input)
{
    double ap[3];
    for (int c = 0; c < 3; c++) {
        int tp = 0, fp = 0;
        for (const Scored &x : ev.scored[c])
            if (x.score >= ev.op_thr[c])
                (x.tp ? tp : fp)++;
        std::printf("%-9s at score >= %.2f: precision %.4f recall %.4f (tp %d, fp %d, missed %d)\n",
                    c == 0 ? "bolt" : c == 1 ? "nut" : "reference", ev.op_thr[c], tp + fp ? (double)tp / (tp + fp) : 0.0,
                    ev.npos[c] ? (double)tp / ev.npos[c] : 0.0, tp, fp, ev.npos[c] - tp);
        ap[c] = average_precision(ev.scored[c], ev.npos[c]);
    }
    std::printf("images %d, objects bolt %d nut %d reference %d; per image %.1f ms median (pre+infer+post)\n",
                ev.images, ev.npos[0], ev.npos[1], ev.npos[2], ev.infer.pct(0.5));
    std::printf("AP50: bolt %.4f  nut %.4f  reference %.4f\n", ap[0], ap[1], ap[2]);
    std::printf("centroid mm: mean %.2f p95 %.2f max %.2f (n=%zu)\n", ev.centroid.mean(), ev.centroid.pct(0.95),
                ev.centroid.max(), ev.centroid.v.size());
    std::printf("yaw deg: bolt mean %.2f p95 %.2f max %.2f | nut mean %.2f p95 %.2f max %.2f\n", ev.yaw_bolt.mean(),
                ev.yaw_bolt.pct(0.95), ev.yaw_bolt.max(), ev.yaw_nut.mean(), ev.yaw_nut.pct(0.95), ev.yaw_nut.max());
    std::printf("size mm: bolt mean %.2f p95 %.2f | nut mean %.2f p95 %.2f\n", ev.size_bolt.mean(),
                ev.size_bolt.pct(0.95), ev.size_nut.mean(), ev.size_nut.pct(0.95));
    std::printf("EVAL vision map50_bolt=%.4f map50_nut=%.4f centroid_mm=%.2f yaw_deg=%.2f size_mm=%.2f "
                "map50_reference=%.4f centroid_p95_mm=%.2f yaw_bolt_p95_deg=%.2f yaw_nut_deg=%.2f size_p95_mm=%.2f images=%d "
                "ignored_difficult=%d input=%s depth=%s\n",
                ap[0], ap[1], ev.centroid.mean(), ev.yaw_bolt.mean(), ev.size_all.mean(), ap[2], ev.centroid.pct(0.95),
                ev.yaw_bolt.pct(0.95), ev.yaw_nut.mean(), ev.size_all.pct(0.95), ev.images, ev.ignored, input.c_str(),
                ev.depth_noise ? "d415" : "ideal");
}

// ---------------------------------------------------------------------------
// --yolo: a folder in ultralytics' layout.

bool is_dir(const std::string &p)
{
    struct stat st;
    return stat(p.c_str(), &st) == 0 && S_ISDIR(st.st_mode);
}

std::string trim(const std::string &t)
{
    size_t a = t.find_first_not_of(" \t\r'\""), b = t.find_last_not_of(" \t\r'\"");
    return a == std::string::npos ? std::string() : t.substr(a, b - a + 1);
}

// data.yaml's class names by id: `names: [a, b]`, `names:` then `  0: a` rows or
// `  - a` rows (the forms ultralytics writes and reads).
std::map<int, std::string> yaml_names(std::istream &in)
{
    std::map<int, std::string> names;
    std::string line;
    bool in_names = false;
    int next = 0;
    while (std::getline(in, line)) {
        std::string t = trim(line.substr(0, line.find('#')));
        if (t.rfind("names:", 0) == 0) {
            std::string rest = trim(t.substr(6));
            in_names = rest.empty();
            if (!rest.empty() && rest[0] == '[') {
                std::stringstream ss(rest.substr(1, rest.find(']') - 1));
                std::string item;
                while (std::getline(ss, item, ','))
                    names[next++] = trim(item);
            }
            continue;
        }
        bool indented = !line.empty() && (line[0] == ' ' || line[0] == '\t');
        if (!in_names || t.empty() || !indented) {
            in_names = in_names && (t.empty() || indented);
            continue;
        }
        if (t[0] == '-')
            names[next++] = trim(t.substr(1));
        else if (t.find(':') != std::string::npos)
            names[std::atoi(t.c_str())] = trim(t.substr(t.find(':') + 1));
    }
    return names;
}

// The folder's class ids -> duet's (bolt 0, nut 1; screws are bolts). Empty on error.
std::map<int, int> yolo_class_map(const std::string &dir, std::string &err)
{
    std::map<int, int> cmap;
    std::ifstream y(dir + "/data.yaml");
    if (!y) {
        err = dir + ": no data.yaml (ultralytics layout: images/, labels/, data.yaml naming the classes)";
        return cmap;
    }
    for (const auto &kv : yaml_names(y)) {
        std::string n = kv.second;
        std::transform(n.begin(), n.end(), n.begin(), [](unsigned char c) { return (char)std::tolower(c); });
        if (n == "bolt" || n == "bolts" || n == "screw" || n == "screws")
            cmap[kv.first] = VGEOM_BOLT;
        else if (n == "nut" || n == "nuts")
            cmap[kv.first] = VGEOM_NUT;
    }
    if (cmap.empty())
        err = dir + "/data.yaml: no class named bolt (or screw) or nut in names";
    return cmap;
}

// Image files under dir (recursively), relative paths, sorted.
void list_images(const std::string &dir, const std::string &rel, std::vector<std::string> &out)
{
    std::vector<cv::String> found;
    cv::glob(dir, found, true);
    for (const cv::String &f : found) {
        std::string e = f.substr(f.find_last_of('.') + 1);
        std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return (char)std::tolower(c); });
        if (e == "png" || e == "jpg" || e == "jpeg" || e == "bmp")
            out.push_back(f.substr(dir.size() + 1));
    }
    std::sort(out.begin(), out.end());
    (void)rel;
}

// One label file: OBB corners or cx cy w h, normalised, classes mapped (others left out).
void read_yolo_labels(const std::string &path, const std::map<int, int> &cmap, int W, int H, Sample &s)
{
    std::ifstream lf(path);
    std::string line;
    while (std::getline(lf, line)) {
        std::istringstream ss(line);
        double c, v;
        std::vector<double> a;
        if (!(ss >> c))
            continue;
        while (ss >> v)
            a.push_back(v);
        auto it = cmap.find((int)c);
        if (it == cmap.end() || (a.size() != 4 && a.size() != 8))
            continue;
        Truth t;
        t.cls = it->second;
        if (a.size() == 4) {
            t.rect = cv::RotatedRect(cv::Point2f((float)(a[0] * W), (float)(a[1] * H)),
                                     cv::Size2f((float)(a[2] * W), (float)(a[3] * H)), 0.0f);
            t.axis_aligned = true;
        } else {
            std::vector<cv::Point2f> p(4);
            for (int k = 0; k < 4; k++)
                p[k] = cv::Point2f((float)(a[2 * k] * W), (float)(a[2 * k + 1] * H));
            t.rect = cv::minAreaRect(p);
            float ang = std::fmod(std::fabs(t.rect.angle), 90.0f);
            t.axis_aligned = ang < 0.5f || ang > 89.5f;
        }
        t.u = t.rect.center.x;
        t.v = t.rect.center.y;
        s.truth.push_back(t);
    }
}

// --zoom: the sample becomes its central 1/zoom, its labels moved into the crop; one cut
// by the crop stays (clipped) when axis-aligned with 60 % of it inside, else it becomes
// difficult: a detection on what remains of it is neither a true nor a false positive.
void zoom_sample(Sample &s, double zoom)
{
    const cv::Rect pix((int)std::lround(s.bgr.cols * (1.0 - 1.0 / zoom) / 2),
                       (int)std::lround(s.bgr.rows * (1.0 - 1.0 / zoom) / 2), (int)std::lround(s.bgr.cols / zoom),
                       (int)std::lround(s.bgr.rows / zoom));
    const double whole = 0.999;   // of a label's bounding box inside the crop: not cut
    s.bgr = s.bgr(pix).clone();
    std::vector<Truth> kept;
    for (Truth t : s.truth) {
        cv::Rect2f bb = t.rect.boundingRect2f(), in = bb & cv::Rect2f(pix);
        double inside = bb.area() > 0 ? in.area() / bb.area() : 0.0;
        in.x -= (float)pix.x;
        in.y -= (float)pix.y;
        if (inside >= whole || (t.axis_aligned && inside >= 0.6)) {
            t.rect = inside >= whole ? cv::RotatedRect(t.rect.center - cv::Point2f((float)pix.x, (float)pix.y),
                                                       t.rect.size, t.rect.angle)
                                     : cv::RotatedRect(cv::Point2f(in.x + in.width / 2, in.y + in.height / 2),
                                                       in.size(), 0.0f);
            t.u = t.rect.center.x;
            t.v = t.rect.center.y;
            kept.push_back(t);
        } else if (in.area() > 0) {
            s.difficult.push_back(cv::Vec3d(in.x + in.width / 2.0, in.y + in.height / 2.0, 0.25 * (in.width + in.height)));
        }
    }
    s.truth = kept;
}

// Every image of a --yolo folder through the detector without depth; 0, or the exit status.
int evaluate_yolo(const Options &o, detector_t *det, Eval &ev)
{
    std::string dir(o.dir), err;
    std::map<int, int> cmap = yolo_class_map(dir, err);
    if (cmap.empty()) {
        log_error("%s", err.c_str());
        return 2;
    }
    std::vector<std::string> rel;
    list_images(dir + "/images", "", rel);
    std::vector<detector_det_t> dets(DETECTOR_MAX_DET);
    for (size_t i = 0; i < rel.size() && (!o.limit || (int)i < o.limit); i++) {
        Sample s;
        std::snprintf(s.name, sizeof s.name, "%s", rel[i].c_str());
        s.bgr = cv::imread(dir + "/images/" + rel[i], cv::IMREAD_COLOR);
        if (s.bgr.empty()) {
            log_error("%s/images/%s: unreadable image (not a PNG, JPEG or BMP OpenCV can decode)", o.dir,
                      rel[i].c_str());
            return 2;
        }
        std::string base = rel[i].substr(0, rel[i].find_last_of('.'));
        read_yolo_labels(dir + "/labels/" + base + ".txt", cmap, s.bgr.cols, s.bgr.rows, s);
        if (o.zoom > 1.0)
            zoom_sample(s, o.zoom);
        for (const Truth &t : s.truth)
            ev.npos[t.cls]++;
        detector_timing_t tm;
        int n = detector_run(det, s.bgr.ptr<uint8_t>(), s.bgr.cols, s.bgr.rows, (int)s.bgr.step[0], nullptr, 0,
                             dets.data(), (int)dets.size(), &tm);
        if (n < 0) {
            log_error("%s: detector failed", rel[i].c_str());
            return 1;
        }
        ev.infer.v.push_back(tm.pre_ms + tm.infer_ms + tm.post_ms);
        ev.images++;
        int m = 0;   // reference detections are no bolt or nut: left out
        for (int k = 0; k < n; k++)
            if (dets[(size_t)k].box.cls == VGEOM_BOLT || dets[(size_t)k].box.cls == VGEOM_NUT)
                dets[(size_t)m++] = dets[(size_t)k];
        score_sample(ev, s, dets.data(), m);
    }
    return 0;
}

// Precision and recall at the operating thresholds, AP50; the EVAL vision_photos line.
void report_yolo(Eval &ev, double zoom)
{
    double ap[2], pr[2], rc[2];
    for (int c = 0; c < 2; c++) {
        int tp = 0, fp = 0;
        for (const Scored &x : ev.scored[c])
            if (x.score >= ev.op_thr[c])
                (x.tp ? tp : fp)++;
        pr[c] = tp + fp ? (double)tp / (tp + fp) : 0.0;
        rc[c] = ev.npos[c] ? (double)tp / ev.npos[c] : std::nan("");
        ap[c] = average_precision(ev.scored[c], ev.npos[c]);
        std::printf("%-4s at score >= %.2f: precision %.4f recall %.4f (tp %d, fp %d, missed %d); AP50 %.4f\n",
                    c ? "nut" : "bolt", ev.op_thr[c], pr[c], rc[c], tp, fp, ev.npos[c] - tp, ap[c]);
    }
    std::printf("images %d, objects bolt %d nut %d; per image %.1f ms median (pre+infer+post)\n", ev.images,
                ev.npos[0], ev.npos[1], ev.infer.pct(0.5));
    char zoom_kv[32] = "";
    if (zoom > 1.0)
        std::snprintf(zoom_kv, sizeof zoom_kv, " zoom=%g", zoom);
    std::printf("EVAL vision_photos map50_bolt=%.4f map50_nut=%.4f precision_bolt=%.4f recall_bolt=%.4f "
                "precision_nut=%.4f recall_nut=%.4f images=%d bolts=%d nuts=%d%s\n",
                ap[0], ap[1], pr[0], rc[0], pr[1], rc[1], ev.images, ev.npos[0], ev.npos[1], zoom_kv);
}

} // namespace

int main(int argc, char **argv)
{
    Options o;
    int status;
    if (parse_options(argc, argv, o, status))
        return status;
    log_init("duet-eval-vision", LOG_INFO);
    if (o.yolo && !is_dir(o.dir)) {
        log_error("%s: no such folder (--yolo DIR: a folder with images/, labels/ and data.yaml)", o.dir);
        return 2;
    }
    if (o.yolo && !is_dir(std::string(o.dir) + "/images")) {
        log_error("%s: no images/ folder (ultralytics layout: images/, labels/, data.yaml)", o.dir);
        return 2;
    }
    std::string input = o.jpeg_q > 0 ? "jpeg" + std::to_string(o.jpeg_q) : "png"; // what the detector got
    static duet_config_t cfg;
    config_load_or_exit(o.cfg_path ? o.cfg_path : config_default_path(), &cfg);
    o.cfg = &cfg;
    detector_params_t dp;
    detector_params_from_config(&cfg, &dp);
    if (o.model)
        std::snprintf(dp.model, sizeof dp.model, "%s", o.model);
    // mAP ranks every detection (as ultralytics' val does with conf 0.001); the 3-D
    // errors are taken at the operating thresholds of the config.
    static Eval ev;
    ev.depth_noise = o.depth_noise;
    for (int c = 0; c < DETECTOR_MAX_CLASSES; c++) {
        ev.op_thr[c] = dp.score[c];
        dp.score[c] = 0.01f;
    }
    char err[512];
    detector_t *det = detector_create(&dp, err, sizeof err);
    if (!det) {
        log_error("%s", err);
        return 2;
    }
    int rc = o.yolo ? evaluate_yolo(o, det, ev) : evaluate(o, det, ev, input);
    if (rc == 0 && ev.images == 0) {
        log_error(o.yolo ? "%s: no images (expected images/*.png or .jpg)" : "%s: no images (expected images/000000.png ...)",
                  o.dir);
        rc = 2;
    }
    if (rc == 0)
        (o.yolo ? report_yolo(ev, o.zoom) : report(ev, input));
    detector_destroy(det);
    return rc;
}
