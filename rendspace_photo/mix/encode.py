"""Display encoding of the live mix: linear float → 8-bit RGBA in one compiled pass.

The same view transform as :func:`rendspace_photo.display.to_display` (exposure, a 3×3 matrix to
the display's primaries, clipping counted and then applied, the sRGB transfer function), fused
into one threaded pass that writes the RGBA bytes a browser canvas takes. The transfer function
is a 65,536-entry table of the linear range [0, 1] (one step is 1.5e-5, 0.05 of an 8-bit code at
the steepest point of the curve), built from the IEC 61966-2-1 formula and tested against
colour-science's ``cctf_encoding`` (``tests/mix/test_encode.py``): the codes agree to ±1 code.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from ..io.display_codes import LUT_SIZE, srgb_encode

__all__ = ["srgb_encode", "encode_lut", "encode_rgba", "LUT_SIZE"]

_LUT = None


def encode_lut() -> np.ndarray:
    """``uint8`` codes of ``srgb_encode(i / 65535)``, rounded to nearest."""
    global _LUT
    if _LUT is None:
        _LUT = np.round(255.0 * srgb_encode(np.arange(LUT_SIZE) / (LUT_SIZE - 1))).astype(
            np.uint8)
    return _LUT


@nb.njit(parallel=True, cache=True)
def _encode_kernel(img, M, lut, out, counts):  # pragma: no cover (compiled)
    P = img.shape[0]
    chunks = counts.shape[0]
    step = (P + chunks - 1) // chunks
    top = np.float32(lut.shape[0] - 1)
    for k in nb.prange(chunks):
        over = 0
        under = 0
        bad = 0
        for p in range(k * step, min(P, (k + 1) * step)):
            r = img[p, 0]
            g = img[p, 1]
            b = img[p, 2]
            hi = False
            lo = False
            nf = False
            for c in range(3):
                v = M[c, 0] * r + M[c, 1] * g + M[c, 2] * b
                if not (v == v) or v == np.inf or v == -np.inf:
                    nf = True
                    v = np.float32(0.0)
                elif v > 1.0:
                    hi = True
                    v = np.float32(1.0)
                elif v < 0.0:
                    lo = True
                    v = np.float32(0.0)
                out[p, c] = lut[int(v * top + np.float32(0.5))]
            out[p, 3] = 255
            over += hi
            under += lo
            bad += nf
        counts[k, 0] = over
        counts[k, 1] = under
        counts[k, 2] = bad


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
    counts = np.zeros((max(1, min(64, flat.shape[0] // 4096)), 3), np.int64)
    _encode_kernel(flat, np.ascontiguousarray(matrix, dtype=np.float32), encode_lut(), out,
                   counts)
    tot = counts.sum(axis=0)
    return out.reshape(H, W, 4), {"pixels": int(flat.shape[0]), "over": int(tot[0]),
                                  "under": int(tot[1]), "nonfinite": int(tot[2])}
