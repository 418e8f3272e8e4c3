// duet-detector: frames in (CAMERA over LCM, image files or folders, a video file, a
// V4L2 device), DETECTIONS out (detection_list_t, stamped with the source frame's
// utime and seq). See vision/detector.h for the pipeline and conventions.
//
//   duet-detector [--config PATH] [--source lcm|images|video|v4l2] [--source-path P]
//                 [--depth-path P] [--model PATH] [--print] [--max-frames N]
//
// Only the newest CAMERA frame is processed: frames that arrive while one is being
// processed replace each other (counted as dropped), so latency stays one frame. The
// sources are in vision/source.h; this file parses the options, starts the detector and
// publishes what it finds.
#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <opencv2/core.hpp>

#include "detector.h"

extern "C" {
#include "common/args.h"
#include "common/auth.h"
#include "common/bus.h"
#include "common/clock.h"
#include "common/config.h"
#include "common/log.h"
#include "common/proc.h"
#include "duet_detection_list_t.h"
#include "duet_heartbeat_t.h"
#include "duet_image_t.h"
}

#include "pipeline.h"
#include "source.h"

namespace {

using Frame = VisionFrame;

struct Options {
    const char *cfg_path = nullptr, *src_kind = nullptr, *src_path = nullptr, *depth_path = nullptr,
               *model = nullptr;
    int print = 0, max_frames = 0;
};

// The command line (common/args.h). Returns true with status set when main should exit.
bool parse_options(int argc, char **argv, Options &o, int &status)
{
    const args_opt_t opts[] = {
        { "--config", ARGS_STRING, &o.cfg_path, "PATH", "configuration file", 0, 0, nullptr, nullptr },
        { "--source", ARGS_CHOICE, &o.src_kind, "lcm|images|video|v4l2", "where frames come from (detector.source)",
          0, 0, "lcm|images|video|v4l2", nullptr },
        { "--source-path", ARGS_STRING, &o.src_path, "P", "file, folder or device (detector.source_path)", 0, 0,
          nullptr, nullptr },
        { "--depth-path", ARGS_STRING, &o.depth_path, "P", "depth folder or device (detector.depth_path)", 0, 0,
          nullptr, nullptr },
        { "--model", ARGS_STRING, &o.model, "PATH", "ONNX model (detector.model)", 0, 0, nullptr, nullptr },
        { "--print", ARGS_FLAG, &o.print, nullptr, "print each frame's detections on stdout", 0, 0, nullptr, nullptr },
        { "--max-frames", ARGS_INT, &o.max_frames, "N", "stop after N frames (0: never)", 0, 2147483647.0, nullptr,
          nullptr },
        ARGS_END
    };
    const args_spec_t spec = {
        "duet-detector",
        "usage: duet-detector [--config PATH] [--source lcm|images|video|v4l2] [--source-path P]\n"
        "                     [--depth-path P] [--model PATH] [--print] [--max-frames N]\n",
        opts, 0, nullptr, nullptr, 0
    };
    return args_parse(&spec, argc, argv, &status) != 0;
}

// Everything the running detector shares between the main thread and the pipeline's.
struct App {
    duet_config_t cfg;
    detector_params_t dp;
    detector_t *det = nullptr;
    std::string source, spath, dpath;
    std::unique_ptr<FrameSource> src;
    lcm_t *lcm = nullptr;
    bus_heartbeat_t hb;
    bool sealed = false, print = false;
    std::vector<duet_detection_t> out;
    std::vector<uint8_t> wire;
    std::atomic<int64_t> frames{0};
    std::atomic<int64_t> last_frame_mono{0};
};

void print_frame(const Frame &fr, const detector_det_t *dets, int n, const detector_timing_t &tm)
{
    // An image file's frame ends with its size and path (tools/prelabel_photos.py reads them).
    std::printf("frame %lld: %d detections (pre %.1f infer %.1f post %.1f ms)%s%s\n", (long long)fr.seq, n, tm.pre_ms,
                tm.infer_ms, tm.post_ms,
                fr.name.empty() ? "" : (" " + std::to_string(fr.bgr.cols) + "x" + std::to_string(fr.bgr.rows) + " ").c_str(),
                fr.name.c_str());
    for (int i = 0; i < n; i++) {
        const detector_det_t &d = dets[i];
        std::printf("  %s %.2f px (%.1f, %.1f) %.1fx%.1f %.1f deg | base (%.4f, %.4f, %.4f) m yaw %.1f deg size %.1f mm\n",
                    d.box.cls == 0 ? "bolt" : d.box.cls == 1 ? "nut" : "reference", d.box.score, d.box.cx, d.box.cy,
                    d.box.w, d.box.h, d.box.angle * 180 / M_PI, d.xyz_base_left[0], d.xyz_base_left[1],
                    d.xyz_base_left[2], d.yaw * 180 / M_PI, d.size * 1e3);
    }
    std::fflush(stdout);
}

// The pipeline's callback (its worker thread): one DETECTIONS message per frame.
void publish(App &a, const Frame &fr, const detector_det_t *dets, int n, const detector_timing_t &tm)
{
    duet_detection_list_t msg;
    std::memset(&msg, 0, sizeof msg);
    for (int i = 0; i < n; i++)
        vision_detection_message(dets[i], a.out[(size_t)i]);
    msg.frame_utime = fr.utime;
    msg.frame_seq = fr.seq;
    msg.num = n;
    msg.detections = a.out.data();
    msg.utime = clock_wall_us();
    msg.latency_ms = (float)((clock_mono_us() - fr.rx_mono) / 1000.0);
    int len = duet_detection_list_t_encoded_size(&msg);
    a.wire.resize((size_t)len);
    len = duet_detection_list_t_encode(a.wire.data(), 0, len, &msg);
    if (len > 0 && a.sealed)
        bus_publish_sealed(a.lcm, BUS_CH_DETECTIONS, a.wire.data(), len);
    else if (len > 0)
        lcm_publish(a.lcm, BUS_CH_DETECTIONS, a.wire.data(), (unsigned)len);
    a.frames++;
    a.last_frame_mono = clock_mono_us();
    if (a.print)
        print_frame(fr, dets, n, tm);
}

// Configuration, the model and the source (files and devices are opened before anything
// is announced, so that a broken one is one clear line). 0 or the exit status.
int prepare(App &a, const Options &o)
{
    config_load_or_exit(o.cfg_path ? o.cfg_path : config_default_path(), &a.cfg);
    log_set_level((log_level_t)a.cfg.log.level);
    int kind = a.cfg.detector.source;
    a.source = o.src_kind ? o.src_kind : kind >= 0 && kind < 4 ? k_source_names[kind] : "?";
    a.spath = o.src_path ? o.src_path : a.cfg.detector.source_path;
    a.dpath = o.depth_path ? o.depth_path : a.cfg.detector.depth_path;
    a.print = o.print != 0;
    proc_install_signals();
    detector_params_from_config(&a.cfg, &a.dp);
    if (o.model)
        std::snprintf(a.dp.model, sizeof a.dp.model, "%s", o.model);
    char err[512];
    a.det = detector_create(&a.dp, err, sizeof err);
    if (!a.det) {
        log_error("%s", err);
        return 2;
    }
    SourceParams sp;
    sp.path = a.spath;
    sp.depth_path = a.dpath;
    sp.loop = a.cfg.detector.loop;
    sp.width = a.cfg.camera.width;
    sp.height = a.cfg.camera.height;
    sp.rate_hz = a.cfg.camera.rate_hz;
    std::string e;
    a.src = source_open(a.source, sp, e);
    if (!a.src) {
        log_error("%s", e.c_str());
        return 2;
    }
    a.out.resize((size_t)a.dp.max_det);
    return 0;
}

// The bus, the key and the source's subscription. 0 or the exit status.
int connect(App &a)
{
    a.lcm = bus_open(a.cfg.lcm.url);
    if (!a.lcm)
        return 1;
    bus_heartbeat_init(&a.hb, a.lcm, "duet-detector");
    // DETECTIONS are sealed with the cell's key (common/auth.h): duet-control refuses
    // anything else. Off the cell (photos from a folder) a missing key only warns.
    char auth_err[512];
    a.sealed = bus_auth_init(a.cfg.bus.key_file, AUTH_SENDER_DETECTOR, auth_err, sizeof auth_err) == 0;
    if (!a.sealed && a.source == "lcm") {
        log_error("%s", auth_err);
        return 2;
    }
    if (!a.sealed)
        log_warn("%s: DETECTIONS go out unsealed (duet-control refuses them)", auth_err);
    std::string e;
    if (!a.src->start(a.lcm, &a.hb, e)) {
        log_error("%s", e.c_str());
        return 1;
    }
    bus_heartbeat_set(&a.hb, DUET_HEARTBEAT_T_STARTING, "waiting for frames");
    std::string coarse;
    for (const detector_coarse_t &c : a.dp.coarse)
        if (c.model[0])
            coarse += std::string(", coarser pass ") + c.model + " at " + std::to_string(c.input_w) + "x" +
                      std::to_string(c.input_h);
    log_info("model %s (%d classes, input %dx%d%s, roi %d,%d %dx%d); source %s%s%s", a.dp.model,
             detector_num_classes(a.det), a.dp.input_w, a.dp.input_h, coarse.c_str(), a.dp.roi_x, a.dp.roi_y,
             a.dp.roi_w, a.dp.roi_h, a.source == "lcm" ? "lcm " BUS_CH_CAMERA : (a.source + " ").c_str(),
             a.spath.c_str(), a.dpath.empty() ? "" : (" + depth " + a.dpath).c_str());
    return 0;
}

// Between frames of a live source: the heartbeat says whether frames still come.
void idle_health(App &a)
{
    int64_t now = clock_mono_us();
    if (now - a.last_frame_mono > 2000000 && a.hb.state != DUET_HEARTBEAT_T_DEGRADED && a.frames > 0)
        bus_heartbeat_set(&a.hb, DUET_HEARTBEAT_T_DEGRADED, "no frames for 2 s");
    if (a.frames > 0 && now - a.last_frame_mono < 2000000 && a.hb.state != DUET_HEARTBEAT_T_OK)
        bus_heartbeat_set(&a.hb, DUET_HEARTBEAT_T_OK, "detecting");
}

// Frames until a signal, the source's end or --max-frames; returns the exit status.
int run(App &a, VisionPipeline &pipe, long max_frames)
{
    Frame fr;
    int64_t submitted = 0;
    clock_rate_t rate;
    double fhz = a.cfg.detector.file_rate_hz;
    clock_rate_init(&rate, fhz > 0 ? fhz : 1000.0);
    while (!proc_should_stop()) {
        // Files and videos are paced by detector.file_rate_hz (devices and LCM by themselves).
        if (a.src->paced() && fhz > 0) {
            int64_t left = clock_rate_remaining_us(&rate);
            if (left > 0) {
                lcm_handle_timeout(a.lcm, (int)std::min<int64_t>(left / 1000 + 1, 100));
                bus_heartbeat_poll(&a.hb);
                continue;
            }
            clock_rate_advance(&rate);
        }
        FrameSource::Next got = a.src->next(fr);
        if (got == FrameSource::END)
            return 0;
        if (got == FrameSource::FAILED)
            return 1;
        if (got == FrameSource::SKIP)
            continue;
        bus_heartbeat_poll(&a.hb);
        if (got == FrameSource::IDLE) {
            idle_health(a);
            continue;
        }
        // Live sources: the newest frame wins; files: every frame is processed.
        if (a.src->live())
            pipe.submit(fr);
        else
            pipe.submit_wait(fr);
        submitted++;
        a.hb.rx_messages = a.frames;
        a.hb.rx_rejected = a.src->rejected() + pipe.failed();
        if (a.frames > 0 && a.hb.state != DUET_HEARTBEAT_T_OK)
            bus_heartbeat_set(&a.hb, DUET_HEARTBEAT_T_OK, "detecting");
        proc_watchdog();
        if (max_frames > 0 && submitted >= max_frames)
            break;
    }
    return 0;
}

} // namespace

int main(int argc, char **argv)
{
    Options o;
    int status;
    if (parse_options(argc, argv, o, status))
        return status;
    log_init("duet-detector", LOG_INFO);
    static App a;
    int rc = prepare(a, o);
    if (rc == 0)
        rc = connect(a);
    if (rc != 0) {
        if (a.lcm)
            lcm_destroy(a.lcm);
        if (a.det)
            detector_destroy(a.det);
        return rc;
    }
    proc_ready("duet-detector");
    // Detection and publishing run on a worker thread (vision/pipeline.h) while this
    // thread receives and decodes the next frame.
    a.last_frame_mono = clock_mono_us();
    int exit_code;
    {
        VisionPipeline pipe(a.det, a.dp.max_det, [&](const Frame &fr, const detector_det_t *dets, int n,
                                                     const detector_timing_t &tm) { publish(a, fr, dets, n, tm); });
        exit_code = run(a, pipe, o.max_frames);
        pipe.drain();
        proc_stopping();
        log_info("stopping: %lld frames, %lld rejected, %lld dropped (newer frame arrived)",
                 (long long)a.frames.load(), (long long)(a.src->rejected() + pipe.failed()),
                 (long long)(a.src->dropped() + pipe.dropped()));
    }
    bus_heartbeat_set(&a.hb, DUET_HEARTBEAT_T_STOPPING, "stopping");
    a.src->stop(a.lcm);
    a.src.reset();
    lcm_destroy(a.lcm);
    detector_destroy(a.det);
    return exit_code;
}
