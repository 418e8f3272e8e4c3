// pipeline: two stages on two threads for duet-detector (C++ only, vision-internal).
// The caller's thread receives and decodes frame k+1 while a worker thread runs the
// detector on frame k and hands its results to a callback (which publishes). One
// frame waits at most: a newer frame replaces a waiting one (counted as dropped), so
// latency stays bounded by about two frame times and the newest frame always wins.
#ifndef DUET_VISION_PIPELINE_H
#define DUET_VISION_PIPELINE_H

#include <condition_variable>
#include <cstdint>
#include <functional>
#include <string>
#include <mutex>
#include <thread>
#include <vector>

#include <opencv2/core.hpp>

#include "detector.h"

extern "C" {
#include "duet_detection_t.h"
}

// One detection as DETECTIONS carries it (lcmtypes/duet_detection_t.lcm): every field
// set, the rest zero. What duet-detector publishes and bench_vision times.
void vision_detection_message(const detector_det_t &d, duet_detection_t &o);

struct VisionFrame {
    cv::Mat bgr;
    cv::Mat depth;          // CV_16UC1 or empty
    int64_t utime = 0, seq = 0;
    int64_t rx_mono = 0;    // receipt time (monotonic us) for the latency figure
    double fx = 0, fy = 0, cx = 0, cy = 0, depth_scale = 0;  // 0: keep the detector's
    std::string name;       // the image file it came from ("" for other sources)
};

class VisionPipeline {
public:
    using Callback = std::function<void(const VisionFrame &, const detector_det_t *, int, const detector_timing_t &)>;

    VisionPipeline(detector_t *det, int max_det, Callback cb);
    ~VisionPipeline();

    // Queues a frame (swapped with f). Returns false when it replaced a waiting frame.
    bool submit(VisionFrame &f);
    // Queues a frame after the waiting slot is free (no frame is ever dropped): for
    // throughput measurements and file sources.
    void submit_wait(VisionFrame &f);
    // Blocks until nothing is waiting or running.
    void drain();
    int64_t dropped() const { return dropped_; }
    int64_t failed() const { return failed_; }

private:
    void run();
    detector_t *det_;
    Callback cb_;
    std::vector<detector_det_t> dets_;
    std::mutex mu_;
    std::condition_variable cv_;
    VisionFrame waiting_;
    bool have_waiting_ = false, busy_ = false, stop_ = false;
    int64_t dropped_ = 0, failed_ = 0;
    std::thread worker_;
};

#endif
