"""The compiled kernels of :func:`rendspace_photo.inverse.normal.rhs_pass` and
:func:`~rendspace_photo.inverse.normal.residual_pass`.

Kept apart from :mod:`.normal` so that a fit of a small basis (summed in numpy, see
:data:`~rendspace_photo.inverse.normal.NUMPY_VALUES`) never imports numba. Both kernels read
float32 or half values (as ``uint16`` bits) in place, at a chunk's offset in the rows of the
basis, with float64 accumulators, over ``n_chunks`` threads' partial sums.
"""
from __future__ import annotations

from contextlib import contextmanager

import numba as nb
import numpy as np

from ..halfbits import to_f32 as _to_f32

__all__ = ["rhs_cross_kernel", "rhs_band_kernel", "residual_kernel", "residual_rgb_kernel",
           "residual_general_kernel", "residual_diag_kernel",
           "one_thread",
           "SERIAL_VALUES", "RB"]


@nb.njit(parallel=True, fastmath={"reassoc", "contract"}, cache=True)
def rhs_cross_kernel(B, off, T, w, C, cross, n_chunks):
    """Partial sums of Σ_p w_p B_n[off + p·C + c] T[p, m] over pixel chunks, float64
    accumulators (``off``: the first value of this chunk in the rows of ``B``)."""
    N = B.shape[0]
    P, M = T.shape
    part = np.zeros((n_chunks, N, C, M))
    step = (P + n_chunks - 1) // n_chunks
    for k in nb.prange(n_chunks):
        p0 = k * step
        p1 = min(P, p0 + step)
        acc = part[k]
        for n in range(N):
            row = B[n]
            a = acc[n]
            for p in range(p0, p1):
                wp = w[p]
                for c in range(C):
                    v = np.float64(_to_f32(row[off + p * C + c])) * wp
                    if cross:
                        for m in range(M):
                            a[c, m] += v * T[p, m]
                    else:
                        a[c, c] += v * T[p, c]
    return part.sum(axis=0)


RB = 96  # values per block of the per-band right-hand-side kernel


@nb.njit(parallel=True, fastmath={"reassoc", "contract"}, cache=True)
def rhs_band_kernel(B, off, T, wv, C, use_w, n_chunks):
    """Σ_j w_j B_n[off + j] T[j] split by band j mod C (per-band modes), float64, over the
    ``len(T)`` values of this chunk (from ``off`` in the rows of ``B``); row ``N`` of the result
    is Σ_j w_j T[j]² by band.

    Blocks are a multiple of C values long, so offset q in every block has band q mod C.
    """
    N = B.shape[0]
    L = T.shape[0]
    rb = C * max(1, RB // C)
    part = np.zeros((n_chunks, N + 1, C))   # row N: Σ_j w_j T[j]² by band (tᵀWt)
    step = ((L + n_chunks - 1) // n_chunks + rb - 1) // rb * rb
    for k in nb.prange(n_chunks):
        j0 = k * step
        j1 = min(L, j0 + step)
        acc = np.zeros(rb)
        base = j0
        while base + rb <= j1:
            t = T[base:base + rb]
            if use_w:
                ww = wv[base:base + rb]
                for q in range(rb):
                    acc[q] += np.float64(t[q]) * np.float64(t[q]) * ww[q]
            else:
                for q in range(rb):
                    acc[q] += np.float64(t[q]) * np.float64(t[q])
            base += rb
        for q in range(rb):
            part[k, N, q % C] += acc[q]
        for j in range(base, j1):
            v = np.float64(T[j]) * np.float64(T[j])
            part[k, N, j % C] += v * wv[j] if use_w else v
        for n in range(N):
            for q in range(rb):
                acc[q] = 0.0
            base = j0
            while base + rb <= j1:
                b = B[n, off + base:off + base + rb]
                t = T[base:base + rb]
                if use_w:
                    ww = wv[base:base + rb]
                    for q in range(rb):
                        acc[q] += np.float64(_to_f32(b[q])) * np.float64(t[q]) * ww[q]
                else:
                    for q in range(rb):
                        acc[q] += np.float64(_to_f32(b[q])) * np.float64(t[q])
                base += rb
            for q in range(rb):
                part[k, n, q % C] += acc[q]
            for j in range(base, j1):
                v = np.float64(_to_f32(B[n, off + j])) * np.float64(T[j])
                part[k, n, j % C] += v * wv[j] if use_w else v
    return part.sum(axis=0)


_PB = 512  # pixels per block of the residual kernel (its float64 accumulators: 12 KiB at M = 3)


@nb.njit(inline="always")
def _part(task, P, chunk_px, n_chunks):  # pragma: no cover (compiled)
    """Pixels ``p0 … p1 − 1`` of ``task``: chunk ``task // n_chunks`` of ``chunk_px`` pixels,
    its part ``task % n_chunks`` of ``n_chunks`` — the partition a call per chunk makes."""
    c0 = (task // n_chunks) * chunk_px
    c1 = min(P, c0 + chunk_px)
    step = (c1 - c0 + n_chunks - 1) // n_chunks
    p0 = min(c1, c0 + (task % n_chunks) * step)
    return p0, min(c1, p0 + step)


def residual_kernel(B, off, Wt, T, img, rr, C, n_chunks, chunk_px=None) -> None:
    """Per pixel ``p`` of this chunk: ``f_m = Σ_n Σ_c W[n, m, c] B_n[off + p·C + c]`` in float64,
    ``img[p] = f`` rounded to float32 and ``rr[p] = Σ_m (T[p, m] − f_m)²``.

    3×3 weights on RGB go to :func:`residual_rgb_kernel`, any other (M, C) to
    :func:`residual_general_kernel`. ``T``'s pixels are taken as chunks of ``chunk_px`` (None:
    one chunk), each cut into ``n_chunks`` parts over the threads, all in one call: a lazy basis
    read chunk by chunk (one call each) and an in-memory one (one call for every chunk) meet the
    same parts and give the same values bit for bit
    (:func:`~rendspace_photo.inverse.normal.residual_pass`). One call saves a wake-up of the
    threads per chunk: measured 2× on the 2-core machine under load (``rendspace bench fit``).
    """
    P = T.shape[0]
    cp = max(1, P if chunk_px is None else int(chunk_px))
    if C == 3 and T.shape[1] == 3:
        residual_rgb_kernel(B, off, np.ascontiguousarray(Wt.reshape(Wt.shape[0], 9)), T, img,
                            rr, n_chunks, cp)
    else:
        residual_general_kernel(B, off, Wt, T, img, rr, C, n_chunks, cp)


@nb.njit(parallel=True, fastmath={"reassoc", "contract"}, cache=True)
def residual_general_kernel(B, off, Wt, T, img, rr, C, n_chunks, chunk_px):
    """:func:`residual_kernel` for any (M, C): each light's values are read in runs of ``_PB``
    pixels, accumulated in float64."""
    N = B.shape[0]
    P, M = T.shape
    n_outer = (P + chunk_px - 1) // chunk_px
    for task in nb.prange(n_outer * n_chunks):
        p0, p1 = _part(task, P, chunk_px, n_chunks)
        acc = np.zeros((_PB, M))
        for b0 in range(p0, p1, _PB):
            b1 = min(p1, b0 + _PB)
            acc[:] = 0.0
            for n in range(N):
                for p in range(b0, b1):
                    q = p - b0
                    j = off + p * C
                    for c in range(C):
                        v = np.float64(_to_f32(B[n, j + c]))
                        for m in range(M):
                            acc[q, m] += Wt[n, m, c] * v
            for p in range(b0, b1):
                s = 0.0
                for m in range(M):
                    f = acc[p - b0, m]
                    img[p, m] = f
                    d = np.float64(T[p, m]) - f
                    s += d * d
                rr[p] = s


_P3 = 32  # pixels per block of the 3×3 residual kernel (three float64 accumulators: 768 B)


@nb.njit(parallel=True, fastmath={"reassoc", "contract"}, cache=True)
def residual_rgb_kernel(B, off, W9, T, img, rr, n_chunks, chunk_px):
    """:func:`residual_kernel` for 3×3 weights on RGB (M = C = 3), the layout of the relight
    kernel's 3×3 path: per block of 32 pixels the band values are read straight from the
    interleaved basis, the nine weights of a light are float64 scalars in registers
    (``W9[n, 3m + c]``), two lights a pass, into three float64 band accumulators in L1 cache;
    then ``img`` (rounded once to float32) and ``rr[p] = Σ_m (T[p, m] − f_m)²`` from the float64
    sums. The general kernel's runtime-length loops over ``m`` and ``c`` were not unrolled by
    LLVM: 11–17× the relight kernel's time (``rendspace bench fit``)."""
    N = B.shape[0]
    P = T.shape[0]
    zero = np.zeros(9)
    n_outer = (P + chunk_px - 1) // chunk_px
    for task in nb.prange(n_outer * n_chunks):
        p0, p1 = _part(task, P, chunk_px, n_chunks)
        a0 = np.zeros(_P3)
        a1 = np.zeros(_P3)
        a2 = np.zeros(_P3)
        for b0 in range(p0, p1, _P3):
            npb = min(p1, b0 + _P3) - b0
            for q in range(npb):
                a0[q] = 0.0
                a1[q] = 0.0
                a2[q] = 0.0
            base = off + 3 * b0
            for n in range(0, N, 2):
                n2 = n + 1 if n + 1 < N else n     # an odd last light: paired with zero weights
                x = B[n, base:base + 3 * npb]
                y = B[n2, base:base + 3 * npb]
                wa = W9[n]
                wb = W9[n2] if n2 != n else zero
                xa0, xa1, xa2, xa3, xa4, xa5, xa6, xa7, xa8 = (wa[0], wa[1], wa[2], wa[3], wa[4],
                                                               wa[5], wa[6], wa[7], wa[8])
                yb0, yb1, yb2, yb3, yb4, yb5, yb6, yb7, yb8 = (wb[0], wb[1], wb[2], wb[3], wb[4],
                                                               wb[5], wb[6], wb[7], wb[8])
                for q in range(npb):
                    r = np.float64(_to_f32(x[3 * q]))
                    g = np.float64(_to_f32(x[3 * q + 1]))
                    b = np.float64(_to_f32(x[3 * q + 2]))
                    r2 = np.float64(_to_f32(y[3 * q]))
                    g2 = np.float64(_to_f32(y[3 * q + 1]))
                    b2 = np.float64(_to_f32(y[3 * q + 2]))
                    a0[q] += (xa0 * r + xa1 * g + xa2 * b) + (yb0 * r2 + yb1 * g2 + yb2 * b2)
                    a1[q] += (xa3 * r + xa4 * g + xa5 * b) + (yb3 * r2 + yb4 * g2 + yb5 * b2)
                    a2[q] += (xa6 * r + xa7 * g + xa8 * b) + (yb6 * r2 + yb7 * g2 + yb8 * b2)
            for q in range(npb):
                p = b0 + q
                f0, f1, f2 = a0[q], a1[q], a2[q]
                img[p, 0] = f0
                img[p, 1] = f1
                img[p, 2] = f2
                d0 = np.float64(T[p, 0]) - f0
                d1 = np.float64(T[p, 1]) - f1
                d2 = np.float64(T[p, 2]) - f2
                rr[p] = d0 * d0 + d1 * d1 + d2 * d2


@nb.njit(parallel=True, fastmath={"reassoc", "contract"}, cache=True)
def residual_diag_kernel(B, off, D, T, img, rr, C, n_chunks):
    """:func:`residual_kernel` for diagonal weights (scalar and per-band fits):
    ``f_j = Σ_n D[n, j mod C] B_n[off + j]`` over the ``len(T)`` values of this chunk, light by
    light in runs of ``RB`` values (``T``, ``img``: the chunk's flat values; ``rr`` per pixel)."""
    N = B.shape[0]
    L = T.shape[0]
    rb = C * max(1, RB // C)
    Dx = np.empty((N, rb))
    for n in range(N):
        for q in range(rb):
            Dx[n, q] = D[n, q % C]
    step = ((L + n_chunks - 1) // n_chunks + rb - 1) // rb * rb
    for k in nb.prange(n_chunks):
        j0 = k * step
        j1 = min(L, j0 + step)
        acc = np.zeros(rb)
        for base in range(j0, j1, rb):
            e = min(j1, base + rb) - base
            for q in range(e):
                acc[q] = 0.0
            for n in range(N):
                for q in range(e):
                    acc[q] += Dx[n, q] * np.float64(_to_f32(B[n, off + base + q]))
            for q in range(e):
                img[base + q] = acc[q]
            for q in range(0, e, C):
                s = 0.0
                for c in range(C):
                    d = np.float64(T[base + q + c]) - acc[q + c]
                    s += d * d
                rr[(base + q) // C] = s


#: Below this many basis values a right-hand-side pass runs its kernel on the calling thread
#: only: the work is then ≤ about 1 ms on one core, less than what waking the other threads
#: costs on a busy machine (the p90 of a cached 8-light × 0.05 MP fit fell from 25 ms to 0.5 ms
#: with 7 other jobs on 2 cores, docs/benchmarks.md); the sums are the same, chunk for chunk.
SERIAL_VALUES = 1 << 22


@contextmanager
def one_thread(values: int):
    """numba's threads for a pass over ``values`` basis values: 1 below :data:`SERIAL_VALUES`
    (``numba.set_num_threads`` is per calling thread), else all."""
    if values >= SERIAL_VALUES:
        yield
        return
    before = nb.get_num_threads()
    nb.set_num_threads(1)
    try:
        yield
    finally:
        nb.set_num_threads(before)
