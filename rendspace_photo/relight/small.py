"""The weighted sum of a small basis in numpy: no compiled kernel to import or load.

:func:`rendspace_photo.relight.relight` uses it for bases of at most :data:`SMALL_VALUES`
values (``N·H·W·C``). The compiled kernels (:mod:`.kernel`) run ~10× faster per value, but the
first call of a process pays numba's import and the loading of the cached machine code — about
0.5 s on the development machine (``rendspace bench`` startup rows), the time numpy needs for
some 10⁸ half values. Below the threshold numpy costs at most a few tens of milliseconds, so a
one-shot ``rendspace relight`` of a small space (the demo room: 2.6 M values) returns before the
kernel could have started. The mixer and the fit call the kernels directly.

Accumulation is in float32, one light at a time, as the kernels do; only the order of the
additions differs (results agree to ``N · 2⁻²⁴`` of the output's magnitude, tested).
"""
from __future__ import annotations

import numpy as np

__all__ = ["SMALL_VALUES", "numpy_weighted_sum"]

#: Largest basis (values, ``N·H·W·C``) relit in numpy: 2²⁴ (e.g. 16 lights × 0.35 MP RGB).
SMALL_VALUES = 1 << 24


def numpy_weighted_sum(images: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """``Σ_n W_n · B_n`` in numpy, float32 (the result of
    :func:`rendspace_photo.relight.kernel.weighted_sum`).

    Parameters
    ----------
    images : (N, H, W, C) ndarray of float32 or float16
    weights : (N, M, C) array_like
        One ``(M, C)`` matrix per light.

    Returns
    -------
    (H, W, M) ndarray of float32
    """
    N, H, Wd, C = images.shape
    W32 = np.asarray(weights, dtype=np.float64).astype(np.float32)
    M = W32.shape[1]
    out = np.zeros((H, Wd, M), np.float32)
    tmp = np.empty((H, Wd, C), np.float32)
    eye = np.eye(C, dtype=np.float32)
    # a sum beyond float32 becomes ±Inf as in the kernel, silently: the writers refuse
    # non-finite images (io/images.py), so no numpy overflow warning here
    with np.errstate(over="ignore", invalid="ignore"):
        for n in range(N):
            w = W32[n]
            if not np.any(w):
                continue
            np.copyto(tmp, images[n], casting="unsafe")        # half → float32, exact
            if M == C and not np.any(w * (1 - eye)):           # diagonal: scalar or per band
                d = np.diagonal(w)
                out += tmp * (d[0] if np.all(d == d[0]) else d)
            else:
                out += tmp @ w.T
    return out
