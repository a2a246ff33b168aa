"""The Gram matrices of a basis, in one place: ``info``'s, the fit's and the space file's.

* :func:`gram_matrix` — the scalar Gram ``G_ij = I_i · I_j`` (paper §7: the sum over all pixels
  and bands of the pointwise product), behind ``rendspace info`` and the scalar fit;
* :func:`cross_gram` — the *cross-band* Gram ``F[(n, c), (m, d)] = Σ_p B_n[p, c] B_m[p, d]``
  (index ``n·C + c``), which holds the Gram matrices of every fit mode without a mask
  (:func:`grams_from_cross`): ``matrix`` ``F`` itself, ``rgb`` ``F[c::C, c::C]`` per band,
  ``scalar`` their sum;
* :func:`band_energy` — the diagonal of ``F`` from the pixels, the check that a Gram stored in a
  space file (:func:`encode_gram`, :func:`decode_gram`) still matches them (:func:`attach_gram`);
* :data:`RANK_RTOL` — the relative singular-value tolerance of rank decisions, shared by the fit
  and ``info``.

Everything is accumulated in float64, in chunks of :data:`CHUNK_PIXELS` pixels (the extra
memory is a few MB per light), with numpy (BLAS for the products): no compiled kernel, so
loading a space or describing it compiles nothing. :mod:`rendspace_photo.io.store` stores
``F`` in the space file, :mod:`rendspace_photo.inverse` uses it, :mod:`rendspace_photo.analysis`
reports the rank and conditioning of ``G``.
"""
from __future__ import annotations

import base64

import numpy as np

__all__ = ["gram_matrix", "gram_matches", "cross_gram", "CrossGramSum", "one_blas_thread",
           "band_energy",
           "grams_from_cross", "encode_gram", "decode_gram", "attach_gram", "warn_gram_mismatch",
           "MAX_STORED_UNKNOWNS", "RANK_RTOL", "CHUNK_PIXELS", "CHUNK_VALUES"]

#: Largest ``N·C`` whose cross Gram was stored in the JSON header by format-1 files written
#: before the Gram part (``rendspace/gram``, any size) existed; kept for old imports.
MAX_STORED_UNKNOWNS = 192
#: Singular values of a scaled design below this fraction of the largest are treated as zero
#: (``fit`` and ``info`` use at least the basis storage's machine epsilon: 2⁻²³ float32,
#: 2⁻¹⁰ half).
RANK_RTOL = 1e-10
#: Pixels per chunk of the float64 passes.
CHUNK_PIXELS = 16384
#: Values (pixels × unknowns) per chunk of :class:`CrossGramSum` (2 MiB of float64).
CHUNK_VALUES = 1 << 18


def _pixel_chunks(images, chunk_pixels: int):
    """(N, p, C) float64 blocks of consecutive pixels of an (N, H, W, C) basis, in memory or
    lazy (:func:`rendspace_photo.blocks.value_chunks`: the same chunks either way)."""
    from .blocks import is_lazy, value_chunks

    basis = images if is_lazy(images) else np.asarray(images)
    N, C = basis.shape[0], basis.shape[-1]
    for X in value_chunks(basis, max(1, int(chunk_pixels)) * C):
        yield X.reshape(N, -1, C).astype(np.float64)


def gram_matrix(images, *, chunk_values: int = 1 << 18) -> np.ndarray:
    """Gram matrix of the basis images, float64.

    Parameters
    ----------
    images : (N, H, W, C) array_like, or a lazy basis (:mod:`rendspace_photo.blocks`)
    chunk_values : int, optional
        Values per light converted to float64 at a time (bounds the extra memory; the same
        chunks in memory and streamed, so the same sums).

    Returns
    -------
    (N, N) ndarray of float64
        ``G[i, j] = Σ_{pixels, bands} B_i · B_j``. On a Dask scheduler
        (:mod:`rendspace_photo.cluster`): per row block, added in a tree (equal to float64
        rounding, not bit for bit).
    """
    from .blocks import is_lazy, value_chunks
    from .cluster import current_scheduler

    if current_scheduler() is not None:
        from functools import partial

        from .cluster import add, task_rows, tree_reduce

        return tree_reduce(images, task_rows(images),
                           partial(gram_matrix, chunk_values=chunk_values), combine=add)

    basis = images if is_lazy(images) else np.asarray(images)
    N = basis.shape[0]
    G = np.zeros((N, N))
    with one_blas_thread():
        for X in value_chunks(basis, chunk_values):
            X = X.astype(np.float64)
            G += X @ X.T
    return G


def gram_matches(F: np.ndarray, energy: np.ndarray, *, rtol: float = 1e-9) -> bool:
    """Whether the diagonal of a cross-band Gram ``F`` equals the per-band energies ``energy``
    (N, C) to ``rtol``: both are float64 sums of the same stored values in different orders, so
    they agree to ~``P·2⁻⁵³`` relative; 1e-9 catches any edit of the pixels."""
    e = np.asarray(energy, dtype=np.float64).reshape(-1)
    return bool(np.allclose(np.diag(F), e, rtol=rtol,
                            atol=rtol * max(float(e.max(initial=0.0)), 1e-300)))


def cross_gram(images, *, chunk_pixels: int = CHUNK_PIXELS) -> np.ndarray:
    """``F`` of a basis: ``(N·C, N·C)`` float64, index ``n·C + c``, one chunked pass."""
    N, C = images.shape[0], images.shape[-1]
    F = np.zeros((N * C, N * C))
    with one_blas_thread():
        for X in _pixel_chunks(images, chunk_pixels):
            A = X.transpose(1, 0, 2).reshape(-1, N * C)          # column n·C + c
            F += A.T @ A
    return F


class CrossGramSum:
    """``F`` accumulated from consecutive rows of pixels, as a file writer produces them.

    :meth:`add` takes pixel-major rows ``(p, k)`` (column ``n·C + c``: the EXR's interleaved
    order, so no transpose is needed) in any block size; the sum runs over fixed chunks of
    ``max(64, CHUNK_VALUES // k)`` pixels whatever the blocks, so the result does not depend
    on how the rows were cut (nor on the memory budget). float64 throughout; memory: ``k²``
    float64 plus one chunk of :data:`CHUNK_VALUES` float64 (2 MiB).
    """

    def __init__(self, k: int):
        self.k = int(k)
        self.chunk = max(64, CHUNK_VALUES // self.k)
        self.F = np.zeros((self.k, self.k))
        self._buf: np.ndarray | None = None   # the chunk being filled, float64, made once
        self._have = 0

    def add(self, rows: np.ndarray) -> None:
        """Add ``rows`` ``(p, k)`` (any float dtype) to the sum."""
        with one_blas_thread():
            self._add(rows.reshape(-1, self.k))

    def _add(self, rows: np.ndarray) -> None:
        if self._buf is None:
            self._buf = np.empty((self.chunk, self.k))
        while rows.shape[0]:
            take = min(self.chunk - self._have, rows.shape[0])
            self._buf[self._have:self._have + take] = rows[:take]
            self._have += take
            if self._have == self.chunk:
                self._flush()
            rows = rows[take:]

    def _flush(self) -> None:
        if self._have:
            assert self._buf is not None
            A = self._buf[:self._have]
            self.F += A.T @ A
        self._have = 0

    def result(self) -> np.ndarray:
        """``F`` ``(k, k)`` float64 of every row added."""
        with one_blas_thread():
            self._flush()
        return self.F


_BLAS = None


def one_blas_thread():
    """A context in which BLAS runs on one thread (threadpoolctl). The Gram's products are
    tall and skinny (chunks of a few thousand pixels × k): threaded OpenBLAS spends its time
    waking threads — 0.62 s against 0.0057 s single-threaded for a 7281 × 36 chunk measured on
    a loaded 2-core machine — and one thread makes the sums independent of the core count."""
    global _BLAS
    if _BLAS is None:
        from threadpoolctl import ThreadpoolController

        _BLAS = ThreadpoolController()
    return _BLAS.limit(limits=1, user_api="blas")


def grams_from_cross(F: np.ndarray, C: int) -> dict:
    """Per-mode lists of Gram matrices, as :func:`rendspace_photo.inverse.normal.gram_pass`
    returns them (``G`` of each sub-problem)."""
    per_band = [np.ascontiguousarray(F[c::C, c::C]) for c in range(C)]
    return {"matrix": [F.copy()], "rgb": per_band, "scalar": [np.sum(per_band, axis=0)]}


def band_energy(images, *, chunk_pixels: int = CHUNK_PIXELS) -> np.ndarray:
    """``Σ_p B_n[p, c]²`` per light and band, float64, shape (N, C) — the diagonal of ``F``."""
    N, C = images.shape[0], images.shape[-1]
    out = np.zeros((N, C))
    for X in _pixel_chunks(images, chunk_pixels):
        out += np.einsum("npc,npc->nc", X, X)
    return out


def encode_gram(F: np.ndarray) -> dict:
    """JSON-able form of ``F`` (little-endian float64, base64)."""
    return {"layout": "n*C+c", "shape": list(F.shape),
            "float64_le_base64": base64.b64encode(np.ascontiguousarray(F, "<f8").tobytes())
            .decode("ascii")}


def decode_gram(obj, k: int) -> np.ndarray | None:
    """``F`` from :func:`encode_gram`'s form, or None if it is malformed or of the wrong size."""
    try:
        if obj.get("layout") != "n*C+c" or list(obj["shape"]) != [k, k]:
            return None
        F = np.frombuffer(base64.b64decode(obj["float64_le_base64"]), "<f8").reshape(k, k)
    except (AttributeError, KeyError, TypeError, ValueError):
        return None
    return F.astype(np.float64) if np.all(np.isfinite(F)) else None


def attach_gram(space, F: np.ndarray, *, rtol: float = 1e-9, energy=None) -> bool:
    """Keep ``F`` with ``space`` (``space.derived["gram"]``) if its diagonal matches the pixels
    (``energy``, (N, C), when already known — a streamed pass; otherwise computed from the
    in-memory basis). See :func:`gram_matches` for ``rtol``."""
    e = band_energy(space.images) if energy is None else energy
    if not gram_matches(F, e, rtol=rtol):
        return False
    space.derived["gram"] = grams_from_cross(np.asarray(F), space.n_bands)
    return True


def warn_gram_mismatch(path) -> None:
    """The warning when a stored Gram matrix does not match the pixels (an edited file)."""
    from .errors import warn

    warn(f"{str(path)!r}: the stored Gram matrix does not match the pixels (was the file "
         "edited?); fits will recompute it", stacklevel=3)
