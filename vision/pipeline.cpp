// pipeline: see pipeline.h.
#include <cstring>

#include "pipeline.h"

#include <utility>

VisionPipeline::VisionPipeline(detector_t *det, int max_det, Callback cb)
    : det_(det), cb_(std::move(cb)), dets_((size_t)(max_det > 0 ? max_det : DETECTOR_MAX_DET))
{
    worker_ = std::thread([this] { run(); });
}

VisionPipeline::~VisionPipeline()
{
    {
        std::lock_guard<std::mutex> lk(mu_);
        stop_ = true;
    }
    cv_.notify_all();
    worker_.join();
}

bool VisionPipeline::submit(VisionFrame &f)
{
    bool replaced;
    {
        std::lock_guard<std::mutex> lk(mu_);
        replaced = have_waiting_;
        if (replaced)
            dropped_++;
        std::swap(waiting_, f);
        have_waiting_ = true;
    }
    cv_.notify_all();
    return !replaced;
}

void VisionPipeline::submit_wait(VisionFrame &f)
{
    {
        std::unique_lock<std::mutex> lk(mu_);
        cv_.wait(lk, [this] { return !have_waiting_; });
        std::swap(waiting_, f);
        have_waiting_ = true;
    }
    cv_.notify_all();
}

void VisionPipeline::drain()
{
    std::unique_lock<std::mutex> lk(mu_);
    cv_.wait(lk, [this] { return !have_waiting_ && !busy_; });
}

void VisionPipeline::run()
{
    VisionFrame cur;
    for (;;) {
        {
            std::unique_lock<std::mutex> lk(mu_);
            busy_ = false;
            cv_.notify_all();
            cv_.wait(lk, [this] { return stop_ || have_waiting_; });
            if (stop_)
                return;
            std::swap(cur, waiting_);
            have_waiting_ = false;
            busy_ = true;
        }
        cv_.notify_all();   // the waiting slot is free
        if (cur.fx > 0)
            detector_set_intrinsics(det_, cur.fx, cur.fy, cur.cx, cur.cy, cur.depth_scale);
        detector_timing_t tm = {0, 0, 0};
        const uint16_t *dptr = cur.depth.empty() ? nullptr : cur.depth.ptr<uint16_t>();
        int dstride = cur.depth.empty() ? 0 : (int)(cur.depth.step[0] / 2);
        int n = detector_run(det_, cur.bgr.ptr<uint8_t>(), cur.bgr.cols, cur.bgr.rows, (int)cur.bgr.step[0], dptr,
                             dstride, dets_.data(), (int)dets_.size(), &tm);
        if (n < 0) {
            failed_++;
            continue;
        }
        cb_(cur, dets_.data(), n, tm);
    }
}

void vision_detection_message(const detector_det_t &d, duet_detection_t &o)
{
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
