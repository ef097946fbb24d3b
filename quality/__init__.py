"""screwcell quality: angle-torque curves, templates, Fréchet distance, verdicts (paper 2.4)."""
from .curve import Curve
from .frechet import TemplateIndex, frechet_distance, frechet_distance_bounded, frechet_distance_reference
from .readers import read_atlas_trace, read_cs351_json, read_csv_curve, read_curve, strip_cs351_verdict
from .templates import TemplateSet, fit_templates
from .verdict import UNKNOWN, Verdict, classify_curve, classify_radius, evaluate

__all__ = ["Curve", "frechet_distance", "frechet_distance_bounded", "frechet_distance_reference", "TemplateIndex",
           "read_curve", "read_csv_curve", "read_cs351_json", "read_atlas_trace", "strip_cs351_verdict",
           "TemplateSet", "fit_templates", "Verdict", "classify_curve", "classify_radius", "evaluate", "UNKNOWN"]
