"""The laser distance sensor: one beam, from a tiny-FOV depth render, with noise and no-return.

``QueryObject`` has no ray cast, so the beam is an exact single-pixel depth render along the
sensor's Z axis. A label render tells what the beam hit: a return is valid only from the
plate's working face (a spot inside a threaded bore, on the table or in the air gives no
return, as on a real triangulation sensor). Readings are noisy with the sensor's accuracy;
noise is drawn from the seed and the reading number, so runs are reproducible.
"""
from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import LeafSystem
from pydrake.systems.sensors import ImageDepth32F, ImageLabel16I

LASER_IMAGE_SIZE = 3       # pixels; the centre pixel is the beam
LASER_FOV_RAD = 1e-4       # a 0.1 mrad cone: exact to micrometres at 0.2 m


class LaserRangeSensor(LeafSystem):
    """Input ``depth_image`` / ``label_image`` from the beam camera, ``trigger`` (reading
    number, from the controller); output ``distance`` in metres or ``no_return``."""

    def __init__(self, valid_labels, min_range_m, max_range_m, noise_sigma_m, no_return,
                 seed=0, dropout_readings=()):
        super().__init__()
        self._valid = set(int(x) for x in valid_labels)
        self._min, self._max = float(min_range_m), float(max_range_m)
        self._sigma = float(noise_sigma_m)
        self._no_return = float(no_return)
        self._seed = int(seed)
        self._dropouts = set(int(i) for i in dropout_readings)
        self._depth = self.DeclareAbstractInputPort("depth_image", AbstractValue.Make(ImageDepth32F()))
        self._label = self.DeclareAbstractInputPort("label_image", AbstractValue.Make(ImageLabel16I()))
        self._trigger = self.DeclareVectorInputPort("trigger", 1)
        self.DeclareVectorOutputPort("distance", 1, self._calc)
        self.no_return = self._no_return

    def true_range(self, context):
        """(depth in m, label) at the beam pixel, before noise."""
        c = LASER_IMAGE_SIZE // 2
        d = float(self._depth.Eval(context).data[c, c, 0])
        lab = int(self._label.Eval(context).data[c, c, 0])
        return d, lab

    def _calc(self, context, output):
        n = int(round(self._trigger.Eval(context)[0]))
        d, lab = self.true_range(context)
        if n in self._dropouts or not np.isfinite(d) or lab not in self._valid or not (self._min <= d <= self._max):
            output.SetFromVector([self._no_return])
            return
        rng = np.random.default_rng([self._seed, 7, max(n, 0)])
        output.SetFromVector([d + rng.normal(0.0, self._sigma)])
