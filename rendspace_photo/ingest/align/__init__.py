"""Align a frame to a reference frame lit by a different light, to sub-pixel accuracy.

A rendering space needs its frames pixel-registered; this subpackage estimates each frame's
motion, decides whether it is worth correcting, and corrects it, one module per idea:

* :mod:`.estimate` — the lighting-robust image, phase correlation, ECC coarse to fine with
  outlier rounds, the fallbacks (:func:`estimate_alignment`, :func:`lighting_robust_image`);
* :mod:`.significance` — the motion's uncertainty (tile-clustered sandwich covariance) and
  the 5σ test that decides whether a frame is resampled;
* :mod:`.warp` — the one resampling of the original frame (:func:`apply_alignment`);
* :mod:`.alignment` — the result, :class:`Alignment`, and the matrix convention;
  :mod:`.frames` — the checks and matrix geometry the stages share.
"""
from .alignment import Alignment
from .estimate import ALIGNMENT_MODELS, SKIP_BELOW_PX, estimate_alignment, lighting_robust_image
from .significance import SIGNIFICANCE
from .warp import INTERPOLATIONS, apply_alignment

__all__ = [
    "ALIGNMENT_MODELS",
    "INTERPOLATIONS",
    "SIGNIFICANCE",
    "SKIP_BELOW_PX",
    "Alignment",
    "apply_alignment",
    "estimate_alignment",
    "lighting_robust_image",
]
