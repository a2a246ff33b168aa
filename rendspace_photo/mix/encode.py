"""Display encoding of the live mix: linear float → 8-bit RGBA in one compiled pass.

The same view transform as :func:`rendspace_photo.display.to_display` (exposure, a 3×3 matrix to
the display's primaries, clipping counted and then applied, the sRGB transfer function), fused
into one threaded pass that writes the RGBA bytes a browser canvas takes: the kernel of
:mod:`rendspace_photo.io.display_codes` (a 65,536-entry table of the linear range corrected at
the exact code boundaries, so the codes equal the float64 formula's), with an alpha column.
"""
from __future__ import annotations

import numpy as np

from ..io.display_codes import LUT_SIZE, code_boundaries, encode_into, srgb_encode

__all__ = ["srgb_encode", "encode_lut", "encode_rgba", "LUT_SIZE"]


def encode_lut() -> np.ndarray:
    """``uint8`` codes of ``srgb_encode(i / 65535)``, rounded to nearest."""
    return code_boundaries()[0]


def encode_rgba(image: np.ndarray, matrix) -> tuple[np.ndarray, dict]:
    """Encode a linear image for an 8-bit sRGB-transfer display.

    Parameters
    ----------
    image : (H, W, 3) ndarray of float32
        Linear, in the working space.
    matrix : (3, 3) array_like
        Working space → display primaries, with the exposure ``2^E`` already multiplied in.

    Returns
    -------
    rgba : (H, W, 4) ndarray of uint8
        Display codes, alpha 255; non-finite pixels are black (and counted).
    counts : dict
        ``pixels``, ``over``, ``under`` (any channel above 1 or below 0 before clipping) and
        ``nonfinite``.
    """
    img = np.ascontiguousarray(image, dtype=np.float32)
    H, W = img.shape[:2]
    flat = img.reshape(-1, 3)
    out = np.empty((flat.shape[0], 4), np.uint8)
    over, under, bad = encode_into(flat, matrix, out)
    return out.reshape(H, W, 4), {"pixels": int(flat.shape[0]), "over": over, "under": under,
                                  "nonfinite": bad}
