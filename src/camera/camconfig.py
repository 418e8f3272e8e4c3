"""duet-camera configuration: the keys it reads from the cell's libconfig file.

The C processes validate every other section (src/common/config.c) and leave the
`realsense` group to this schema; duet-camera checks that group strictly (unknown keys,
wrong types and out-of-range values are one line and exit status 2, as in C) and reads
the shared keys it needs (lcm.url, log.level, camera.width/height/rate_hz).
"""
import io
import os
import re

import libconf


class ConfigError(Exception):
    """One line: 'file:line: problem (expected ...)'."""


# The realsense group: name -> (type, default, lo, hi, unit or choices, meaning).
# Defaults follow Intel's post-processing guide for librealsense (the SDK's own defaults:
# spatial alpha 0.5, delta 20, magnitude 2; temporal alpha 0.4, delta 20, persistence 3).
REALSENSE = {
    "serial": ("str", "", None, None, "", "camera serial number; \"\" = the first one found"),
    "depth_width": ("int", 0, 0, 4096, "px", "depth stream width; 0 = camera.width"),
    "depth_height": ("int", 0, 0, 4096, "px", "depth stream height; 0 = camera.height"),
    "jpeg_quality": ("int", 90, 1, 100, "", "CAMERA colour JPEG quality (duet-sim: 90)"),
    "png_level": ("int", 1, 0, 9, "", "CAMERA depth PNG zlib level (duet-sim: 1)"),
    "frame_timeout_s": ("float", 1.0, 0.1, 10.0, "s", "no frameset this long: camera lost"),
    "reconnect_s": ("float", 1.0, 0.1, 60.0, "s", "retry period while the camera is absent"),
    "decimation": ("int", 1, 1, 8, "", "decimation filter magnitude; 1 = off"),
    "spatial": ("bool", True, None, None, "", "edge-preserving spatial filter"),
    "spatial_alpha": ("float", 0.5, 0.25, 1.0, "", "spatial filter smooth alpha"),
    "spatial_delta": ("int", 20, 1, 50, "", "spatial filter smooth delta"),
    "spatial_magnitude": ("int", 2, 1, 5, "", "spatial filter iterations"),
    "temporal": ("bool", True, None, None, "", "temporal filter"),
    "temporal_alpha": ("float", 0.4, 0.0, 1.0, "", "temporal filter smooth alpha"),
    "temporal_delta": ("int", 20, 1, 100, "", "temporal filter smooth delta"),
    "temporal_persistence": ("int", 3, 0, 8, "", "temporal filter persistence mode"),
    "hole_filling": ("enum", "off", None, None, "off|fill_from_left|farthest|nearest",
                     "hole-filling filter"),
}

# Shared keys (their full schema is src/common/config.c; checked here again only as far
# as duet-camera uses them).
SHARED = {
    "lcm.url": ("str", None, None, None, "", ""),
    "log.level": ("enum", None, None, None, "debug|info|warn|error", ""),
    "camera.width": ("int", None, 16, 4096, "px", ""),
    "camera.height": ("int", None, 16, 4096, "px", ""),
    "camera.rate_hz": ("float", None, 1.0, 120.0, "Hz", ""),
}


def _type_text(typ, lo, hi, unit):
    if typ == "int":
        return "an integer in %g .. %g%s" % (lo, hi, " " + unit if unit else "")
    if typ == "float":
        return "a number in %g .. %g%s" % (lo, hi, " " + unit if unit else "")
    if typ == "bool":
        return "true or false"
    if typ == "enum":
        return "one of \"%s\"" % unit
    return "a quoted string"


class _Locator:
    """Finds the file and line of a key for messages (libconf keeps no positions)."""

    def __init__(self, path):
        self.files = []
        self._collect(path, os.path.dirname(path), set())

    def _collect(self, path, incdir, seen):
        if path in seen or not os.path.exists(path):
            return
        seen.add(path)
        with io.open(path, encoding="utf-8", errors="replace") as f:
            lines = f.read().split("\n")
        self.files.append((path, lines))
        for ln in lines:
            m = re.match(r'\s*@include\s+"([^"]+)"', ln)
            if m:
                self._collect(os.path.join(incdir, m.group(1)), incdir, seen)

    def find(self, group, key):
        """'file:line' of `key` inside `group = {` (or of the group when key is None)."""
        for path, lines in self.files:
            depth_in = False
            for i, ln in enumerate(lines, 1):
                code = ln.split("#", 1)[0]
                if re.match(r"\s*%s\s*[=:]" % re.escape(group), code):
                    if key is None:
                        return "%s:%d" % (path, i)
                    depth_in = True
                if depth_in and key is not None and re.search(r"(^|[\s{;])%s\s*[=:]" % re.escape(key), code):
                    return "%s:%d" % (path, i)
                if depth_in and "}" in code and not re.match(r"\s*%s\s*[=:]" % re.escape(group), code):
                    depth_in = False
        return self.files[0][0] if self.files else "?"


def _check(where, name, typ, value, lo, hi, unit):
    expected = _type_text(typ, lo, hi, unit)
    if typ == "bool":
        if not isinstance(value, bool):
            raise ConfigError("%s: %s: wrong type (expected %s)" % (where, name, expected))
        return value
    if typ == "int":
        if isinstance(value, bool) or not isinstance(value, int):
            raise ConfigError("%s: %s: wrong type (expected %s)" % (where, name, expected))
    elif typ == "float":
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError("%s: %s: wrong type (expected %s)" % (where, name, expected))
        value = float(value)
    elif typ in ("str", "enum"):
        if not isinstance(value, str):
            raise ConfigError("%s: %s: wrong type (expected %s)" % (where, name, expected))
        if typ == "enum" and value not in unit.split("|"):
            raise ConfigError("%s: %s: \"%s\" is not allowed (expected %s)" % (where, name, value, expected))
        return value
    if not (lo <= value <= hi):  # also false for NaN
        raise ConfigError("%s: %s: %g is out of range (expected %s)" % (where, name, value, expected))
    return value


def load(path):
    """Returns a dict of the keys above (realsense keys by their short name, shared keys
    by their dotted name), or raises ConfigError with one line."""
    try:
        with io.open(path, encoding="utf-8") as f:
            tree = libconf.load(f, includedir=os.path.dirname(path) or ".")
    except OSError as e:
        raise ConfigError("%s: cannot read the file: %s (check the path, or pass --config FILE)"
                          % (path, e.strerror or e))
    except Exception as e:  # libconf's parse errors carry the line in their text
        text = " ".join(str(e).split())
        raise ConfigError("%s: syntax error: %s (fix the line; see config/common.conf for the format)"
                          % (path, text))
    loc = _Locator(path)
    out = {}
    for dotted, (typ, _d, lo, hi, unit, _m) in SHARED.items():
        group, key = dotted.split(".")
        g = tree.get(group)
        if not isinstance(g, dict) or key not in g:
            raise ConfigError("%s: missing key %s (expected %s)" % (path, dotted, _type_text(typ, lo, hi, unit)))
        out[dotted] = _check(loc.find(group, key), dotted, typ, g[key], lo, hi, unit)
    rsg = tree.get("realsense", {})
    if not isinstance(rsg, dict):
        raise ConfigError("%s: realsense: wrong type (expected a group { ... })" % loc.find("realsense", None))
    for key, value in rsg.items():
        if key not in REALSENSE:
            raise ConfigError("%s: unknown key realsense.%s (expected one of %s)"
                              % (loc.find("realsense", key), key, ", ".join(REALSENSE)))
    for key, (typ, default, lo, hi, unit, _m) in REALSENSE.items():
        if key in rsg:
            out[key] = _check(loc.find("realsense", key), "realsense." + key, typ, rsg[key], lo, hi, unit)
        else:
            out[key] = default
    for k in ("depth_width", "depth_height"):
        if out[k] and out[k] < 16:
            raise ConfigError("%s: realsense.%s: %d is out of range (expected 0 or 16 .. 4096 px)"
                              % (loc.find("realsense", k), k, out[k]))
    return out
