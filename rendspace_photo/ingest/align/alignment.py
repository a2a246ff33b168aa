"""The result of an alignment: :class:`Alignment`, the motion and how well it fits.

Transform convention
--------------------
:attr:`Alignment.matrix` ``M`` (3×3 float64) maps **reference** pixel coordinates to **moving**
pixel coordinates: ``(x', y', w')ᵀ = M · (x, y, 1)ᵀ``, ``(x'/w', y'/w')``; x to the right, y down,
the centre of the pixel at row ``r``, column ``c`` at ``(x, y) = (c, r)``. The moving frame is put
on the reference grid by sampling it at ``M · p`` for every reference pixel ``p``
(:func:`apply_alignment`). This is OpenCV's convention for ``findTransformECC`` with the reference
as template, and that of :mod:`rendspace_photo._fixtures.motion`.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .significance import SIGNIFICANCE

__all__ = ["Alignment"]


@dataclass(frozen=True)
class Alignment:
    """The estimated motion of a frame relative to the reference, and how well it fits.

    Attributes
    ----------
    matrix : (3, 3) ndarray of float64
        Reference pixel coordinates → moving pixel coordinates (module docstring: x right, y down,
        pixel centres at integers). Warping samples the moving frame at ``matrix · (x, y, 1)``.
    model : str
        The model fitted: ``translation``, ``euclidean``, ``affine`` or ``homography``
        (``auto`` fits ``euclidean``).
    requested_model : str
        The model asked for (may be ``auto``).
    shift_px : float
        Largest displacement [px] of the four corners and the centre of the frame under ``matrix``.
    rotation_deg : float
        Rotation [°] of the linear part (of its closest similarity, for affine and homography);
        positive turns the x axis towards +y (clockwise as displayed).
    initial_shift_px : (2,) tuple of float
        ``(dx, dy)`` [px] of the phase-correlation start.
    correlation_before, correlation_after : float
        Correlation coefficient (ECC, in [−1, 1]) of the lighting-robust images over the usable
        pixels, without warping and after warping by ``matrix``: the residual report.
    converged : bool
        One more ECC (Gauss-Newton) step from the result, on the same pixels, moves the corners and
        centre of the bounding box of the fitted pixels by at most ``CONVERGED_STEP_PX``.
    skipped : bool
        Not to be resampled (``reason`` says why): only a significant motion (``shift_px >
        SIGNIFICANCE · uncertainty_px``), at least ``skip_below_px``, that raises the correlation
        to ``min_correlation`` or more is resampled.
    valid_fraction : float
        Fraction of reference pixels that entered the final fit: usable in both frames, inside the
        overlap and not rejected as outliers.
    uncertainty_px : float
        Standard uncertainty [px] of the motion: the largest 1-σ displacement error (in its worst
        direction) at the corners and centre of the frame, from the tile-clustered sandwich
        covariance of the estimate (module docstring); ``inf`` where the frames cannot measure it.
    fallback : str or None
        Why ECC's result was not used (it failed or did not converge) and what was kept instead:
        the phase-correlation translation, or no motion where that correlated worse than none;
        None when ECC's result is the estimate.
    reason : str
        Why the frame is resampled (``"significant"``) or not: ``"not significant"``, ``"below
        the threshold"`` (``skip_below_px``), ``"no better than no motion"`` (the correlation
        does not rise) or ``"untrustworthy: …"`` (the correlation after alignment is below
        ``min_correlation``).
    """

    matrix: np.ndarray
    model: str
    requested_model: str
    shift_px: float
    rotation_deg: float
    initial_shift_px: tuple[float, float]
    correlation_before: float
    correlation_after: float
    converged: bool
    skipped: bool
    valid_fraction: float
    uncertainty_px: float = 0.0
    fallback: str | None = None
    reason: str = ""

    @property
    def significance(self) -> float:
        """``shift_px / uncertainty_px``: the motion in standard uncertainties (``inf`` for an
        exact, nonzero estimate; 0 for no motion or an unmeasurable one)."""
        if self.shift_px == 0 or math.isinf(self.uncertainty_px):
            return 0.0
        if self.uncertainty_px == 0:
            return math.inf
        return self.shift_px / self.uncertainty_px

    @property
    def significant(self) -> bool:
        """The motion exceeds ``SIGNIFICANCE`` standard uncertainties."""
        return self.significance > SIGNIFICANCE

    def to_json(self) -> dict:
        """JSON-compatible dict of every field (``matrix`` as a nested list, row-major)."""
        return {"matrix": [[float(v) for v in row] for row in self.matrix],
                "model": self.model, "requested_model": self.requested_model,
                "shift_px": float(self.shift_px), "rotation_deg": float(self.rotation_deg),
                "initial_shift_px": [float(v) for v in self.initial_shift_px],
                "correlation_before": float(self.correlation_before),
                "correlation_after": float(self.correlation_after),
                "converged": bool(self.converged), "skipped": bool(self.skipped),
                "valid_fraction": float(self.valid_fraction),
                "uncertainty_px": _json_number(self.uncertainty_px),
                "significance": _json_number(self.significance),
                "significance_threshold": SIGNIFICANCE, "significant": self.significant,
                "fallback": self.fallback, "reason": self.reason,
                "convention": "reference (x, y, 1) -> moving, x right, y down, pixel centres at "
                              "integers"}

def _json_number(value: float):
    """A float for JSON: infinity (an unmeasurable uncertainty) is ``None``."""
    return float(value) if math.isfinite(value) else None
