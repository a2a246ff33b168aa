"""Least-squares problems against a basis, compressed in one chunked float64 pass (paper §7).

A fit asks for module weights ``x`` that minimise ``Σ_p w_p ‖T_p − Σ_n W_n B_n,p‖²`` (pixel
weights ``w_p`` from a mask or robust reweighting). The design depends on the mode:

* ``scalar`` — one unknown per light; rows are (pixel, band) pairs, columns are lights;
* ``rgb`` — one unknown per light and band; ``C`` independent problems, rows are pixels;
* ``matrix`` — a ``(M, C)`` matrix per light (colour crosstalk); columns are (light, band) pairs,
  one right-hand side per output band, all sharing one design.

Each problem is reduced, in one pass over the basis, to ``k × k`` quantities (``k`` = unknowns):
either the Gram matrix ``G = AᵀWA`` with ``b = AᵀWt`` and ``tᵀWt`` (paper §7: ``B_ij = I_i · I_j``,
``c_i = I · I_i``), or — when the problem is ill-conditioned — the ``R`` factor of a streaming QR
factorisation of ``[A | t]``, which does not square the condition number.

On a Dask scheduler (:func:`rendspace_photo.cluster.use_scheduler`) :func:`gram_pass` and
:func:`rhs_pass` run on every row block as a task (the target and pixel weights cut into the
same rows) and the per-block sums are added in a binary tree: equal to the local pass to float64
rounding (another order of the same sums), not bit for bit. :func:`qr_pass` (the
ill-conditioned path) stays local.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..blocks import is_lazy, value_chunks
from ..cluster import current_scheduler
from ..errors import InputError

__all__ = ["MODES", "Problem", "unknowns", "gram_pass", "rhs_pass", "qr_pass", "residual_pass",
           "CHUNK_PIXELS", "NUMPY_VALUES",
           "rhs_chunk_pixels", "chunk_pixels"]

MODES = ("scalar", "rgb", "matrix")
#: Pixels per chunk of the float64 passes (bounds the extra memory to a few MB per light), for up
#: to 16 lights; more lights take fewer pixels per chunk (:func:`chunk_pixels`).
CHUNK_PIXELS = 16384


def chunk_pixels(n_lights: int) -> int:
    """Pixels per chunk of the Gram and QR passes: :data:`CHUNK_PIXELS`, halved as often as
    needed to keep a chunk's float64 design within 2¹⁸ pixel-lights (6 MiB for 3 bands; the
    pass holds about three such copies), never below 1024. It depends on the light count only,
    so in-memory and streamed passes sum the same chunks."""
    p = CHUNK_PIXELS
    while p > 1024 and p * int(n_lights) > 1 << 18:
        p //= 2
    return p


def unknowns(mode: str, N: int, C: int) -> tuple[int, int, int]:
    """(number of sub-problems, unknowns per sub-problem, right-hand sides per sub-problem)."""
    if mode == "scalar":
        return 1, N, 1
    if mode == "rgb":
        return C, N, 1
    if mode == "matrix":
        return 1, N * C, C
    raise InputError(f"unknown fit mode {mode!r}; valid: {', '.join(MODES)}")


def _chunks(images, target, weights):
    """Yield float64 design blocks per sub-problem layout for consecutive pixel chunks.

    ``images`` is an ndarray or a lazy basis (:mod:`rendspace_photo.blocks`): the chunks are the
    same either way, so are the sums.
    """
    N = images.shape[0]
    C = images.shape[-1]
    tflat = target.reshape(-1, target.shape[-1])
    wflat = None if weights is None else weights.reshape(-1)
    step = chunk_pixels(N)
    for i, Xv in enumerate(value_chunks(images, step * C)):
        p0 = i * step
        X = Xv.reshape(N, -1, C).astype(np.float64)                    # (N, p, C)
        T = tflat[p0:p0 + step].astype(np.float64)                    # (p, M)
        w = None if wflat is None else wflat[p0:p0 + step].astype(np.float64)
        yield X, T, w


def _designs(mode, X, T, w):
    """Per sub-problem: (A (rows, k), t (rows, r), row weights or None)."""
    N, p, C = X.shape
    if mode == "scalar":
        A = X.reshape(N, p * C).T
        t = T.reshape(p * C, 1)
        ww = None if w is None else np.repeat(w, C)
        return [(A, t, ww)]
    if mode == "rgb":
        return [(X[:, :, c].T, T[:, c:c + 1], w) for c in range(C)]
    A = X.transpose(1, 0, 2).reshape(p, N * C)                        # column n·C + c
    return [(A, T, w)]


@dataclass
class Problem:
    """One compressed least-squares problem ``min ‖A x − t‖²_W``.

    Attributes
    ----------
    G : (k, k) ndarray of float64
        ``AᵀWA`` (Gram path) — or ``RᵀR`` reconstructed from the QR factor (QR path).
    b : (k, r) ndarray
        ``AᵀWt``.
    tt : (r,) ndarray
        ``tᵀWt`` per right-hand side.
    R, q : ndarray or None
        QR path only: ``R`` (k, k) upper triangular and ``q = Qᵀt`` (k, r), with
        ``‖A x − t‖² = ‖R x − q‖² + rho2``.
    rho2 : (r,) ndarray or None
        QR path only: the squared residual of the best unconstrained fit.
    """

    G: np.ndarray
    b: np.ndarray
    tt: np.ndarray
    R: np.ndarray | None = None
    q: np.ndarray | None = None
    rho2: np.ndarray | None = None


def gram_pass(mode: str, images, target, weights=None, *, gram=None) -> list[Problem]:
    """Normal equations of every sub-problem in one chunked float64 pass.

    Parameters
    ----------
    mode : {'scalar', 'rgb', 'matrix'}
    images : (N, H, W, C) ndarray
    target : (H, W, M) ndarray (``M = C``), or None for the Gram matrices only
    weights : (H, W) ndarray, optional
        Per-pixel weights ≥ 0 (mask); None means 1 everywhere.
    gram : list of (k, k) ndarray, optional
        Gram matrices already known for these ``weights`` (cached): only ``b`` and ``tt`` are
        accumulated.
    """
    n_sub, k, r = unknowns(mode, images.shape[0], images.shape[-1])
    if gram is not None and target is not None:  # cached Gram: the right-hand sides only
        b, tt = rhs_pass(mode, images, target, weights)
        return [Problem(G=g.copy(), b=b[i], tt=tt[i]) for i, g in enumerate(gram)]
    if current_scheduler() is not None and gram is None:
        return _cluster_pass(_block_gram, mode, images, target, weights, None)
    if target is None:
        target = np.zeros(images.shape[1:3] + (images.shape[-1],), np.float32)
    G = [np.zeros((k, k)) for _ in range(n_sub)] if gram is None else [g.copy() for g in gram]
    b = [np.zeros((k, r)) for _ in range(n_sub)]
    tt = [np.zeros(r) for _ in range(n_sub)]
    for X, T, w in _chunks(images, target, weights):
        for i, (A, t, ww) in enumerate(_designs(mode, X, T, w)):
            Aw = A if ww is None else A * ww[:, None]
            if gram is None:
                G[i] += A.T @ Aw
            b[i] += Aw.T @ t
            tw = t if ww is None else t * ww[:, None]
            tt[i] += np.einsum("ij,ij->j", t, tw)
    return [Problem(G=G[i], b=b[i], tt=tt[i]) for i in range(n_sub)]


def _block_gram(block, *rest):
    """:func:`gram_pass` of one row block, as (G, b, tt) lists (the tasks of the Dask path)."""
    mode, target, weights, gram = _block_args(rest)
    probs = gram_pass(mode, block, target, weights, gram=gram)
    return [p.G for p in probs], [p.b for p in probs], [p.tt for p in probs]


def _block_rhs(block, *rest):
    """:func:`rhs_pass` of one row block (a task of the Dask path)."""
    mode, target, weights, _ = _block_args(rest)
    return rhs_pass(mode, block, target, weights)


def _block_args(rest):
    """(mode, target, weights, gram) of a task: the row arrays given, then the flags."""
    *arrays, mode, has_target, has_weights, gram = rest
    target = arrays.pop(0) if has_target else None
    weights = arrays.pop(0) if has_weights else None
    return mode, target, weights, gram


def _cluster_pass(fn, mode, images, target, weights, gram):
    """``fn`` (:func:`_block_gram` or :func:`_block_rhs`) over row blocks on the scheduler in
    force, the target and weights cut into the same rows, summed in a tree."""
    from ..cluster import add, task_rows, tree_reduce

    rows = task_rows(images)
    row_args = tuple(a for a in (target, weights) if a is not None)
    out = tree_reduce(images, rows, fn, mode, target is not None, weights is not None, gram,
                      combine=add, row_args=row_args)
    if fn is _block_rhs:
        return out
    G, b, tt = out
    return [Problem(G=G[i], b=b[i], tt=tt[i]) for i in range(len(G))]


#: Largest basis (values, ``N·H·W·C``) whose right-hand sides are summed in numpy, not by the
#: compiled kernels (:mod:`.kernels`): 2²⁰, where numpy takes about 2 ms and a first kernel call
#: of a process about 0.5 s (numba's import and the cached code's load, the ``startup`` bench
#: rows), so a one-shot fit of a small space never starts numba.
NUMPY_VALUES = 1 << 20


def rhs_chunk_pixels(n_lights: int) -> int:
    """Pixels per chunk of :func:`rhs_pass`: about 2²⁰ values of all lights together (a power
    of two, at least 4096), so a chunk's copy stays small whatever the light count."""
    return max(4096, 1 << max(1, (1 << 20) // max(1, int(n_lights))).bit_length() - 1)


def rhs_pass(mode: str, images, target, weights=None, *, engine: str = "auto"
             ) -> tuple[list, list]:
    """``b = AᵀWt`` and ``tᵀWt`` of every sub-problem, reading the basis as stored (one pass).

    A threaded kernel with float64 accumulators reads float32 or half values directly: the
    per-target cost of a fit whose Gram matrix is cached. The basis (an ndarray or a lazy basis)
    is taken in chunks of :func:`rhs_chunk_pixels` pixels, summed in order, so a lazy and an
    in-memory basis give the same sums.

    ``engine``: ``'kernel'`` (compiled), ``'numpy'``, or ``'auto'`` — numpy for bases of at most
    :data:`NUMPY_VALUES` values, else the kernel (the same sums to rounding: both accumulate
    float64 products of the stored values).
    """
    if current_scheduler() is not None:
        return _cluster_pass(_block_rhs, mode, images, target, weights, None)
    N, C = images.shape[0], images.shape[-1]
    T = np.ascontiguousarray(target, dtype=np.float32).reshape(-1, target.shape[-1])
    w = None if weights is None else np.ascontiguousarray(weights, dtype=np.float64).reshape(-1)
    use_w = w is not None
    wm = np.ones(T.shape[0]) if w is None else w     # the matrix kernel always weighs
    if mode == "matrix":
        if w is None:
            tt_band = np.einsum("pm,pm->m", T, T, dtype=np.float64)  # (M,), no float64 copy
        else:
            tt_band = np.einsum("pm,pm,p->m", T, T, w, dtype=np.float64)
    if getattr(images, "is_compressed", False):   # V·(Uᵀ·Wt) per tile: cost with the rank
        return _compressed_rhs(mode, images, T, w, tt_band if mode == "matrix" else None)
    step = rhs_chunk_pixels(N)
    values = N * T.shape[0] * C
    if engine not in ("auto", "numpy", "kernel"):
        raise InputError(f"unknown engine {engine!r}; valid: auto, numpy, kernel")
    if engine == "numpy" or (engine == "auto" and values <= NUMPY_VALUES):
        total = _rhs_sums_numpy(mode, images, T, wm if use_w else None, step, N, C)
    else:
        from .kernels import one_thread

        with one_thread(values):
            total = _rhs_sums(mode, images, T, wm, use_w, step, N, C)
    if mode == "matrix":
        return [total.reshape(N * C, -1)], [tt_band]
    D, tt_band = total[:N], total[N]
    if mode == "scalar":
        return [D.sum(axis=1)[:, None]], [np.array([tt_band.sum()])]
    return [D[:, c][:, None] for c in range(C)], [np.array([tt_band[c]]) for c in range(C)]


def _compressed_rhs(mode, cb, T, w, tt_band) -> tuple[list, list]:
    """:func:`rhs_pass` of a compressed basis (:meth:`CompressedBasis.project_target`)."""
    N, C = cb.shape[0], cb.shape[-1]
    D = cb.project_target(T, w)                                       # (N, C, M)
    if mode == "matrix":
        return [D.reshape(N * C, -1)], [tt_band]
    Tw = T.astype(np.float64) ** 2 if w is None else T.astype(np.float64) ** 2 * w[:, None]
    tt = Tw.sum(axis=0)                                               # (C,)
    Db = np.einsum("ncc->nc", D)
    if mode == "scalar":
        return [Db.sum(axis=1)[:, None]], [np.array([tt.sum()])]
    return [Db[:, c][:, None] for c in range(C)], [np.array([tt[c]]) for c in range(C)]


def _rhs_sums_numpy(mode, images, T, w, step, N, C) -> np.ndarray:
    """:func:`_rhs_sums` in numpy (float64 copies of each chunk): for bases of at most
    :data:`NUMPY_VALUES` values, where importing numba and loading the kernels would cost more
    than the pass. The same chunks, so a lazy and an in-memory basis give the same sums."""
    M = T.shape[1]
    total = np.zeros((N, C, M) if mode == "matrix" else (N + 1, C))
    for i, Xv in enumerate(value_chunks(images, step * C)):
        p0 = i * step
        X = np.array(Xv, dtype=np.float64).reshape(N, -1, C)         # (N, p, C), a fresh copy
        t = T[p0:p0 + X.shape[1]].astype(np.float64)                  # (p, M)
        tw = t if w is None else t * w[p0:p0 + X.shape[1], None]
        if mode == "matrix":
            total += np.einsum("npc,pm->ncm", X, tw)
        else:
            total[:N] += np.einsum("npc,pc->nc", X, tw)
            total[N] += np.einsum("pc,pc->c", t, tw)
    return total


def _rhs_sums(mode, images, T, wm, use_w, step, N, C) -> np.ndarray:
    """The kernels of :func:`rhs_pass` over the chunks, summed in order. An in-memory basis is
    read in place (the kernels take the chunk's offset in its rows: no copy); a lazy one's
    chunks as they are read."""
    from ..halfbits import kernel_view
    from .kernels import rhs_band_kernel, rhs_cross_kernel

    if is_lazy(images):
        chunks = ((0, np.ascontiguousarray(Xv)) for Xv in value_chunks(images, step * C))
    else:
        flat = np.ascontiguousarray(np.asarray(images).reshape(N, -1))  # a view when contiguous
        chunks = ((j, flat) for j in range(0, flat.shape[1], step * C))
    total: np.ndarray | None = None
    for i, (off, X) in enumerate(chunks):
        p0 = i * step
        p1 = min(T.shape[0], p0 + step)
        B = kernel_view(X)
        if mode == "matrix":
            part = rhs_cross_kernel(B, off, T[p0:p1], wm[p0:p1], C, True, 16)  # (N, C, M)
        else:   # (N + 1, C): row N is this chunk's tᵀWt by band, summed in the same pass
            wv = np.repeat(wm[p0:p1], C) if use_w else np.zeros(1)
            part = rhs_band_kernel(B, off, T[p0:p1].reshape(-1), wv, C, use_w, 16)
        total = part if total is None else total + part
    assert total is not None            # a basis has at least one pixel: one chunk at least
    return total


def residual_pass(images, W, target, weights=None, *, engine: str = "auto"
                  ) -> tuple[np.ndarray, np.ndarray, float]:
    """The fitted image, the per-pixel squared residual norm and ``‖T‖²_w`` in one pass.

    Parameters
    ----------
    images : (N, H, W, C) ndarray or lazy basis
    W : (N, M, C) array_like
        Weight matrices.
    target : (H, W, M) ndarray, finite
    weights : (H, W) ndarray, optional
        Pixel weights for ``‖T‖²_w`` (None: 1).
    engine : {'auto', 'kernel', 'numpy'}, optional
        As for :func:`rhs_pass` (numpy up to :data:`NUMPY_VALUES` basis values).

    Returns
    -------
    image : (H, W, M) ndarray of float32
        ``Σ_n W_n B_n``, summed in float64 and rounded once.
    rr : (H, W) ndarray of float64
        ``‖T_p − image_p‖²`` from the float64 sum (before rounding).
    tnorm : float
        ``Σ_p w_p ‖T_p‖²``.

    A lazy and an in-memory basis are cut into the same chunks (:func:`rhs_chunk_pixels`) and
    summed by the same code, so they give the same values bit for bit; before, the fitted image
    came from the relight kernel (float32) on an in-memory basis and from its numpy twin or row
    blocks elsewhere, which moved a robust fit's weights by 4e-9 between the two (the residual
    drives the Huber weights).
    """
    N, H, Wd, C = images.shape
    Wt = np.ascontiguousarray(W, dtype=np.float64)
    M = Wt.shape[1]
    T = np.ascontiguousarray(target, dtype=np.float32).reshape(-1, M)
    w = None if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    tnorm = float(np.einsum("pm,pm->", T, T, dtype=np.float64) if w is None else
                  np.einsum("pm,pm,p->", T, T, w, dtype=np.float64))
    image = np.empty((H * Wd, M), np.float32)
    rr = np.empty(H * Wd)
    if engine not in ("auto", "numpy", "kernel"):
        raise InputError(f"unknown engine {engine!r}; valid: auto, numpy, kernel")
    if engine == "numpy" or (engine == "auto" and N * H * Wd * C <= NUMPY_VALUES):
        step = chunk_pixels(N)
        for i, Xv in enumerate(value_chunks(images, step * C)):
            p0 = i * step
            X = np.array(Xv, dtype=np.float64).reshape(N, -1, C)         # a fresh copy
            p1 = p0 + X.shape[1]
            fitted = np.zeros((X.shape[1], M))
            for n in range(N):                                          # lights in order
                fitted += X[n] @ Wt[n].T
            image[p0:p1] = fitted
            rr[p0:p1] = np.sum((T[p0:p1] - fitted) ** 2, axis=1)
        return image.reshape(H, Wd, M), rr.reshape(H, Wd), tnorm
    from ..halfbits import kernel_view
    from .kernels import residual_diag_kernel, residual_kernel

    diag = M == C and not np.any(Wt * (1 - np.eye(C))[None])      # scalar and per-band fits
    D = np.ascontiguousarray(np.diagonal(Wt, axis1=1, axis2=2)) if diag else None
    step = rhs_chunk_pixels(N)     # the same chunks in memory and lazy (see the docstring)
    if D is None and not is_lazy(images):      # every chunk in one call, the same parts
        flat = np.ascontiguousarray(np.asarray(images).reshape(N, -1))
        residual_kernel(kernel_view(flat), 0, Wt, T, image, rr, C, 16, chunk_px=step)
        return image.reshape(H, Wd, M), rr.reshape(H, Wd), tnorm
    if is_lazy(images):
        chunks = ((0, np.ascontiguousarray(Xv)) for Xv in value_chunks(images, step * C))
    else:
        flat = np.ascontiguousarray(np.asarray(images).reshape(N, -1))  # a view when contiguous
        chunks = ((j, flat) for j in range(0, flat.shape[1], step * C))
    for i, (off, X) in enumerate(chunks):
        p0 = i * step
        p1 = min(T.shape[0], p0 + step)
        B = kernel_view(X)
        if D is not None:
            residual_diag_kernel(B, off, D, T[p0:p1].reshape(-1), image[p0:p1].reshape(-1),
                                 rr[p0:p1], C, 16)
        else:
            residual_kernel(B, off, Wt, T[p0:p1], image[p0:p1], rr[p0:p1], C, 16)
    return image.reshape(H, Wd, M), rr.reshape(H, Wd), tnorm


def qr_pass(mode: str, images, target, weights=None, *, scale=None, only=None
            ) -> list[Problem | None]:
    """Streaming QR of ``[A D⁻¹ | t]`` (rows scaled by √w) in one chunked pass.

    Stable where the Gram matrix is not: the condition number is not squared. ``scale`` holds the
    column scales ``D`` per sub-problem (``None``: unscaled); the returned ``R`` is of the scaled
    design, ``G`` and ``b`` of the unscaled one. ``only`` restricts the pass to one sub-problem
    (the others come back as None).
    """
    n_sub, k, r = unknowns(mode, images.shape[0], images.shape[-1])
    Rs: list[np.ndarray] = [np.zeros((0, k + r)) for _ in range(n_sub)]
    for X, T, w in _chunks(images, target, weights):
        for i, (A, t, ww) in enumerate(_designs(mode, X, T, w)):
            if only is not None and i != only:
                continue
            M = np.hstack([A if scale is None else A / scale[i], t])
            if ww is not None:
                M = M * np.sqrt(ww)[:, None]
            Rs[i] = np.asarray(np.linalg.qr(np.vstack([Rs[i], M]), mode="r"))
    out: list[Problem | None] = []
    for i in range(n_sub):
        if only is not None and i != only:
            out.append(None)
            continue
        Rf = np.zeros((k + r, k + r))
        Rf[:Rs[i].shape[0]] = Rs[i][:k + r]
        R, q, S = Rf[:k, :k], Rf[:k, k:], Rf[k:, k:]
        rho2 = np.sum(S ** 2, axis=0)
        d = np.ones(k) if scale is None else scale[i]
        Ru = R * d[None, :]
        out.append(Problem(G=Ru.T @ Ru, b=Ru.T @ q, tt=np.sum(q ** 2, axis=0) + rho2,
                           R=R, q=q, rho2=rho2))
    return out
