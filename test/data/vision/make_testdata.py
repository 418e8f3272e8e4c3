#!/usr/bin/env python3
"""Regenerates test/data/vision from rendered scenes (run in build/venv-train):

  build/bin/duet-export-dataset --seed 7000000 4 build/vision/ds_test
  build/venv-train/bin/python test/data/vision/make_testdata.py build/vision/ds_test \
      models/duet-obb-640x480.onnx

Colour is stored as JPEG (quality 90, what duet-sim sends on CAMERA is JPEG too), depth
as the exported 16-bit PNG; labels and truth are copied. ort_ref.txt holds
onnxruntime's raw output for frame 0 (anchors whose best class score >= 0.25: index,
cx cy w h, 3 scores, angle), the reference test_vision_model compares OpenCV against.
Seeds 7000000+ are never used for training (seed 1..) or evaluation (900000..).
"""
import os
import shutil
import sys

import numpy as np
import onnxruntime as ort
from PIL import Image

src, model = sys.argv[1], sys.argv[2]
dst = os.path.dirname(os.path.abspath(__file__))
for sub in ("images", "depth", "labels", "truth"):
    os.makedirs(os.path.join(dst, sub), exist_ok=True)
names = sorted(f[:-4] for f in os.listdir(os.path.join(src, "images")) if f.endswith(".png"))
for n in names:
    Image.open(os.path.join(src, "images", n + ".png")).convert("RGB").save(
        os.path.join(dst, "images", n + ".jpg"), quality=90)
    shutil.copy(os.path.join(src, "depth", n + ".png"), os.path.join(dst, "depth", n + ".png"))
    shutil.copy(os.path.join(src, "labels", n + ".txt"), os.path.join(dst, "labels", n + ".txt"))
    shutil.copy(os.path.join(src, "truth", n + ".txt"), os.path.join(dst, "truth", n + ".txt"))
sess = ort.InferenceSession(model, providers=["CPUExecutionProvider"])
inp = sess.get_inputs()[0]
h, w = inp.shape[2], inp.shape[3]
im = np.asarray(Image.open(os.path.join(dst, "images", names[0] + ".jpg")).convert("RGB"), dtype=np.float32) / 255.0
assert im.shape[:2] == (h, w), "frame and model input differ"
out = sess.run(None, {inp.name: im.transpose(2, 0, 1)[None].copy()})[0][0]
with open(os.path.join(dst, "ort_ref.txt"), "w") as f:
    for i in range(out.shape[1]):
        if out[4:4 + 3, i].max() >= 0.25:
            f.write("%d " % i + " ".join("%.6f" % v for v in out[:, i]) + "\n")
print("wrote %d frames to %s" % (len(names), dst))
