"""The industrial camera: image formation on top of the clean render, and the render engine.

A hardware-triggered camera: the controller raises ``trigger`` to the frame number it wants.
The camera exposes that frame at the next simulator step once it is ready -- at most ``fps``
frames a second (CameraConfig.fps): a trigger that comes sooner after the previous exposure
is held until the frame period has passed. ``frame_number`` is the number of the frame on
``rgb_image``, so a controller waits for it rather than assuming a delay. ``rgb_image`` is the
rendered frame with exposure gain, an illumination ramp, vignetting, shot and read noise,
drawn from the seed and the frame number. A frame listed in ``dropped_frames`` comes back
black, as a lost GigE frame would.

Region of interest: an industrial camera reads out a window of its sensor, and a smaller
window reads out faster. ``roi`` [row0, col0, rows, cols] (full-frame pixels; rows 0 = the
full frame) is latched with the trigger; the frame is then rendered only there -- a pinhole
camera with the same focal lengths and the principal point shifted by the window's origin,
so its pixels are the full frame's crop -- and ``rgb_image`` is the window (``roi`` output:
where it sits). The frame period scales with the rows read (a rolling read-out):
``rows / height / fps``. Gain map, noise and decals are indexed in full-frame pixels, so a
window's pixels are exactly the full frame's there (up to the renderer's edge rasterisation).
Nothing is rendered until someone reads ``rgb_image``.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import EventStatus, LeafSystem
from pydrake.geometry import LightParameter, MakeRenderEngineVtk, RenderEngineVtkParams
from pydrake.systems.sensors import ImageRgba8U


class CameraModel(LeafSystem):
    """Optional decals: ``decals`` (list of world points, e.g. marks pressed by the bit) are
    composited as dark dots of ``decal_radius_m`` through the true camera pose
    ``camera_pose`` and ``intrinsics``, so marks made during the run show in later frames.

    The clean frame comes from ``rgb_in`` (a full-frame RgbdSensor), or, given ``render``
    (color camera, parent frame id, X_PB as RgbdSensor takes them), from ``query_object``,
    rendered only over the latched ROI."""

    def __init__(self, width, height, noise, seed=0, dropped_frames=(), intrinsics=None, decal_radius_m=0.4e-3,
                 fps=float("inf"), render=None):
        super().__init__()
        from pydrake.geometry import QueryObject
        from pydrake.math import RigidTransform

        self._intr = intrinsics
        self._decal_r = float(decal_radius_m)
        self._w, self._h = int(width), int(height)
        self._noise = noise
        self._seed = int(seed)
        self._dropped = set(int(i) for i in dropped_frames)
        self._render = render
        self._in = self.DeclareAbstractInputPort("rgb_in", AbstractValue.Make(ImageRgba8U(self._w, self._h)))
        self._trigger = self.DeclareVectorInputPort("trigger", 1)
        self._decals = self.DeclareAbstractInputPort("decals", AbstractValue.Make([]))
        self._X_WC = self.DeclareAbstractInputPort("camera_pose", AbstractValue.Make(RigidTransform()))
        self._roi_in = self.DeclareVectorInputPort("roi", 4)                 # optional: full frame
        self._query = self.DeclareAbstractInputPort("query_object", AbstractValue.Make(QueryObject()))
        self._fps = float(fps)
        self._period = 1.0 / float(fps)
        # [frame number on the output, its exposure time, its ROI (4)]; frame 0 = none yet
        self._exposed = self.DeclareDiscreteState(np.array([0.0, -np.inf, 0.0, 0.0, float(self._h), float(self._w)]))
        self.DeclarePerStepDiscreteUpdateEvent(self._expose)
        self.DeclareAbstractOutputPort("rgb_image", lambda: AbstractValue.Make(ImageRgba8U(self._w, self._h)), self._calc,
                                       {self.xd_ticket(), self.all_input_ports_ticket()})
        self.DeclareVectorOutputPort("frame_number", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._exposed).GetAtIndex(0)),
                                     {self.xd_ticket()})
        self.DeclareVectorOutputPort("roi", 4, lambda c, o: o.SetFromVector(c.get_discrete_state(self._exposed).get_value()[2:6]),
                                     {self.xd_ticket()})
        self._gain = self._gain_map()

    def read_out_period(self, rows: int) -> float:
        """Frame period of a window of ``rows`` rows: a rolling read-out takes time per row."""
        return self._period * min(max(int(rows), 1), self._h) / self._h

    def window(self, roi) -> tuple:
        """(row0, col0, rows, cols) of a requested ROI, clipped to the sensor; rows 0 = full."""
        r0, c0, nr, nc = (int(round(v)) for v in roi)
        if nr <= 0 or nc <= 0:
            return 0, 0, self._h, self._w
        r0, c0 = min(max(r0, 0), self._h - 1), min(max(c0, 0), self._w - 1)
        return r0, c0, min(nr, self._h - r0), min(nc, self._w - c0)

    def _expose(self, context, discrete_state):
        """Take a new trigger once the frame period since the last exposure has passed."""
        n = int(round(self._trigger.Eval(context)[0]))
        x = context.get_discrete_state(self._exposed).get_value()
        if n == int(x[0]):
            return EventStatus.DidNothing()
        t = context.get_time()
        roi = self.window(self._roi_in.Eval(context)) if self._roi_in.HasValue(context) else (0, 0, self._h, self._w)
        if t >= x[1] + self.read_out_period(x[4] if x[0] > 0 else self._h) - 1e-9:
            discrete_state.get_mutable_vector(self._exposed).SetFromVector([float(n), t, *map(float, roi)])
        return EventStatus.Succeeded()

    def _gain_map(self):
        nz = self._noise
        rows, cols = np.mgrid[0:self._h, 0:self._w].astype(np.float32)
        u = (cols - (self._w - 1) / 2) / (self._w / 2)
        v = (rows - (self._h - 1) / 2) / (self._h / 2)
        gain = np.full((self._h, self._w), float(nz.exposure), dtype=np.float32)
        if nz.illumination_ramp:
            gain *= (1.0 - nz.illumination_ramp * (u + 1) / 2)
        if nz.vignetting:
            gain *= (1.0 - nz.vignetting * (u * u + v * v) / 2)
        return gain

    def frame_number(self, context) -> int:
        """The frame on the output (the last one exposed)."""
        return int(round(context.get_discrete_state(self._exposed).GetAtIndex(0)))

    def _roi(self, context) -> tuple:
        x = context.get_discrete_state(self._exposed).get_value()
        return tuple(int(v) for v in x[2:6])

    def _clean(self, context, roi):
        """The clean RGBA frame over the window (copied out of Drake's cache)."""
        r0, c0, nr, nc = roi
        if self._render is None or (nr, nc) == (self._h, self._w):
            return self._in.Eval(context).data[r0:r0 + nr, c0:c0 + nc]   # the full-frame sensor
        return render_window(self._query.Eval(context), *self._render, roi)

    def _calc(self, context, output):
        n = self.frame_number(context)
        roi = self._roi(context)
        r0, c0, nr, nc = roi
        value = output.get_mutable_value()
        if (value.height(), value.width()) != (nr, nc):
            value.resize(nc, nr)
        if n in self._dropped:
            value.mutable_data[:] = 0
            value.mutable_data[:, :, 3] = 255
            return
        # a monochrome sensor: one grey channel, written to R, G and B. In place where numpy
        # allows, in the same float32 operations in the same order as ever (the pixels are the
        # same bit for bit: tests/test_rtf_tick.py), without a temporary per step
        import cv2

        src = self._clean(context, roi)
        grey = cv2.cvtColor(np.ascontiguousarray(src), cv2.COLOR_RGBA2GRAY).astype(np.float32)   # copies out of Drake's cache
        self._composite_decals(context, grey, r0, c0)
        grey *= self._gain[r0:r0 + nr, c0:c0 + nc]
        nz = self._noise
        if nz.shot_noise or nz.read_noise_dn:
            rng = np.random.default_rng([self._seed, 11, max(n, 0)])
            sigma = grey * np.float32((nz.shot_noise * 255.0) ** 2 / 255.0)
            sigma += np.float32(nz.read_noise_dn ** 2)
            cv2.sqrt(sigma, sigma)
            self._times_noise_field(rng, roi, sigma)
            grey += sigma
        grey += np.float32(0.5)
        np.clip(grey, 0, 255, out=grey)
        g8 = grey.astype(np.uint8)
        cv2.cvtColor(g8, cv2.COLOR_GRAY2RGBA, dst=value.mutable_data)     # grey in R, G, B; alpha 255

    def _times_noise_field(self, rng, roi, sigma):
        """``sigma *= self._noise_field(rng, roi)`` without building the rolled full-frame field:
        the roll is four blocks of the stored field (flipped as the draw says), multiplied in
        place block by block -- the same products, so the same pixels."""
        r0, c0, nr, nc = roi
        if (nr, nc) != (self._h, self._w):
            sigma *= self._noise_field(rng, roi)
            return
        if getattr(self, "_field", None) is None:
            self._field = np.random.default_rng([self._seed, 13]).standard_normal((self._h, self._w), dtype=np.float32)
        a, b, k = int(rng.integers(self._h)), int(rng.integers(self._w)), int(rng.integers(4))
        f = self._field
        for rows_out, rows_in in _roll_blocks(self._h, a, bool(k & 1)):
            for cols_out, cols_in in _roll_blocks(self._w, b, bool(k & 2)):
                sigma[rows_out, cols_out] *= f[rows_in, cols_in]

    def _noise_field(self, rng, roi=None):
        """Unit Gaussian noise for one frame: a fixed field drawn once, shifted and flipped by a
        random amount per frame (pixel noise stays independent of the scene and of the previous
        frame, and a 10 MP frame costs a roll instead of ten million fresh draws). ``roi``: only
        that window of the full frame's field."""
        if getattr(self, "_field", None) is None:
            self._field = np.random.default_rng([self._seed, 13]).standard_normal((self._h, self._w), dtype=np.float32)
        a, b, k = int(rng.integers(self._h)), int(rng.integers(self._w)), int(rng.integers(4))
        r0, c0, nr, nc = roi or (0, 0, self._h, self._w)
        if (nr, nc) == (self._h, self._w):
            f = np.roll(self._field, (a, b), axis=(0, 1))
            if k & 1:
                f = f[::-1]
            if k & 2:
                f = f[:, ::-1]
            return f
        # the same values by index: flip, then undo the roll
        rows, cols = np.arange(r0, r0 + nr), np.arange(c0, c0 + nc)
        if k & 1:
            rows = self._h - 1 - rows
        if k & 2:
            cols = self._w - 1 - cols
        return self._field[np.ix_((rows - a) % self._h, (cols - b) % self._w)]

    def _composite_decals(self, context, grey, r0=0, c0=0):
        """``grey`` is the window whose top-left pixel is full-frame (r0, c0)."""
        decals = self._decals.Eval(context) if self._decals.HasValue(context) else []
        if not decals or self._intr is None:
            return
        X_CW = self._X_WC.Eval(context).inverse()
        fx, fy = self._intr.focal_x(), self._intr.focal_y()
        cx, cy = self._intr.center_x() - 0.5 - c0, self._intr.center_y() - 0.5 - r0
        h, w = grey.shape
        for p_W in decals:
            p = X_CW @ np.asarray(p_W, float)
            if p[2] <= 0:
                continue
            col, row = fx * p[0] / p[2] + cx, fy * p[1] / p[2] + cy
            r = fx * self._decal_r / p[2]
            ra, rb = int(max(0, row - r - 2)), int(min(h, row + r + 3))
            ca, cb = int(max(0, col - r - 2)), int(min(w, col + r + 3))
            if ra >= rb or ca >= cb:
                continue
            # area coverage by 4x4 supersampling, so the dot's centre is sub-pixel exact
            ss = (np.arange(4) + 0.5) / 4 - 0.5
            rr = np.arange(ra, rb)[:, None, None, None] + ss[None, None, :, None]
            cc = np.arange(ca, cb)[None, :, None, None] + ss[None, None, None, :]
            cover = ((rr - row) ** 2 + (cc - col) ** 2 <= r * r).mean(axis=(2, 3))
            patch = grey[ra:rb, ca:cb]
            grey[ra:rb, ca:cb] = patch * (1 - cover) + 12.0 * cover


def _roll_blocks(n: int, shift: int, flip: bool):
    """(output slice, input slice) pairs with out[i] = x[(i - shift) % n] (``np.roll``), or,
    with ``flip``, out[i] = x[(n - 1 - i - shift) % n] (the roll, then reversed)."""
    s = shift % n
    if not flip:                 # out[s:] = x[:n-s], out[:s] = x[n-s:]
        return [(slice(s, n), slice(0, n - s)), (slice(0, s), slice(n - s, n))]
    # out[i] = x[m - i] for i <= m (m = n-1-s), out[i] = x[n + m - i] after it
    m = n - 1 - s
    first = (slice(0, m + 1), slice(m, None, -1))
    second = (slice(m + 1, n), slice(n - 1, m, -1))
    return [first, second]


def render_window(query_object, color_camera, parent_frame_id, X_PB, roi):
    """The clean RGBA pixels of window ``roi`` (row0, col0, rows, cols) of ``color_camera``'s
    frame: a pinhole camera with the same focal lengths and the principal point shifted by
    the window's origin. Drake's CameraInfo wants the principal point inside the image, so
    the window rendered is the ROI grown to contain it, then cropped."""
    from pydrake.geometry import ColorRenderCamera, RenderCameraCore
    from pydrake.systems.sensors import CameraInfo

    core = color_camera.core()
    K = core.intrinsics()
    r0, c0, nr, nc = roi
    # grow to contain the principal point strictly inside (open interval)
    R0 = min(r0, int(np.floor(K.center_y())) - 1)
    C0 = min(c0, int(np.floor(K.center_x())) - 1)
    R1 = max(r0 + nr, int(np.ceil(K.center_y())) + 1)
    C1 = max(c0 + nc, int(np.ceil(K.center_x())) + 1)
    R0, C0, R1, C1 = max(R0, 0), max(C0, 0), min(R1, K.height()), min(C1, K.width())
    info = CameraInfo(C1 - C0, R1 - R0, K.focal_x(), K.focal_y(), K.center_x() - C0, K.center_y() - R0)
    cam = ColorRenderCamera(RenderCameraCore(core.renderer_name(), info, core.clipping(), core.sensor_pose_in_camera_body()),
                            False)
    img = query_object.RenderColorImage(cam, parent_frame_id, X_PB)
    return np.array(img.data[r0 - R0:r0 - R0 + nr, c0 - C0:c0 - C0 + nc], copy=True)


def _ring_light() -> list:
    """A ring light: a point light at the camera."""
    return [LightParameter(type="point", frame="camera", position=[0, 0, 0], intensity=0.95,
                           attenuation_values=[1.0, 0.0, 0.0])]


def make_render_engine(camera):
    """The render engine camera.renderer_class asks for. A class *name* gets the cell's ring
    light and camera.background as the clear colour; a params struct is used exactly as given
    (Drake's CameraConfig semantics). Which classes are accepted: cell.scenario_checks."""
    rc = camera.renderer_class
    bg = camera.background
    if isinstance(rc, str):
        if rc in ("", "RenderEngineVtk"):
            params = RenderEngineVtkParams()
            params.lights = _ring_light()
            params.default_clear_color = [bg.r(), bg.g(), bg.b()]
            return MakeRenderEngineVtk(params)
        from pydrake.geometry import RenderEngineGlParams

        params = RenderEngineGlParams()
        params.lights = _ring_light()
        params.default_clear_color = bg
        return _make_gl(params)
    if isinstance(rc, RenderEngineVtkParams):
        return MakeRenderEngineVtk(rc)
    return _make_gl(rc)


def _make_gl(params):
    from pydrake.geometry import MakeRenderEngineGl

    try:
        return MakeRenderEngineGl(params)
    except RuntimeError as e:   # no X display: RenderEngineGl is not headless, RenderEngineVtk is (EGL)
        from models.errors import InputError

        raise InputError("scenario", "camera.renderer_class", f"RenderEngineGl cannot start here ({str(e).splitlines()[0][:120]}); use RenderEngineVtk") from None
