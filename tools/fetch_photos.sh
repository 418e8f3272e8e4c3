#!/bin/sh
# Gets the public real photographs listed in models/photos-manifest.tsv and builds the
# held-out and training folders of models/README.md ("Real photographs"):
#   OUT/heldout, OUT/train              ultralytics layout, frames at their own 16:9
#   OUT/heldout_as_stored, OUT/train_as_stored   the source's 416x416 JPEGs unchanged
# Never part of `make test` or CI: it needs the network (or a local clone) and ~200 MB.
#
#   tools/fetch_photos.sh [OUT]          OUT defaults to build/photos/kletech-nutsandbolts
#   PHOTOS_SRC_GIT=DIR tools/fetch_photos.sh   use a clone (or bare mirror) already here
#
# Every image and label file is checked against the manifest's sha256 before use
# (tools/photos_build.py); a mismatch stops with one line naming the first bad file.
set -eu

REPO_URL=https://github.com/ThammannagariGangaraju/nuts-and-bolts-detector.git
COMMIT=112760ce7920524d76e3178519e156ef912623d9
SUBDIR=Datasets/datasets

ROOT=$(cd "$(dirname "$0")/.." && pwd)
OUT=${1:-$ROOT/build/photos/kletech-nutsandbolts}
PY=${PYTHON:-$ROOT/build/venv/bin/python}
[ -x "$PY" ] || { echo "fetch_photos: $PY missing: run 'make venv' first (OpenCV, NumPy)" >&2; exit 2; }
mkdir -p "$OUT"

GIT_DIR_SRC=${PHOTOS_SRC_GIT:-}
if [ -z "$GIT_DIR_SRC" ]; then
    GIT_DIR_SRC=$OUT/source.git
    if [ ! -d "$GIT_DIR_SRC" ]; then
        # best.pt in the source is a Git LFS file; the photos are plain git blobs.
        GIT_LFS_SKIP_SMUDGE=1 git clone --bare --quiet "$REPO_URL" "$GIT_DIR_SRC" || {
            echo "fetch_photos: cannot clone $REPO_URL (no network? set PHOTOS_SRC_GIT=DIR to a clone)" >&2
            exit 1
        }
    fi
fi
git --git-dir="$GIT_DIR_SRC" cat-file -e "$COMMIT^{commit}" 2>/dev/null || {
    echo "fetch_photos: $GIT_DIR_SRC lacks commit $COMMIT (fetch it, or point PHOTOS_SRC_GIT at a newer clone)" >&2
    exit 1
}
rm -rf "$OUT/raw"
mkdir -p "$OUT/raw"
git --git-dir="$GIT_DIR_SRC" archive "$COMMIT" "$SUBDIR" | tar -x -C "$OUT/raw"
"$PY" "$ROOT/tools/photos_build.py" build "$OUT/raw/$SUBDIR" "$OUT"
echo "fetch_photos: done; evaluate with: make eval-photos PHOTOS_EVAL=$OUT/heldout"
