"""duet video: cell.mp4, the camera view of a recorded run with what the cell made of it.

    build/venv/bin/python tools/video.py RUN/run.lcmlog [--out RUN/cell.mp4] [--fps N]

Every CAMERA frame in the log (the launcher's recorder keeps 1.5 a second of camera
time, --camera-hz) becomes one video frame, drawn with:
  - the detections of that frame (DETECTIONS whose frame_seq is the frame's seq, else
    of the newest frame at most 15 frames earlier; the oriented pixel boxes of
    detection_t, class and score),
  - each arm's planner state, `*` on the lock holder, and the lock holder by name,
  - d_min: the planner's (link centre lines; red under d_stop, yellow under d_slow,
    the limits it applies to) and, in simulation, SIM_TRUTH's (link surfaces, ~70 mm
    less: the two links' radii),
  - time since the start of the log, parts sorted and remaining.
The state shown is the newest PLANNER_STATUS / SIM_TRUTH received before the frame.
The video runs at the frames' own rate (one second of video per second of camera time)
unless --fps is given. MPEG-4 Part 2 ('mp4v', what OpenCV's pip wheel encodes; VLC,
ffplay and mpv play it). A log without CAMERA frames writes nothing and says so in one
line (exit 0); an unreadable log or a video that cannot be written exits 1.
"""

import argparse
import bisect
import math
import os
import struct
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, os.path.join(ROOT, "build", "lcmtypes", "python"))

import cv2  # noqa: E402  (opencv-python-headless, tools/requirements.txt)
import lcm  # noqa: E402
import numpy as np  # noqa: E402
from duet import detection_list_t, image_t, planner_status_t, sim_truth_t  # noqa: E402

STATE_NAMES = ["IDLE", "PICK", "PICK_LOCK", "GRIP", "PLACE", "PLACE_LOCK", "UNGRIP", "DONE"]
CLASS_NAMES = {0: "bolt", 1: "nut", 2: "ref"}
CLASS_BGR = {0: (0, 140, 255), 1: (255, 200, 0), 2: (160, 160, 160)}  # orange, cyan, grey
ARM_BGR = ((200, 120, 30), (30, 130, 255))  # left blue, right orange (tools/plot.py's colours)
WHITE, RED, YELLOW, GREEN = (255, 255, 255), (60, 60, 255), (0, 230, 255), (90, 220, 90)
FONT = cv2.FONT_HERSHEY_SIMPLEX


def decode_color(img):
    """image_t colour -> BGR uint8 array, or None for a frame without usable colour."""
    if img.color_encoding == image_t.COLOR_JPEG:
        bgr = cv2.imdecode(np.frombuffer(img.color, np.uint8), cv2.IMREAD_COLOR)
        return bgr
    n = img.width * img.height * 3
    if img.color_encoding in (image_t.COLOR_RGB8, image_t.COLOR_BGR8) and len(img.color) == n > 0:
        arr = np.frombuffer(img.color, np.uint8).reshape(img.height, img.width, 3)
        return cv2.cvtColor(arr, cv2.COLOR_RGB2BGR) if img.color_encoding == image_t.COLOR_RGB8 else arr.copy()
    return None


def first_pass(path):
    """frame_seq -> detection_list_t (detections come after their frame), and the CAMERA
    frames' own stamps (image_t.utime, the int64 after the 8-byte fingerprint)."""
    dets, stamps = {}, []
    for ev in lcm.EventLog(path, "r"):
        if ev.channel == "DETECTIONS":
            try:
                d = detection_list_t.decode(ev.data)
            except ValueError:
                continue
            dets[d.frame_seq] = d
        elif ev.channel == "CAMERA" and len(ev.data) >= 16:
            stamps.append(struct.unpack_from(">q", ev.data, 8)[0])
    return dets, stamps


def text(frame, s, org, color=WHITE, scale=0.5):
    cv2.putText(frame, s, org, FONT, scale, (0, 0, 0), 3, cv2.LINE_AA)
    cv2.putText(frame, s, org, FONT, scale, color, 1, cv2.LINE_AA)


def draw_detections(frame, dets):
    for d in dets.detections if dets is not None else []:
        box = cv2.boxPoints(((d.px_cx, d.px_cy), (d.px_w, d.px_h), math.degrees(d.px_angle)))
        color = CLASS_BGR.get(d.cls, WHITE)
        cv2.polylines(frame, [np.round(box).astype(np.int32)], True, color, 2, cv2.LINE_AA)
        label = "%s %.2f" % (CLASS_NAMES.get(d.cls, "?"), d.score)
        top = int(min(p[1] for p in box)) - 4
        text(frame, label, (int(d.px_cx - 20), max(12, top)), color, 0.4)


def dist_color(d, status):
    if status is None:
        return WHITE
    if d < status.d_stop:
        return RED
    if d < status.d_slow:
        return YELLOW
    return GREEN


def line(frame, y, pieces, scale=0.45):
    """Draws (text, colour) pieces left to right on one banner line."""
    x = 8
    for s, color in pieces:
        text(frame, s, (x, y), color, scale)
        x += cv2.getTextSize(s + "   ", FONT, scale, 1)[0][0]


def banner_rows(t_s, status, truth, ndet):
    """The banner's three rows of (text, colour): time, each arm's state (`*` on the
    lock holder) and the lock holder; d_min; sorting progress and detections."""
    row1 = [("t %.1f s" % t_s, WHITE)]
    row2 = []
    if status is None:
        row1.append(("no PLANNER_STATUS yet", YELLOW))
    else:
        holder = "none"
        for i, arm in enumerate(("left", "right")):
            a = status.arms[i]
            name = STATE_NAMES[a.state] if 0 <= a.state < len(STATE_NAMES) else "?"
            row1.append(("%s %s%s" % (arm, name, "*" if a.lock else ""), ARM_BGR[i]))
            holder = arm if a.lock else holder
        row1.append(("lock: %s" % holder, WHITE))
        row2.append(("d_min %.3f m centre lines" % status.d_min, dist_color(status.d_min, status)))
    if truth is not None:
        # White: d_stop and d_slow are limits on the centre-line distance, not on this one.
        row2.append(("%.3f m surfaces (sim)" % truth.d_min, WHITE))
    if status is not None:
        row2.append(("d_stop %.3f d_slow %.3f" % (status.d_stop, status.d_slow), WHITE))
    if truth is not None:
        row3 = [("sorted %d  remaining %d  contacts %d" % (truth.sorted, truth.remaining, truth.contacts), WHITE)]
    elif status is not None:
        row3 = [("sorted %d  known %d" % (status.objects_sorted, status.objects_known), WHITE)]
    else:
        row3 = []
    row3.append(("detections %d" % ndet, WHITE))
    return row1, row2, row3


def draw_status(frame, t_s, status, truth, ndet):
    band = frame[0:64, :]
    band[:] = (band * 0.35).astype(np.uint8)
    for y, row in zip((18, 38, 58), banner_rows(t_s, status, truth, ndet)):
        line(frame, y, row)


# The detector works on the newest frame it has (about 8 to 30 a second), so a kept
# frame often has no list of its own: it is drawn with the newest list of a frame at
# most this many frames before it (0.5 s at 30 Hz), the parts barely move in between.
MAX_FRAMES_BACK = 15


def detections_for(dets, det_seqs, seq):
    """The detections of frame `seq`, else of the newest frame up to MAX_FRAMES_BACK before it."""
    i = bisect.bisect_right(det_seqs, seq) - 1
    if i >= 0 and seq - det_seqs[i] <= MAX_FRAMES_BACK:
        return dets[det_seqs[i]]
    return None


def render(path, out, fps=None):
    """Writes `out`; returns (frames written, frames in the log), or (0, 0) for none."""
    dets, stamps = first_pass(path)
    det_seqs = sorted(dets)
    writer, written, total = None, 0, 0
    t0 = status = truth = None
    tmp = out[:-4] + ".part.mp4" if out.endswith(".mp4") else out + ".part.mp4"
    if not stamps:
        return 0, 0
    if fps is None:
        span = (max(stamps) - min(stamps)) * 1e-6
        fps = (len(stamps) - 1) / span if len(stamps) > 1 and span > 0 else 2.0
        fps = min(30.0, max(1.0, fps))
    for ev in lcm.EventLog(path, "r"):
        if t0 is None:
            t0 = ev.timestamp
        try:
            if ev.channel == "PLANNER_STATUS":
                status = planner_status_t.decode(ev.data)
            elif ev.channel == "SIM_TRUTH":
                truth = sim_truth_t.decode(ev.data)
            elif ev.channel == "CAMERA":
                img = image_t.decode(ev.data)
            else:
                continue
        except ValueError:
            continue  # another type on the channel, or a corrupt event
        if ev.channel != "CAMERA":
            continue
        total += 1
        frame = decode_color(img)
        if frame is None:
            continue
        if writer is None:
            size = (frame.shape[1], frame.shape[0])
            writer = cv2.VideoWriter(tmp, cv2.VideoWriter_fourcc(*"mp4v"), fps, size)
            if not writer.isOpened():
                raise OSError("OpenCV cannot write %s" % tmp)
        elif (frame.shape[1], frame.shape[0]) != size:
            frame = cv2.resize(frame, size)
        d = detections_for(dets, det_seqs, img.seq)
        draw_detections(frame, d)
        draw_status(frame, (ev.timestamp - t0) * 1e-6, status, truth, d.num if d is not None else 0)
        writer.write(frame)
        written += 1
    if writer is not None:
        writer.release()
        os.replace(tmp, out)
    return written, total


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("log")
    ap.add_argument("--out", help="the video (default: cell.mp4 beside the log)")
    ap.add_argument("--fps", type=float, help="video frame rate (default: the frames' own rate)")
    args = ap.parse_args()
    out = args.out or os.path.join(os.path.dirname(os.path.abspath(args.log)), "cell.mp4")
    if args.fps is not None and not 0.1 <= args.fps <= 120:
        print("video: --fps %g is out of range (expected 0.1 .. 120)" % args.fps, file=sys.stderr)
        return 2
    try:
        written, total = render(args.log, out, args.fps)
    except (IOError, OSError) as e:
        print("video: %s: %s" % (args.log, e), file=sys.stderr)
        return 1
    if total == 0:
        print("video: %s has no CAMERA frames; %s skipped" % (args.log, os.path.basename(out)))
        return 0
    if written == 0:
        print("video: none of the %d CAMERA frames in %s has a colour image; %s skipped" %
              (total, args.log, os.path.basename(out)))
        return 0
    print("video: %d frames (%d in the log) -> %s" % (written, total, out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
