"""Row blocks and value chunks of a basis, in memory or opened lazily from its file.

Every streaming pass takes a *basis*: an ``(N, H, W, C)`` ndarray, or an object that reads row
blocks on demand (:class:`rendspace_photo.io.lazy.LazyBasis`, recognised by its ``read_rows``).
Two ways to walk it:

* :func:`row_blocks` — ``(y0, y1, block)`` with ``block`` ``(n, y1 − y0, W, C)``: the relight
  kernel and the preview pyramid work on rows. :func:`block_rows` picks the rows per block from
  a byte budget, aligned so that a block holds whole kernel tiles (then a streamed relight is
  bit for bit the in-memory one).
* :func:`value_chunks` — consecutive ``(N, n)`` runs of every light's flattened values, of a
  fixed length ``n`` whatever the row blocks they are read in. The float64 reductions (Gram
  matrices, right-hand sides, statistics) accumulate chunk by chunk, so their result does not
  depend on the budget, nor on whether the basis was in memory: the summation order is the same.

Memory of a pass: one block plus one chunk, and for a lazy read the decoders' fixed
:func:`read_overhead` (one EXR chunk with every channel of the file per decoder; a block read
runs :func:`read_threads` decoders side by side, as many as its budget holds), all bounded by
the budget (:mod:`rendspace_photo.budget`).
"""
from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np

from .budget import current_budget
from .errors import InputError

__all__ = ["is_lazy", "read_rows", "row_bytes", "read_overhead", "read_threads", "block_share",
           "block_rows", "row_blocks",
           "value_chunks", "light_stats", "PIZ_ROWS", "STATS_CHUNK", "BLOCK_BYTES"]

#: Scanlines per compressed PIZ chunk of an EXR file: blocks of a multiple decode each chunk once.
PIZ_ROWS = 32
#: Bytes of a row block of :func:`value_chunks` by default (reads of this size run at the
#: decoder's full speed; larger ones gain nothing).
BLOCK_BYTES = 64 << 20
#: Values of all lights together per chunk of :func:`light_stats` (its float64 copy is 8 MiB).
STATS_CHUNK = 1 << 20


def is_lazy(basis) -> bool:
    """True for a basis read on demand (it has ``read_rows``), False for an ndarray."""
    return hasattr(basis, "read_rows")


def read_rows(basis, y0: int, y1: int, lights=None, *, threads: int = 1) -> np.ndarray:
    """Rows ``y0 … y1 − 1`` of ``lights`` (default all): a view in memory, a read otherwise (on
    ``threads`` decoders where the reader has them: :func:`read_threads`)."""
    if is_lazy(basis):
        if threads > 1 and hasattr(basis, "read_threads"):
            return basis.read_rows(y0, y1, lights, threads=threads)
        return basis.read_rows(y0, y1, lights)
    if lights is None:
        return basis[:, y0:y1]
    return basis[np.asarray(lights, dtype=np.int64), y0:y1]


def row_bytes(basis, lights=None) -> int:
    """Bytes one row of a block of ``lights`` (default all) holds: ``n · W · C · itemsize``."""
    if is_lazy(basis):
        return int(basis.row_bytes(lights))
    N, _, W, C = basis.shape
    n = N if lights is None else len(lights)
    return n * W * C * np.dtype(basis.dtype).itemsize


def read_overhead(basis, lights=None, *, threads: int = 1) -> int:
    """Bytes a block read holds besides the block, whatever its rows: 0 in memory; for a lazy
    basis the decoders' (``LazyBasis.read_overhead``: one EXR chunk of every channel per
    decoder, ``threads`` of them)."""
    if not is_lazy(basis):
        return 0
    if threads > 1 and hasattr(basis, "read_threads"):
        return int(basis.read_overhead(lights, threads=threads))
    return int(basis.read_overhead(lights))


def read_threads(basis, budget: int, *, lights=None) -> int:
    """Decoders a block read of ``budget`` bytes runs side by side (``LazyBasis.read_threads``:
    as many as leave a block of a step per decoder, up to the cores); 1 in memory or for a
    reader without them. :func:`block_rows` sizes its blocks for this many; pass it on to
    :func:`row_blocks`."""
    if is_lazy(basis) and hasattr(basis, "read_threads"):
        return int(basis.read_threads(int(budget), lights))
    return 1


def block_share(basis, budget: int, fraction: float, *, lights=None) -> int:
    """Bytes for the block reads of a pass that gives ``fraction`` of ``budget`` to its blocks:
    the reader's fixed :func:`read_overhead` and ``fraction`` of what is left (the overhead
    does not shrink with the block, so it is not shared)."""
    over = read_overhead(basis, lights)
    return over + max(1, int(fraction * max(0, int(budget) - over)))


def block_rows(basis, budget: int, *, lights=None, align_values: int = 1) -> tuple[int, bool]:
    """Rows per block for ``budget`` bytes, and whether the blocks are aligned.

    Parameters
    ----------
    basis : ndarray or lazy basis
    budget : int
        Bytes a block read may hold: the block (:func:`row_bytes` per row) and the reader's
        :func:`read_overhead` on its :func:`read_threads` decoders [bytes].
    lights : sequence of int, optional
        Lights read per block (default all).
    align_values : int, optional
        Blocks should hold a multiple of this many values per light (the relight kernel's tile).

    Returns
    -------
    rows : int
        ≥ 1, and at most ``H``.
    aligned : bool
        Every block but the last holds a multiple of ``align_values`` values (always true when
        one block holds the whole image).
    """
    _, H, W, C = basis.shape
    free = int(budget) - read_overhead(basis, lights,
                                       threads=read_threads(basis, budget, lights=lights))
    rows = max(1, free // max(1, row_bytes(basis, lights)))
    if rows >= H:
        return H, True
    unit = int(align_values) // math.gcd(W * C, int(align_values))   # rows per aligned step
    if rows < unit:   # no aligned block fits: whole PIZ chunks at least, when they fit
        return (rows // PIZ_ROWS * PIZ_ROWS if rows >= PIZ_ROWS else rows), False
    piz = unit * PIZ_ROWS // math.gcd(unit, PIZ_ROWS)
    step = piz if rows >= piz else unit
    return rows // step * step, True


def row_blocks(basis, rows: int, *, lights=None,
               threads: int = 1) -> Iterator[tuple[int, int, np.ndarray]]:
    """Yield ``(y0, y1, block)`` over the image, ``block`` ``(n, y1 − y0, W, C)`` as stored,
    each read on ``threads`` decoders (:func:`read_threads` of the budget that sized ``rows``)."""
    H = basis.shape[1]
    if rows < 1:
        raise InputError(f"rows per block must be ≥ 1, got {rows}")
    for y0 in range(0, H, rows):
        y1 = min(H, y0 + rows)
        yield y0, y1, read_rows(basis, y0, y1, lights, threads=threads)


def value_chunks(basis, n_values: int, *, rows: int | None = None) -> Iterator[np.ndarray]:
    """Yield ``(N, n)`` arrays of consecutive flattened values of every light, ``n = n_values``
    (the last may be shorter), as stored.

    In memory these are views of the basis; a lazy basis is read in blocks of ``rows`` rows
    (default: blocks of :data:`BLOCK_BYTES`, or a quarter of the memory budget if less) and the
    chunks cut from them, so the chunk sequence is the same whatever ``rows`` is.
    """
    N, H, W, C = basis.shape
    n_values = int(n_values)
    if not is_lazy(basis):
        flat = np.asarray(basis).reshape(N, -1)
        for j in range(0, flat.shape[1], n_values):
            yield flat[:, j:j + n_values]
        return
    threads = 1
    if rows is None:
        share = block_share(basis, current_budget(), 0.25)
        most = min(BLOCK_BYTES + read_overhead(basis, threads=read_threads(basis, share)), share)
        threads = read_threads(basis, most)
        rows, _ = block_rows(basis, most)
    pending: list[np.ndarray] = []
    have = 0
    for _, _, block in row_blocks(basis, rows, threads=threads):
        part = block.reshape(N, -1)
        while part.shape[1]:
            take = min(n_values - have, part.shape[1])
            pending.append(part[:, :take])
            have += take
            part = part[:, take:]
            if have == n_values:
                yield pending[0] if len(pending) == 1 else np.concatenate(pending, axis=1)
                pending, have = [], 0
        del block, part                     # before the next block is read
    if have:
        yield pending[0] if len(pending) == 1 else np.concatenate(pending, axis=1)


def light_stats(basis, *, rows: int | None = None, gram: bool = False) -> dict:
    """Per light: the largest |value|, the sum and the sum of squares per band, in one pass.

    Parameters
    ----------
    basis : (N, H, W, C) array_like, or a lazy basis
    rows : int, optional
        Rows per block read of a lazy basis (the sums do not depend on it).
    gram : bool, optional
        Also the lights' Gram matrix, in the same pass (``rendspace info`` of a space that
        stores none: one read of the file instead of two).

    Returns
    -------
    dict
        ``max`` (N,) float64, ``sum`` (N, C) float64, ``energy`` (N, C) float64
        (``Σ_p B_n[p, c]²``, the diagonal of the cross-band Gram), ``pixels`` (int), and with
        ``gram`` ``gram`` (N, N) float64 (``G_ij = Σ_{p,c} B_i B_j``, paper §7).
        Accumulated over chunks of about :data:`STATS_CHUNK` values (all lights), so the same
        in memory and lazy; on a Dask scheduler (:mod:`rendspace_photo.cluster`) per row block,
        the blocks' sums added in a tree (equal to float64 rounding; the maxima exactly).
    """
    from .cluster import current_scheduler

    if current_scheduler() is not None:   # Dask: per row block, combined in a tree
        from functools import partial

        from .cluster import task_rows, tree_reduce

        return tree_reduce(basis, task_rows(basis), partial(light_stats, gram=gram),
                           combine=_add_stats)
    from contextlib import nullcontext

    N, H, W, C = basis.shape
    chunk = C * max(256, STATS_CHUNK // (N * C))   # whole pixels; depends on the shape only
    mx = np.zeros(N)
    s = np.zeros((N, C))
    e = np.zeros((N, C))
    G = np.zeros((N, N)) if gram else None
    if gram:
        from .gram import one_blas_thread   # tall, skinny products (its docstring)
    with one_blas_thread() if gram else nullcontext():
        for X in value_chunks(basis, chunk, rows=rows):
            x64 = X.astype(np.float64)
            x = x64.reshape(N, -1, C)
            mx = np.maximum(mx, np.abs(x).max(axis=(1, 2), initial=0.0))
            s += x.sum(axis=1)
            e += np.einsum("npc,npc->nc", x, x)
            if G is not None:
                G += x64 @ x64.T
    out = {"max": mx, "sum": s, "energy": e, "pixels": H * W}
    if G is not None:
        out["gram"] = G
    return out


def _add_stats(a: dict, b: dict) -> dict:
    """The :func:`light_stats` of two row ranges together."""
    out = {"max": np.maximum(a["max"], b["max"]), "sum": a["sum"] + b["sum"],
           "energy": a["energy"] + b["energy"], "pixels": a["pixels"] + b["pixels"]}
    if "gram" in a:
        out["gram"] = a["gram"] + b["gram"]
    return out
