"""duet-camera: the overhead RealSense camera (D415; D435 alike) on CAMERA.

    duet-camera [--config FILE] [--bag FILE | --record FILE] [--max-frames N]

Captures colour and depth of the same frameset with Intel's SDK (pyrealsense2), filters
the depth and aligns it to the colour stream in the SDK (capture.py), and publishes
image_t on CAMERA exactly as duet-sim does: JPEG colour, PNG Z16 depth in the device's
depth units, the colour stream's own intrinsics, the device timestamp. Like every duet
process: one config file (camconfig.py), HEARTBEAT every second and on each change,
"ready duet-camera" once it publishes (its first frame, or its first heartbeat that says
why there is none), SIGINT/SIGTERM stop it cleanly, and under systemd READY=1 and the
watchdog (sd_notify protocol, see notify()).

No camera, or a camera unplugged: one log line, a DEGRADED heartbeat naming the reason,
and a retry every realsense.reconnect_s until it is back; never an exit.
--bag FILE plays a recording (every frameset, paced by its own timestamps) and exits 0 at
its end; --record FILE records what the camera streams (a new FILE.N after a reconnect).
Bad input (config, --bag file) is one line and exit status 2.
"""
import argparse
import os
import signal
import socket
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import camconfig  # noqa: E402

NAME = "duet-camera"
# heartbeat_t states (lcmtypes/heartbeat_t.lcm)
STARTING, OK, DEGRADED, FAULT, STOPPING = 0, 1, 2, 3, 4
LEVELS = ["debug", "info", "warn", "error"]
_level = 1


def log(level, fmt, *args):
    if LEVELS.index(level) < _level:
        return
    text = (fmt % args) if args else fmt
    sys.stderr.write("%s %s: %s\n" % (level, NAME, " ".join(text.splitlines())))
    sys.stderr.flush()


def fail(line, code=2):
    log("error", "%s", line)
    sys.exit(code)


def notify(state):
    """sd_notify(3) without libsystemd: one datagram to $NOTIFY_SOCKET (a path, or an
    abstract socket when it starts with '@'). No-op outside systemd."""
    addr = os.environ.get("NOTIFY_SOCKET")
    if not addr:
        return
    if addr[0] == "@":
        addr = "\0" + addr[1:]
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_DGRAM | socket.SOCK_CLOEXEC) as s:
            s.connect(addr)
            s.sendall(state.encode())
    except OSError:
        pass


class Watchdog:
    """WATCHDOG=1 at half of WATCHDOG_USEC, fed only from healthy loop iterations."""

    def __init__(self):
        usec = os.environ.get("WATCHDOG_USEC")
        pid = os.environ.get("WATCHDOG_PID")
        ok = usec and usec.isdigit() and (not pid or pid == str(os.getpid()))
        self.period = int(usec) / 2e6 if ok else 0.0
        self.last = 0.0

    def feed(self):
        if self.period > 0:
            now = time.monotonic()
            if now - self.last >= self.period:
                self.last = now
                notify("WATCHDOG=1")


_publish_failed = [0]


def publish(lc, channel, msg):
    """lc.publish; a failure (the bus's socket refused the datagram) is counted and
    logged every 100th time, never fatal: the next frame or heartbeat tries again."""
    try:
        lc.publish(channel, msg.encode())
        return True
    except (IOError, OSError) as e:
        if _publish_failed[0] % 100 == 0:
            log("warn", "%s publish failed: %s (%d so far)", channel, e, _publish_failed[0] + 1)
        _publish_failed[0] += 1
        return False


class Heartbeat:
    def __init__(self, lc, heartbeat_t):
        self.lc = lc
        self.t = heartbeat_t
        self.state = STARTING
        self.message = "starting"
        self.rx = 0
        self.rejected = 0
        self.t0 = time.monotonic()
        self.last = -1e9

    def set(self, state, message):
        if state != self.state or message != self.message:
            self.state, self.message = state, message
            self.publish()

    def poll(self):
        if time.monotonic() - self.last >= 1.0:
            self.publish()

    def publish(self):
        m = self.t()
        m.utime = int(time.time() * 1e6)
        m.process = NAME
        m.pid = os.getpid()
        m.state = self.state
        m.message = self.message
        m.uptime_us = int((time.monotonic() - self.t0) * 1e6)
        m.rx_messages = self.rx
        m.rx_rejected = self.rejected
        publish(self.lc, "HEARTBEAT", m)
        self.last = time.monotonic()


class Absent(Exception):
    """No camera to stream from (the reason is one line)."""


class Source:
    """An open pipeline: a device or a recording."""

    def __init__(self, pipe, profile, label, playback=None):
        import pyrealsense2 as rs
        self.pipe = pipe
        self.profile = profile
        self.label = label
        self.playback = playback
        dev = profile.get_device()
        self.depth_scale = dev.first_depth_sensor().get_depth_scale()
        c = profile.get_stream(rs.stream.color).as_video_stream_profile()
        d = profile.get_stream(rs.stream.depth).as_video_stream_profile()
        self.describe = "%s: colour %dx%d depth %dx%d at %d Hz, depth scale %.6g m, depth-to-colour %s mm" % (
            label, c.width(), c.height(), d.width(), d.height(), c.fps(), self.depth_scale,
            "[%s]" % ", ".join("%.1f" % (1000 * v + 0.0) for v in d.get_extrinsics_to(c).translation))
        ci = c.get_intrinsics()
        if any(abs(x) > 1e-6 for x in ci.coeffs):
            # image_t carries a pinhole model only (lcmtypes/image_t.lcm).
            self.describe += "; colour lens distortion %s %s is not in image_t (pinhole only)" % (
                ci.model, ["%.4g" % x for x in ci.coeffs])

    def ended(self):
        import pyrealsense2 as rs
        return self.playback is not None and self.playback.current_status() == rs.playback_status.stopped

    def close(self):
        try:
            self.pipe.stop()
        except RuntimeError:
            pass


def stream_config(cfg):
    import pyrealsense2 as rs
    c = rs.config()
    w, h, fps = cfg["camera.width"], cfg["camera.height"], int(round(cfg["camera.rate_hz"]))
    c.enable_stream(rs.stream.color, w, h, rs.format.rgb8, fps)
    c.enable_stream(rs.stream.depth, cfg["depth_width"] or w, cfg["depth_height"] or h, rs.format.z16, fps)
    return c


def device_opener(cfg, record=None, ctx=None):
    """Returns open(): a Source on the configured camera, or raises Absent."""
    import pyrealsense2 as rs
    state = {"n": 0}

    def open_device():
        # One context for the process: it follows devices coming and going (udev), and
        # creating one per retry costs ~0.1 s.
        if "ctx" not in state:
            state["ctx"] = ctx if ctx is not None else rs.context()
        context = state["ctx"]
        devs = list(context.query_devices())
        serials = []
        for d in devs:
            try:
                serials.append(d.get_info(rs.camera_info.serial_number))
            except RuntimeError:
                serials.append("?")
        if not devs:
            raise Absent("no RealSense camera found (check its USB 3 cable; lsusb lists it as Intel)")
        want = cfg["serial"]
        if want and want not in serials:
            raise Absent("RealSense serial %s not found (connected: %s; fix realsense.serial)"
                         % (want, ", ".join(serials)))
        pick = want or serials[0]
        c = stream_config(cfg)
        c.enable_device(pick)
        path = None
        if record:
            state["n"] += 1
            path = record if state["n"] == 1 else "%s.%d%s" % (os.path.splitext(record)[0], state["n"],
                                                             os.path.splitext(record)[1])
            c.enable_record_to_file(path)
        pipe = rs.pipeline(context)
        try:
            profile = pipe.start(c)
        except RuntimeError as e:
            raise Absent("camera %s did not start: %s" % (pick, " ".join(str(e).split())))
        dev = profile.get_device()
        name = dev.get_info(rs.camera_info.name) if dev.supports(rs.camera_info.name) else "RealSense"
        src = Source(pipe, profile, "%s %s" % (name, pick))
        if path:
            src.describe += ", recording to %s" % path
        return src

    return open_device


def open_bag(cfg, path):
    """A Source playing path frameset by frameset, or exits 2 with one line."""
    import pyrealsense2 as rs
    if not os.path.isfile(path):
        fail("--bag %s: no such file (give a recording made with duet-camera --record)" % path)
    c = rs.config()
    try:
        c.enable_device_from_file(path, repeat_playback=False)
        pipe = rs.pipeline()
        profile = pipe.start(c)
    except RuntimeError as e:
        fail("--bag %s: not a RealSense recording the SDK can play (%s)" % (path, " ".join(str(e).split())))
    pb = profile.get_device().as_playback()
    pb.set_real_time(False)  # every frameset, paced below by the recording's own stamps
    try:
        return Source(pipe, profile, "recording %s" % path, playback=pb)
    except RuntimeError as e:
        pipe.stop()
        fail("--bag %s: the recording lacks a colour or a depth stream (%s)" % (path, " ".join(str(e).split())))


class Camera:
    """The capture loop; stop() (or a signal) ends it."""

    def __init__(self, cfg, lc, types, opener, is_bag=False, max_frames=0):
        self.cfg = cfg
        self.lc = lc
        self.image_t = types["image_t"]
        self.hb = Heartbeat(lc, types["heartbeat_t"])
        self.opener = opener
        self.is_bag = is_bag
        self.max_frames = max_frames
        self.stopped = False
        self.ready = False
        self.seq = 0
        self.wd = Watchdog()

    def stop(self):
        self.stopped = True

    def _ready(self):
        if not self.ready:
            self.ready = True
            notify("READY=1")
            log("info", "ready %s", NAME)

    def _sleep(self, seconds):
        end = time.monotonic() + seconds
        while not self.stopped and time.monotonic() < end:
            self.hb.poll()
            if self.ready:
                self.wd.feed()
            time.sleep(min(0.05, max(0.0, end - time.monotonic())))

    def run(self):
        """Returns the exit status."""
        import pyrealsense2 as rs
        from capture import Capture, FrameError
        self.hb.set(STARTING, "opening the camera")
        absent_why = None
        code = 0
        while not self.stopped:
            try:
                src = self.opener()
            except Absent as e:
                why = str(e)
                if why != absent_why:  # one line per distinct reason, not per retry
                    log("warn", "%s; retrying every %g s", why, self.cfg["reconnect_s"])
                    absent_why = why
                self.hb.set(DEGRADED, "no camera: " + why)
                self._ready()
                self._sleep(self.cfg["reconnect_s"])
                continue
            absent_why = None
            log("info", "streaming from %s", src.describe)
            cap = Capture(self.cfg, src.depth_scale)
            lost = self._stream(src, cap, rs, FrameError)
            src.close()
            if lost is None:  # stopped, bag ended, or max frames
                break
            if self.is_bag:
                log("error", "%s stopped delivering frames: %s", src.label, lost)
                self.hb.set(FAULT, "recording failed: " + lost)
                code = 1
                break
            log("warn", "camera lost: %s; reconnecting every %g s", lost, self.cfg["reconnect_s"])
            absent_why = "camera lost"
            self.hb.set(DEGRADED, "camera lost: " + lost)
            self._sleep(self.cfg["reconnect_s"])
        self.hb.set(STOPPING, "stopping")
        notify("STOPPING=1")
        log("info", "stopping: %d frames published, %d framesets rejected", self.hb.rx, self.hb.rejected)
        return code

    def _stream(self, src, cap, rs, FrameError):
        """Publishes framesets until stopped (None) or the camera is lost (the reason)."""
        timeout = self.cfg["frame_timeout_s"]
        last_frame = time.monotonic()
        pace0 = None  # (recording stamp ms, monotonic s) of the first frameset of a bag
        bad_logged = 0
        published = 0
        last_pub = time.monotonic()
        while not self.stopped:
            self.hb.poll()
            if self.ready:  # the loop is alive; what it gets is in the heartbeat
                self.wd.feed()
            try:
                ok, frames = src.pipe.try_wait_for_frames(100)
            except RuntimeError as e:  # the device went away under the pipeline
                return " ".join(str(e).split())
            if not ok:
                if src.ended():
                    log("info", "%s: end of the recording", src.label)
                    return None
                if time.monotonic() - last_frame > timeout:
                    return "no frameset for %g s (unplugged, or the USB link stalled)" % timeout
                if self.hb.state == OK and time.monotonic() - last_frame > 0.5:
                    self.hb.set(DEGRADED, "no frameset for 0.5 s")
                continue
            last_frame = time.monotonic()
            if self.is_bag:
                stamp = frames.get_timestamp()
                if pace0 is None:
                    pace0 = (stamp, time.monotonic())
                wait = pace0[1] + (stamp - pace0[0]) / 1000.0 - time.monotonic()
                if wait > 0:
                    self._sleep(min(wait, 5.0))
                    if self.stopped:
                        return None
            try:
                msg = cap.process(frames, self.image_t, self.seq)
            except (FrameError, RuntimeError) as e:
                self.hb.rejected += 1
                if time.monotonic() - last_pub > 1.0:  # nothing published for 1 s: say why
                    self.hb.set(DEGRADED, "framesets rejected: " + " ".join(str(e).split()))
                    self._ready()
                # The SDK's syncer may hand out a lone stream before the first pair:
                # counted, not logged.
                if published and bad_logged < 3:
                    bad_logged += 1
                    log("warn", "frameset rejected: %s (%d so far)", " ".join(str(e).split()), self.hb.rejected)
                continue
            if not publish(self.lc, "CAMERA", msg):
                continue
            last_pub = time.monotonic()
            self.seq += 1
            published += 1
            self.hb.rx += 1
            self._ready()
            if self.hb.state != OK:
                self.hb.set(OK, "streaming " + src.label)
            if self.max_frames and self.hb.rx >= self.max_frames:
                return None
        return None


def lcm_types():
    root = os.environ.get("DUET_LCMTYPES_PY") or os.path.join(HERE, "..", "..", "build", "lcmtypes", "python")
    sys.path.insert(0, os.path.abspath(root))
    try:
        from duet import heartbeat_t, image_t
    except ImportError:
        fail("the generated LCM Python types are missing (%s): run 'make' first, or set DUET_LCMTYPES_PY" % root)
    return {"heartbeat_t": heartbeat_t, "image_t": image_t}


def main(argv=None):
    global _level
    ap = argparse.ArgumentParser(prog=NAME, description="RealSense capture on CAMERA (see src/camera/README.md)")
    ap.add_argument("--config", default=os.environ.get("DUET_CONFIG") or "config/cell.conf",
                    help="config file (default $DUET_CONFIG, else config/cell.conf)")
    g = ap.add_mutually_exclusive_group()
    g.add_argument("--bag", metavar="FILE", help="play a RealSense recording instead of a camera")
    g.add_argument("--record", metavar="FILE", help="also record the camera's streams into FILE (.db3)")
    ap.add_argument("--max-frames", type=int, default=0, metavar="N", help="stop after N frames (0: never)")
    try:
        args = ap.parse_args(argv)
    except SystemExit as e:
        return int(e.code or 0)
    if args.max_frames < 0:
        fail("--max-frames %d: expected 0 (never stop) or a positive count" % args.max_frames)
    if args.record and not args.record.endswith(".db3"):
        fail("--record %s: the SDK (2.59) writes rosbag2 files: give a name ending in .db3" % args.record)
    if args.record and not os.path.isdir(os.path.dirname(os.path.abspath(args.record))):
        fail("--record %s: the folder does not exist (create it first)" % args.record)
    try:
        cfg = camconfig.load(args.config)
    except camconfig.ConfigError as e:
        fail(str(e))
    env_level = os.environ.get("DUET_LOG_LEVEL")
    _level = LEVELS.index(env_level if env_level in LEVELS else cfg["log.level"])
    types = lcm_types()
    import lcm
    url = os.environ.get("LCM_DEFAULT_URL") or cfg["lcm.url"]
    try:
        lc = lcm.LCM(url)
    except Exception as e:  # the binding raises a bare RuntimeError/IOError
        fail("cannot open LCM at %s (%s); fix: check lcm.url in the config or LCM_DEFAULT_URL" % (url, e), 1)
    if args.bag:
        src = open_bag(cfg, args.bag)
        opened = [src]

        def opener():
            if not opened:  # a recording is played once
                raise Absent("the recording has ended")
            return opened.pop()
    else:
        opener = device_opener(cfg, args.record)
    cam = Camera(cfg, lc, types, opener, is_bag=bool(args.bag), max_frames=args.max_frames)

    def on_signal(_sig, _frm):
        cam.stop()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    return cam.run()


if __name__ == "__main__":
    sys.exit(main())
