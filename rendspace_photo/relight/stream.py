"""The weighted sum over a basis read in row blocks (a lazy space), within the memory budget.

:func:`streamed_sum` runs :func:`~rendspace_photo.relight.kernel.weighted_sum` on row blocks of
the lights whose weight is not zero (only their channels are read), writing each block's rows of
the output. Blocks hold whole kernel tiles (:func:`~rendspace_photo.relight.kernel.tile_layout`)
whenever the budget allows one, and then the result is bit for bit the in-memory one: every
value is summed over the same lights in the same order, and the tile-activity map of a block is
the in-memory map's rows. A budget too small for an aligned block still streams, with results
equal to rounding (≤ N·2⁻²⁴ relative: the tile tails are summed in another order).

Memory: the ``(H, W, M)`` float32 output plus one block (see :mod:`rendspace_photo.blocks`).
A compressed basis is summed from its factors instead (:mod:`.compressed`).

On a Dask scheduler (:func:`rendspace_photo.cluster.use_scheduler`) each aligned row block is one
task running the same per-block sum (:func:`block_sum`) and the output rows are written in
order: bit for bit the local result when the blocks hold whole tiles or whole 96-value kernel
blocks (every value is the same sum), which is every block of 32 rows or more of RGB, and
smaller ones rounded to such a multiple where one fits; otherwise equal to rounding
(≤ N·2⁻²⁴ relative).
"""
from __future__ import annotations

import math

import numpy as np

from ..blocks import block_rows, is_lazy, read_overhead, read_threads, row_blocks, row_bytes
from ..budget import current_budget, require
from .kernel import _BLOCK, tile_activity, tile_layout, weighted_sum
from .small import numpy_weighted_sum

__all__ = ["streamed_sum", "relight_memory", "block_sum"]


def relight_memory(basis, n_outputs: int, lights=None) -> tuple[int, int]:
    """(bytes held — the output —, bytes of the smallest block read: one row and the
    reader's fixed overhead) of a streamed relight."""
    _, H, W, _ = basis.shape
    return H * W * int(n_outputs) * 4, row_bytes(basis, lights) + read_overhead(basis, lights)


def block_sum(block, weights, skip_empty_tiles: bool = True, small: bool = False) -> np.ndarray:
    """``Σ_n W_n · B_n`` of one in-memory block ``(n, rows, W, C)``, ``weights`` ``(n, M, C)``:
    the compiled kernel (with the block's tile activity), or numpy for ``small`` bases
    (:mod:`.small`, what the local path does for them)."""
    if small:
        return numpy_weighted_sum(block, weights)
    act = tile_activity(block) if skip_empty_tiles else None
    return weighted_sum(block, weights, activity=act)


def _whole_simd_rows(rows: int, row_values: int) -> int:
    """``rows`` rounded down to whole 96-value kernel blocks per row block, when at least one
    such step fits: the kernel sums a block's tail apart from its whole 96-value blocks (another
    rounding), so blocks of whole 96-value blocks give the in-memory values bit for bit even when
    they cannot hold whole tiles (measured: 2828 px, 24 or 32 rows equal, 28 rows 1.3e-7)."""
    step = _BLOCK // math.gcd(int(row_values), _BLOCK)
    return rows // step * step if rows >= step else rows


def streamed_sum(basis, weights, *, skip_empty_tiles: bool = True, budget: int | None = None,
                 what: str = "relight", small: bool = False) -> np.ndarray:
    """``Σ_n W_n · B_n`` of a basis read in row blocks.

    Parameters
    ----------
    basis : (N, H, W, C) ndarray or lazy basis
        See :mod:`rendspace_photo.blocks`.
    weights : (N, M, C) array_like
        One matrix per light (:func:`~rendspace_photo.relight.resolve_for`).
    skip_empty_tiles : bool, optional
        Skip the tiles where a light is exactly zero (its activity, per block).
    budget : int, optional
        Bytes for the output and one block (default :func:`~rendspace_photo.budget.current_budget`).
    what : str, optional
        The job's name in a refusal.
    small : bool, optional
        On a Dask scheduler only: sum each block in numpy (the local path of small bases).

    Returns
    -------
    (H, W, M) ndarray of float32

    Raises
    ------
    InputError
        When the output and a one-row block do not fit the budget (before any read).
    """
    Wt = np.asarray(weights, dtype=np.float64)
    if getattr(basis, "is_compressed", False):   # its factors: cost with the rank
        from .compressed import compressed_sum

        return compressed_sum(basis, Wt)
    N, H, Wd, C = basis.shape
    M = Wt.shape[1]
    live = np.flatnonzero(np.any(Wt != 0, axis=(1, 2)))
    held, row = relight_memory(basis, M, live)
    budget = current_budget() if budget is None else budget
    advice = ("fewer lights (--only)" if row > held else "") + (
        "" if basis.dtype == np.float16 or row <= held else ", or the space stored as half")
    avail = require(f"{what} of {N} lights × {Wd}×{H} px", held, row, budget=budget,
                    advice=advice, held_name="the output")
    out = np.zeros((H, Wd, M), np.float32)
    if live.size == 0:
        return out
    from ..cluster import current_scheduler

    if current_scheduler() is not None:   # Dask: one task per aligned block, rows in order
        from ..cluster import map_blocks, task_rows

        tile, _ = tile_layout(C, 1)
        rows = _whole_simd_rows(task_rows(basis, avail, lights=live, align_values=tile), Wd * C)
        for y0, y1, part in map_blocks(basis, rows, block_sum, Wt[live], skip_empty_tiles,
                                       small, lights=live):
            out[y0:y1] = part
            del part
        return out
    if not is_lazy(basis):   # already in memory: one call, threads over the whole image
        act = tile_activity(basis) if skip_empty_tiles else None
        return weighted_sum(basis, Wt, activity=act, out=out)
    tile, _ = tile_layout(C, 1)
    rows, _ = block_rows(basis, avail, lights=live, align_values=tile)
    threads = read_threads(basis, avail, lights=live)   # the decoders block_rows sized for
    Wl = Wt[live]
    for y0, y1, block in row_blocks(basis, rows, lights=live, threads=threads):
        act = tile_activity(block) if skip_empty_tiles else None
        weighted_sum(block, Wl, activity=act, out=out[y0:y1])
        del block, act                      # before the next block is read
    return out
