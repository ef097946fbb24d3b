"""The industrial camera: image formation on top of the clean render, and the render engine.

A hardware-triggered camera: the controller raises ``trigger`` to the frame number it wants.
The camera exposes that frame at the next simulator step once it is ready -- at most ``fps``
frames a second (CameraConfig.fps): a trigger that comes sooner after the previous exposure
is held until the frame period has passed. ``frame_number`` is the number of the frame on
``rgb_image``, so a controller waits for it rather than assuming a delay. ``rgb_image`` is the
rendered frame with exposure gain, an illumination ramp, vignetting, shot and read noise,
drawn from the seed and the frame number. A frame listed in ``dropped_frames`` comes back
black, as a lost GigE frame would.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.geometry import LightParameter, MakeRenderEngineVtk, RenderEngineVtkParams
from pydrake.systems.sensors import ImageRgba8U


class CameraModel(LeafSystem):
    """Optional decals: ``decals`` (list of world points, e.g. marks pressed by the bit) are
    composited as dark dots of ``decal_radius_m`` through the true camera pose
    ``camera_pose`` and ``intrinsics``, so marks made during the run show in later frames."""

    def __init__(self, width, height, noise, seed=0, dropped_frames=(), intrinsics=None, decal_radius_m=0.4e-3,
                 fps=float("inf")):
        super().__init__()
        from pydrake.math import RigidTransform

        self._intr = intrinsics
        self._decal_r = float(decal_radius_m)
        self._w, self._h = int(width), int(height)
        self._noise = noise
        self._seed = int(seed)
        self._dropped = set(int(i) for i in dropped_frames)
        self._in = self.DeclareAbstractInputPort("rgb_in", AbstractValue.Make(ImageRgba8U(self._w, self._h)))
        self._trigger = self.DeclareVectorInputPort("trigger", 1)
        self._decals = self.DeclareAbstractInputPort("decals", AbstractValue.Make([]))
        self._X_WC = self.DeclareAbstractInputPort("camera_pose", AbstractValue.Make(RigidTransform()))
        self._period = 1.0 / float(fps)
        # [frame number on the output, its exposure time]; frame 0 = none yet
        self._exposed = self.DeclareDiscreteState(np.array([0.0, -np.inf]))
        self.DeclarePerStepDiscreteUpdateEvent(self._expose)
        self.DeclareAbstractOutputPort("rgb_image", lambda: AbstractValue.Make(ImageRgba8U(self._w, self._h)), self._calc,
                                       {self.xd_ticket(), self.all_input_ports_ticket()})
        self.DeclareVectorOutputPort("frame_number", 1, lambda c, o: o.SetAtIndex(0, c.get_discrete_state(self._exposed).GetAtIndex(0)),
                                     {self.xd_ticket()})
        self._gain = self._gain_map()

    def _expose(self, context, discrete_state):
        """Take a new trigger once the frame period since the last exposure has passed."""
        n = int(round(self._trigger.Eval(context)[0]))
        x = context.get_discrete_state(self._exposed).get_value()
        t = context.get_time()
        if n != int(x[0]) and t >= x[1] + self._period - 1e-9:
            discrete_state.get_mutable_vector(self._exposed).SetFromVector([float(n), t])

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

    def _calc(self, context, output):
        n = self.frame_number(context)
        out = output.get_mutable_value()
        if n in self._dropped:
            out.mutable_data[:] = 0
            out.mutable_data[:, :, 3] = 255
            return
        # copy out of Drake's cache before changing it
        # a monochrome sensor: one grey channel, written to R, G and B
        import cv2

        src = self._in.Eval(context).data
        grey = cv2.cvtColor(src, cv2.COLOR_RGBA2GRAY).astype(np.float32)   # copies out of Drake's cache
        self._composite_decals(context, grey)
        grey *= self._gain
        nz = self._noise
        if nz.shot_noise or nz.read_noise_dn:
            rng = np.random.default_rng([self._seed, 11, max(n, 0)])
            sigma = cv2.sqrt(grey * np.float32((nz.shot_noise * 255.0) ** 2 / 255.0) + np.float32(nz.read_noise_dn ** 2))
            grey += sigma * self._noise_field(rng)
        g8 = np.clip(grey + 0.5, 0, 255).astype(np.uint8)
        data = out.mutable_data
        data[:, :, 0] = g8
        data[:, :, 1] = g8
        data[:, :, 2] = g8
        data[:, :, 3] = 255

    def _noise_field(self, rng):
        """Unit Gaussian noise for one frame: a fixed field drawn once, shifted and flipped by a
        random amount per frame (pixel noise stays independent of the scene and of the previous
        frame, and a 10 MP frame costs a roll instead of ten million fresh draws)."""
        if getattr(self, "_field", None) is None:
            self._field = np.random.default_rng([self._seed, 13]).standard_normal((self._h, self._w), dtype=np.float32)
        f = np.roll(self._field, (int(rng.integers(self._h)), int(rng.integers(self._w))), axis=(0, 1))
        k = int(rng.integers(4))
        if k & 1:
            f = f[::-1]
        if k & 2:
            f = f[:, ::-1]
        return f

    def _composite_decals(self, context, grey):
        decals = self._decals.Eval(context) if self._decals.HasValue(context) else []
        if not decals or self._intr is None:
            return
        X_CW = self._X_WC.Eval(context).inverse()
        fx, fy = self._intr.focal_x(), self._intr.focal_y()
        cx, cy = self._intr.center_x() - 0.5, self._intr.center_y() - 0.5
        for p_W in decals:
            p = X_CW @ np.asarray(p_W, float)
            if p[2] <= 0:
                continue
            col, row = fx * p[0] / p[2] + cx, fy * p[1] / p[2] + cy
            r = fx * self._decal_r / p[2]
            r0, r1 = int(max(0, row - r - 2)), int(min(self._h, row + r + 3))
            c0, c1 = int(max(0, col - r - 2)), int(min(self._w, col + r + 3))
            if r0 >= r1 or c0 >= c1:
                continue
            # area coverage by 4x4 supersampling, so the dot's centre is sub-pixel exact
            ss = (np.arange(4) + 0.5) / 4 - 0.5
            rr = np.arange(r0, r1)[:, None, None, None] + ss[None, None, :, None]
            cc = np.arange(c0, c1)[None, :, None, None] + ss[None, None, None, :]
            cover = ((rr - row) ** 2 + (cc - col) ** 2 <= r * r).mean(axis=(2, 3))
            patch = grey[r0:r1, c0:c1]
            grey[r0:r1, c0:c1] = patch * (1 - cover) + 12.0 * cover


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
