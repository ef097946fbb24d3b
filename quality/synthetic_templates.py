"""The simulated cell's default templates: per screw size, shapes from process-model runs (8 per
class, as the paper), the ok accept region split-conformal on further good runs, cached per size.
Split from quality/templates.py (its names are re-exported there).
"""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np

from models.errors import InputError

from .templates import FORMAT, SYNTHETIC_CALIBRATION_RUNS, TemplateSet, calibrate_acceptance, fit_templates


def _cache_dir() -> Path:
    env = os.environ.get("SCREWCELL_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or os.path.join(os.path.expanduser("~"), ".cache")
    return Path(base) / "screwcell"


def synthetic_cache_key(size: str, seed: int, per_class: int, k: int) -> str:
    """Hash of everything the synthetic templates depend on: the process-model parameters, the
    call's arguments and the source of the modules that simulate, normalise and fit."""
    import hashlib
    from dataclasses import asdict

    from . import frechet, normalise, process_model, teaching
    from .process_model import ProcessParams

    h = hashlib.sha256()
    h.update(json.dumps([FORMAT, size, int(seed), int(per_class), int(k), asdict(ProcessParams()),
                         SYNTHETIC_CALIBRATION_RUNS], sort_keys=True).encode())
    from models import screw_sizes
    from . import conformal, edges, joint, polyfit, templates
    for mod in (process_model, normalise, frechet, teaching, screw_sizes, conformal, edges, joint, polyfit, templates):
        h.update(Path(mod.__file__).read_bytes())
    h.update(Path(__file__).read_bytes())
    return h.hexdigest()[:24]


def default_synthetic_templates(sizes=("M2", "M3", "M4", "M5"), seed: int = 0, per_class: int = 8,
                                cache: bool = True) -> dict[str, TemplateSet]:
    """Templates per screw size fitted to process-model curves (8 per class, as in the paper),
    so a simulated cell can judge screws without user data; the ok accept region is calibrated
    on ``SYNTHETIC_CALIBRATION_RUNS`` further good runs (``calibrate_acceptance``), so that alpha
    holds (8 good runs alone would reject about one good hole in nine). Deterministic in seed.

    Fitting takes about a second per size, so results are cached in the user cache directory
    ($SCREWCELL_CACHE_DIR, else $XDG_CACHE_HOME/screwcell or ~/.cache/screwcell), one file per
    size keyed by a hash of the process-model parameters and the code; written atomically; an
    unreadable or unwritable cache just means computing."""
    from .process_model import good_curves, synthetic_curves

    out = {}
    for k, size in enumerate(sizes):
        path = _cache_dir() / f"synthetic-{size}-{synthetic_cache_key(size, seed, per_class, k)}.json" if cache else None
        if path is not None:
            try:
                out[size] = TemplateSet.from_json(json.loads(path.read_text(encoding="utf-8")), str(path))
                continue
            except (OSError, ValueError, InputError):
                pass
        rng = np.random.default_rng([seed, k])
        train = synthetic_curves(size, per_class, rng)
        out[size] = fit_templates(train, screw_type=size)
        calibrate_acceptance(out[size], good_curves(size, SYNTHETIC_CALIBRATION_RUNS, np.random.default_rng([seed, k, 1])),
                             failures=train)
        # judge with what the cache file gives back (its phases and exemplars are rounded), so a
        # run that fitted the templates and one that read them decide on the same numbers
        out[size] = TemplateSet.from_json(json.loads(json.dumps(out[size].to_json())), f"synthetic templates {size}")
        if path is not None:
            try:
                path.parent.mkdir(parents=True, exist_ok=True)
                out[size].save(path)
            except OSError:
                pass
    return out
