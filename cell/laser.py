"""The laser distance sensor: one beam, from a tiny-FOV depth render, with noise and no-return.

``QueryObject`` has no ray cast, so the beam is an exact single-pixel depth render along the
sensor's Z axis. The sensor ranges on whatever the beam hits -- the plate's face, a bore's
floor, the fixture, the coupon or the table -- as a real one does; it has no idea what it
hit. It gives no return outside its measuring range (nothing there, or too near/far) and on
an injected dropout. Telling the working face from the rest is the program's job (framing
keeps returns near the levelled face). Readings are noisy with the sensor's accuracy; noise
is drawn from the seed and the reading number, so runs are reproducible.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F

LASER_IMAGE_SIZE = 3       # pixels; the centre pixel is the beam
LASER_FOV_RAD = 1e-4       # a 0.1 mrad cone: exact to micrometres at 0.2 m


class LaserRangeSensor(LeafSystem):
    """Input ``depth_image`` from the beam camera, ``trigger`` (reading number, from the
    controller); output ``distance`` in metres or ``no_return``."""

    def __init__(self, min_range_m, max_range_m, noise_sigma_m, no_return, seed=0, dropout_readings=()):
        super().__init__()
        self._min, self._max = float(min_range_m), float(max_range_m)
        self._sigma = float(noise_sigma_m)
        self._no_return = float(no_return)
        self._seed = int(seed)
        self._dropouts = set(int(i) for i in dropout_readings)
        self._depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
        self._trigger = self.DeclareVectorInputPort("trigger", 1)
        self.DeclareVectorOutputPort("distance", 1, self._calc)
        self.no_return = self._no_return

    def true_range(self, context) -> float:
        """Depth in m at the beam pixel, before noise (inf: nothing within the render range)."""
        c = LASER_IMAGE_SIZE // 2
        return float(self._depth.Eval(context).data[c, c, 0])

    def _calc(self, context, output):
        n = int(round(self._trigger.Eval(context)[0]))
        d = self.true_range(context)
        if n in self._dropouts or not np.isfinite(d) or not (self._min <= d <= self._max):
            output.SetFromVector([self._no_return])
            return
        rng = np.random.default_rng([self._seed, 7, max(n, 0)])
        output.SetFromVector([d + rng.normal(0.0, self._sigma)])
