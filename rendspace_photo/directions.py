"""Directions: the one check and normalisation of 3-vectors (sun directions, light vectors).

Scene frame: x east, y north, z up (paper §6). Everything that takes a direction — a sun
capture's metadata, the steering, the sky models, the mixer — validates it here, so a zero,
non-finite or wrongly shaped vector gets the same answer everywhere.
"""
from __future__ import annotations

import numpy as np

from .errors import InputError

__all__ = ["unit_vectors"]

#: A vector whose norm is this close to 1 [float64 ulps] is kept bit for bit: stored unit
#: vectors round-trip exactly.
_UNIT_ULPS = 8


def unit_vectors(directions, *, what: str = "sun direction", single: bool = False) -> np.ndarray:
    """Finite, non-zero 3-vectors scaled to unit length without overflow or underflow.

    Parameters
    ----------
    directions : (3,) or (..., 3) array_like
        Directions in any units (only the direction counts).
    what : str, optional
        What they are, for the error message.
    single : bool, optional
        Require exactly one vector, shape ``(3,)``.

    Returns
    -------
    (3,) or (..., 3) ndarray of float64
        Unit vectors, the input's shape. A vector within 8 ulps of unit length is returned
        unchanged (bit for bit); others are divided by their largest component first, so
        ``1e-320`` or ``1e300`` components neither underflow nor overflow the norm.

    Raises
    ------
    InputError
        Not finite, not 3 components, or a zero vector.
    """
    d = np.asarray(directions, dtype=np.float64)
    if (d.shape != (3,)) if single else (d.ndim == 0 or d.shape[-1] != 3 or d.size == 0):
        raise InputError(f"{what} must be a finite non-zero 3-vector, got shape {d.shape}")
    if not np.all(np.isfinite(d)):
        raise InputError(f"{what} must be a finite non-zero 3-vector, got "
                         f"{np.ravel(d)[:6].tolist()}")
    peak = np.max(np.abs(d), axis=-1, keepdims=True)
    if np.any(peak == 0.0):
        raise InputError(f"{what} must be a finite non-zero 3-vector, got the zero vector")
    with np.errstate(over="ignore", under="ignore"):   # only to find unit vectors
        norm = np.linalg.norm(d, axis=-1, keepdims=True)
    scaled = d / peak                # max |d_i| = 1: the norm neither overflows nor underflows
    unit = scaled / np.linalg.norm(scaled, axis=-1, keepdims=True)
    exact = np.abs(norm - 1.0) <= _UNIT_ULPS * np.finfo(np.float64).eps
    return np.where(exact, d, unit)
