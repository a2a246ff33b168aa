"""float32 → half conversion for the space file, fused with interleaving and error measurement.

Saving a half space needs three things of every value: its binary16 bits (LLVM ``fptrunc``,
round to nearest even — ``vcvtps2ph``), its place in the EXR's interleaved ``(H, W, N·C)``
buffer, and the rounding error it suffered (reported by the store). numpy does these as three
passes, its float32 → float16 cast at about 1 GB/s (measured on the development machines);
this kernel does them as one.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from ..halfbits import f32_to_half_bits as _f32_to_half_bits
from ..halfbits import half_bits_to_f32 as _half_bits_to_f32

__all__ = ["to_half_interleaved"]

_SMALLEST_NORMAL = np.float32(2.0 ** -14)


@nb.njit(parallel=True, cache=True)
def _kernel(images, out, stats):  # pragma: no cover (compiled)
    N, H, W, C = images.shape
    for y in nb.prange(H):
        amax = np.float32(0.0)
        rel = np.float32(0.0)
        small = np.float32(0.0)
        flushed = 0
        row = out[y]
        for n in range(N):
            src = images[n, y]
            for x in range(W):
                for c in range(C):
                    v = src[x, c]
                    h = _f32_to_half_bits(v)
                    row[x, n * C + c] = h
                    a = abs(v)
                    amax = max(amax, a)
                    e = abs(_half_bits_to_f32(h) - v)
                    if a >= _SMALLEST_NORMAL:
                        rel = max(rel, e / a)
                    else:
                        small = max(small, e)
                        if (h & np.uint16(0x7FFF)) == 0 and v != 0:
                            flushed += 1
        stats[y, 0] = amax
        stats[y, 1] = rel
        stats[y, 2] = small
        stats[y, 3] = flushed


def to_half_interleaved(images: np.ndarray) -> tuple[np.ndarray, dict]:
    """Half-float, EXR-interleaved copy of a float32 basis, and what the rounding cost.

    Parameters
    ----------
    images : (N, H, W, C) ndarray of float32
        Finite values.

    Returns
    -------
    inter : (H, W, N·C) ndarray of float16
        Channel ``n·C + c`` of pixel ``(y, x)`` is ``images[n, y, x, c]`` rounded to nearest even.
    stats : dict
        ``max_abs`` (largest |value| before rounding), ``max_relative_error`` (values ≥ 2⁻¹⁴),
        ``max_abs_error_below_2^-14`` and ``values_flushed_to_zero``.
    """
    imgs = np.ascontiguousarray(images, dtype=np.float32)
    N, H, W, C = imgs.shape
    bits = np.empty((H, W, N * C), np.uint16)
    stats = np.zeros((max(H, 1), 4), np.float64)
    if imgs.size:
        _kernel(imgs, bits, stats)
    return bits.view(np.float16), {
        "max_abs": float(stats[:, 0].max()),
        "max_relative_error": float(stats[:, 1].max()),
        "max_abs_error_below_2^-14": float(stats[:, 2].max()),
        "values_flushed_to_zero": int(stats[:, 3].sum()),
    }
