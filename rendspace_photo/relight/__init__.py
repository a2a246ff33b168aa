"""Relighting: module weights (paper §5.3) and the weighted-sum kernel (paper eq. 4).

This subpackage is callable: ``rendspace_photo.relight(space, weights)`` is :func:`relight`.
It is what ``from rendspace_photo import relight`` gives, so the public function and the
subpackage (``rendspace_photo.relight.kernel``, ``.weights``, ``.look``) are one name, never
one hiding the other.
"""
from __future__ import annotations

import sys
import types

import numpy as np

from .look import Look, load_look, parse_look
from .small import SMALL_VALUES, numpy_weighted_sum
from .weights import parse_value, resolve_weights, weight_matrix

__all__ = [
    "relight",
    "resolve_for",
    "space_activity",
    "weighted_sum",
    "tile_activity",
    "tile_layout",
    "TILE_PIXELS",
    "parse_value",
    "resolve_weights",
    "weight_matrix",
    "Look",
    "load_look",
    "parse_look",
]

#: Names of the compiled kernel module, imported on first use (numba takes ~0.3 s to import).
_KERNEL_NAMES = ("TILE_PIXELS", "tile_activity", "tile_layout", "weighted_sum")


def __getattr__(name):
    if name in _KERNEL_NAMES:
        from . import kernel

        return getattr(kernel, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def space_activity(space) -> np.ndarray:
    """The tile-activity map of a space, computed once and kept with it (its basis is read-only)."""
    from .kernel import tile_activity

    act = space.derived.get("tile_activity")
    if act is None:
        act = space.derived["tile_activity"] = tile_activity(space.images)
    return act


def resolve_for(space, weights=None, *, only=None, exposure: float = 0.0,
                output_matrix=None) -> np.ndarray:
    """The ``(N, M, C)`` float64 weight matrices of ``weights`` for ``space``."""
    return resolve_weights(weights, space.names, n_bands=space.n_bands,
                           colour_space=space.colour_space, only=only, exposure=exposure,
                           output_matrix=output_matrix)


def relight(space, weights=None, *, only=None, exposure: float = 0.0, output_matrix=None,
            skip_empty_tiles: bool = True, scheduler=None) -> np.ndarray:
    """Relit image of a rendering space.

    .. math::  I = 2^{E} \\sum_n W_n B_n  \\qquad \\text{(paper eq. 4, §5.3)}

    Parameters
    ----------
    space : RenderingSpace
    weights : mapping of str to weight, optional
        The ``"weights"`` object of a look file: a scalar, a per-band list, ``{"matrix": …}``,
        ``{"kelvin": K}``, ``{"illuminant": name}``, each with optional ``intensity``/``ev``
        (see :mod:`rendspace_photo.relight.weights`). Lights not mentioned keep weight 1.
    only : sequence of str, optional
        Keep only these lights (the others get weight 0).
    exposure : float, optional
        Global exposure ``E`` [stops].
    output_matrix : (M, C) array_like, optional
        Applied after every light's weight (e.g. spectral bands → XYZ).
    skip_empty_tiles : bool, optional
        Skip tiles where a light is exactly zero (default True). Only the order of the
        float32 additions changes, so results agree to rounding (≤ N·2⁻²⁴ relative).
        Bases of at most :data:`~rendspace_photo.relight.small.SMALL_VALUES` values are summed
        in numpy instead of the compiled kernel (:mod:`rendspace_photo.relight.small`: no
        kernel start-up for a one-shot relight), with the same rounding bound.
    scheduler : str or distributed.Client, optional
        Run on Dask: ``'threads'``, ``'processes'`` or a scheduler address
        (:func:`rendspace_photo.cluster.use_scheduler`; default: the one in force, else local).
        Each row block is a task; the result is bit for bit the local one.

    Returns
    -------
    (H, W, M) ndarray of float32
        Linear, in the space's colour space (``M = C`` unless matrices change it).

    Notes
    -----
    A space opened lazily (``load_space``) is read in row blocks of the lights whose weight is
    not zero, within the memory budget (:mod:`rendspace_photo.budget`), bit for bit the
    in-memory result when the budget holds an aligned block (:mod:`.stream`). A compressed
    space (``rendspace compress``) is relit from its factors, per tile ``U_t (V_tᵀ W)``, after
    its error bound has been checked (:func:`rendspace_photo.relight.compressed.compressed_sum`:
    a :class:`~rendspace_photo.errors.WeightError` for weights it cannot represent).
    """
    from ..budget import current_budget
    from ..cluster import current_scheduler, use_scheduler

    W = resolve_for(space, weights, only=only, exposure=exposure, output_matrix=output_matrix)
    if space.compressed is not None:   # the factors: cost with the rank, weights checked first
        from .compressed import compressed_sum

        return compressed_sum(space.compressed, W)
    small = int(np.prod(space.basis.shape)) <= SMALL_VALUES and (
        not space.is_lazy or 2 * space.nbytes() <= current_budget())
    with use_scheduler(scheduler):
        if current_scheduler() is not None:   # Dask: row blocks as tasks, the same sums
            from .stream import streamed_sum

            return streamed_sum(space.basis, W, skip_empty_tiles=skip_empty_tiles, small=small)
    if small:
        return numpy_weighted_sum(space.images, W)   # small: read whole, summed in numpy
    if space.is_lazy:   # opened, not read: row blocks of the lights used, within the budget
        from .stream import streamed_sum

        return streamed_sum(space.basis, W, skip_empty_tiles=skip_empty_tiles)
    from .kernel import weighted_sum

    activity = space_activity(space) if skip_empty_tiles else None
    return weighted_sum(space.images, W, activity=activity)


class _CallableModule(types.ModuleType):
    """The module type of this subpackage: calling it is :func:`relight`."""

    def __call__(self, space, weights=None, **options) -> np.ndarray:
        return relight(space, weights, **options)


_CallableModule.__call__.__doc__ = relight.__doc__
sys.modules[__name__].__class__ = _CallableModule
