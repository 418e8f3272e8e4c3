// bench_vision: end-to-end detector throughput on this machine, against ultralytics'
// own predict on the same model and onnxruntime on the same ONNX file, in one run.
//
//   bench_vision [--config PATH] [--model ONNX] [--pt PT] [--frames N] [--data DIR]
//
// Frames: rendered scenes (duet-export-dataset output, DIR default build/vision/ds_eval_900000_200,
// else test/data/vision), each encoded once as duet-sim sends it on CAMERA (JPEG
// colour + 16-bit PNG depth in an image_t). Per frame, timed: LCM decode of the
// image_t, JPEG + PNG decode, preprocessing, inference, decoding, NMS, 3-D, building
// and publishing detection_list_t (on a memq:// LCM, so the publish costs its
// encode but no network). The baselines run in tools/bench/bench_vision.py inside
// build/venv-train (skipped, with a note, when that venv is absent): ultralytics
// predict on the .pt with the JPEG decode in its loop too, and onnxruntime.
// Last line: BENCH vision fps=... ultralytics_fps=... ratio=... ort_fps=...
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <string>
#include <sys/stat.h>
#include <vector>
#include <mutex>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>

#include "render/codec.h"
#include "vision/detector.h"
#include "vision/imgcodec.h"
#include "vision/pipeline.h"

extern "C" {
#include "common/config.h"
#include "common/log.h"
#include "duet_detection_list_t.h"
#include "duet_image_t.h"
#include <lcm/lcm.h>
}

namespace {

double now_ms()
{
    return std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

bool exists(const std::string &p)
{
    struct stat st;
    return stat(p.c_str(), &st) == 0;
}

struct Ctx {
    detector_t *det;
    lcm_t *lcm;
    std::vector<detector_det_t> dets;
    std::vector<duet_detection_t> out;
    int64_t ndet = 0;
};

// The same per-frame work as duet-detector's loop.
void process(Ctx &c, const uint8_t *wire, int wire_len)
{
    duet_image_t msg;
    if (duet_image_t_decode(wire, 0, wire_len, &msg) < 0)
        return;
    cv::Mat bgr, depth;
    std::string why;
    if (imgcodec_decode_frame(&msg, bgr, depth, why) == 0) {
        int n = detector_run(c.det, bgr.ptr<uint8_t>(), bgr.cols, bgr.rows, (int)bgr.step[0],
                             depth.empty() ? nullptr : depth.ptr<uint16_t>(), depth.empty() ? 0 : (int)(depth.step[0] / 2),
                             c.dets.data(), (int)c.dets.size(), nullptr);
        if (n > 0) {
            duet_detection_list_t dl;
            std::memset(&dl, 0, sizeof dl);
            for (int i = 0; i < n; i++)
                vision_detection_message(c.dets[(size_t)i], c.out[(size_t)i]);
            dl.frame_utime = msg.utime;
            dl.frame_seq = msg.seq;
            dl.num = n;
            dl.detections = c.out.data();
            duet_detection_list_t_publish(c.lcm, "DETECTIONS", &dl);
            c.ndet += n;
        }
    }
    duet_image_t_decode_cleanup(&msg);
}

// Frames under dir/images (at most 64), each encoded once as duet-sim's CAMERA message.
void encode_frames(const std::string &dir, const duet_config_t &cfg, const detector_params_t &dp,
                   std::vector<std::string> &paths, std::vector<std::vector<uint8_t>> &wire)
{
    uint8_t *jpg = nullptr, *png = nullptr;
    size_t jpg_cap = 0, jpg_len = 0, png_cap = 0, png_len = 0;
    for (int i = 0; i < 64; i++) {
        char name[32];
        std::snprintf(name, sizeof name, "%06d", i);
        std::string p = dir + "/images/" + name + ".png";
        if (!exists(p))
            p = dir + "/images/" + name + ".jpg";
        cv::Mat bgr = cv::imread(p, cv::IMREAD_COLOR);
        if (bgr.empty())
            break;
        cv::Mat depth = cv::imread(dir + "/depth/" + name + ".png", cv::IMREAD_UNCHANGED);
        cv::Mat rgb;
        cv::cvtColor(bgr, rgb, cv::COLOR_BGR2RGB);
        // duet-sim's own encoders: the payload duet-detector gets in the simulated cell.
        duet_image_t m;
        std::memset(&m, 0, sizeof m);
        if (!rgb.isContinuous() ||
            codec_jpeg_encode(rgb.ptr<uint8_t>(), rgb.cols, rgb.rows, cfg.sim.jpeg_quality, &jpg, &jpg_cap, &jpg_len) != 0)
            break;
        m.width = rgb.cols;
        m.height = rgb.rows;
        m.color_encoding = DUET_IMAGE_T_COLOR_JPEG;
        m.color_size = (int32_t)jpg_len;
        m.color = jpg;
        m.depth_encoding = DUET_IMAGE_T_DEPTH_NONE;
        if (!depth.empty() && depth.isContinuous() &&
            codec_png16_encode(depth.ptr<uint16_t>(), depth.cols, depth.rows, 1, &png, &png_cap, &png_len) == 0) {
            m.depth_encoding = DUET_IMAGE_T_DEPTH_Z16_PNG;
            m.depth_size = (int32_t)png_len;
            m.depth = png;
        }
        m.utime = i;
        m.seq = i;
        m.fx = dp.fx; m.fy = dp.fy; m.cx = dp.cx; m.cy = dp.cy;
        m.depth_scale = dp.depth_scale;
        int len = duet_image_t_encoded_size(&m);
        std::vector<uint8_t> buf((size_t)len);
        duet_image_t_encode(buf.data(), 0, len, &m);
        wire.push_back(std::move(buf));
        paths.push_back(p);
    }
    std::free(jpg);
    std::free(png);
}

// The JPEGs the baselines decode: the same bytes as on the wire, under tmp/jpg. 0 or -1.
int write_jpgs(const std::string &tmp, const std::vector<std::vector<uint8_t>> &wire)
{
    std::string cmd = "mkdir -p " + tmp + "/jpg";
    if (std::system(cmd.c_str()) != 0)
        return -1;
    for (size_t i = 0; i < wire.size(); i++) {
        duet_image_t m;
        duet_image_t_decode(wire[i].data(), 0, (int)wire[i].size(), &m);
        char name[64];
        std::snprintf(name, sizeof name, "%s/jpg/%06zu.jpg", tmp.c_str(), i);
        FILE *f = std::fopen(name, "wb");
        if (f) {
            std::fwrite(m.color, 1, (size_t)m.color_size, f);
            std::fclose(f);
        }
        duet_image_t_decode_cleanup(&m);
    }
    return 0;
}

// Of sorted latencies (ms): the median and the 95th percentile; NAN when there are none.
double median(const std::vector<double> &sorted)
{
    return sorted.empty() ? NAN : sorted[sorted.size() / 2];
}

double p95(const std::vector<double> &sorted)
{
    return sorted.empty() ? NAN : sorted[(size_t)(0.95 * (double)(sorted.size() - 1))];
}

// One thread, frame after frame, after a warm-up: FPS; lat gets the sorted latencies (ms).
double run_sequential(Ctx &c, const std::vector<std::vector<uint8_t>> &wire, int frames, std::vector<double> &lat)
{
    for (int i = 0; i < 5; i++)
        process(c, wire[(size_t)i % wire.size()].data(), (int)wire[(size_t)i % wire.size()].size());
    double t0 = now_ms();
    for (int i = 0; i < frames; i++) {
        double a = now_ms();
        const auto &w = wire[(size_t)i % wire.size()];
        process(c, w.data(), (int)w.size());
        // memq keeps what is published until handled: drain it.
        while (lcm_handle_timeout(c.lcm, 0) > 0) {}
        lat.push_back(now_ms() - a);
    }
    double wall = now_ms() - t0;
    std::sort(lat.begin(), lat.end());
    return frames / (wall / 1000.0);
}

// duet-detector's own arrangement (vision/pipeline.h): this thread decodes frame
// k+1 while the worker detects and publishes frame k. No frame is skipped here.
// FPS; plat gets the sorted latencies from receipt to publish (ms).
double run_pipeline(Ctx &c, const std::vector<std::vector<uint8_t>> &wire, int frames, std::vector<double> &plat)
{
    std::mutex mu;
    VisionPipeline pipe(c.det, DETECTOR_MAX_DET, [&](const VisionFrame &f, const detector_det_t *d, int n,
                                                     const detector_timing_t &) {
        duet_detection_list_t dl;
        std::memset(&dl, 0, sizeof dl);
        std::vector<duet_detection_t> o((size_t)n);
        for (int i = 0; i < n; i++)
            vision_detection_message(d[i], o[(size_t)i]);
        dl.frame_utime = f.utime;
        dl.frame_seq = f.seq;
        dl.num = n;
        dl.detections = o.data();
        duet_detection_list_t_publish(c.lcm, "DETECTIONS", &dl);
        std::lock_guard<std::mutex> lk(mu);
        plat.push_back(now_ms() - (double)f.rx_mono / 1000.0);
    });
    double p0 = now_ms();
    VisionFrame vf;
    for (int i = 0; i < frames; i++) {
        const auto &w = wire[(size_t)i % wire.size()];
        double a = now_ms();
        duet_image_t msg;
        if (duet_image_t_decode(w.data(), 0, (int)w.size(), &msg) < 0)
            continue;
        std::string why;
        imgcodec_decode_frame(&msg, vf.bgr, vf.depth, why);
        vf.utime = msg.utime;
        vf.seq = msg.seq;
        vf.rx_mono = (int64_t)(a * 1000.0);
        duet_image_t_decode_cleanup(&msg);
        pipe.submit_wait(vf);
    }
    pipe.drain();
    double fps = frames / ((now_ms() - p0) / 1000.0);
    while (lcm_handle_timeout(c.lcm, 0) > 0) {}
    std::sort(plat.begin(), plat.end());
    return fps;
}

// Mean stage times over 20 runs on one frame.
detector_timing_t stage_times(Ctx &c, const std::string &image, const std::string &depth_png)
{
    detector_timing_t sum = {0, 0, 0};
    cv::Mat bgr = cv::imread(image, cv::IMREAD_COLOR);
    cv::Mat depth = cv::imread(depth_png, cv::IMREAD_UNCHANGED);
    for (int i = 0; i < 20; i++) {
        detector_timing_t tm;
        detector_run(c.det, bgr.ptr<uint8_t>(), bgr.cols, bgr.rows, (int)bgr.step[0],
                     depth.empty() ? nullptr : depth.ptr<uint16_t>(), depth.empty() ? 0 : (int)(depth.step[0] / 2),
                     c.dets.data(), (int)c.dets.size(), &tm);
        sum.pre_ms += tm.pre_ms / 20;
        sum.infer_ms += tm.infer_ms / 20;
        sum.post_ms += tm.post_ms / 20;
    }
    return sum;
}

// ultralytics and onnxruntime in the training venv (tools/bench/bench_vision.py) on the
// JPEGs under tmp/jpg; NAN where a baseline is absent.
void run_baselines(const detector_params_t &dp, const std::string &ptp, const std::string &tmp, int frames,
                   double &ufps, double &ofps)
{
    ufps = ofps = NAN;
    std::string py = "build/venv-train/bin/python";
    if (!exists(py)) {
        std::printf("note: %s absent (make train-venv): ultralytics and onnxruntime baselines skipped\n", py.c_str());
        return;
    }
    if (!exists(ptp)) {
        std::printf("note: %s absent: ultralytics baseline skipped\n", ptp.c_str());
        return;
    }
    std::string out = tmp + "/baselines.txt";
    std::string c2 = py + " tools/bench/bench_vision.py --pt " + ptp + " --onnx " + dp.model + " --jpg " + tmp +
                     "/jpg --frames " + std::to_string(frames) + " --imgsz " + std::to_string(dp.input_h) + "," +
                     std::to_string(dp.input_w) + " --threads " + std::to_string(dp.threads) + " > " + out;
    if (std::system(c2.c_str()) != 0) {
        std::printf("note: the baseline script failed; see %s\n", out.c_str());
        return;
    }
    FILE *f = std::fopen(out.c_str(), "r");
    char line[512];
    while (f && std::fgets(line, sizeof line, f)) {
        std::fputs(line, stdout);
        std::sscanf(line, "ultralytics_fps=%lf", &ufps);
        std::sscanf(line, "ort_fps=%lf", &ofps);
    }
    if (f)
        std::fclose(f);
}

} // namespace

int main(int argc, char **argv)
{
    const char *cfg_path = nullptr, *model = nullptr, *pt = nullptr, *data = nullptr;
    int frames = 200;
    for (int i = 1; i < argc; i++) {
        std::string a = argv[i];
        if (a == "--config" && i + 1 < argc) cfg_path = argv[++i];
        else if (a == "--model" && i + 1 < argc) model = argv[++i];
        else if (a == "--pt" && i + 1 < argc) pt = argv[++i];
        else if (a == "--frames" && i + 1 < argc) frames = std::atoi(argv[++i]);
        else if (a == "--data" && i + 1 < argc) data = argv[++i];
        else {
            std::fprintf(stderr, "usage: bench_vision [--config PATH] [--model ONNX] [--pt PT] [--frames N] [--data DIR]\n");
            return 2;
        }
    }
    log_init("bench_vision", LOG_INFO);
    static duet_config_t cfg;
    config_load_or_exit(cfg_path ? cfg_path : config_default_path(), &cfg);
    detector_params_t dp;
    detector_params_from_config(&cfg, &dp);
    if (model)
        std::snprintf(dp.model, sizeof dp.model, "%s", model);
    std::string ptp = pt ? pt : std::string(dp.model).substr(0, std::string(dp.model).rfind('-')) + ".pt";
    std::string dir = data ? data : (exists("build/vision/ds_eval_900000_200/images") ? "build/vision/ds_eval_900000_200" : "test/data/vision");

    std::vector<std::string> paths;
    std::vector<std::vector<uint8_t>> wire;
    encode_frames(dir, cfg, dp, paths, wire);
    if (wire.empty()) {
        log_error("no frames under %s/images (run make eval-vision or duet-export-dataset first)", dir.c_str());
        return 2;
    }
    std::string tmp = "build/vision/bench";
    if (write_jpgs(tmp, wire) != 0)
        return 1;

    char err[512];
    detector_t *det = detector_create(&dp, err, sizeof err);
    if (!det) {
        log_error("%s", err);
        return 2;
    }
    Ctx c;
    c.det = det;
    c.lcm = lcm_create("memq://");
    c.dets.resize(DETECTOR_MAX_DET);
    c.out.resize(DETECTOR_MAX_DET);
    std::vector<double> lat, plat;
    double fps_seq = run_sequential(c, wire, frames, lat);
    double fps = run_pipeline(c, wire, frames, plat);
    detector_timing_t tm_sum = stage_times(c, paths[0], dir + "/depth/000000.png");
    std::printf("model %s, input %dx%d, %d threads; %zu distinct frames from %s\n", dp.model, dp.input_w, dp.input_h,
                dp.threads, wire.size(), dir.c_str());
    std::printf("per frame: image_t decode + JPEG/PNG decode + pre + infer + post (3-D) + publish\n");
    std::printf("  sequential, one thread: %.1f FPS over %d frames; latency median %.1f ms p95 %.1f ms; stages pre %.2f "
                "infer %.2f post %.2f ms; %.1f detections/frame\n",
                fps_seq, frames, median(lat), p95(lat), tm_sum.pre_ms, tm_sum.infer_ms,
                tm_sum.post_ms, (double)c.ndet / (frames + 5));
    std::printf("  duet-detector pipeline (decode || detect+publish): %.1f FPS; latency median %.1f ms p95 %.1f ms\n",
                fps, median(plat), p95(plat));
    detector_destroy(det);
    lcm_destroy(c.lcm);
    std::fflush(stdout);

    double ufps, ofps;
    run_baselines(dp, ptp, tmp, frames, ufps, ofps);
    std::printf("BENCH vision fps=%.1f ultralytics_fps=%.1f ratio=%.2f ort_fps=%.1f fps_sequential=%.1f "
                "latency_p50_ms=%.1f latency_p95_ms=%.1f\n",
                fps, ufps, std::isnan(ufps) ? NAN : fps / ufps, ofps, fps_seq, median(plat),
                p95(plat));
    return 0;
}
