#!/usr/bin/env python3
"""Baselines for bench_vision (run by it inside build/venv-train).

ultralytics: YOLO(pt).predict on each frame, the JPEG decode (cv2.imdecode of the same
bytes duet-detector receives) inside the timed loop, at the same input size and thread
count. onnxruntime: the same ONNX file, decode + resize-free preprocessing + run (no
NMS: a lower bound of what an onnxruntime detector would cost).
Prints `ultralytics_fps=...` and `ort_fps=...` lines.
"""
import argparse
import glob
import os
import time

os.environ.setdefault("YOLO_OFFLINE", "1")
os.environ.setdefault("YOLO_CONFIG_DIR", os.path.abspath("build/vision/train/yolo-config"))
os.environ.setdefault("MPLCONFIGDIR", os.path.abspath("build/vision/train/yolo-config"))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--pt", required=True)
    ap.add_argument("--onnx", required=True)
    ap.add_argument("--jpg", required=True)
    ap.add_argument("--frames", type=int, default=200)
    ap.add_argument("--imgsz", default="480,640")
    ap.add_argument("--threads", type=int, default=2)
    a = ap.parse_args()
    import cv2
    import numpy as np
    import torch
    torch.set_num_threads(a.threads)
    cv2.setNumThreads(a.threads)
    h, w = (int(v) for v in a.imgsz.split(","))
    blobs = [open(p, "rb").read() for p in sorted(glob.glob(os.path.join(a.jpg, "*.jpg")))]
    bufs = [np.frombuffer(b, np.uint8) for b in blobs]

    from ultralytics import YOLO
    model = YOLO(a.pt, task="obb")
    for i in range(5):
        model.predict(cv2.imdecode(bufs[i % len(bufs)], cv2.IMREAD_COLOR), imgsz=(h, w), device="cpu", verbose=False)
    t0 = time.perf_counter()
    for i in range(a.frames):
        img = cv2.imdecode(bufs[i % len(bufs)], cv2.IMREAD_COLOR)
        model.predict(img, imgsz=(h, w), device="cpu", verbose=False, conf=0.25)
    dt = time.perf_counter() - t0
    print("ultralytics_fps=%.2f (ultralytics predict on %s, %d frames, JPEG decode included, torch %d threads)"
          % (a.frames / dt, a.pt, a.frames, a.threads))

    import onnxruntime as ort
    so = ort.SessionOptions()
    so.intra_op_num_threads = a.threads
    so.inter_op_num_threads = 1
    sess = ort.InferenceSession(a.onnx, so, providers=["CPUExecutionProvider"])
    name = sess.get_inputs()[0].name

    def pre(img):
        x = cv2.resize(img, (w, h)) if img.shape[:2] != (h, w) else img
        return np.ascontiguousarray(x[:, :, ::-1].transpose(2, 0, 1)[None], dtype=np.float32) / 255.0

    for i in range(5):
        sess.run(None, {name: pre(cv2.imdecode(bufs[i % len(bufs)], cv2.IMREAD_COLOR))})
    t0 = time.perf_counter()
    for i in range(a.frames):
        img = cv2.imdecode(bufs[i % len(bufs)], cv2.IMREAD_COLOR)
        sess.run(None, {name: pre(img)})
    dt = time.perf_counter() - t0
    print("ort_fps=%.2f (onnxruntime %s on %s, decode + preprocess + run, no NMS)"
          % (a.frames / dt, ort.__version__, a.onnx))


if __name__ == "__main__":
    main()
