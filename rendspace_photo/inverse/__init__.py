"""Inverse problems: fit module weights to a target image (paper §7)."""
from .fit import HUBER_K, FitResult, fit, read_mask, read_target
from .normal import MODES
from .solve import Constraints

__all__ = ["fit", "FitResult", "Constraints", "read_target", "read_mask", "MODES", "HUBER_K"]
