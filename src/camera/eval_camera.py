"""make eval-camera: depth-to-colour alignment of duet-camera's frame path on the SDK's
software device (src/camera/swscene.py: known intrinsics, a 15 mm baseline, a 50 mm step
on a tilted floor, moving every frame).

Each frameset goes through capture.Capture (the SDK's rs.align, the JPEG/PNG encoding
duet-camera publishes) and is decoded again; the aligned depth at every colour pixel is
compared with the ray-cast geometry. Prints
    EVAL camera align_err_px=... align_err_mm=... frames=... wrong_px=... baseline_mm=15
align_err_px: the worst misplaced pixel of the step over all frames (distance from its
centre to where the geometry agrees with it); align_err_mm: the worst depth error of the
pixels placed right (1 mm Z16 units: 0.5 mm of it is quantisation). Goal <= 1 px, <= 1 mm.
With --no-align the raw depth is scored as if it were aligned (the error alignment removes).
"""
import argparse
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
sys.path.insert(0, os.environ.get("DUET_LCMTYPES_PY") or os.path.join(HERE, "..", "..", "build", "lcmtypes", "python"))

import numpy as np  # noqa: E402

import camconfig  # noqa: E402
import capture  # noqa: E402
import swscene  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--frames", type=int, default=8)
    ap.add_argument("--no-align", action="store_true")
    args = ap.parse_args()
    from duet import image_t
    cfg = {k: v[1] for k, v in camconfig.REALSENSE.items()}
    cfg.update(spatial=False, temporal=False)  # the geometry, not the smoothing
    cam = swscene.SoftwareCamera()
    sync = cam.start()
    cap = capture.Capture(cfg, swscene.DEPTH_UNITS)
    worst_px = worst_mm = 0.0
    frames = wrong = 0
    for k in range(args.frames + 1):
        cam.inject(k)
        ok, fs = sync.try_wait_for_frames(2000)
        if not ok or fs.size() < 2:
            continue  # the syncer's first frameset may hold colour alone
        if args.no_align:
            d = np.asanyarray(fs.get_depth_frame().get_data()) * swscene.DEPTH_UNITS
        else:
            m = cap.process(fs, image_t, k)
            d = capture.decode_png16(m.depth) * m.depth_scale
            if swscene.frame_of_color(capture.decode_jpeg(m.color)) != k:
                print("eval-camera: frame %d paired with another frame's colour" % k, file=sys.stderr)
                return 1
        px, mm, n_wrong, _ = swscene.score(d, k)
        worst_px, worst_mm = max(worst_px, px), max(worst_mm, mm)
        frames += 1
        wrong += n_wrong
    cam.close()
    print("EVAL camera align_err_px=%.2f align_err_mm=%.2f frames=%d wrong_px=%d baseline_mm=%g%s"
          % (worst_px, worst_mm, frames, wrong, swscene.BASELINE_M * 1000, " align=off" if args.no_align else ""))
    return 0


if __name__ == "__main__":
    sys.exit(main())
