#!/usr/bin/env bash
# Installs duet-camera's Python side on the cell computer, after `make install` (which
# copies build/bin/duet-camera and tools/systemd/duet-camera.service):
#   sudo src/camera/install.sh [PREFIX]        (default /usr/local; DESTDIR for staging)
# PREFIX/lib/duet/camera: the sources; PREFIX/lib/duet/venv-camera: a fresh venv from
# src/camera/requirements.txt (pip needs PyPI, or PIP_FIND_LINKS with the wheels);
# PREFIX/lib/duet/lcmtypes-python: the generated LCM types. The udev rules that let
# the duet user open the camera are Intel's (see src/camera/README.md).
set -euo pipefail
cd "$(dirname "$0")/../.."
PREFIX=${1:-/usr/local}
DESTDIR=${DESTDIR:-}
LIB=$PREFIX/lib/duet
[ -d build/lcmtypes/python/duet ] || { echo "install: run 'make' first (build/lcmtypes/python is missing)" >&2; exit 2; }
install -d "$DESTDIR$LIB/camera" "$DESTDIR$LIB/lcmtypes-python" "$DESTDIR$PREFIX/bin"
for f in duet_camera.py camconfig.py capture.py requirements.txt; do
  install -m 0644 "src/camera/$f" "$DESTDIR$LIB/camera/"
done
cp -r build/lcmtypes/python/duet "$DESTDIR$LIB/lcmtypes-python/"
install -m 0755 src/camera/duet-camera "$DESTDIR$PREFIX/bin/duet-camera"
if [ -z "${DUET_CAMERA_NO_VENV:-}" ]; then
  /usr/bin/python3 -m venv "$DESTDIR$LIB/venv-camera"
  "$DESTDIR$LIB/venv-camera/bin/pip" install -q --disable-pip-version-check -r src/camera/requirements.txt
fi
echo "install: duet-camera in $PREFIX/bin; enable it with: systemctl enable --now duet-camera"
