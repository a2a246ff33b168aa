"""The captures' noise, and the steering rank that minimises the expected error under it.

**Noise from the images** (:func:`estimate_noise`). The 3 × 3 kernel
``N = [[1, −2, 1], [−2, 4, −2], [1, −2, 1]]`` (Immerkær 1996) annihilates every image that is
locally linear in x and y; on white noise of variance ``σ²`` its response has variance
``36 σ²``. Edges and shadows of a scene respond too, but cover a small fraction of the pixels, so
the *median* absolute response, ``0.6745 · 6σ`` for Gaussian noise, is used:
``σ̂ = median|N * I| / (6 · 0.6745)``, per capture and band, the median of those returned.

**Rank by noise** (:func:`noise_rank`). Eq. 11–12 steer the normalised captures
``Y_n = I_n / L1(s_n)`` with ``α(s) = v(s)ᵀ V_r S_r⁻¹ U_rᵀ`` (the SVD ``M = U S Vᵀ`` of the SH
design, ``r`` singular directions kept). Keeping direction ``j`` adds noise variance
``σ_Y² (v(s)·V_j)² / S_j²`` to the steered image; dropping it adds the squared bias
``(v(s)·V_j)² β_j²`` of the image's component ``β_j = U_jᵀ Y / S_j`` along it, estimated from
the captures as ``max(‖U_jᵀ Y‖²/P − σ_Y², 0) / S_j²``. Averaged over target suns uniform on the
upper hemisphere (``c_j = mean_s (v(s)·V_j)²``), the expected error per value of keeping the
first ``r`` directions is

.. math::

    E(r) = \\sum_{j<r} c_j \\frac{\\sigma_Y^2}{S_j^2}
         + \\sum_{j \\ge r} c_j \\frac{\\max(\\|U_j^\\mathsf{T} Y\\|^2/P - \\sigma_Y^2, 0)}{S_j^2}

and the rank is its minimiser (``σ_Y² = mean_n σ² / L1(s_n)²``). It replaces the fixed
:data:`.steer.RANK_RTOL` when a noise level is given or estimated.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .patches import fibonacci_hemisphere
from .steer import basis_functions

__all__ = ["estimate_noise", "noise_rank", "NoiseRank", "MAD_GAUSS"]

#: Median absolute value of a standard normal variable.
MAD_GAUSS = 0.6745
_TARGETS = 512             # target suns (Fibonacci hemisphere) of the averaged error
_VALUES = 1 << 18          # pixel values sampled for the projections
_STRUCTURAL = 1e-12        # singular values below this fraction of the largest are exactly 0


def estimate_noise(images, idx=None) -> float:
    """Noise standard deviation per value [image units] of captures (n, H, W[, C]).

    The median over captures and bands of ``median|N * I| / (6 · 0.6745)`` (module docstring).
    ``idx`` selects captures; they are read one at a time (float32, as stored).
    """
    idx = range(len(images)) if idx is None else idx
    per: list[float] = []
    for i in idx:
        a = np.asarray(images[i], dtype=np.float32)
        if a.ndim == 2:
            a = a[..., None]
        if a.ndim != 3 or a.shape[0] < 3 or a.shape[1] < 3:
            raise InputError(f"noise estimation needs images (n, H, W[, C]) of at least 3 × 3 "
                             f"pixels, got shape {a.shape} per capture")
        if not np.all(np.isfinite(a)):
            raise InputError("the captures hold non-finite values")
        r = (a[:-2, :-2] - 2 * a[:-2, 1:-1] + a[:-2, 2:]
             - 2 * a[1:-1, :-2] + 4 * a[1:-1, 1:-1] - 2 * a[1:-1, 2:]
             + a[2:, :-2] - 2 * a[2:, 1:-1] + a[2:, 2:])
        per.extend(np.median(np.abs(r).reshape(-1, a.shape[2]), axis=0))
    if not per:
        raise InputError("no captures to estimate the noise of")
    return float(np.median(per) / (6.0 * MAD_GAUSS))


@dataclass(frozen=True)
class NoiseRank:
    """The rank chosen by :func:`noise_rank` and the expected errors it compared."""

    rank: int
    noise_rms: float                 # σ of the captures [image units]
    expected_rms: tuple              # √E(r) for r = 1 … structural rank, relative to the image
    singular_values: tuple

    def to_json(self) -> dict:
        return {"rank_by": "noise", "noise_rms": self.noise_rms,
                "expected_rms_at_rank": float(self.expected_rms[self.rank - 1])}


def noise_rank(directions, images, *, order: int, sigma: float, l1=None) -> NoiseRank:
    """Steering rank minimising the expected error at noise ``sigma`` (module docstring).

    Parameters
    ----------
    directions : (n, 3) array_like
        Capture sun directions.
    images : (n, ...) array_like
        The captures.
    order : int
        Steering order K.
    sigma : float
        Noise standard deviation per value of the captures [image units], ≥ 0.
    l1 : (n,) array_like, optional
        ``L1(s_n)`` of the captures' sky (default 1: no normalisation).
    """
    if not (np.isfinite(sigma) and sigma >= 0):
        raise InputError(f"noise must be a finite number ≥ 0, got {sigma!r}")
    d = np.asarray(directions, dtype=np.float64)
    flat = np.asarray(images).reshape(len(d), -1)
    step = max(1, flat.shape[1] // _VALUES)
    l1 = np.ones(len(d)) if l1 is None else np.asarray(l1, dtype=np.float64)
    Y = flat[:, ::step].astype(np.float64) / l1[:, None]
    P = Y.shape[1]
    sig2 = float(np.mean(sigma ** 2 / l1 ** 2))
    M = basis_functions(d, order=order, basis="sh")
    U, S, Vt = np.linalg.svd(M, full_matrices=False)
    structural = int(np.count_nonzero(S > S[0] * _STRUCTURAL))
    v = basis_functions(fibonacci_hemisphere(_TARGETS), order=order, basis="sh")
    c = np.mean((v @ Vt.T) ** 2, axis=0)                             # (k,)
    power = np.sum((U.T @ Y) ** 2, axis=1) / P                        # ‖U_jᵀ Y‖² / P
    var = c * sig2 / S ** 2
    bias = c * np.maximum(power - sig2, 0.0) / S ** 2
    E = np.array([var[:r].sum() + bias[r:structural].sum() for r in range(1, structural + 1)])
    scale = float(np.mean(Y ** 2)) or 1.0
    r = int(np.argmin(E)) + 1
    return NoiseRank(rank=r, noise_rms=float(sigma),
                     expected_rms=tuple(float(x) for x in np.sqrt(E / scale)),
                     singular_values=tuple(float(x) for x in S))
