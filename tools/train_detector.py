#!/usr/bin/env python3
"""Train duet's nut/bolt YOLOv8-OBB detector and export it for OpenCV 4.6 DNN.

Never part of CI. Runs inside build/venv-train (vision/requirements-train.txt, made by
`make train-venv`). Offline: the model is built from a yaml (no pretrained download),
ultralytics' settings, fonts and plots stay in the build tree.

  tools/train_detector.py --data build/vision/ds_train [--photos DIR] \
      --out models/duet-obb --epochs 30 --time-limit-min 35

--data are folders with images/*.png|jpg and labels/*.txt in the ultralytics OBB
format (`class x1 y1 ... x4 y4`, normalised): what `duet-export-dataset` (also
`--realistic`) / `duet-sim --export-dataset` write.
--photos are labelled real photographs in ultralytics' layout: images/ (sub-folders
allowed), labels/ beside it with the same relative names, data.yaml with the class
names. Classes are matched by name (bolt and screw -> bolt, nut -> nut; other names
are left out); labels may be OBB corners or plain `cls cx cy w h` boxes. Each photo is
scaled down to fit 640x480 (what duet-detector's letterbox does with it), written in
the OBB format at each --photo-scales multiple of that size (the photos' parts at more
of the pixel sizes the detector's two passes see), and its crops repeated
--photo-repeat times (a few real photos among thousands of renders).

The network (see models/README.md for why):
- YOLOv8n-OBB layout, width multiplier --width (0.0625: 8..64 channels), ReLU instead
  of SiLU (OpenCV 4.6 fuses ReLU into the convolution but runs SiLU as a separate
  Sigmoid and multiply), DFL with reg_max 4 (objects are < 64 px, a smaller box branch).
- Trained at full resolution (no rescaling of the 640x480 frames): the detector runs at
  scale 1 on the full frame or on a crop (detector.roi), so the sizes it sees in
  pixels are the ones it learned.

Export: ONNX opset 12, simplified, static, for each requested input size (HxW); then
the OpenCV 4.6 graph fix: the stride constant of the box decode (/model.22/Mul_5 in
stock YOLOv8, found here by its shape) is a [1, N] tensor multiplied with [1, 4, N]
boxes, a broadcast OpenCV 4.6 cannot run; it is replaced by the same values broadcast
to [1, 4, N]. The fixed file is checked against onnxruntime on random and real inputs.
"""
import argparse
import glob
import json
import os
import random
import shutil
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)


def setup_offline(workdir):
    cfg = os.path.join(workdir, "yolo-config")
    os.makedirs(cfg, exist_ok=True)
    os.environ["YOLO_OFFLINE"] = "1"
    os.environ["YOLO_CONFIG_DIR"] = cfg
    os.environ["MPLCONFIGDIR"] = cfg
    # The dataset check downloads Arial.ttf unless a font is already there.
    font = os.path.join(cfg, "Arial.ttf")
    if not os.path.exists(font):
        for cand in ("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf",
                     "/usr/share/fonts/truetype/liberation/LiberationSans-Regular.ttf"):
            if os.path.exists(cand):
                shutil.copy(cand, font)
                break
    return cfg


def model_yaml(path, width, nc=3, reg_max=4, act="nn.ReLU()"):
    import ultralytics
    base = open(os.path.join(os.path.dirname(ultralytics.__file__),
                             "cfg/models/v8/yolov8-obb.yaml")).read()
    y = base.replace("nc: 80", "nc: %d" % nc)
    y = y.replace("n: [0.33, 0.25, 1024]", "n: [0.33, %g, 1024]" % width)
    y = "# duet detector: YOLOv8n-OBB layout, width %g, %s, reg_max %d\n" % (width, act, reg_max) + \
        "activation: %s\nreg_max: %d\n" % (act, reg_max) + y
    with open(path, "w") as f:
        f.write(y)
    return path


def list_images(folder):
    out = []
    for ext in ("png", "jpg", "jpeg"):
        out += glob.glob(os.path.join(folder, "images", "*." + ext))
    return sorted(out)


PHOTO_CLASSES = {"bolt": 0, "bolts": 0, "screw": 0, "screws": 0, "nut": 1, "nuts": 1}


def photo_class_map(folder):
    """data.yaml's names -> duet's class ids (bolt 0, nut 1); exits on a bad folder."""
    import yaml
    y = os.path.join(folder, "data.yaml")
    if not os.path.isfile(y):
        sys.exit("train_detector: %s has no data.yaml (ultralytics layout: images/, labels/, data.yaml)" % folder)
    names = (yaml.safe_load(open(y)) or {}).get("names") or {}
    if isinstance(names, list):
        names = dict(enumerate(names))
    cmap = {int(k): PHOTO_CLASSES[str(v).strip().lower()] for k, v in names.items()
            if str(v).strip().lower() in PHOTO_CLASSES}
    if not cmap:
        sys.exit("train_detector: %s: data.yaml names no bolt, screw or nut class" % y)
    return cmap


def label_corners(values):
    """One label line's numbers after the class: 8 (OBB corners) or 4 (cx cy w h),
    normalised -> 4x2 normalised corners, or None."""
    if len(values) == 8:
        return [(values[2 * k], values[2 * k + 1]) for k in range(4)]
    if len(values) == 4:
        cx, cy, w, h = values
        return [(cx - w / 2, cy - h / 2), (cx + w / 2, cy - h / 2), (cx + w / 2, cy + h / 2), (cx - w / 2, cy + h / 2)]
    return None


def prepare_photos(src, dst, max_w=640, max_h=480, scales=(1.0,)):
    """A labelled photo folder -> dst/images/*.png + dst/labels/*.txt (OBB corners,
    duet's classes), each photo scaled down to fit max_w x max_h, then once at each of
    `scales` times that (labels are normalised, so they hold at every scale). Returns
    the count of images written."""
    from PIL import Image
    cmap = photo_class_map(src)
    os.makedirs(os.path.join(dst, "images"), exist_ok=True)
    os.makedirs(os.path.join(dst, "labels"), exist_ok=True)
    n = 0
    root = os.path.join(src, "images")
    for p in sorted(glob.glob(os.path.join(root, "**", "*"), recursive=True)):
        if os.path.splitext(p)[1].lower() not in (".png", ".jpg", ".jpeg", ".bmp"):
            continue
        rel = os.path.splitext(os.path.relpath(p, root))[0]
        lab = os.path.join(src, "labels", rel + ".txt")
        rows = []
        if os.path.exists(lab):
            for line in open(lab):
                v = line.split()
                if not v or int(float(v[0])) not in cmap:
                    continue
                c = label_corners([float(x) for x in v[1:]])
                if c:
                    rows.append("%d " % cmap[int(float(v[0]))] + " ".join("%.6f %.6f" % q for q in c))
        src_im = Image.open(p).convert("RGB")
        fit = min(1.0, max_w / src_im.size[0], max_h / src_im.size[1])
        for k in scales:
            s = fit * k
            im = src_im
            if s != 1.0:
                im = im.resize((max(1, round(im.size[0] * s)), max(1, round(im.size[1] * s))), Image.BILINEAR)
            name = "photo_" + rel.replace(os.sep, "_") + ("" if k == 1.0 else "_x%.2f" % k)
            im.save(os.path.join(dst, "images", name + ".png"), compress_level=1)
            with open(os.path.join(dst, "labels", name + ".txt"), "w") as f:
                f.write("\n".join(rows) + ("\n" if rows else ""))
            n += 1
    return n


def tile_origins(size, tile):
    """Crop origins along one side of `size` px: every tile/2 px, and the far edge.
    An object at most tile/2 px across lies wholly inside at least one crop (the four
    corners alone left a 640 px side without any overlap: a part straddling x = 320
    was cut in both crops and never labelled whole)."""
    if size <= tile:
        return [0]
    step = max(1, tile // 2)
    return sorted(set(list(range(0, size - tile + 1, step)) + [size - tile]))


def make_tiles(src_dirs, dst, tile, seed, repeat=None):
    """Cuts every frame into tile x tile crops at scale 1 (tile_origins: 6 per 640x480
    frame, overlapping by half a crop), keeping the labels of the objects wholly inside
    a crop. Objects cut by a crop's border stay unlabelled there; every object up to
    tile/2 px across is whole in at least one crop. Training on 320 px crops costs a
    quarter of a full frame per step at the same pixel scale."""
    import numpy as np
    from PIL import Image
    os.makedirs(os.path.join(dst, "images"), exist_ok=True)
    os.makedirs(os.path.join(dst, "labels"), exist_ok=True)
    n = 0
    for d in src_dirs:
        tag = os.path.basename(os.path.normpath(d))
        reps = (repeat or {}).get(d, 1)
        for p in list_images(d):
            b = os.path.splitext(os.path.basename(p))[0]
            lab = os.path.join(d, "labels", b + ".txt")
            im = Image.open(p).convert("RGB")
            W, H = im.size
            rows = []
            if os.path.exists(lab):
                for line in open(lab):
                    v = line.split()
                    if len(v) == 9:
                        rows.append((int(v[0]), np.array([float(x) for x in v[1:]]).reshape(4, 2) * (W, H)))
            xs = tile_origins(W, tile)
            ys = tile_origins(H, tile)
            for x0 in xs:
                for y0 in ys:
                    crop = im.crop((x0, y0, x0 + tile, y0 + tile))
                    out = []
                    for c, pts in rows:
                        q = pts - (x0, y0)
                        if (q >= 0).all() and (q <= tile).all():
                            out.append("%d " % c + " ".join("%.6f" % (v / tile) for v in q.reshape(-1)))
                    for k in range(reps):
                        name = "%s_%s_%d_%d_%d" % (tag, b, x0, y0, k)
                        crop.save(os.path.join(dst, "images", name + ".png"), compress_level=1)
                        with open(os.path.join(dst, "labels", name + ".txt"), "w") as f:
                            f.write("\n".join(out) + ("\n" if out else ""))
                        n += 1
    return n


def write_data_yaml(workdir, data_dirs, val_frac, seed):
    imgs = []
    for d in data_dirs:
        imgs += list_images(d)
    if not imgs:
        sys.exit("train_detector: no images under %s" % ", ".join(d + "/images" for d in data_dirs))
    rnd = random.Random(seed)
    rnd.shuffle(imgs)
    nval = max(1, int(len(imgs) * val_frac))
    val, train = imgs[:nval], imgs[nval:]
    tl = os.path.join(workdir, "train.txt")
    vl = os.path.join(workdir, "val.txt")
    open(tl, "w").write("\n".join(os.path.abspath(p) for p in train) + "\n")
    open(vl, "w").write("\n".join(os.path.abspath(p) for p in val) + "\n")
    y = os.path.join(workdir, "data.yaml")
    with open(y, "w") as f:
        f.write("path: %s\ntrain: %s\nval: %s\nnames:\n  0: bolt\n  1: nut\n  2: reference\n"
                % (workdir, tl, vl))
    return y, len(train), len(val)


def broadcast_stride_fix(path_in, path_out):
    """The OpenCV 4.6 graph fix; returns the names of the Mul nodes changed."""
    import numpy as np
    import onnx
    from onnx import numpy_helper, shape_inference
    m = onnx.load(path_in)
    inits = {i.name: i for i in m.graph.initializer}
    inferred = shape_inference.infer_shapes(m)
    shapes = {}
    for vi in list(inferred.graph.value_info) + list(inferred.graph.input) + list(inferred.graph.output):
        shapes[vi.name] = [d.dim_value for d in vi.type.tensor_type.shape.dim]
    fixed = []
    for node in m.graph.node:
        if node.op_type != "Mul":
            continue
        for k, name in enumerate(node.input):
            if name not in inits:
                continue
            c = numpy_helper.to_array(inits[name])
            other = shapes.get(node.input[1 - k])
            if c.ndim == 2 and c.shape[0] == 1 and other and len(other) == 3 \
                    and other[2] == c.shape[1] and other[1] > 1:
                b = np.ascontiguousarray(np.broadcast_to(c[:, None, :], (1, other[1], c.shape[1])))
                inits[name].CopyFrom(numpy_helper.from_array(b.astype(c.dtype), name))
                fixed.append(node.name)
    onnx.save(m, path_out)
    return fixed


def check_against_onnxruntime(path_ref, path_fixed, h, w, images):
    """Max abs difference between the original graph and the fixed one (onnxruntime
    runs both; OpenCV's own check is in test_vision_model)."""
    import numpy as np
    import onnxruntime as ort
    from PIL import Image
    a = ort.InferenceSession(path_ref, providers=["CPUExecutionProvider"])
    b = ort.InferenceSession(path_fixed, providers=["CPUExecutionProvider"])
    name = a.get_inputs()[0].name
    xs = [np.random.RandomState(0).rand(1, 3, h, w).astype(np.float32)]
    for p in images[:3]:
        im = np.asarray(Image.open(p).convert("RGB").resize((w, h)), dtype=np.float32) / 255.0
        xs.append(im.transpose(2, 0, 1)[None].copy())
    worst = 0.0
    for x in xs:
        ya = a.run(None, {name: x})[0]
        yb = b.run(None, {name: x})[0]
        worst = max(worst, float(np.abs(ya - yb).max()))
    return worst


def export(weights, out_prefix, sizes, sample_images):
    from ultralytics import YOLO
    results = []
    for (h, w) in sizes:
        model = YOLO(weights, task="obb")
        f = model.export(format="onnx", imgsz=(h, w), opset=12, simplify=True, dynamic=False,
                         verbose=False)
        raw = "%s-%dx%d.raw.onnx" % (out_prefix, w, h)
        shutil.move(f, raw)
        dst = "%s-%dx%d.onnx" % (out_prefix, w, h)
        fixed = broadcast_stride_fix(raw, dst)
        if not fixed:
            sys.exit("train_detector: the stride Mul to broadcast was not found in %s" % raw)
        diff = check_against_onnxruntime(raw, dst, h, w, sample_images)
        if diff > 1e-3:
            sys.exit("train_detector: fixed graph differs from the exported one by %g" % diff)
        os.remove(raw)
        print("exported %s (fixed %s; |fixed - exported| <= %.2g in onnxruntime)"
              % (dst, ",".join(fixed), diff))
        # The record names files as the repository does (never this machine's paths).
        rel = os.path.relpath(dst, ROOT) if dst.startswith(ROOT + os.sep) else os.path.basename(dst)
        results.append({"file": rel, "input": [h, w], "fixed_nodes": fixed, "ort_max_diff": diff})
    return results


def average_weights(a_path, b_path, out_path):
    """Writes the uniform average of two checkpoints of the same network (their EMA
    weights where saved; BatchNorm statistics averaged too) as a checkpoint ultralytics
    loads and exports. A continued run and the weights it started from, averaged, kept
    the gains of both on the held-out photos where either alone traded one class for
    the other (models/README.md, run 15)."""
    import copy
    import torch
    ca = torch.load(a_path, map_location="cpu", weights_only=False)
    cb = torch.load(b_path, map_location="cpu", weights_only=False)
    ma = (ca.get("ema") or ca["model"]).float()
    mb = (cb.get("ema") or cb["model"]).float()
    sa, sb = ma.state_dict(), mb.state_dict()
    if sa.keys() != sb.keys() or any(sa[k].shape != sb[k].shape for k in sa):
        sys.exit("train_detector: --average-with %s: not the same network as %s" % (b_path, a_path))
    avg = copy.deepcopy(ma)
    avg.load_state_dict({k: (0.5 * (v + sb[k]) if v.dtype.is_floating_point else v) for k, v in sa.items()})
    ckpt = dict(ca)
    # Half precision, as ultralytics stores a finished run's weights (and exports from).
    ckpt.update({"model": avg.half(), "ema": None, "optimizer": None, "updates": None})
    torch.save(ckpt, out_path)


def main():
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--data", action="append", required=True, help="exported dataset folder (repeatable)")
    ap.add_argument("--photos", action="append", default=[], help="labelled real photos folder (repeatable)")
    ap.add_argument("--photo-repeat", type=int, default=4, help="each photo crop this many times per epoch")
    ap.add_argument("--photo-scales", default="1",
                    help="comma list: each photo at these multiples of its fitted size (its parts at more pixel sizes)")
    ap.add_argument("--out", default=os.path.join(ROOT, "models", "duet-obb"), help="output prefix")
    ap.add_argument("--workdir", default=os.path.join(ROOT, "build", "vision", "train"))
    ap.add_argument("--epochs", type=int, default=30)
    ap.add_argument("--time-limit-min", type=float, default=0.0,
                    help="train for this many minutes (ultralytics fits the epochs to it); 0: --epochs")
    ap.add_argument("--imgsz", type=int, default=320)
    ap.add_argument("--tile", type=int, default=320, help="train on crops of this size at scale 1 (0: full frames)")
    ap.add_argument("--batch", type=int, default=16)
    ap.add_argument("--width", type=float, default=0.0625)
    ap.add_argument("--reg-max", type=int, default=4)
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--limit", type=int, default=0, help="use at most this many images (quick checks)")
    ap.add_argument("--val-frac", type=float, default=0.08)
    ap.add_argument("--export-sizes", default="480x640,384x512,288x384,192x256", help="HxW list")
    ap.add_argument("--export-only", default="", help="skip training: export these weights")
    ap.add_argument("--average-with", default="",
                    help="export the uniform average of the trained (or --export-only) weights and these (.pt)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--reuse-tiles", action="store_true", help="keep the crops of an earlier run")
    ap.add_argument("--init", default="", help="start from these weights (.pt) instead of the yaml")
    ap.add_argument("--lr0", type=float, default=0.0, help="AdamW learning rate (0: ultralytics' auto choice)")
    ap.add_argument("--mosaic", type=float, default=1.0)
    args = ap.parse_args()
    try:
        photo_scales = tuple(float(v) for v in args.photo_scales.split(",") if v.strip())
    except ValueError:
        photo_scales = ()
    if not photo_scales or not all(0.0 < k < 10.0 for k in photo_scales):
        sys.exit("train_detector: --photo-scales %s: give positive multiples under 10, e.g. 0.7,1,1.4"
                 % args.photo_scales)
    args.workdir = os.path.abspath(args.workdir)
    args.out = os.path.abspath(args.out)

    os.makedirs(args.workdir, exist_ok=True)
    setup_offline(args.workdir)
    import torch
    import ultralytics
    import ultralytics.utils.torch_utils as tu
    from ultralytics import YOLO
    # On CPU ultralytics uses cpu_count - 1 threads (1 here); 2 halves epoch time.
    tu.NUM_THREADS = args.threads
    torch.set_num_threads(args.threads)

    sizes = [tuple(int(v) for v in s.split("x")) for s in args.export_sizes.split(",") if s]
    photo_dirs = []
    for k, src in enumerate(args.photos):
        dst = os.path.join(args.workdir, "photos_%d" % k)
        shutil.rmtree(dst, ignore_errors=True)
        print("photos: %d from %s" % (prepare_photos(src, dst, scales=photo_scales), src))
        photo_dirs.append(dst)
    data_dirs = args.data + photo_dirs
    if args.limit:
        # A subset in its own folder of links (quick learnability checks).
        sub = os.path.join(args.workdir, "subset")
        shutil.rmtree(sub, ignore_errors=True)
        os.makedirs(os.path.join(sub, "images"))
        os.makedirs(os.path.join(sub, "labels"))
        imgs = []
        for d in data_dirs:
            imgs += list_images(d)
        random.Random(args.seed).shuffle(imgs)
        for p in imgs[:args.limit]:
            b = os.path.basename(p)
            d = os.path.dirname(os.path.dirname(p))
            tag = str(abs(hash(d)) % 10000) + "_"
            os.symlink(os.path.abspath(p), os.path.join(sub, "images", tag + b))
            lab = os.path.join(d, "labels", os.path.splitext(b)[0] + ".txt")
            os.symlink(os.path.abspath(lab), os.path.join(sub, "labels", tag + os.path.splitext(b)[0] + ".txt"))
        data_dirs = [sub]
    if args.tile:
        tiles = os.path.join(args.workdir, "tiles")
        if args.reuse_tiles and os.path.isdir(os.path.join(tiles, "images")):
            print("tiles: reusing %s" % tiles)
        else:
            shutil.rmtree(tiles, ignore_errors=True)
            t0 = time.time()
            nt = make_tiles(data_dirs, tiles, args.tile, args.seed, {d: args.photo_repeat for d in photo_dirs})
            print("tiles: %d crops of %dx%d in %.0f s" % (nt, args.tile, args.tile, time.time() - t0))
        data_dirs = [tiles]
    data_yaml, ntrain, nval = write_data_yaml(args.workdir, data_dirs, args.val_frac, args.seed)
    sample = list_images(data_dirs[0])

    card = {"init": args.init, "lr0": args.lr0, "time_limit_min": args.time_limit_min,
            "ultralytics": ultralytics.__version__, "torch": torch.__version__,
            "train_images": ntrain, "val_images": nval, "data": args.data, "photos": args.photos,
            "photo_repeat": args.photo_repeat, "photo_scales": args.photo_scales,
            "width": args.width, "reg_max": args.reg_max, "imgsz": args.imgsz, "tile": args.tile}
    if args.export_only:
        weights = args.export_only
        # A trained candidate's record (its .json beside the .pt) stays with its export.
        rec = os.path.splitext(weights)[0] + ".json"
        if os.path.isfile(rec):
            with open(rec) as f:
                old = json.load(f)
            card.update({k: v for k, v in old.items() if k not in ("exports",)})
        card["export_only"] = weights
    else:
        if args.init:
            model = YOLO(args.init, task="obb")
        else:
            yml = model_yaml(os.path.join(args.workdir, "duet-obb-n.yaml"), args.width, reg_max=args.reg_max)
            model = YOLO(yml, task="obb")
        t0 = time.time()
        model.train(data=data_yaml, epochs=args.epochs, imgsz=args.imgsz, batch=args.batch,
                    device="cpu", workers=0, pretrained=(args.init or False), amp=False, plots=False,
                    project=args.workdir, name="run", exist_ok=True, seed=args.seed,
                    # A time bound makes ultralytics fit the epoch count (and the LR
                    # schedule) to it after the first epoch; 0 = train --epochs.
                    time=(args.time_limit_min / 60.0) if args.time_limit_min > 0 else None,
                    patience=100, cache="ram",
                    # Geometry: the camera is fixed and parts lie flat, so no perspective or
                    # shear; small scale jitter (sizes in pixels carry the part size).
                    degrees=0.0, scale=0.1, translate=0.1, shear=0.0, perspective=0.0,
                    flipud=0.5, fliplr=0.5, mosaic=args.mosaic, close_mosaic=1, mixup=0.0,
                    **({"optimizer": "AdamW", "lr0": args.lr0} if args.lr0 > 0 else {}),
                    # Short CPU runs: warm up over ~100 steps, not 3 epochs.
                    warmup_epochs=0.3,
                    # nbs = batch: one optimizer step per batch (ultralytics' default
                    # nbs=64 accumulates 4 batches of 16: 4x fewer steps per CPU minute).
                    nbs=args.batch,
                    hsv_h=0.02, hsv_s=0.5, hsv_v=0.4, verbose=True, val=True)
        card["train_seconds"] = round(time.time() - t0, 1)
        weights = os.path.join(args.workdir, "run", "weights", "best.pt")
        metrics = model.val(data=data_yaml, imgsz=args.imgsz, batch=args.batch, device="cpu",
                            plots=False, workers=0)
        card["val_map50"] = float(metrics.box.map50)
        card["val_map50_95"] = float(metrics.box.map)
        try:
            card["val_map50_per_class"] = {n: float(v) for n, v in
                                           zip(["bolt", "nut", "reference"], metrics.box.ap50)}
        except Exception:  # older/newer metrics layouts
            pass
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    if args.average_with:
        average_weights(weights, args.average_with, args.out + ".pt")
        card["averaged_with"] = args.average_with
    else:
        shutil.copy(weights, args.out + ".pt")
    card["exports"] = export(args.out + ".pt", args.out, sizes, sample)
    with open(args.out + ".json", "w") as f:
        json.dump(card, f, indent=2)
    print(json.dumps(card, indent=2))


if __name__ == "__main__":
    main()
