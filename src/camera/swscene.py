"""A RealSense camera without hardware, and the geometry it sees, for the tests and
`make eval-camera`.

SoftwareCamera is the SDK's software_device with a depth sensor (Z16) and a colour
sensor (RGB8), each with known intrinsics, and a known depth-to-colour extrinsic: a
15 mm baseline along x as on a D415 (its depth origin, the left imager, sits about 15 mm
from the colour sensor, issue 11). Frames are injected by hand;
rs.recorder turns them into a recording that duet-camera --bag plays.

The scene, in the depth camera's frame (x right, y down, z forward, metres): a floor
tilted about y, z = FLOOR_Z + FLOOR_SLOPE * x, and on it a block whose flat top at
BLOCK_Z covers a rectangle of depth pixels, its side walls along the depth camera's
rays (so the depth image shows an exact step). The block moves FRAME_SHIFT_PX per frame
and the colour pattern carries the frame index, so a published frame shows which
depth and which colour image it paired.

oracle() casts every colour pixel's ray (numpy, independently of the SDK) and says what
it must see: the block top, the floor, the block's wall (which the depth camera sees
edge-on: no depth there) or nothing. score() compares an aligned depth image with it.
"""
import numpy as np
import pyrealsense2 as rs

W, H = 640, 480
# Depth: a plausible D415 depth stream at 640x480; colour: config/common.conf's D415
# colour intrinsics (paper Eq. 6). The two differ on purpose.
DEPTH_K = (590.0, 590.0, 321.5, 239.0)
COLOR_K = (602.063, 602.063, 317.316, 243.314)
BASELINE_M = 0.015           # depth-to-colour translation along x (issue 11)
DEPTH_UNITS = 0.001          # metres per Z16 unit: the D400 default
STEREO_BASELINE_MM = 55.0    # D415 left-right imager baseline
FLOOR_Z = 0.75               # m, the table 0.75 m below the camera (config cell.right_from_camera)
FLOOR_SLOPE = 0.10           # dz/dx of the tilted floor
BLOCK_Z = 0.70               # m: a 50 mm step
BLOCK_U0, BLOCK_W = 180, 160  # depth pixels, first column and width of the block
BLOCK_V0, BLOCK_H = 150, 180
FRAME_SHIFT_PX = 8
EPOCH_MS = 1.7e12            # frame stamps in the global_time domain (ms since the epoch)

NEAR, FAR, WALL, OUT = 0, 1, 2, 3


def _intr(k):
    i = rs.intrinsics()
    i.width, i.height = W, H
    i.fx, i.fy, i.ppx, i.ppy = k
    i.model = rs.distortion.none
    i.coeffs = [0.0] * 5
    return i


def block_cols(k):
    u0 = BLOCK_U0 + FRAME_SHIFT_PX * k
    return u0, u0 + BLOCK_W - 1


def floor_z_along(a, ox):
    """z where the ray o + s (a, b, 1), o = (ox, 0, 0), meets the floor (s = z)."""
    return (FLOOR_Z + FLOOR_SLOPE * ox) / (1.0 - FLOOR_SLOPE * a)


def depth_image(k):
    """Z16 depth image of frame k (units DEPTH_UNITS)."""
    fx, fy, cx, cy = DEPTH_K
    u = np.arange(W, dtype=np.float64)[None, :]
    v = np.arange(H, dtype=np.float64)[:, None]
    a = (u - cx) / fx
    z = np.broadcast_to(floor_z_along(a, 0.0), (H, W)).copy()
    u0, u1 = block_cols(k)
    z[BLOCK_V0:BLOCK_V0 + BLOCK_H, u0:u1 + 1] = BLOCK_Z
    del v
    return np.round(z / DEPTH_UNITS).astype(np.uint16)


def frame_green(k):
    return (40 + 23 * k) % 256


def color_image(k):
    """RGB8 colour image of frame k: a 16 px checkerboard in red, the frame index in green."""
    u = np.arange(W)[None, :]
    v = np.arange(H)[:, None]
    img = np.zeros((H, W, 3), np.uint8)
    img[..., 0] = np.where(((u // 16) + (v // 16)) % 2 == 0, 220, 30)
    img[..., 1] = frame_green(k)
    img[..., 2] = 128
    return img


def frame_of_color(rgb):
    """The frame index whose green level is nearest the image's mean green (k < 11)."""
    g = float(np.mean(rgb[..., 1]))
    ks = np.arange(11)
    return int(ks[np.argmin(np.abs(np.array([frame_green(x) for x in ks]) - g))])


def oracle(k, us=None, vs=None):
    """What colour pixel centres (us, vs) (default: every pixel) see in frame k: class
    (NEAR, FAR, WALL, OUT) and depth in metres (0 for WALL and OUT)."""
    fx, fy, cx, cy = COLOR_K
    dfx, dfy, dcx, dcy = DEPTH_K
    if us is None:
        us, vs = np.meshgrid(np.arange(W, dtype=np.float64), np.arange(H, dtype=np.float64))
    a = (us - cx) / fx
    b = (vs - cy) / fy
    ox = -BASELINE_M  # colour origin in the depth frame: p_c = p_d + t  =>  o = -t
    u0, u1 = block_cols(k)
    lo_u, hi_u = u0 - 0.5, u1 + 0.5
    lo_v, hi_v = BLOCK_V0 - 0.5, BLOCK_V0 + BLOCK_H - 0.5

    def in_block(x, y, z):
        ud = dfx * x / z + dcx
        vd = dfy * y / z + dcy
        return (ud >= lo_u) & (ud <= hi_u) & (vd >= lo_v) & (vd <= hi_v), ud, vd

    top, _, _ = in_block(ox + a * BLOCK_Z, b * BLOCK_Z, BLOCK_Z)
    zf = floor_z_along(a, ox)
    under, ud, vd = in_block(ox + a * zf, b * zf, zf)
    inside = (ud >= -0.5) & (ud <= W - 0.5) & (vd >= -0.5) & (vd <= H - 0.5)
    cls = np.where(top, NEAR, np.where(under, WALL, np.where(inside, FAR, OUT)))
    z = np.where(cls == NEAR, BLOCK_Z, np.where(cls == FAR, zf, 0.0))
    return cls, z


def score(depth_m, k, tol_m=0.01, max_wrong=3000):
    """Compares an aligned depth image (metres) with the geometry of frame k.

    Returns (err_px, err_mm, n_wrong, n_valid): err_px is the largest distance from a
    misclassified pixel (measured block top where the oracle says floor, or floor where
    it says top, or a hole on either) to the nearest position, along its row or column,
    where the oracle agrees with the measurement (the step edge, to 0.01 px); err_mm is
    the largest depth error over the pixels classified right. More than max_wrong
    misclassified pixels (an edge holds ~2 per row) give err_px = inf without a search."""
    cls, z = oracle(k)
    zn = np.full_like(z, BLOCK_Z)
    zf = floor_z_along((np.arange(W)[None, :] - COLOR_K[2]) / COLOR_K[0], -BASELINE_M) + 0 * z
    meas = np.where(depth_m <= 0, WALL, np.where(np.abs(depth_m - zn) < tol_m, NEAR,
                    np.where(np.abs(depth_m - zf) < tol_m, FAR, -1)))
    valid = (cls == NEAR) | (cls == FAR)
    right = valid & (meas == cls)
    err_mm = float(np.max(np.abs(depth_m[right] - z[right])) * 1000.0) if right.any() else float("inf")
    wrong = valid & (meas != cls)
    # A measurement that is none of the classes (-1) cannot be explained by an edge shift.
    if np.any(wrong & (meas == -1)):
        return float("inf"), err_mm, int(wrong.sum()), int(valid.sum())
    err_px = 0.0
    vs_, us_ = np.nonzero(wrong)
    if len(us_) > max_wrong:  # far more than edge pixels: not an edge shift (err_px inf)
        return float("inf"), err_mm, int(wrong.sum()), int(valid.sum())
    if len(us_):
        m = meas[vs_, us_]
        e = cls[vs_, us_]
        u = us_.astype(np.float64)
        v = vs_.astype(np.float64)

        def nearest(base, offs):
            """Per pixel, the offset (base + one of offs) nearest the pixel centre whose
            point the oracle classes as measured (for a hole: as anything but the
            expected class), and its length (inf if none)."""
            r_out = np.full(len(u), np.inf)
            o_out = np.zeros((len(u), 2))
            for i in range(0, len(u), 64):
                sl = slice(i, i + 64)
                du = base[sl, 0:1] + offs[None, :, 0]
                dv = base[sl, 1:2] + offs[None, :, 1]
                c, _ = oracle(k, u[sl, None] + du, v[sl, None] + dv)
                ok = np.where(m[sl, None] == WALL, c != e[sl, None], c == m[sl, None])
                r = np.where(ok, np.hypot(du, dv), np.inf)
                j = np.argmin(r, axis=1)
                n = np.arange(len(j))
                r_out[sl] = r[n, j]
                o_out[sl, 0], o_out[sl, 1] = du[n, j], dv[n, j]
            return r_out, o_out

        g = np.arange(-40, 41) * 0.1  # 0.1 px steps within 4 px, then 0.01 px around the hit
        r, at = nearest(np.zeros((len(u), 2)), np.stack(np.meshgrid(g, g), -1).reshape(-1, 2))
        if np.all(np.isfinite(r)):
            f = np.arange(-10, 11) * 0.01
            r, _ = nearest(at, np.stack(np.meshgrid(f, f), -1).reshape(-1, 2))
        err_px = float(np.max(r))
    return err_px, err_mm, int(wrong.sum()), int(valid.sum())


class SoftwareCamera:
    """The software device; optionally recording (path ends in .db3) or added to ctx."""

    def __init__(self, record=None, ctx=None, serial="000000000415", fps=30, baseline=BASELINE_M,
                 depth_k=DEPTH_K):
        self.dev = rs.software_device()
        self.dev.register_info(rs.camera_info.name, "Intel RealSense D415 (software device)")
        self.dev.register_info(rs.camera_info.serial_number, serial)
        self.depth_sensor = self.dev.add_sensor("Stereo Module")
        self.color_sensor = self.dev.add_sensor("RGB Camera")
        vs = rs.video_stream()
        vs.type, vs.index, vs.uid = rs.stream.depth, 0, 0
        vs.width, vs.height, vs.fps, vs.bpp, vs.fmt = W, H, fps, 2, rs.format.z16
        vs.intrinsics = _intr(depth_k)
        self.dprof = self.depth_sensor.add_video_stream(vs)
        self.depth_sensor.add_read_only_option(rs.option.depth_units, DEPTH_UNITS)
        # The stereo baseline a D400 reports (mm): the SDK's disparity transform needs it
        # to filter in the disparity domain; without it the spatial filter works on depth
        # and biases a flat floor by +4 mm. 55 mm: the D415's (Intel D400 datasheet).
        self.depth_sensor.add_read_only_option(rs.option.stereo_baseline, STEREO_BASELINE_MM)
        vc = rs.video_stream()
        vc.type, vc.index, vc.uid = rs.stream.color, 0, 1
        vc.width, vc.height, vc.fps, vc.bpp, vc.fmt = W, H, fps, 3, rs.format.rgb8
        vc.intrinsics = _intr(COLOR_K)
        self.cprof = self.color_sensor.add_video_stream(vc)
        ex = rs.extrinsics()
        ex.rotation = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
        ex.translation = [baseline, 0.0, 0.0]
        self.dprof.register_extrinsics_to(self.cprof, ex)
        self.dev.create_matcher(rs.matchers.default)
        self.recorder = rs.recorder(record, self.dev) if record else None
        self.ctx = ctx
        if ctx is not None:
            self.dev.add_to(ctx)
        self._keep = []
        self.started = False

    def start(self, sink=None):
        """Opens and starts both sensors (into sink, a callable or syncer; default: a
        syncer returned for in-process use). With ctx, a pipeline does this itself."""
        sink = sink if sink is not None else rs.syncer()
        self.depth_sensor.open(self.dprof)
        self.color_sensor.open(self.cprof)
        self.depth_sensor.start(sink)
        self.color_sensor.start(sink)
        self.started = True
        return sink

    def inject(self, k, period_ms=1000.0 / 30, depth=None, color=None, streams=("depth", "color")):
        """Frame k (depth first, then colour, same stamp and frame number); streams
        names which of the two sensors deliver it."""
        d = depth_image(k) if depth is None else depth
        c = color_image(k) if color is None else color
        ts = EPOCH_MS + k * period_ms
        df = rs.software_video_frame()
        df.pixels, df.bpp, df.stride = np.ascontiguousarray(d), 2, W * 2
        df.timestamp, df.domain, df.frame_number = ts, rs.timestamp_domain.global_time, k
        df.profile = self.dprof.as_video_stream_profile()
        df.depth_units = DEPTH_UNITS
        cf = rs.software_video_frame()
        cf.pixels, cf.bpp, cf.stride = np.ascontiguousarray(c), 3, W * 3
        cf.timestamp, cf.domain, cf.frame_number = ts, rs.timestamp_domain.global_time, k
        cf.profile = self.cprof.as_video_stream_profile()
        self._keep = [d, c]  # the SDK reads the pixels after on_video_frame returns
        if "depth" in streams:
            self.depth_sensor.on_video_frame(df)
        if "color" in streams:
            self.color_sensor.on_video_frame(cf)
        return ts

    def close(self):
        if self.started:
            for s in (self.depth_sensor, self.color_sensor):
                s.stop()
                s.close()
            self.started = False
        self.recorder = None  # the recording is complete once the recorder is released


def record(path, frames, period_ms=1000.0 / 30, baseline=BASELINE_M, depth_k=DEPTH_K):
    """Records frames (a count, or a list of (depth, colour) image pairs) to path."""
    cam = SoftwareCamera(record=path, baseline=baseline, depth_k=depth_k)
    sync = cam.start()
    items = range(frames) if isinstance(frames, int) else range(len(frames))
    for k in items:
        if isinstance(frames, int):
            cam.inject(k, period_ms)
        else:
            cam.inject(k, period_ms, depth=frames[k][0], color=frames[k][1])
        sync.try_wait_for_frames(500)  # paces injection to the SDK's own pace
    cam.close()
    del cam


class SoftwareSource:
    """The software camera as duet_camera.Camera's source (what a device's pipeline is to
    it): framesets through the SDK's syncer, closed like a pipeline. For tests of the
    capture loop in-process (the software device does not enumerate in rs.context)."""

    class _Pipe:
        def __init__(self, sync):
            self.sync = sync

        def try_wait_for_frames(self, timeout_ms):
            return self.sync.try_wait_for_frames(timeout_ms)

    def __init__(self, **kw):
        self.cam = SoftwareCamera(**kw)
        self.pipe = self._Pipe(self.cam.start())
        self.label = "software D415"
        self.describe = "software D415 (test)"
        self.depth_scale = DEPTH_UNITS

    def ended(self):
        return False

    def close(self):
        self.cam.close()
