"""Truncated factorisation of a basis, tile by tile: the maths of a compressed space.

A tile is a band of whole rows of the image (``rows`` rows, all ``W`` columns; rows a multiple
of the 32-row PIZ chunk, :data:`rendspace_photo.blocks.PIZ_ROWS`, so a tile is whole chunks of
the file and whole row blocks of :mod:`rendspace_photo.blocks`). Its values form the
``(P·C) × N`` matrix ``B_t`` (row ``p·C + c``: pixel ``p``, band ``c``; column ``n``: light),
factored as

.. math::  B_t \\approx U_t V_t^{\\mathsf T},\\qquad U_t = B_t V_t\\;((P·C) × k),\\;
           V_t\\;(N × k)\\ \\text{orthonormal columns}

with ``V_t`` the first ``k`` right singular vectors (so ``U_t = U Σ`` of the SVD: the ``k``
*component images*, ``(k, rows, W, C)``, values in the basis's units). Every weight kind is an
``(N, M, C)`` matrix (``relight.weights``), and a relit tile is the relight of the components
with the weights projected on ``V_t`` (docs/maths.md, "The compressed basis"):

.. math::  I_t[p, m] = \\sum_{n,c} W[n,m,c]\\,B_t[(p,c), n]
           \\approx \\sum_{j,c} U_t[(p,c), j]\\,W'_t[j,m,c],\\qquad
           W'_t[j] = \\sum_n V_t[n,j]\\,W[n].

The error of one weight is bounded before any pixel is read (:func:`weight_error`), from the
largest discarded singular value and the residual norm of every light.

Two routes to ``V_t`` (:func:`factor_tile`): the thin SVD of ``B_t`` (LAPACK ``gesdd``), or the
eigen-decomposition of the ``N × N`` Gram matrix ``B_tᵀB_t`` — one float64 ``syrk`` over the
tile, much cheaper for tall tiles, but it squares the condition number: an eigenvalue is
accurate to about ``N·ε₆₄·λ₁`` only, so the Gram route falls back to the SVD when the
discarded energy is within :data:`GRAM_SAFETY` of that (a requested error below about
``√(GRAM_SAFETY·N·ε₆₄)``, ~10⁻⁵ for 145 lights).
"""
from __future__ import annotations

import numpy as np

from .blocks import PIZ_ROWS
from .errors import InputError, param

__all__ = ["TILE_PIXELS_MIN", "GRAM_SAFETY", "ROUTES", "tile_rows", "check_target",
           "choose_rank", "factor_tile", "factor_rows", "row_chunks", "tile_components",
           "residual_norms", "spectral_bound", "tile_gram",
           "project_weights", "weight_error", "output_norm2", "tile_sum", "reconstruct",
           "compressed_cross_gram"]

#: Pixels a tile holds at least (whole 32-row chunks): its ``V_t`` (k × N) and Gram stay small
#: next to its ``k`` component images.
TILE_PIXELS_MIN = 1 << 15
#: The Gram route keeps its result only where the discarded energy exceeds this many times the
#: eigenvalues' rounding error (``N·ε₆₄·λ₁``); otherwise the tile is factored by the SVD.
GRAM_SAFETY = 1e3
#: Factorisation routes: ``auto`` (Gram for tiles with ``P·C ≥ 4N``, else SVD), ``gram``, ``svd``.
ROUTES = ("auto", "gram", "svd")
_EPS64 = float(np.finfo(np.float64).eps)
_EPS32 = float(np.finfo(np.float32).eps)


def tile_rows(height: int, width: int, *, min_pixels: int = TILE_PIXELS_MIN) -> int:
    """Rows per tile: whole 32-row chunks holding at least ``min_pixels`` pixels (≤ ``height``)."""
    chunks = max(1, -(-int(min_pixels) // (PIZ_ROWS * int(width))))
    return min(int(height), chunks * PIZ_ROWS)


def check_target(n_lights: int, *, rank=None, error=None) -> tuple[int | None, float | None]:
    """Validate ``rank`` (1 … N) or ``error`` (0 < E < 1), exactly one of them."""
    if (rank is None) == (error is None):
        raise InputError(f"give {param('rank')} or {param('error')}, exactly one")
    if rank is not None:
        if isinstance(rank, bool) or not float(rank).is_integer() or not 1 <= rank <= n_lights:
            raise InputError(f"{param('rank')} must be an integer from 1 to the number of lights "
                             f"({n_lights}), got {rank!r}")
        return int(rank), None
    e = float(error)
    if not (np.isfinite(e) and 0 < e < 1):
        raise InputError(f"{param('error')} (relative Frobenius error per tile) must be > 0 and "
                         f"< 1, got {error!r}")
    return None, e


def choose_rank(sigma, *, rank=None, error=None) -> int:
    """The kept rank of a tile from its singular values (descending).

    ``rank``: ``min(rank, number of non-zero σ)``; ``error``: the smallest ``k`` with
    ``√(Σ_{j>k} σ_j²) ≤ error · √(Σ_j σ_j²)`` (relative Frobenius error; 0 for a black tile).
    """
    s = np.asarray(sigma, dtype=np.float64)
    nonzero = int(np.count_nonzero(s > 0))
    if rank is not None:
        return min(int(rank), nonzero)
    e2 = s ** 2
    tail = np.concatenate([np.cumsum(e2[::-1])[::-1], [0.0]])   # tail[k] = Σ_{j≥k} σ_j²
    ok = np.flatnonzero(tail <= float(error) ** 2 * tail[0])
    return int(min(ok[0], nonzero))


def _matrix(block) -> np.ndarray:
    """(P·C, N) float64 view-copy of an (N, rows, W, C) block."""
    N = block.shape[0]
    return np.asarray(block, dtype=np.float64).reshape(N, -1).T


def row_chunks(read, y0: int, y1: int, rows: int | None):
    """``(a, b, block)`` over rows ``y0 … y1 − 1`` of a tile in chunks of ``rows`` rows
    (None: one chunk), ``block = read(a, b)`` (N, b − a, W, C) as stored."""
    step = (y1 - y0) if rows is None else max(1, int(rows))
    for a in range(y0, y1, step):
        b = min(y1, a + step)
        yield a, b, read(a, b)


def factor_tile(block, *, rank=None, error=None, route: str = "auto") -> dict:
    """Truncated factorisation of one tile.

    Parameters
    ----------
    block : (N, rows, W, C) array_like of float
        The tile of every light, as stored.
    rank, error :
        The kept rank ``k`` or the relative Frobenius error per tile (:func:`choose_rank`).
    route : {'auto', 'gram', 'svd'}, optional
        See the module docstring; ``gram`` still falls back to the SVD where it is inaccurate.

    Returns
    -------
    dict
        ``V`` (N, k) float64 orthonormal columns, ``sigma`` (min(N, P·C),) float64 every
        singular value (descending), ``rank`` k, ``route`` (``'gram'`` or ``'svd'``: the one
        used).
    """
    b = np.asarray(block)
    return factor_rows(lambda a, c: b[:, a:c], 0, b.shape[1], None, rank=rank, error=error,
                       route=route)


def factor_rows(read, y0: int, y1: int, chunk_rows: int | None, *, rank=None, error=None,
                route: str = "auto") -> dict:
    """:func:`factor_tile` of rows ``y0 … y1 − 1`` read in chunks of ``chunk_rows`` rows
    (``read(a, b)`` → (N, b − a, W, C)), holding one chunk in float64 at a time.

    The Gram route accumulates ``B_tᵀB_t`` chunk by chunk (float64 ``syrk``, the same sum in
    another order: entries differ by ``rows·ε₆₄·|B|ᵀ|B|``); where it falls back to the SVD, the
    SVD is of the triangular factor ``R`` of a chunked QR (TSQR: ``R ← qr([R; X_chunk])``), whose
    singular values and right singular vectors are ``B_t``'s to ``N·ε₆₄·σ₁`` (backward stable),
    without squaring the condition number. With one chunk (``chunk_rows`` None or ≥ the rows)
    it is the unchunked factorisation: one ``syrk``, or LAPACK's SVD of the tile itself.
    """
    if route not in ROUTES:
        raise InputError(f"unknown factorisation route {route!r}; valid: {', '.join(ROUTES)}")
    step = y1 - y0 if chunk_rows is None else int(chunk_rows)
    one = step >= y1 - y0
    first = read(y0, min(y1, y0 + step))
    N = first.shape[0]
    PC = (y1 - y0) * int(np.prod(first.shape[2:]))
    if not one:
        del first                    # a view would keep its reader's buffer alive: re-read
    chunks = [(y0, y1, first)] if one else row_chunks(read, y0, y1, step)
    if route == "gram" or (route == "auto" and PC >= 4 * N):
        G = np.zeros((N, N))
        for _, _, blk in chunks:
            X = _matrix(blk)
            G += X.T @ X
            del X, blk
        lam, vec = np.linalg.eigh(G)                         # ascending
        lam, vec = np.maximum(lam[::-1], 0.0), vec[:, ::-1]
        sigma = np.sqrt(lam[:min(N, PC)])
        k = choose_rank(sigma, rank=rank, error=error)
        noise = GRAM_SAFETY * N * _EPS64 * float(lam[0]) if lam.size else 0.0
        discarded = float(lam[k:].sum())
        if lam[0] == 0 or k == N or discarded > noise or (error is not None and k == 0):
            return {"V": np.ascontiguousarray(vec[:, :k]), "sigma": sigma, "rank": k,
                    "route": "gram"}
        chunks = [(y0, y1, first)] if one else row_chunks(read, y0, y1, step)
    if one:
        _, sigma, vt = np.linalg.svd(_matrix(first), full_matrices=False)
    else:
        R = np.zeros((0, N))
        for _, _, blk in chunks:
            R = np.asarray(np.linalg.qr(np.vstack([R, _matrix(blk)]), mode="r"))  # R alone
            del blk
        _, sigma, vt = np.linalg.svd(R, full_matrices=False)
    k = choose_rank(sigma, rank=rank, error=error)
    return {"V": np.ascontiguousarray(vt[:k].T), "sigma": sigma, "rank": k, "route": "svd"}


def tile_components(read, y0: int, y1: int, chunk_rows: int | None, V, store) -> tuple:
    """Pass 2 of a tile in chunks: the components ``U_t = B_t V_t`` as stored and their residual.

    Parameters
    ----------
    read : callable
        ``read(a, b)`` → (N, b − a, W, C) rows of every light, as stored.
    y0, y1 : int
        The tile's rows.
    chunk_rows : int or None
        Rows per chunk (None: the whole tile at once).
    V : (N, k) float64
    store : callable
        (k, rows, W, C) float64 → the stored components (float32 or float16).

    Returns
    -------
    U : (k, rows, W, C) as ``store`` gives
    residual : (N, C) float64
        ``‖(B − U Vᵀ)[:, n, c]‖`` of the *stored* ``U`` (what a reader reconstructs).
    residual_fro, norm_fro : float
        ``‖B − U Vᵀ‖_F`` and ``‖B‖_F``. The per-chunk sums of squares add in float64, so the
        chunked norms are the whole tile's to ``rows·ε₆₄`` relative.
    """
    k = V.shape[1]
    parts = []
    r2, b2 = 0.0, 0.0
    for _, _, blk in row_chunks(read, y0, y1, chunk_rows):
        N, r, W, C = blk.shape
        X = np.asarray(blk, np.float64)
        del blk
        Uc = store((V.T @ X.reshape(N, -1)).reshape(k, r, W, C))
        rr, _, bf = residual_norms(X, Uc, V)
        parts.append(Uc)
        r2, b2 = r2 + rr ** 2, b2 + bf ** 2
        del X
    U = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)
    r = np.sqrt(r2)
    return U, r, float(np.sqrt((r ** 2).sum())), float(np.sqrt(b2))


def residual_norms(block, U, V) -> tuple[np.ndarray, float, float]:
    """Per light and band ``‖(B − U Vᵀ)[:, n, c]‖`` (float64), and ``‖B − U Vᵀ‖_F``, ``‖B‖_F``.

    ``block`` (N, rows, W, C), ``U`` (k, rows, W, C) the components as stored (float32),
    ``V`` (N, k). Computed in float64 from the stored values, so they hold for what a reader
    reconstructs.
    """
    N, C = block.shape[0], block.shape[-1]
    B = np.asarray(block, dtype=np.float64).reshape(N, -1, C)
    k = U.shape[0]
    R = B - (V @ np.asarray(U, dtype=np.float64).reshape(k, -1)).reshape(N, -1, C) if k else B
    r = np.sqrt(np.einsum("npc,npc->nc", R, R))
    return r, float(np.sqrt((r ** 2).sum())), float(np.sqrt(np.einsum("npc,npc->", B, B)))


def spectral_bound(sigma, k: int, route: str, residual_fro: float, *,
                   unit: float = _EPS32, floor: float = 0.0, values: int = 0) -> float:
    """An upper bound of ``‖B_t − U_t V_tᵀ‖₂`` (the stored factors): ``σ_{k+1}`` plus its
    rounding (``N·ε₆₄·σ₁`` for the SVD, ``√(GRAM_SAFETY·N·ε₆₄)·σ₁`` for the Gram route's square
    root of an eigenvalue) plus the rounding of the stored components (``unit·σ₁·√k``, and
    ``floor·√values`` for values stored with an absolute error ``floor``: half's subnormals),
    never more than the exact Frobenius norm of the residual (which bounds the 2-norm)."""
    s = np.asarray(sigma, dtype=np.float64)
    if s.size == 0 or s[0] == 0:
        return float(residual_fro)
    n = s.size
    nxt = float(s[k]) if k < n else 0.0
    rnd = (np.sqrt(GRAM_SAFETY * n * _EPS64) if route == "gram" else n * _EPS64) * float(s[0])
    stored = float(unit) * float(s[0]) * np.sqrt(max(k, 1)) + float(floor) * np.sqrt(values)
    return float(min(residual_fro, nxt + rnd + stored))


def tile_gram(U) -> np.ndarray:
    """Cross-band Gram of the components, ``(k·C, k·C)`` float64, index ``j·C + c``."""
    k, C = U.shape[0], U.shape[-1]
    A = np.asarray(U, dtype=np.float64).reshape(k, -1, C).transpose(1, 0, 2).reshape(-1, k * C)
    return A.T @ A


def project_weights(V, W) -> np.ndarray:
    """``W'[j, m, c] = Σ_n V[n, j] W[n, m, c]``: (N, M, C) weights on the (k) components."""
    W = np.asarray(W, dtype=np.float64)
    return np.tensordot(np.asarray(V, dtype=np.float64).T, W, axes=1)


def weight_error(W, bound: float, residual) -> np.ndarray:
    """Upper bound of ``‖(B − U Vᵀ) w‖`` per output band for the (N, M, C) weights ``W``.

    Band ``m`` of the relit tile is ``Σ_c E_c w_{m,c}`` with ``E_c`` the residual's rows of band
    ``c`` and ``w_{m,c} = W[:, m, c]``; each term is bounded twice — by ``‖E_c‖₂‖w‖ ≤
    bound·‖w‖`` and by ``Σ_n |w_n|·‖E_c[:, n]‖`` (``residual`` (N, C)) — and the smaller kept.

    Returns
    -------
    (M,) float64
    """
    W = np.asarray(W, dtype=np.float64)
    r = np.asarray(residual, dtype=np.float64)
    spec = float(bound) * np.sqrt((W ** 2).sum(axis=0))                 # (M, C)
    cols = np.einsum("nmc,nc->mc", np.abs(W), r)
    return np.minimum(spec, cols).sum(axis=1)


def output_norm2(Wp, G) -> np.ndarray:
    """``‖U W'‖²`` per output band (M,) from the components' Gram (:func:`tile_gram`)."""
    k, M, C = Wp.shape
    A = np.asarray(Wp, dtype=np.float64).transpose(1, 0, 2).reshape(M, k * C)   # j·C + c
    Gk = np.asarray(G, dtype=np.float64)[:k * C, :k * C]
    return np.maximum(np.einsum("mi,ij,mj->m", A, Gk, A), 0.0)


def tile_sum(U, Wp) -> np.ndarray:
    """``Σ_{j,c} U[j, p, c] W'[j, m, c]``: (k, rows, W, C) components → (rows, W, M) float32."""
    k, r, w, C = U.shape
    M = Wp.shape[1]
    if k == 0:
        return np.zeros((r, w, M), np.float32)
    A = np.ascontiguousarray(np.moveaxis(np.asarray(U, dtype=np.float32), 0, 2)).reshape(
        r * w, k * C)
    Wm = np.asarray(Wp, dtype=np.float32).transpose(0, 2, 1).reshape(k * C, M)
    return (A @ Wm).reshape(r, w, M)


def reconstruct(U, V) -> np.ndarray:
    """``U Vᵀ`` as images: (k, rows, W, C) and (n, k) → (n, rows, W, C) float32."""
    k, r, w, C = U.shape
    n = V.shape[0]
    if k == 0:
        return np.zeros((n, r, w, C), np.float32)
    out = np.asarray(V, dtype=np.float32) @ np.asarray(U, dtype=np.float32).reshape(k, -1)
    return out.reshape(n, r, w, C)


def compressed_cross_gram(Vs, Gs, n_bands: int) -> np.ndarray:
    """``F = Σ_t (V_t ⊗ I_C) G_t (V_t ⊗ I_C)ᵀ``: the (N·C, N·C) cross-band Gram of the
    compressed basis (index ``n·C + c``), from the per-tile ``V_t`` (N, k_t) and component Grams
    ``G_t`` (k_t·C, k_t·C) — no pixel read."""
    C = int(n_bands)
    N = Vs[0].shape[0]
    F = np.zeros((N * C, N * C))
    eye = np.eye(C)
    for V, G in zip(Vs, Gs):
        k = V.shape[1]
        if k:
            K = np.kron(np.asarray(V, dtype=np.float64), eye)         # (N·C, k·C)
            F += K @ np.asarray(G, dtype=np.float64)[:k * C, :k * C] @ K.T
    return F
