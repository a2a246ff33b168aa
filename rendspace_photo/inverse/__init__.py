"""Inverse problems: fit module weights to a target image (paper §7)."""
from .fit import HUBER_K, FitResult, fit, read_mask
from .many import FitBatch, TargetFit, fit_many
from .normal import MODES
from .solve import Constraints
from .target import TargetImage

__all__ = ["fit", "fit_many", "FitResult", "FitBatch", "TargetFit", "Constraints", "TargetImage",
           "read_mask", "MODES", "HUBER_K"]
