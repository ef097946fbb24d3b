"""The industrial camera's image formation on top of the clean render.

A hardware-triggered camera: the controller raises ``trigger`` to the frame number it wants,
and ``rgb_image`` is the rendered frame with exposure gain, an illumination ramp,
vignetting, shot and read noise, drawn from the seed and the frame number. A frame listed in
``dropped_frames`` comes back black, as a lost GigE frame would.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageRgba8U


class CameraModel(LeafSystem):
    def __init__(self, width, height, noise, seed=0, dropped_frames=()):
        super().__init__()
        self._w, self._h = int(width), int(height)
        self._noise = noise
        self._seed = int(seed)
        self._dropped = set(int(i) for i in dropped_frames)
        self._in = self.DeclareAbstractInputPort("rgb_in", AbstractValue.Make(ImageRgba8U(self._w, self._h)))
        self._trigger = self.DeclareVectorInputPort("trigger", 1)
        self.DeclareAbstractOutputPort("rgb_image", lambda: AbstractValue.Make(ImageRgba8U(self._w, self._h)), self._calc)
        self._gain = self._gain_map()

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
        return int(round(self._trigger.Eval(context)[0]))

    def _calc(self, context, output):
        n = self.frame_number(context)
        out = output.get_mutable_value()
        if n in self._dropped:
            out.mutable_data[:] = 0
            out.mutable_data[:, :, 3] = 255
            return
        # copy out of Drake's cache before changing it
        rgb = np.array(self._in.Eval(context).data[:, :, :3], dtype=np.float32)
        rgb *= self._gain[:, :, None]
        nz = self._noise
        rng = np.random.default_rng([self._seed, 11, max(n, 0)])
        if nz.shot_noise or nz.read_noise_dn:
            sigma = np.sqrt((nz.shot_noise * 255.0) ** 2 * (rgb / 255.0) + nz.read_noise_dn ** 2).astype(np.float32)
            noise = rng.standard_normal((self._h, self._w, 1), dtype=np.float32)
            rgb += sigma * noise
        out.mutable_data[:, :, :3] = np.clip(rgb + 0.5, 0, 255).astype(np.uint8)
        out.mutable_data[:, :, 3] = 255
