"""The frames of a steering matrix: ``Ω · B`` as one product, within the memory budget.

For ``T`` frames the weights form a ``(T, N)`` matrix ``Ω`` and the frames are ``Ω · B`` with
the basis viewed as ``(N, H·W·C)`` (paper §6.6). :func:`day_frames` computes them in groups of
frames whose output fits a budget; each group is one pass over the basis in pixel chunks (a
float32 BLAS product per chunk), instead of ``T`` separate relights. A lazy basis is read in
row blocks; when the groups would need more than :data:`_MAX_PASSES` passes over its file, the
frames are computed in one pass and spooled to a temporary file; on a Dask scheduler each row
block is a task (:mod:`rendspace_photo.cluster`). :mod:`.animate` writes them as files and a
video; :mod:`.year` does the same for a weather file's hours.
"""
from __future__ import annotations

from collections.abc import Iterator

import numpy as np

from ..blocks import (block_rows, is_lazy, read_overhead, read_threads, row_blocks, row_bytes,
                      value_chunks)
from ..budget import require
from ..cluster import current_scheduler
from ..errors import InputError

__all__ = ["day_frames", "FRAME_BUDGET_BYTES"]

#: Output bytes computed per group of frames.
FRAME_BUDGET_BYTES = 512 * 1024 ** 2
_CHUNK_VALUES = 1 << 20
_MIN_CHUNK = 1 << 12
#: Passes over a lazy basis (one per group of frames) beyond which the frames are spooled to a
#: temporary file instead: one decode, but every frame written to disk and read back. Measured
#: (16 lights × 2 MP, 48 frames, 46 MiB budget, this machine's disk): 79 s spooled against 161 s
#: for 48 passes; with 3 passes re-reading is cheaper than writing 1.1 GB.
_MAX_PASSES = 4


def day_frames(space, W, *, budget_bytes: int = FRAME_BUDGET_BYTES) -> Iterator[np.ndarray]:
    """Yield the frames ``Ω · B`` one at a time, each (H, W, C) float32, in order.

    Parameters
    ----------
    space : RenderingSpace
    W : (T, N) array_like
        Scalar weight of every light per frame (see :func:`steering_matrix`).
    budget_bytes : int, optional
        Output computed per group, at most (the memory budget, :mod:`rendspace_photo.budget`,
        bounds it too). A lazy space (``load_space``) is read once per group, in row blocks;
        when that would be more than four passes, the frames are spooled to a temporary file
        after a single pass instead. A compressed space is computed from its factors
        (:func:`rendspace_photo.io.compressed.compressed_frames`).
    """
    W = np.asarray(W, dtype=np.float32)
    N = space.n_lights
    if W.ndim != 2 or W.shape[1] != N:
        raise InputError(f"steering matrix must be (T, {N}), got {W.shape}")
    if space.compressed is not None:   # from the factors: cost with the rank, weights checked
        from ..io.compressed import compressed_frames

        yield from compressed_frames(space.compressed, W, budget_bytes=budget_bytes)
        return
    basis = space.basis
    shape = tuple(basis.shape[1:])
    H, Wd, C = shape
    L = H * Wd * C
    block = row_bytes(basis) + read_overhead(basis) if is_lazy(basis) else 0
    avail = require(f"daylight frames of {N} lights × {Wd}×{H} px", 4 * L,
                    block + N * _MIN_CHUNK * 4, advice="fewer lights", held_name="one frame")
    # values per chunk: every output value is one dot product over the lights whatever the
    # chunk, so the chunk may follow the budget (a quarter of what is left for it)
    cv = int(min(_CHUNK_VALUES, max(_MIN_CHUNK, (avail - block) // 4 // (4 * N))))
    group = max(1, int(min(budget_bytes, avail - block - N * cv * 4 + 4 * L) // (4 * L)))
    if current_scheduler() is not None:   # Dask: per group, one task per row block
        yield from _cluster_frames(basis, W, group, avail - group * 4 * L, shape)
        return
    if is_lazy(basis) and -(-W.shape[0] // group) > _MAX_PASSES:   # decode the file once
        yield from _spooled(basis, W, avail, shape)
        return
    for g0 in range(0, W.shape[0], group):
        Wg = W[g0:g0 + group]
        out = np.empty((Wg.shape[0], L), np.float32)
        for i, X in enumerate(value_chunks(basis, cv)):   # the product into its place (BLAS)
            j = i * cv
            with np.errstate(over="ignore", invalid="ignore"):   # the writer refuses inf/NaN
                np.matmul(Wg, X if X.dtype == np.float32 else X.astype(np.float32),
                          out=out[:, j:j + X.shape[1]])
        for t in range(Wg.shape[0]):
            yield out[t].reshape(shape)


def _block_frames(block, Wg) -> np.ndarray:
    """``Ω_g · B`` of one row block: (T_g, values of the block) float32 (a Dask task)."""
    X = block.reshape(block.shape[0], -1)
    return Wg @ (X if X.dtype == np.float32 else X.astype(np.float32))


def _cluster_frames(basis, W, group: int, avail: int, shape) -> Iterator[np.ndarray]:
    """:func:`day_frames` on the Dask scheduler in force: for each group of frames, every row
    block is a task computing its rows of the group's frames, written into place in order.
    Every value is the same dot product over the lights as on the local path."""
    from ..cluster import map_blocks, task_rows

    H, Wd, C = shape
    L = H * Wd * C
    for g0 in range(0, W.shape[0], group):
        Wg = W[g0:g0 + group]
        rows = task_rows(basis, max(1, avail), extra_row_bytes=4 * Wg.shape[0] * Wd * C)
        out = np.empty((Wg.shape[0], L), np.float32)
        for y0, y1, part in map_blocks(basis, rows, _block_frames, Wg):
            out[:, y0 * Wd * C:y1 * Wd * C] = part
            del part
        for t in range(Wg.shape[0]):
            yield out[t].reshape(shape)


def _spooled(basis, W, avail: int, shape) -> Iterator[np.ndarray]:
    """The frames of a lazy basis whose frames do not fit the budget together: one pass over
    the file's row blocks writes every frame's values to a temporary file (``T·H·W·C·4``
    bytes on disk, removed afterwards), then the frames are read back one at a time. Each value
    is the same dot product over the lights as in memory."""
    import os
    import tempfile

    W = np.asarray(W, dtype=np.float32)   # float32 products: 4 bytes a value on the spool
    T, N = W.shape
    L = int(np.prod(shape))
    frame = 4 * L
    # the reader's fixed overhead, then half of the rest for the block, half for its products
    over = read_overhead(basis)
    share = max(1, (avail - frame - over) // 2)
    rows, _ = block_rows(basis, over + share)
    threads = read_threads(basis, over + share)   # the decoders block_rows sized the rows for
    cv = int(max(_MIN_CHUNK, min(_CHUNK_VALUES, share // (4 * (T + N)))))
    with tempfile.TemporaryFile(prefix="rendspace-frames-") as spool:
        fd = spool.fileno()
        j0 = 0
        for _, _, blk in row_blocks(basis, rows, threads=threads):
            flat = blk.reshape(N, -1)
            for c0 in range(0, flat.shape[1], cv):
                with np.errstate(over="ignore", invalid="ignore"):   # refused when written
                    Y = W @ flat[:, c0:c0 + cv].astype(np.float32)      # (T, n)
                for t in range(T):
                    os.pwrite(fd, Y[t].tobytes(), 4 * (t * L + j0 + c0))
            j0 += flat.shape[1]
            del blk, flat
        for t in range(T):
            out = np.empty(L, np.float32)
            if os.preadv(fd, [out.data.cast("B")], 4 * t * L) != frame:
                raise OSError("the temporary frame file was cut short")
            yield out.reshape(shape)
