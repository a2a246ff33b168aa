"""A day of daylight: many sun positions as one matrix product with the basis (paper §6.6).

For ``T`` frames the steering weights form a ``(T, N)`` matrix ``Ω`` and the frames are
``Ω · B`` with the basis viewed as ``(N, H·W·C)``. It is computed in groups of frames whose
output fits a memory budget; each group is one pass over the basis in pixel chunks (a float32
BLAS product per chunk), instead of ``T`` separate relights.
"""
from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..errors import InputError
from .relight import check_cloudiness, daylight_weights

__all__ = ["steering_matrix", "day_frames", "FRAME_BUDGET_BYTES"]

#: Output bytes computed per group of frames.
FRAME_BUDGET_BYTES = 512 * 1024 ** 2
_CHUNK_VALUES = 1 << 20


def steering_matrix(space, directions, *, sky="clear", order=2, basis="sh", cloudiness=0.0):
    """``Ω`` (T, N) — every light's weight per frame — and the per-frame warnings.

    ``cloudiness`` is one value in [0, 1] or one per frame (T,): the weights are linear in it
    (paper §6.7, :func:`~.relight.daylight_weights`), so the overcast end, which does not depend
    on the sun, is computed once and blended in.
    """
    d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    if d.shape[0] == 0:
        raise InputError("no frames")
    c = np.asarray(cloudiness, dtype=object)
    if c.ndim == 0:
        c = np.full(d.shape[0], check_cloudiness(cloudiness))
    elif c.shape != (d.shape[0],):
        raise InputError(f"cloudiness must be one value or one per frame ({d.shape[0]}), "
                         f"got shape {c.shape}")
    else:
        c = np.array([check_cloudiness(v) for v in c])
    W = np.zeros((d.shape[0], space.n_lights))
    notes = []
    index = {n: i for i, n in enumerate(space.names)}
    for t, s in enumerate(d):
        dw = daylight_weights(space, s, sky=sky, order=order, basis=basis)
        for name, w in dw.weights.items():
            W[t, index[name]] = w
        notes.append(dw.warnings)
    if np.any(c > 0):
        ov = daylight_weights(space, d[0], sky=sky, order=order, basis=basis, cloudiness=1.0)
        W1 = np.zeros(space.n_lights)
        for name, w in ov.weights.items():
            W1[index[name]] = w
        W = (1.0 - c)[:, None] * W + c[:, None] * W1[None, :]
    return W, notes


def day_frames(space, W, *, budget_bytes: int = FRAME_BUDGET_BYTES) -> Iterator[np.ndarray]:
    """Yield the frames ``Ω · B`` one at a time, each (H, W, C) float32, in order.

    Parameters
    ----------
    space : RenderingSpace
    W : (T, N) array_like
        Scalar weight of every light per frame (see :func:`steering_matrix`).
    budget_bytes : int, optional
        Output computed per group (bounds the memory).
    """
    W = np.asarray(W, dtype=np.float32)
    N = space.n_lights
    if W.ndim != 2 or W.shape[1] != N:
        raise InputError(f"steering matrix must be (T, {N}), got {W.shape}")
    flat = space.images.reshape(N, -1)
    L = flat.shape[1]
    shape = space.images.shape[1:]
    group = max(1, int(budget_bytes // (4 * L)))
    for g0 in range(0, W.shape[0], group):
        Wg = W[g0:g0 + group]
        out = np.empty((Wg.shape[0], L), np.float32)
        for j in range(0, L, _CHUNK_VALUES):
            out[:, j:j + _CHUNK_VALUES] = Wg @ flat[:, j:j + _CHUNK_VALUES].astype(np.float32)
        for t in range(Wg.shape[0]):
            yield out[t].reshape(shape)
