#!/usr/bin/env python3
"""Builds the real-photo folders of models/README.md ("Real photographs") from their
public source, checked file by file against models/photos-manifest.tsv.

Never part of CI or `make test` (it needs the source's files; tools/fetch_photos.sh
gets them). Runs in build/venv (OpenCV and NumPy from tools/requirements.txt):

  build/venv/bin/python tools/photos_build.py build SRC OUT [--manifest M]
  build/venv/bin/python tools/photos_build.py manifest SRC > models/photos-manifest.tsv

SRC is the source's dataset folder (Datasets/datasets of the repository named in the
manifest's header, at its commit). `build` writes, for each role of the manifest
(heldout, train), OUT/<role>/ in ultralytics' layout (images/, labels/, data.yaml
naming 0 bolt, 1 nut; plain `cls cx cy w h` boxes, as the source has them) and
OUT/<role>_as_stored/ with the source's JPEG files byte for byte. `manifest` writes the
manifest again from SRC by the rules below (used once, to make the committed one).

What the source is, and what this does to it (models/README.md has the figures):
- Roboflow export of 416x416 frames, "stretched": the photos were 16:9 landscape (the
  nuts' boxes are 1.74 times as tall as wide, median of the 254 in valid/ and test/).
  `build` scales each frame back to 16:9 (740x416) so parts have their own shape; the
  *_as_stored folders keep the squeezed originals.
- Some label files hold several boxes on one line: a box's last number runs into the
  next box's class digit ("...0.11298076923076923" + "1" -> "0.112980769230769231").
  parse_labels splits them at that digit (the lost digit is the 17th decimal).
- Roboflow's augmented training copies include 4-image mosaics with black cutout
  squares; their tiles come from any frame, so they are never used (has_cutout).
- Frames come from six capture sessions, named by the file prefix (image, image1,
  image12, image112, image1112, imagee1). Neighbouring frames are near duplicates, so
  the held-out set is whole sessions (HELDOUT_GROUPS), never frames next to trained
  ones.
"""
import argparse
import hashlib
import os
import re
import shutil
import sys

HELDOUT_GROUPS = ("image12", "image1112")   # mixed bolts, screws, nuts, washers on wood
ASPECT = 16.0 / 9.0                          # the photos' own aspect (see the docstring)
SPLITS = ("train", "valid", "test")          # the source's folders: SPLIT/SPLIT/images
NAMES = "names:\n  0: bolt\n  1: nut\n"
HEAD = """\
# Real photographs of nuts and bolts (models/README.md, "Real photographs").
# Source: github.com/ThammannagariGangaraju/nuts-and-bolts-detector
#   commit 112760ce7920524d76e3178519e156ef912623d9, folder Datasets/datasets:
#   a Roboflow Universe export of kletech-university/nutsandbolts version 2
#   (https://universe.roboflow.com/kletech-university/nutsandbolts/dataset/2),
#   licence CC BY 4.0 (its data.yaml: `license: CC BY 4.0`; README.dataset.txt and
#   README.roboflow.txt say the same). Attribution: KLE Technological University
#   (Roboflow workspace kletech-university); the copies here are rescaled to 16:9
#   and their merged label lines split (tools/photos_build.py).
# Rows: only the frames used (no Roboflow mosaic/cutout copies); role heldout = the
# capture sessions never trained on (tools/photos_build.py HELDOUT_GROUPS).
# Rebuild: tools/fetch_photos.sh (never part of make test).
"""
NAME_RE = re.compile(r"^(.+?)_(\d+)_png\.rf\.[0-9a-f]+\.jpg$")


def sha256(path):
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def parse_labels(text):
    """The source's label text -> [(cls, cx, cy, w, h)], normalised, merged lines split."""
    out = []
    for line in text.splitlines():
        t = line.split()
        if not t:
            continue
        if (len(t) - 1) % 4:
            raise ValueError("label line with %d numbers (expected 1 + 4k): %r" % (len(t), line))
        cls, k = int(t[0]), (len(t) - 1) // 4
        for i in range(k):
            f = t[1 + 4 * i:5 + 4 * i]
            nxt = None
            if i < k - 1:
                nxt, f = int(f[3][-1]), f[:3] + [f[3][:-1]]
            out.append((cls,) + tuple(float(v) for v in f))
            cls = nxt
    return out


def has_cutout(img):
    """True for Roboflow's cutout copies: a black square of 15 px or more, or over 2 %
    of the pixels black (squares run together on dark tables; the 123 frames of valid/
    and test/, never augmented, have at most 1.4 % under 3 grey levels)."""
    import cv2
    mx = img.max(axis=2)
    if (mx < 3).mean() > 0.02:
        return True
    n, _, st, _ = cv2.connectedComponentsWithStats((mx < 12).astype("uint8"))
    return any(w >= 15 and h >= 15 and a >= 0.85 * w * h and 0.5 < w / h < 2 for _, _, w, h, a in st[1:n])


def source_rows(src):
    """Every image of SRC: (relative path, group, frame, label relative path)."""
    rows = []
    for split in SPLITS:
        d = os.path.join(split, split, "images")
        for name in sorted(os.listdir(os.path.join(src, d))):
            m = NAME_RE.match(name)
            if not m:
                raise ValueError("%s: not a Roboflow file name (PREFIX_FRAME_png.rf.HASH.jpg)" % name)
            lab = os.path.join(split, split, "labels", name[:-4] + ".txt")
            rows.append((os.path.join(d, name), m.group(1), int(m.group(2)), lab))
    return rows


def make_manifest(src, out):
    import cv2
    out.write(HEAD)
    out.write("role\tgroup\tpath\tsha256\tlabel_sha256\tbolts\tnuts\n")
    for path, group, _, lab in source_rows(src):
        if has_cutout(cv2.imread(os.path.join(src, path))):
            continue
        boxes = parse_labels(open(os.path.join(src, lab)).read())
        role = "heldout" if group in HELDOUT_GROUPS else "train"
        nb = sum(1 for b in boxes if b[0] == 0)
        out.write("%s\t%s\t%s\t%s\t%s\t%d\t%d\n" % (role, group, path, sha256(os.path.join(src, path)),
                                                  sha256(os.path.join(src, lab)), nb, len(boxes) - nb))


def read_manifest(path):
    rows = []
    for line in open(path):
        if line.startswith("#") or line.startswith("role\t") or not line.strip():
            continue
        role, group, p, h, lh, nb, nn = line.rstrip("\n").split("\t")
        rows.append(dict(role=role, group=group, path=p, sha=h, label_path=labels_of(p), label_sha=lh,
                         bolts=int(nb), nuts=int(nn)))
    return rows


def labels_of(path):
    return path.replace("/images/", "/labels/")[:-4] + ".txt"


def check(src, rows):
    """Every file of the manifest present with its sha256; the failures as text lines."""
    bad = []
    for r in rows:
        for p, h in ((r["path"], r["sha"]), (r["label_path"], r["label_sha"])):
            f = os.path.join(src, p)
            if not os.path.isfile(f):
                bad.append("%s: missing" % p)
            elif sha256(f) != h:
                bad.append("%s: sha256 %s, the manifest says %s" % (p, sha256(f), h))
    return bad


def write_photo(src, r, out):
    """One manifest row into OUT/<role>/ (16:9) and OUT/<role>_as_stored/ (as stored)."""
    import cv2
    name = os.path.basename(r["path"])[:-4]
    boxes = parse_labels(open(os.path.join(src, r["label_path"])).read())
    if (sum(1 for b in boxes if b[0] == 0), sum(1 for b in boxes if b[0] == 1)) != (r["bolts"], r["nuts"]):
        raise ValueError("%s: box counts differ from the manifest's" % r["label_path"])
    text = "".join("%d %.6f %.6f %.6f %.6f\n" % b for b in boxes)
    img = cv2.imread(os.path.join(src, r["path"]))
    wide = cv2.resize(img, (int(round(img.shape[0] * ASPECT)), img.shape[0]), interpolation=cv2.INTER_CUBIC)
    for d, write in ((r["role"], lambda p: cv2.imwrite(p + ".png", wide)),
                     (r["role"] + "_as_stored", lambda p: shutil.copyfile(os.path.join(src, r["path"]), p + ".jpg"))):
        write(os.path.join(out, d, "images", name))
        with open(os.path.join(out, d, "labels", name + ".txt"), "w") as f:
            f.write(text)


def build(src, manifest, out):
    rows = read_manifest(manifest)
    bad = check(src, rows)
    if bad:
        sys.stderr.write("photos_build: %d of the manifest's files do not match (first: %s); get the source at "
                         "the manifest's commit (tools/fetch_photos.sh)\n" % (len(bad), bad[0]))
        return 1
    for role in sorted({r["role"] for r in rows}):
        for d in (role, role + "_as_stored"):
            shutil.rmtree(os.path.join(out, d), ignore_errors=True)
            for sub in ("images", "labels"):
                os.makedirs(os.path.join(out, d, sub))
            with open(os.path.join(out, d, "data.yaml"), "w") as f:
                f.write("# built by tools/photos_build.py from models/photos-manifest.tsv\n" + NAMES)
    for r in rows:
        write_photo(src, r, out)
    for role in sorted({r["role"] for r in rows}):
        sel = [r for r in rows if r["role"] == role]
        print("%s: %d photos, %d bolts, %d nuts -> %s" % (role, len(sel), sum(r["bolts"] for r in sel),
                                                         sum(r["nuts"] for r in sel), os.path.join(out, role)))
    return 0


def main():
    here = os.path.dirname(os.path.abspath(__file__))
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("what", choices=("build", "manifest"))
    ap.add_argument("src", help="the source's dataset folder (Datasets/datasets)")
    ap.add_argument("out", nargs="?", help="build: the output folder (e.g. build/photos/kletech-nutsandbolts)")
    ap.add_argument("--manifest", default=os.path.join(os.path.dirname(here), "models", "photos-manifest.tsv"))
    a = ap.parse_args()
    if not os.path.isdir(os.path.join(a.src, "train", "train", "images")):
        sys.stderr.write("photos_build: %s has no train/train/images (give the source's Datasets/datasets)\n" % a.src)
        return 2
    if a.what == "manifest":
        make_manifest(a.src, sys.stdout)
        return 0
    if not a.out:
        sys.stderr.write("photos_build: build needs OUT (e.g. build/photos/kletech-nutsandbolts)\n")
        return 2
    return build(a.src, a.manifest, a.out)


if __name__ == "__main__":
    sys.exit(main())
