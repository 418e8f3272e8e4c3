// source: where duet-detector's frames come from (C++ only, vision-internal). Every
// kind of source (CAMERA over LCM, image files or a folder, a video file, a V4L2
// device) implements FrameSource; source_open() picks one by its name, in one place.
//
// Life of a source: source_open() opens files and devices before anything is announced
// (a broken one is one clear line, exit status 2); start() joins the bus once it is open
// (only the LCM source needs it; a failure there is exit status 1); next() is called in
// a loop for frames; stop() leaves the bus before it is destroyed.
#ifndef DUET_VISION_SOURCE_H
#define DUET_VISION_SOURCE_H

#include <cstdint>
#include <memory>
#include <string>

#include <lcm/lcm.h>

extern "C" {
#include "common/bus.h"
}

#include "pipeline.h"

struct SourceParams {
    std::string path;          // detector.source_path or --source-path
    std::string depth_path;    // detector.depth_path or --depth-path ("" for none)
    bool loop = false;         // detector.loop: files and videos start again at the end
    int width = 0, height = 0; // camera.width/height: asked of a V4L2 device
    double rate_hz = 0;        // camera.rate_hz: asked of a V4L2 device
};

class FrameSource {
public:
    enum Next {
        FRAME,    // fr holds a frame
        IDLE,     // nothing yet (a live source between frames)
        SKIP,     // nothing this time, ask again at once (a bad file, a video's rewind)
        END,      // no more frames: stop, exit status 0
        FAILED    // the source broke (logged): stop, exit status 1
    };
    virtual ~FrameSource() = default;
    // Joins the bus (lcm, with the heartbeat that counts undecodable messages).
    virtual bool start(lcm_t *, bus_heartbeat_t *, std::string &) { return true; }
    virtual void stop(lcm_t *) {}
    virtual Next next(VisionFrame &fr) = 0;
    // Live: the newest frame wins (a waiting one is replaced); else every frame counts.
    virtual bool live() const = 0;
    // Paced by detector.file_rate_hz (files and videos; devices and LCM pace themselves).
    virtual bool paced() const { return false; }
    int64_t rejected() const { return rejected_; }   // frames that could not be read
    virtual int64_t dropped() const { return 0; }    // frames replaced by a newer one
protected:
    int64_t rejected_ = 0;
};

// The source named kind ("lcm", "images", "video", "v4l2"), opened; nullptr with the
// reason in err when it cannot be.
std::unique_ptr<FrameSource> source_open(const std::string &kind, const SourceParams &p, std::string &err);

// The names source_open() takes, in the order of config.h's CONFIG_SOURCE_* values.
extern const char *const k_source_names[4];

#endif
