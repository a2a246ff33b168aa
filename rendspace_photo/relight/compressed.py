"""Relighting a compressed basis from its factors: per tile the components with ``V_tᵀ W``.

A tile's relit rows are ``Σ_{j} W'_{t,j} U_{t,j}`` with ``W'_t = V_tᵀ W`` (docs/maths.md, "The
compressed basis"): an ordinary weighted sum over the ``k_t`` component images, so it runs on
the same code as a full basis — numpy for at most
:data:`~rendspace_photo.relight.small.SMALL_VALUES` component values (no kernel start-up),
the compiled kernel otherwise, reading half components as stored. Cost and memory grow with
the rank, not with the number of lights. The weights are checked against the file's stated
error first (:func:`rendspace_photo.io.compressed.check_weights`).
"""
from __future__ import annotations

import numpy as np

from ..budget import require
from ..io.compressed import check_weights
from ..lowrank import project_weights
from .small import SMALL_VALUES, numpy_weighted_sum

__all__ = ["compressed_sum"]


def compressed_sum(cb, W, *, check: bool = True) -> np.ndarray:
    """``Σ_n W_n B_n`` of a compressed basis.

    Parameters
    ----------
    cb : CompressedBasis
        :class:`rendspace_photo.io.compressed.CompressedBasis` (``space.compressed``).
    W : (N, M, C) array_like
        One matrix per light (:func:`~rendspace_photo.relight.resolve_for`).
    check : bool, optional
        Refuse weights the kept rank cannot represent within the stated error, before any
        pixel is read (a :class:`~rendspace_photo.errors.WeightError`). The fit, which fits the
        compressed basis itself, passes False.

    Returns
    -------
    (H, W, M) ndarray of float32
        Equal to the relight of the reconstruction ``U_t V_tᵀ`` to float32 rounding
        (``k·C·2⁻²⁴`` relative), and to the full basis within the checked bound.

    Notes
    -----
    Memory: the output plus one tile of components (twice: the file's interleaved buffer and
    the copy in component order).
    """
    W = np.asarray(W, dtype=np.float64)
    N, H, Wd, C = cb.shape
    M = W.shape[1]
    require(f"relight of the compressed {N} lights × {Wd}×{H} px", H * Wd * M * 4,
            cb.row_bytes([]) * cb.tile_rows, held_name="the output")
    if check:
        check_weights(cb, W)
    small = int(cb.ranks.sum()) * cb.tile_rows * Wd * C <= SMALL_VALUES
    if not small:
        from .kernel import weighted_sum
    out = np.zeros((H, Wd, M), np.float32)
    with cb.opened() as inp:
        for t, (y0, y1) in enumerate(cb.tiles):
            k = int(cb.ranks[t])
            if k == 0:
                continue
            U = cb.read_components(y0, y1, k, inp=inp, as_stored=True)
            Wp = project_weights(cb.V[t], W)
            if small:
                out[y0:y1] = numpy_weighted_sum(U, Wp)
            else:
                weighted_sum(U, Wp, out=out[y0:y1])
            del U
    return out
