"""A decoded fit target: the image a fit matches, how it was read, what to leave out.

:func:`rendspace_photo.inverse.fit` takes an array or a :class:`TargetImage`; decoding a file
(RAW like the space's frames, 8/16-bit through the sRGB EOTF, video frames) is the ingest
layer's :func:`rendspace_photo.ingest.target.load_target`, which returns one.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

__all__ = ["TargetImage"]


@dataclass
class TargetImage:
    """A decoded fit target.

    Attributes
    ----------
    image : (H, W, C) ndarray of float32
        Linear, in the space's colour space (and, for RAW with known exposures, its scale).
    info : dict
        How it was read (JSON-compatible): ``kind`` (``linear``, ``display``, ``raw``, ``video``),
        ``path`` and the decode details (see :func:`raw_target`, :func:`video_targets`).
    clipped : (H, W) ndarray of bool, optional
        Pixels to leave out of a fit (clipped RAW photosites); ``None`` when none are known.
    warnings : list of str
        Things the user should know about the decode (fallback white balance or scale).
    """

    image: np.ndarray
    info: dict
    clipped: np.ndarray | None = None
    warnings: list = field(default_factory=list)
