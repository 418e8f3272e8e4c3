#!/usr/bin/env python3
"""Pre-labels real photographs with duet-detector, for correction by hand.

Never part of CI's training; the standard library and the built detector only:

  tools/prelabel_photos.py PHOTOS_DIR OUT_DIR [--config config/sim.conf] [--model ONNX]

PHOTOS_DIR holds the photos (png/jpg/bmp, sub-folders allowed). OUT_DIR receives an
ultralytics OBB folder: images/ (the photos, copied; a sub-folder's photo is named
`sub__name.png`), labels/ (`cls x1 y1 .. x4 y4`, normalised, classes 0 bolt, 1 nut;
the detector's reference class is left out) and data.yaml. The boxes are the ones
duet-detector finds (`--source images --print`): the same letterbox, all three passes
(detector.model2, model3), thresholds and NMS as on the cell, so what you correct is what the
cell would have done. Correct them in a labelling tool that reads and writes this format
(CVAT: import and export "Ultralytics YOLO Oriented Bounding Boxes 1.0"), then train with
`make train PHOTOS=OUT_DIR` or evaluate with `make eval-photos PHOTOS_EVAL=OUT_DIR`
(models/README.md: keep a held-out set that is never trained on).
"""
import argparse
import math
import os
import re
import shutil
import subprocess
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
EXTS = (".png", ".jpg", ".jpeg", ".bmp")
CLASSES = {"bolt": 0, "nut": 1}
# duet-detector --print (vision/detector_main.cpp): a frame line, then one line a box.
FRAME = re.compile(r"^frame \d+: \d+ detections \(.*\) (\d+)x(\d+) (.+)$")
BOX = re.compile(r"^  (\w+) [\d.]+ px \(([-\d.]+), ([-\d.]+)\) ([\d.]+)x([\d.]+) ([-\d.]+) deg")


def corners(cx, cy, w, h, angle_deg):
    """The four corners (px) of a box of w x h about (cx, cy), w along the angle
    (detector.h: clockwise on screen, image y down)."""
    a = math.radians(angle_deg)
    ux, uy = math.cos(a) * w / 2, math.sin(a) * w / 2
    vx, vy = -math.sin(a) * h / 2, math.cos(a) * h / 2
    return [(cx + sx * ux + sy * vx, cy + sx * uy + sy * vy) for sx, sy in ((-1, -1), (1, -1), (1, 1), (-1, 1))]


def parse(output):
    """{image path: (width, height, [(class, corners px)])} from duet-detector --print."""
    frames, cur = {}, None
    for line in output.splitlines():
        m = FRAME.match(line)
        if m:
            cur = frames.setdefault(m.group(3), (int(m.group(1)), int(m.group(2)), []))
            continue
        m = BOX.match(line)
        if m and cur is not None and m.group(1) in CLASSES:
            cx, cy, w, h, ang = (float(m.group(i)) for i in range(2, 7))
            cur[2].append((CLASSES[m.group(1)], corners(cx, cy, w, h, ang)))
    return frames


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("photos")
    ap.add_argument("out")
    ap.add_argument("--config", default="config/sim.conf", help="duet's config (the detector section)")
    ap.add_argument("--model", default="", help="ONNX model instead of detector.model")
    ap.add_argument("--detector", default=os.path.join(ROOT, "build", "bin", "duet-detector"))
    args = ap.parse_args()
    if not os.path.isdir(args.photos):
        sys.exit("prelabel_photos: %s: no such folder" % args.photos)
    if not os.access(args.detector, os.X_OK):
        sys.exit("prelabel_photos: %s is not built (make all)" % args.detector)
    files = sorted(os.path.join(d, f) for d, _, fs in os.walk(args.photos) for f in fs
                   if os.path.splitext(f)[1].lower() in EXTS)
    if not files:
        sys.exit("prelabel_photos: %s: no png/jpg/bmp photos" % args.photos)
    img_dir, lab_dir = os.path.join(args.out, "images"), os.path.join(args.out, "labels")
    os.makedirs(img_dir, exist_ok=True)
    os.makedirs(lab_dir, exist_ok=True)
    names = {}
    for p in files:
        name = os.path.relpath(p, args.photos).replace(os.sep, "__")
        shutil.copy(p, os.path.join(img_dir, name))
        names[os.path.join(img_dir, name)] = name
    cmd = [args.detector, "--config", args.config, "--source", "images", "--source-path", img_dir, "--print"]
    if args.model:
        cmd += ["--model", args.model]
    # detector.file_rate_hz paces the files (10 a second by default).
    r = subprocess.run(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    if r.returncode != 0:
        sys.exit("prelabel_photos: duet-detector failed: %s" % (r.stderr.strip().splitlines() or ["?"])[-1])
    frames = parse(r.stdout)
    boxes = 0
    for path, name in names.items():
        if path not in frames:
            sys.exit("prelabel_photos: duet-detector gave nothing for %s (unreadable image?)" % name)
        w, h, found = frames[path]
        rows = ["%d " % c + " ".join("%.6f %.6f" % (min(max(x / w, 0.0), 1.0), min(max(y / h, 0.0), 1.0))
                                     for x, y in q) for c, q in found]
        with open(os.path.join(lab_dir, os.path.splitext(name)[0] + ".txt"), "w") as f:
            f.write("\n".join(rows) + ("\n" if rows else ""))
        boxes += len(rows)
    with open(os.path.join(args.out, "data.yaml"), "w") as f:
        f.write("path: .\ntrain: images\nval: images\nnames:\n  0: bolt\n  1: nut\n")
    print("prelabel_photos: %d photos, %d boxes -> %s" % (len(files), boxes, args.out))


if __name__ == "__main__":
    main()
