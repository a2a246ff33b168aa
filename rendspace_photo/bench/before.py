"""The relight kernels as they were before issue 13's changes, kept for the bench's "before" rows.

``rendspace bench`` (entry ``relight``) times each of these beside the kernel that replaced it,
in the same run: the general M×N kernel on 3×3 weights, the stride-3 3×3 kernel, and the RGB
kernels (weights per pixel group on float32, the replicated row on half) that the run loop of
:mod:`rendspace_photo.relight._rot3` replaced. The two compiled ones are copies of the kernels
as they were (``kernel.py`` at ``d7a0ba7``), not maintained code paths.
"""
from __future__ import annotations

import numba as nb
import numpy as np

from ..halfbits import to_f32 as _to_f32
from ..relight.kernel import _BLOCK, _CACHE, _FASTMATH, _active_lights, _start_block

__all__ = ["general_matrix", "stride3", "rgb_before"]


def general_matrix(B, Wt, out):
    """The M×N matrix kernel on any weights (the 3×3 path before its own kernel)."""
    from ..relight.kernel import _as_kernel_input, _matrix_kernel, tile_layout

    Bk = _as_kernel_input(B)
    N, C = B.shape[0], B.shape[-1]
    tile, n_tiles = tile_layout(C, Bk.shape[1])
    W = np.ascontiguousarray(np.asarray(Wt, np.float32).reshape(N, -1))
    _matrix_kernel(Bk, W, np.ones((N, n_tiles), np.bool_), C, tile, out.reshape(-1))
    return out


@nb.njit(parallel=True, fastmath=_FASTMATH, cache=_CACHE)
def _stride3_kernel(B, W9, active, tile, group, out):
    """The 3×3 kernel before the rotated accumulators (for its bench row): out[3p + m] =
    Σ_n Σ_c W9[n, 3m + c] · B[n, 3p + c].

    Per block of 32 pixels the band values are read straight from the interleaved basis (LLVM
    vectorises the stride-3 loads with shuffles), the nine weights of a light are scalars held
    in registers, and two lights are taken per pass into three band accumulators of 32 values
    in L1 cache, interleaved into the output once per block.
    """
    N, L = B.shape
    P = _BLOCK // 3
    for t in nb.prange(active.shape[1]):
        idx = np.empty(N, np.int64)
        m = _active_lights(active, t, idx)
        j0 = t * tile
        j1 = min(L, j0 + tile)
        a0 = np.zeros(P, np.float32)
        a1 = np.zeros(P, np.float32)
        a2 = np.zeros(P, np.float32)
        n_full = (j1 - j0) // _BLOCK
        for g0 in range(0, m if n_full else 0, group):  # a few light streams at once
            g1 = min(m, g0 + group)
            for q in range(n_full):
                base = j0 + q * _BLOCK
                dst = out[base:base + _BLOCK]
                if g0 == 0:
                    for p in range(P):
                        a0[p] = 0.0
                        a1[p] = 0.0
                        a2[p] = 0.0
                else:
                    for p in range(P):
                        a0[p] = dst[3 * p]
                        a1[p] = dst[3 * p + 1]
                        a2[p] = dst[3 * p + 2]
                i = g0
                while i + 2 <= g1:
                    na, nb_ = idx[i], idx[i + 1]
                    x = B[na, base:base + _BLOCK]
                    y = B[nb_, base:base + _BLOCK]
                    wa = W9[na]
                    wb = W9[nb_]
                    xa0, xa1, xa2, xa3, xa4, xa5, xa6, xa7, xa8 = (
                        wa[0], wa[1], wa[2], wa[3], wa[4], wa[5], wa[6], wa[7], wa[8])
                    yb0, yb1, yb2, yb3, yb4, yb5, yb6, yb7, yb8 = (
                        wb[0], wb[1], wb[2], wb[3], wb[4], wb[5], wb[6], wb[7], wb[8])
                    for p in range(P):
                        r = _to_f32(x[3 * p])
                        g = _to_f32(x[3 * p + 1])
                        b = _to_f32(x[3 * p + 2])
                        r2 = _to_f32(y[3 * p])
                        g2 = _to_f32(y[3 * p + 1])
                        b2 = _to_f32(y[3 * p + 2])
                        a0[p] += (xa0 * r + xa1 * g + xa2 * b) + (yb0 * r2 + yb1 * g2 + yb2 * b2)
                        a1[p] += (xa3 * r + xa4 * g + xa5 * b) + (yb3 * r2 + yb4 * g2 + yb5 * b2)
                        a2[p] += (xa6 * r + xa7 * g + xa8 * b) + (yb6 * r2 + yb7 * g2 + yb8 * b2)
                    i += 2
                while i < g1:
                    na = idx[i]
                    x = B[na, base:base + _BLOCK]
                    wa = W9[na]
                    xa0, xa1, xa2, xa3, xa4, xa5, xa6, xa7, xa8 = (
                        wa[0], wa[1], wa[2], wa[3], wa[4], wa[5], wa[6], wa[7], wa[8])
                    for p in range(P):
                        r = _to_f32(x[3 * p])
                        g = _to_f32(x[3 * p + 1])
                        b = _to_f32(x[3 * p + 2])
                        a0[p] += xa0 * r + xa1 * g + xa2 * b
                        a1[p] += xa3 * r + xa4 * g + xa5 * b
                        a2[p] += xa6 * r + xa7 * g + xa8 * b
                    i += 1
                for p in range(P):
                    dst[3 * p] = a0[p]
                    dst[3 * p + 1] = a1[p]
                    dst[3 * p + 2] = a2[p]
        for j in range(j0 + (n_full if m else 0) * _BLOCK, j1):  # tail, or a tile with no light
            p3 = j - j % 3
            mm = j % 3
            v = np.float32(0.0)
            for i in range(m):
                n = idx[i]
                for c in range(3):
                    v += W9[n, 3 * mm + c] * _to_f32(B[n, p3 + c])
            out[j] = v


@nb.njit(parallel=True, fastmath=_FASTMATH, cache=_CACHE)
def _rgb_group_kernel(B, w3, active, tile, group, out):
    """The float32 RGB kernel before the runs of 8 pixels (for its bench row): out[3p + c] =
    Σ_n w3[n, c] · B[n, 3p + c], weights read per pixel group."""
    N, L = B.shape
    for t in nb.prange(active.shape[1]):
        idx = np.empty(N, np.int64)
        m = _active_lights(active, t, idx)
        j0 = t * tile
        j1 = min(L, j0 + tile)
        acc = np.zeros(_BLOCK, np.float32)
        n_full = (j1 - j0) // _BLOCK
        for g0 in range(0, m if n_full else 0, group):  # a few light streams at once
            g1 = min(m, g0 + group)
            for q in range(n_full):
                base = j0 + q * _BLOCK
                dst = out[base:base + _BLOCK]
                _start_block(acc, dst, g0)
                i = g0
                while i + 4 <= g1:
                    na, nb_, nc, nd = idx[i], idx[i + 1], idx[i + 2], idx[i + 3]
                    a, b = B[na, base:base + _BLOCK], B[nb_, base:base + _BLOCK]
                    c, d = B[nc, base:base + _BLOCK], B[nd, base:base + _BLOCK]
                    for p in range(_BLOCK // 3):
                        for ch in range(3):
                            k = 3 * p + ch
                            acc[k] += ((w3[na, ch] * _to_f32(a[k]) + w3[nb_, ch] * _to_f32(b[k]))
                                       + (w3[nc, ch] * _to_f32(c[k]) + w3[nd, ch] * _to_f32(d[k])))
                    i += 4
                while i < g1:
                    na = idx[i]
                    a = B[na, base:base + _BLOCK]
                    for p in range(_BLOCK // 3):
                        for ch in range(3):
                            k = 3 * p + ch
                            acc[k] += w3[na, ch] * _to_f32(a[k])
                    i += 1
                for k in range(_BLOCK):
                    dst[k] = acc[k]
        for j in range(j0 + (n_full if m else 0) * _BLOCK, j1):
            v = np.float32(0.0)
            for i in range(m):
                v += w3[idx[i], j % 3] * _to_f32(B[idx[i], j])
            out[j] = v


def rgb_before(B, w, out):
    """The RGB path before the runs of 8 pixels: weights per pixel group on float32, the
    replicated weight row (the per-band kernel) on half."""
    from ..relight.kernel import _GROUP, _as_kernel_input, _diag_kernel, tile_layout

    Bk = _as_kernel_input(B)
    N = B.shape[0]
    tile, n_tiles = tile_layout(3, Bk.shape[1])
    act = np.ones((N, n_tiles), np.bool_)
    d = np.ascontiguousarray(w, np.float32)
    if B.dtype == np.float32:
        _rgb_group_kernel(Bk, d, act, tile, _GROUP, out.reshape(-1))
    else:
        wrep = np.ascontiguousarray(np.tile(d, (1, -(-(_BLOCK + 3) // 3))))
        _diag_kernel(Bk, wrep, act, 3, tile, _GROUP, out.reshape(-1))
    return out


def stride3(B, Wt, out):
    """The stride-3 3×3 kernel (the 3×3 path before the rotated accumulators)."""
    from ..relight.kernel import _GROUP, _as_kernel_input, tile_layout

    Bk = _as_kernel_input(B)
    N = B.shape[0]
    tile, n_tiles = tile_layout(3, Bk.shape[1])
    W9 = np.ascontiguousarray(np.asarray(Wt, np.float32).reshape(N, 9))
    _stride3_kernel(Bk, W9, np.ones((N, n_tiles), np.bool_), tile, _GROUP, out.reshape(-1))
    return out
