// source: see source.h.
#include "source.h"

#include <algorithm>
#include <cerrno>
#include <cstring>
#include <dirent.h>
#include <sys/stat.h>
#include <vector>

#include <opencv2/core.hpp>
#include <opencv2/imgcodecs.hpp>
#include <opencv2/videoio.hpp>

extern "C" {
#include "common/clock.h"
#include "common/log.h"
#include "duet_image_t.h"
}

#include "imgcodec.h"

const char *const k_source_names[4] = { "lcm", "images", "video", "v4l2" };

namespace {

// Stamps a frame from a file or a device: received now, the detector's intrinsics.
void stamp_local(VisionFrame &fr)
{
    fr.rx_mono = clock_mono_us();
    fr.utime = clock_wall_us();
    fr.fx = fr.fy = fr.cx = fr.cy = fr.depth_scale = 0;
}

// ---- CAMERA over LCM: only the newest message is kept (older ones are dropped). ----
class LcmSource : public FrameSource {
public:
    ~LcmSource() override
    {
        if (pending_)
            duet_image_t_destroy(pending_);
    }
    bool start(lcm_t *lcm, bus_heartbeat_t *hb, std::string &err) override
    {
        lcm_ = lcm;
        // Undecodable CAMERA messages are counted in the heartbeat (bus_subscribe_typed).
        sub_ = bus_subscribe_typed(lcm, BUS_CH_CAMERA, duet_image_t_get_type_info(), on_camera, this, hb, 2);
        if (!sub_)
            err = std::string("cannot subscribe to ") + BUS_CH_CAMERA;
        return sub_ != nullptr;
    }
    void stop(lcm_t *lcm) override
    {
        bus_unsubscribe(lcm, sub_);
        sub_ = nullptr;
    }
    Next next(VisionFrame &fr) override
    {
        if (bus_handle_for(lcm_, 20000) < 0) {
            log_error("lcm: handle failed");
            return FAILED;
        }
        if (!pending_)
            return IDLE;
        duet_image_t *m = pending_;
        pending_ = nullptr;
        fr.rx_mono = pending_rx_;
        std::string why;
        Next r = IDLE;
        if (imgcodec_decode_frame(m, fr.bgr, fr.depth, why) == 0) {
            fr.utime = m->utime;
            fr.seq = m->seq;
            fr.fx = m->fx;
            fr.fy = m->fy;
            fr.cx = m->cx;
            fr.cy = m->cy;
            fr.depth_scale = m->depth_scale;
            r = FRAME;
        } else {
            rejected_++;
            if (log_every(&lim_bad_, 5000000))
                log_warn("CAMERA frame %lld rejected: %s (%lld so far)", (long long)m->seq, why.c_str(),
                         (long long)rejected_);
        }
        duet_image_t_destroy(m);
        return r;
    }
    bool live() const override { return true; }
    int64_t dropped() const override { return dropped_; }

private:
    static void on_camera(const char *, const void *raw, void *user)
    {
        LcmSource *s = static_cast<LcmSource *>(user);
        if (s->pending_) {
            s->dropped_++;
            duet_image_t_destroy(s->pending_);
        }
        s->pending_ = duet_image_t_copy(static_cast<const duet_image_t *>(raw));
        s->pending_rx_ = clock_mono_us();
    }
    lcm_t *lcm_ = nullptr;
    bus_sub_t *sub_ = nullptr;
    duet_image_t *pending_ = nullptr;   // newest undecoded message (owned copy)
    int64_t pending_rx_ = 0, dropped_ = 0;
    log_limit_t lim_bad_ = { 0, 0 };
};

// ---- image files, or a folder of them (sorted by name), with optional depth PNGs ----
bool is_image_name(const std::string &n)
{
    std::string l = n;
    std::transform(l.begin(), l.end(), l.begin(), ::tolower);
    for (const char *e : { ".png", ".jpg", ".jpeg", ".bmp", ".ppm" })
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

// A source read from detector.source_path (files, a video, a device).
class PathSource : public FrameSource {
protected:
    // Keeps p; false with the reason in err when p has no path.
    bool take(const SourceParams &p, const char *kind, std::string &err)
    {
        p_ = p;
        if (p.path.empty()) {
            err = std::string("detector.source = ") + kind + " needs detector.source_path";
            return false;
        }
        return true;
    }
    SourceParams p_;
};

// Files and videos: every frame counts, paced by detector.file_rate_hz.
class FileSource : public PathSource {
public:
    bool live() const override { return false; }
    bool paced() const override { return true; }
};

class ImageSource : public FileSource {
public:
    bool open(const SourceParams &p, std::string &err)
    {
        return take(p, "images", err) && list_images(p.path, files_, err);
    }
    Next next(VisionFrame &fr) override
    {
        if (i_ >= files_.size()) {
            if (!p_.loop)
                return END;
            i_ = 0;
        }
        stamp_local(fr);
        const std::string &f = files_[i_++];
        fr.seq = (int64_t)i_ - 1;
        fr.name = f;
        fr.bgr = cv::imread(f, cv::IMREAD_COLOR);
        fr.depth.release();
        if (fr.bgr.empty()) {
            rejected_++;
            log_warn("image %s: cannot read it, skipped", f.c_str());
            return SKIP;
        }
        if (!p_.depth_path.empty()) {
            std::string d = p_.depth_path + "/" + base_no_ext(f) + ".png";
            fr.depth = cv::imread(d, cv::IMREAD_UNCHANGED);
            if (!fr.depth.empty() && (fr.depth.type() != CV_16UC1 || fr.depth.size() != fr.bgr.size())) {
                log_warn("depth %s: not a 16-bit image of the colour's size, ignored", d.c_str());
                fr.depth.release();
            }
        }
        return FRAME;
    }

private:
    std::vector<std::string> files_;
    size_t i_ = 0;
};

// ---- a video file (OpenCV's decoders) ----
class VideoSource : public FileSource {
public:
    bool open(const SourceParams &p, std::string &err)
    {
        if (!take(p, "video", err))
            return false;
        if (!cap_.open(p.path) || !cap_.isOpened()) {
            err = "source " + p.path + ": cannot open it as a video file";
            return false;
        }
        return true;
    }
    Next next(VisionFrame &fr) override
    {
        stamp_local(fr);
        if (!cap_.read(fr.bgr) || fr.bgr.empty()) {
            if (!p_.loop)
                return END;
            cap_.set(cv::CAP_PROP_POS_FRAMES, 0);
            return SKIP;
        }
        fr.seq = n_++;
        fr.depth.release();
        return FRAME;
    }

private:
    cv::VideoCapture cap_;
    int64_t n_ = 0;   // frames delivered: the seq
};

// ---- a V4L2 device (colour), with an optional Z16 depth node ----
class V4l2Source : public PathSource {
public:
    bool open(const SourceParams &p, std::string &err)
    {
        if (!take(p, "v4l2", err))
            return false;
        if (!cap_.open(p.path, cv::CAP_V4L2) || !cap_.isOpened()) {
            err = "source " + p.path + ": cannot open it as a V4L2 device";
            return false;
        }
        cap_.set(cv::CAP_PROP_FRAME_WIDTH, p.width);
        cap_.set(cv::CAP_PROP_FRAME_HEIGHT, p.height);
        cap_.set(cv::CAP_PROP_FPS, p.rate_hz);
        if (p.depth_path.empty())
            return true;
        // The D415's depth node streams Z16 over UVC: ask for raw frames.
        if (!dcap_.open(p.depth_path, cv::CAP_V4L2)) {
            err = "source " + p.depth_path + ": cannot open the depth device";
            return false;
        }
        dcap_.set(cv::CAP_PROP_FOURCC, cv::VideoWriter::fourcc('Z', '1', '6', ' '));
        dcap_.set(cv::CAP_PROP_CONVERT_RGB, 0);
        dcap_.set(cv::CAP_PROP_FRAME_WIDTH, p.width);
        dcap_.set(cv::CAP_PROP_FRAME_HEIGHT, p.height);
        return true;
    }
    Next next(VisionFrame &fr) override
    {
        stamp_local(fr);
        if (!cap_.read(fr.bgr) || fr.bgr.empty()) {
            log_error("source %s: the device stopped delivering frames", p_.path.c_str());
            return FAILED;
        }
        fr.seq = n_++;
        fr.depth.release();
        cv::Mat raw;
        if (dcap_.isOpened() && dcap_.read(raw) && !raw.empty()) {
            // Z16 arrives as 2 bytes per pixel; reinterpret as 16-bit.
            if (raw.type() == CV_16UC1)
                fr.depth = raw;
            else if (raw.total() * raw.elemSize() == (size_t)fr.bgr.rows * fr.bgr.cols * 2)
                fr.depth = cv::Mat(fr.bgr.rows, fr.bgr.cols, CV_16UC1, raw.data).clone();
        }
        return FRAME;
    }
    bool live() const override { return true; }

private:
    cv::VideoCapture cap_, dcap_;
    int64_t n_ = 0;
};

template <class S> std::unique_ptr<FrameSource> opened(const SourceParams &p, std::string &err)
{
    std::unique_ptr<S> s(new S);
    if (!s->open(p, err))
        return nullptr;
    return std::unique_ptr<FrameSource>(s.release());
}

} // namespace

std::unique_ptr<FrameSource> source_open(const std::string &kind, const SourceParams &p, std::string &err)
{
    if (kind == "lcm")
        return std::unique_ptr<FrameSource>(new LcmSource);
    if (kind == "images")
        return opened<ImageSource>(p, err);
    if (kind == "video")
        return opened<VideoSource>(p, err);
    if (kind == "v4l2")
        return opened<V4l2Source>(p, err);
    err = "--source " + kind + ": expected lcm, images, video or v4l2";
    return nullptr;
}
