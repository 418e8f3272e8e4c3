// duet-detector: frames in (CAMERA over LCM, image files or folders, a video file, a
// V4L2 device), DETECTIONS out (detection_list_t, stamped with the source frame's
// utime and seq). See vision/detector.h for the pipeline and conventions.
//
//   duet-detector [--config PATH] [--source lcm|images|video|v4l2] [--source-path P]
//                 [--depth-path P] [--model PATH] [--print] [--max-frames N]
//
// Only the newest CAMERA frame is processed: frames that arrive while one is being
// processed replace each other (counted as dropped), so latency stays one frame.
#include <algorithm>
#include <cerrno>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <dirent.h>
#include <string>
#include <sys/stat.h>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/imgproc.hpp>
#include <opencv2/videoio.hpp>

#include "detector.h"

extern "C" {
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

#include "imgcodec.h"
#include "pipeline.h"
#include <atomic>

namespace {

using Frame = VisionFrame;

// ---- CAMERA over LCM ---------------------------------------------------------
struct LcmSource {
    duet_image_t *pending = nullptr;   // newest undecoded message (owned copy)
    int64_t pending_rx = 0;
    int64_t received = 0, dropped = 0, rejected = 0;
    log_limit_t lim_bad = {0, 0};
};

void on_camera(const char *, const void *raw, void *user)
{
    const duet_image_t *msg = static_cast<const duet_image_t *>(raw);
    LcmSource *s = static_cast<LcmSource *>(user);
    s->received++;
    if (s->pending) {
        s->dropped++;
        duet_image_t_destroy(s->pending);
    }
    s->pending = duet_image_t_copy(msg);
    s->pending_rx = clock_mono_us();
}

// ---- files ---------------------------------------------------------------------
bool is_image_name(const std::string &n)
{
    std::string l = n;
    std::transform(l.begin(), l.end(), l.begin(), ::tolower);
    for (const char *e : {".png", ".jpg", ".jpeg", ".bmp", ".ppm"})
        if (l.size() > strlen(e) && l.compare(l.size() - strlen(e), strlen(e), e) == 0)
            return true;
    return false;
}

bool list_images(const std::string &path, std::vector<std::string> &out, std::string &err)
{
    struct stat st;
    if (stat(path.c_str(), &st) != 0) {
        err = "source " + path + ": " + strerror(errno);
        return false;
    }
    if (!S_ISDIR(st.st_mode)) {
        out.push_back(path);
        return true;
    }
    DIR *d = opendir(path.c_str());
    if (!d) {
        err = "source " + path + ": " + strerror(errno);
        return false;
    }
    while (struct dirent *e = readdir(d))
        if (e->d_name[0] != '.' && is_image_name(e->d_name))
            out.push_back(path + "/" + e->d_name);
    closedir(d);
    std::sort(out.begin(), out.end());
    if (out.empty()) {
        err = "source " + path + ": no image files (png, jpg, bmp, ppm) in the folder";
        return false;
    }
    return true;
}

std::string base_no_ext(const std::string &p)
{
    size_t s = p.find_last_of('/');
    std::string b = s == std::string::npos ? p : p.substr(s + 1);
    size_t d = b.find_last_of('.');
    return d == std::string::npos ? b : b.substr(0, d);
}

void usage()
{
    std::fprintf(stderr,
                 "usage: duet-detector [--config PATH] [--source lcm|images|video|v4l2] [--source-path P]\n"
                 "                     [--depth-path P] [--model PATH] [--print] [--max-frames N]\n");
}

} // namespace

int main(int argc, char **argv)
{
    const char *cfg_path = nullptr;
    const char *src_kind = nullptr, *src_path = nullptr, *depth_path = nullptr, *model = nullptr;
    bool print = false;
    long max_frames = 0;
    for (int i = 1; i < argc; i++) {
        std::string a = argv[i];
        auto next = [&](const char **dst) {
            if (i + 1 >= argc) {
                usage();
                std::exit(2);
            }
            *dst = argv[++i];
        };
        if (a == "--config") next(&cfg_path);
        else if (a == "--source") next(&src_kind);
        else if (a == "--source-path") next(&src_path);
        else if (a == "--depth-path") next(&depth_path);
        else if (a == "--model") next(&model);
        else if (a == "--print") print = true;
        else if (a == "--max-frames" && i + 1 < argc) max_frames = std::atol(argv[++i]);
        else {
            usage();
            return 2;
        }
    }
    log_init("duet-detector", LOG_INFO);
    static duet_config_t cfg;
    config_load_or_exit(cfg_path ? cfg_path : config_default_path(), &cfg);
    log_set_level((log_level_t)cfg.log.level);
    int kind = cfg.detector.source;
    if (src_kind) {
        const char *names[] = {"lcm", "images", "video", "v4l2"};
        kind = -1;
        for (int k = 0; k < 4; k++)
            if (!std::strcmp(src_kind, names[k]))
                kind = k;
        if (kind < 0) {
            log_error("--source %s: expected lcm, images, video or v4l2", src_kind);
            return 2;
        }
    }
    std::string spath = src_path ? src_path : cfg.detector.source_path;
    std::string dpath = depth_path ? depth_path : cfg.detector.depth_path;
    proc_install_signals();

    detector_params_t dp;
    detector_params_from_config(&cfg, &dp);
    if (model)
        std::snprintf(dp.model, sizeof dp.model, "%s", model);
    char err[512];
    detector_t *det = detector_create(&dp, err, sizeof err);
    if (!det) {
        log_error("%s", err);
        return 2;
    }

    // Sources other than LCM are opened before anything is announced, so that a
    // broken one is one clear line and exit status 2.
    std::vector<std::string> files;
    size_t file_i = 0;
    cv::VideoCapture cap, dcap;
    if (kind == CONFIG_SOURCE_IMAGES) {
        std::string e;
        if (spath.empty() || !list_images(spath, files, e)) {
            log_error("%s", spath.empty() ? "detector.source = images needs detector.source_path" : e.c_str());
            return 2;
        }
    } else if (kind == CONFIG_SOURCE_VIDEO || kind == CONFIG_SOURCE_V4L2) {
        if (spath.empty()) {
            log_error("detector.source = %s needs detector.source_path", kind == CONFIG_SOURCE_VIDEO ? "video" : "v4l2");
            return 2;
        }
        bool ok = kind == CONFIG_SOURCE_VIDEO ? cap.open(spath) : cap.open(spath, cv::CAP_V4L2);
        if (!ok || !cap.isOpened()) {
            log_error("source %s: cannot open it as a %s", spath.c_str(), kind == CONFIG_SOURCE_VIDEO ? "video file" : "V4L2 device");
            return 2;
        }
        if (kind == CONFIG_SOURCE_V4L2) {
            cap.set(cv::CAP_PROP_FRAME_WIDTH, cfg.camera.width);
            cap.set(cv::CAP_PROP_FRAME_HEIGHT, cfg.camera.height);
            cap.set(cv::CAP_PROP_FPS, cfg.camera.rate_hz);
            if (!dpath.empty()) {
                // The D415's depth node streams Z16 over UVC: ask for raw frames.
                if (!dcap.open(dpath, cv::CAP_V4L2)) {
                    log_error("source %s: cannot open the depth device", dpath.c_str());
                    return 2;
                }
                dcap.set(cv::CAP_PROP_FOURCC, cv::VideoWriter::fourcc('Z', '1', '6', ' '));
                dcap.set(cv::CAP_PROP_CONVERT_RGB, 0);
                dcap.set(cv::CAP_PROP_FRAME_WIDTH, cfg.camera.width);
                dcap.set(cv::CAP_PROP_FRAME_HEIGHT, cfg.camera.height);
            }
        }
    }

    lcm_t *lcm = bus_open(cfg.lcm.url);
    if (!lcm) {
        detector_destroy(det);
        return 1;
    }
    bus_heartbeat_t hb;
    bus_heartbeat_init(&hb, lcm, "duet-detector");
    // DETECTIONS are sealed with the cell's key (common/auth.h): duet-control refuses
    // anything else. Off the cell (photos from a folder) a missing key only warns.
    char auth_err[512];
    int sealed = bus_auth_init(cfg.bus.key_file, AUTH_SENDER_DETECTOR, auth_err, sizeof auth_err) == 0;
    if (!sealed && kind == CONFIG_SOURCE_LCM) {
        log_error("%s", auth_err);
        lcm_destroy(lcm);
        detector_destroy(det);
        return 2;
    }
    if (!sealed)
        log_warn("%s: DETECTIONS go out unsealed (duet-control refuses them)", auth_err);
    LcmSource ls;
    bus_sub_t *camera_sub = nullptr;
    if (kind == CONFIG_SOURCE_LCM) {
        // Undecodable CAMERA messages are counted in the heartbeat (bus_subscribe_typed).
        camera_sub = bus_subscribe_typed(lcm, BUS_CH_CAMERA, duet_image_t_get_type_info(), on_camera, &ls, &hb, 2);
        if (!camera_sub) {
            log_error("cannot subscribe to %s", BUS_CH_CAMERA);
            lcm_destroy(lcm);
            detector_destroy(det);
            return 1;
        }
    }
    bus_heartbeat_set(&hb, DUET_HEARTBEAT_T_STARTING, "waiting for frames");
    log_info("model %s (%d classes, input %dx%d, roi %d,%d %dx%d); source %s%s%s", dp.model,
             detector_num_classes(det), dp.input_w, dp.input_h, dp.roi_x, dp.roi_y, dp.roi_w, dp.roi_h,
             kind == CONFIG_SOURCE_LCM ? "lcm " BUS_CH_CAMERA : kind == CONFIG_SOURCE_IMAGES ? "images " :
             kind == CONFIG_SOURCE_VIDEO ? "video " : "v4l2 ", spath.c_str(), dpath.empty() ? "" : (" + depth " + dpath).c_str());
    proc_ready("duet-detector");

    // Detection and publishing run on a worker thread (vision/pipeline.h) while this
    // thread receives and decodes the next frame.
    std::vector<duet_detection_t> out((size_t)dp.max_det);
    std::atomic<int64_t> frames{0};
    std::atomic<int64_t> last_frame_mono{clock_mono_us()};
    VisionPipeline pipe(det, dp.max_det, [&](const Frame &fr, const detector_det_t *dets, int n, const detector_timing_t &tm) {
        duet_detection_list_t msg;
        std::memset(&msg, 0, sizeof msg);
        for (int i = 0; i < n; i++) {
            const detector_det_t &d = dets[i];
            duet_detection_t &o = out[(size_t)i];
            std::memset(&o, 0, sizeof o);
            o.cls = (int8_t)d.box.cls;
            o.score = d.box.score;
            o.px_cx = d.box.cx;
            o.px_cy = d.box.cy;
            o.px_w = d.box.w;
            o.px_h = d.box.h;
            o.px_angle = d.box.angle;
            for (int k = 0; k < 3; k++) {
                o.xyz_cam[k] = d.xyz_cam[k];
                o.xyz_base_left[k] = d.xyz_base_left[k];
            }
            o.yaw = d.yaw;
            o.size = d.size;
            o.depth_m = d.depth_m;
        }
        msg.frame_utime = fr.utime;
        msg.frame_seq = fr.seq;
        msg.num = n;
        msg.detections = out.data();
        msg.utime = clock_wall_us();
        msg.latency_ms = (float)((clock_mono_us() - fr.rx_mono) / 1000.0);
        static std::vector<uint8_t> wire;
        int len = duet_detection_list_t_encoded_size(&msg);
        wire.resize((size_t)len);
        len = duet_detection_list_t_encode(wire.data(), 0, len, &msg);
        if (len > 0 && sealed)
            bus_publish_sealed(lcm, BUS_CH_DETECTIONS, wire.data(), len);
        else if (len > 0)
            lcm_publish(lcm, BUS_CH_DETECTIONS, wire.data(), (unsigned)len);
        frames++;
        last_frame_mono = clock_mono_us();
        if (print) {
            std::printf("frame %lld: %d detections (pre %.1f infer %.1f post %.1f ms)\n", (long long)fr.seq, n, tm.pre_ms,
                        tm.infer_ms, tm.post_ms);
            for (int i = 0; i < n; i++) {
                const detector_det_t &d = dets[i];
                std::printf("  %s %.2f px (%.1f, %.1f) %.1fx%.1f %.1f deg | base (%.4f, %.4f, %.4f) m yaw %.1f deg size %.1f mm\n",
                            d.box.cls == 0 ? "bolt" : d.box.cls == 1 ? "nut" : "reference", d.box.score, d.box.cx, d.box.cy,
                            d.box.w, d.box.h, d.box.angle * 180 / M_PI, d.xyz_base_left[0], d.xyz_base_left[1],
                            d.xyz_base_left[2], d.yaw * 180 / M_PI, d.size * 1e3);
            }
            std::fflush(stdout);
        }
    });
    Frame fr;
    int64_t bad = 0, submitted = 0;
    clock_rate_t rate;
    double fhz = cfg.detector.file_rate_hz;
    clock_rate_init(&rate, fhz > 0 ? fhz : 1000.0);
    log_limit_t lim_bad = {0, 0};
    int exit_code = 0;
    while (!proc_should_stop()) {
        bool have = false;
        std::string why;
        if (kind == CONFIG_SOURCE_LCM) {
            if (bus_handle_for(lcm, 20000) < 0) {
                log_error("lcm: handle failed");
                exit_code = 1;
                break;
            }
            if (ls.pending) {
                duet_image_t *m = ls.pending;
                ls.pending = nullptr;
                fr.rx_mono = ls.pending_rx;
                if (imgcodec_decode_frame(m, fr.bgr, fr.depth, why) == 0) {
                    fr.utime = m->utime;
                    fr.seq = m->seq;
                    fr.fx = m->fx; fr.fy = m->fy; fr.cx = m->cx; fr.cy = m->cy;
                    fr.depth_scale = m->depth_scale;
                    have = true;
                } else {
                    bad++;
                    if (log_every(&lim_bad, 5000000))
                        log_warn("CAMERA frame %lld rejected: %s (%lld so far)", (long long)m->seq, why.c_str(), (long long)bad);
                }
                duet_image_t_destroy(m);
            }
        } else {
            // Files and devices, paced by detector.file_rate_hz (devices by themselves).
            if (kind != CONFIG_SOURCE_V4L2 && fhz > 0) {
                int64_t left = clock_rate_remaining_us(&rate);
                if (left > 0) {
                    lcm_handle_timeout(lcm, (int)std::min<int64_t>(left / 1000 + 1, 100));
                    bus_heartbeat_poll(&hb);
                    continue;
                }
                clock_rate_advance(&rate);
            }
            fr.rx_mono = clock_mono_us();
            fr.utime = clock_wall_us();
            fr.fx = fr.fy = fr.cx = fr.cy = fr.depth_scale = 0;
            if (kind == CONFIG_SOURCE_IMAGES) {
                if (file_i >= files.size()) {
                    if (!cfg.detector.loop)
                        break;
                    file_i = 0;
                }
                const std::string &f = files[file_i++];
                fr.seq = (int64_t)file_i - 1;
                fr.bgr = cv::imread(f, cv::IMREAD_COLOR);
                fr.depth.release();
                if (fr.bgr.empty()) {
                    bad++;
                    log_warn("image %s: cannot read it, skipped", f.c_str());
                    continue;
                }
                if (!dpath.empty()) {
                    std::string dp2 = dpath + "/" + base_no_ext(f) + ".png";
                    fr.depth = cv::imread(dp2, cv::IMREAD_UNCHANGED);
                    if (!fr.depth.empty() && (fr.depth.type() != CV_16UC1 || fr.depth.size() != fr.bgr.size())) {
                        log_warn("depth %s: not a 16-bit image of the colour's size, ignored", dp2.c_str());
                        fr.depth.release();
                    }
                }
                have = true;
            } else {
                if (!cap.read(fr.bgr) || fr.bgr.empty()) {
                    if (kind == CONFIG_SOURCE_VIDEO && cfg.detector.loop) {
                        cap.set(cv::CAP_PROP_POS_FRAMES, 0);
                        continue;
                    }
                    if (kind == CONFIG_SOURCE_VIDEO)
                        break;
                    log_error("source %s: the device stopped delivering frames", spath.c_str());
                    exit_code = 1;
                    break;
                }
                fr.seq = submitted;
                fr.depth.release();
                if (dcap.isOpened()) {
                    cv::Mat raw;
                    if (dcap.read(raw) && !raw.empty()) {
                        // Z16 arrives as 2 bytes per pixel; reinterpret as 16-bit.
                        if (raw.type() == CV_16UC1)
                            fr.depth = raw;
                        else if (raw.total() * raw.elemSize() == (size_t)fr.bgr.rows * fr.bgr.cols * 2)
                            fr.depth = cv::Mat(fr.bgr.rows, fr.bgr.cols, CV_16UC1, raw.data).clone();
                    }
                }
                have = true;
            }
        }
        bus_heartbeat_poll(&hb);
        int64_t now = clock_mono_us();
        if (!have) {
            if (now - last_frame_mono > 2000000 && hb.state != DUET_HEARTBEAT_T_DEGRADED && frames > 0)
                bus_heartbeat_set(&hb, DUET_HEARTBEAT_T_DEGRADED, "no frames for 2 s");
            if (frames > 0 && now - last_frame_mono < 2000000 && hb.state != DUET_HEARTBEAT_T_OK)
                bus_heartbeat_set(&hb, DUET_HEARTBEAT_T_OK, "detecting");
            continue;
        }
        // Live sources: the newest frame wins; files: every frame is processed.
        if (kind == CONFIG_SOURCE_LCM || kind == CONFIG_SOURCE_V4L2)
            pipe.submit(fr);
        else
            pipe.submit_wait(fr);
        submitted++;
        hb.rx_messages = frames;
        hb.rx_rejected = bad + pipe.failed();
        if (frames > 0 && hb.state != DUET_HEARTBEAT_T_OK)
            bus_heartbeat_set(&hb, DUET_HEARTBEAT_T_OK, "detecting");
        proc_watchdog();
        if (max_frames > 0 && submitted >= max_frames)
            break;
    }
    pipe.drain();
    proc_stopping();
    log_info("stopping: %lld frames, %lld rejected, %lld dropped (newer frame arrived)", (long long)frames.load(),
             (long long)(bad + pipe.failed()), (long long)(ls.dropped + pipe.dropped()));
    bus_heartbeat_set(&hb, DUET_HEARTBEAT_T_STOPPING, "stopping");
    if (ls.pending)
        duet_image_t_destroy(ls.pending);
    bus_unsubscribe(lcm, camera_sub);
    lcm_destroy(lcm);
    detector_destroy(det);
    return exit_code;
}
