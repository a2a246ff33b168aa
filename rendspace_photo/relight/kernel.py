"""The weighted-sum kernel: ``out = Σ_n W_n · B_n`` over a basis, chunked, threaded, tile-skipping.

The basis ``B`` is ``(N, H, W, C)`` float32 or float16. The kernels walk the image in tiles of
contiguous pixels, spread over threads. Scalar weights and per-band weights on other band
counts than 3 take kernels in which blocks of 96 values live in L1 cache and take the
contributions of the lights four at a time (four input streams per pass keep the memory system
busy), then are written once — scalars held in registers, or a weight row replicated along the
block. On RGB, 3×3 matrix weights take every value where it lies into three rotated
accumulators, nine 8-lane vectors per run of 8 pixels held in registers over the lights,
un-rotated once per run (:mod:`._rot3`): three multiply-adds a value, no shuffle per light;
RGB triples (and colour temperatures) take the same run loop with one rotation. These kernels
sweep a tile once per group of 8 lights, the sums so far kept between groups (the output's
block, or the runs' accumulators, in cache): however many lights there are, no more than 8
streams are read at once, few enough for the hardware prefetchers to follow, and the sums are
the same, bit for bit, as in one sweep of every light (measured: 1.1–3× the throughput of one
sweep from 16 to 145 lights; ``rendspace bench``, ``many lights`` rows). Other matrix weights
(M×N): each light's tile is de-interleaved into band planes in L2 cache and the M × C
multiply-adds run over contiguous pixels. Nothing of size ``N × H × W`` is ever allocated: the
memory beyond the output is at most a few tile-sized planes per thread.

Half-float bases are converted in the kernel with the CPU's ``vcvtph2ps`` (F16C) instruction,
emitted through an LLVM ``fpext half → float``, so half storage reads half the bytes at nearly the
same throughput per byte (numpy's own float16 conversion runs at ~1 GB/s on these machines).

Work a scene does not need is skipped: lights whose weight is zero, and for each tile the lights
that are exactly zero there (a spot lamp lights only part of the room); see :func:`tile_activity`.

Accumulation is in float32; with ``N`` lights the relative error against a float64 reference is
below ``N · 2⁻²⁴`` of the output's magnitude (measured by ``rendspace bench``).
"""
from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..errors import ShapeError
from ..halfbits import kernel_view
from ..halfbits import to_f32 as _to_f32
from ._jit import CACHE as _CACHE
from ._jit import FASTMATH as _FASTMATH
from ._jit import active_lights as _active_lights
from ._rot3 import STREAM_VALUES, diagonal_weights, rotated_weights
from ._rot3 import rgb3_kernel as _rgb3_kernel

__all__ = ["weighted_sum", "tile_activity", "tile_layout", "TILE_PIXELS"]

#: Pixels per tile: the granularity of tile skipping.
TILE_PIXELS = 2048
#: Values per inner block (its float32 accumulator stays in L1 cache).
_BLOCK = 96
#: Lights streamed at once: a tile is swept once per group of this many lights, so that the
#: hardware prefetchers follow every stream whatever the light count (`rendspace bench`,
#: ``relight many lights``); a multiple of 4, so the sums are those of one pass over all lights.
_GROUP = 8


def tile_layout(n_bands: int, n_values: int) -> tuple[int, int]:
    """Tile size (in values) and tile count for images of ``n_values`` values and ``n_bands`` bands.

    Returns
    -------
    tile, n_tiles : int
        ``tile`` is a multiple of ``n_bands`` (whole pixels) and of the 96-value block, and holds
        at least :data:`TILE_PIXELS` pixels.
    """
    C = int(n_bands)
    unit = C * _BLOCK // math.gcd(C, _BLOCK)
    tile = unit * max(1, -(-TILE_PIXELS * C // unit))
    return tile, max(1, -(-int(n_values) // tile))


@nb.njit(parallel=True, cache=_CACHE)
def _activity_pairs(B, mask, tile, pairs, act):
    """Scan the (light, tile) ``pairs`` whose end values are zero; mark those with any non-zero."""
    L = B.shape[1]
    for k in nb.prange(pairs.shape[0]):
        n = pairs[k, 0]
        t = pairs[k, 1]
        row = B[n]
        hit = False
        for j in range(t * tile, min(L, (t + 1) * tile)):
            if row[j] & mask:
                hit = True
                break
        act[n, t] = hit


def tile_activity(images: np.ndarray) -> np.ndarray:
    """Which tiles of which lights hold any non-zero value.

    The first and last value of every (light, tile) are looked at together (one vectorised
    gather): a pair with either non-zero is active without reading the tile. Only the others —
    tiles that begin and end dark — are scanned, in parallel, until their first non-zero value.
    A dense basis thus costs microseconds, a basis of spot lights one read of its dark tiles.

    Parameters
    ----------
    images : (N, H, W, C) ndarray of float32 or float16

    Returns
    -------
    (N, n_tiles) ndarray of bool
        ``False`` where light ``n`` is exactly zero (±0) over tile ``t`` (see :func:`tile_layout`),
        so the kernel can skip it there.
    """
    N = images.shape[0]
    flat = np.ascontiguousarray(images).reshape(N, -1)
    tile, n_tiles = tile_layout(images.shape[-1], flat.shape[1])
    mask: np.unsignedinteger   # the bits below the sign, as wide as the values
    if flat.dtype == np.float16:
        bits, mask = flat.view(np.uint16), np.uint16(0x7FFF)
    else:
        bits, mask = flat.view(np.uint32), np.uint32(0x7FFFFFFF)
    L = bits.shape[1]
    if L == 0:
        return np.zeros((N, n_tiles), np.bool_)
    starts = np.arange(n_tiles) * tile
    ends = np.minimum(starts + tile, L) - 1
    act = ((bits[:, starts] & mask) != 0) | ((bits[:, ends] & mask) != 0)
    todo = np.argwhere(~act)
    if todo.size:
        _activity_pairs(bits, mask, tile, np.ascontiguousarray(todo, np.int64), act)
    return act


#: :func:`_weight_form` flags.
_DIAGONAL, _SCALAR, _ALL_LIT = 1, 2, 4


@nb.njit(cache=_CACHE)
def _weight_form(Wt, live):
    """What :func:`weighted_sum` needs to know of its ``(N, M, C)`` float64 weights, in one pass.

    ``live[n]`` is set where light ``n``'s matrix has a non-zero entry. Returns ``-1`` if any
    entry is not finite, else the flags :data:`_DIAGONAL` (``M == C`` and every off-diagonal
    entry rounds to zero in float32), :data:`_SCALAR` (diagonal, and each light's diagonal
    entries equal in float32) and :data:`_ALL_LIT` (every ``live``). A dozen numpy calls did this
    in 20–40 µs, as long as BLAS takes for a 16-light 0.01 MP image (``rendspace bench``,
    ``scalar 16×0.01MP``).
    """
    N, M, C = Wt.shape
    diagonal = M == C
    scalar = diagonal
    all_lit = True
    for n in range(N):
        lit = False
        d0 = np.float32(Wt[n, 0, 0]) if M and C else np.float32(0.0)
        for m in range(M):
            for c in range(C):
                x = Wt[n, m, c]
                if not np.isfinite(x):
                    return -1
                if x != 0.0:
                    lit = True
                x32 = np.float32(x)
                if m != c and x32 != 0:
                    diagonal = False
                elif m == c and x32 != d0:
                    scalar = False
        live[n] = lit
        all_lit = all_lit and lit
    return (_DIAGONAL * diagonal + _SCALAR * (diagonal and scalar)
            + _ALL_LIT * all_lit)


@nb.njit(inline="always")
def _start_block(acc, dst, g0):
    """A block's accumulator: zero for the first group of lights, else the sum so far."""
    if g0 == 0:
        for k in range(acc.shape[0]):
            acc[k] = 0.0
    else:
        for k in range(acc.shape[0]):
            acc[k] = dst[k]


@nb.njit(parallel=True, fastmath=_FASTMATH, cache=_CACHE)
def _scalar_kernel(B, ws, active, tile, group, out):
    """out[j] = Σ_n ws[n] · B[n, j] (one scalar per light, held in a register)."""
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
                    a, b = B[idx[i], base:base + _BLOCK], B[idx[i + 1], base:base + _BLOCK]
                    c, d = B[idx[i + 2], base:base + _BLOCK], B[idx[i + 3], base:base + _BLOCK]
                    wa, wb, wc, wd = ws[idx[i]], ws[idx[i + 1]], ws[idx[i + 2]], ws[idx[i + 3]]
                    for k in range(_BLOCK):
                        acc[k] += ((wa * _to_f32(a[k]) + wb * _to_f32(b[k]))
                                   + (wc * _to_f32(c[k]) + wd * _to_f32(d[k])))
                    i += 4
                while i < g1:
                    a = B[idx[i], base:base + _BLOCK]
                    wa = ws[idx[i]]
                    for k in range(_BLOCK):
                        acc[k] += wa * _to_f32(a[k])
                    i += 1
                for k in range(_BLOCK):
                    dst[k] = acc[k]
        for j in range(j0 + (n_full if m else 0) * _BLOCK, j1):  # tail, or a tile with no light
            v = np.float32(0.0)
            for i in range(m):
                v += ws[idx[i]] * _to_f32(B[idx[i], j])
            out[j] = v


@nb.njit(parallel=True, fastmath=_FASTMATH, cache=_CACHE)
def _diag_kernel(B, wrep, active, C, tile, group, out):
    """out[j] = Σ_n d[n, j % C] · B[n, j] with ``wrep[n, i] = d[n, i % C]`` (per-band weights).

    Inner loops index 1-D contiguous slices only: that is what lets LLVM vectorise them.
    """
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
                ph = base % C
                dst = out[base:base + _BLOCK]
                _start_block(acc, dst, g0)
                i = g0
                while i + 4 <= g1:
                    a, b = B[idx[i], base:base + _BLOCK], B[idx[i + 1], base:base + _BLOCK]
                    c, d = B[idx[i + 2], base:base + _BLOCK], B[idx[i + 3], base:base + _BLOCK]
                    wa = wrep[idx[i], ph:ph + _BLOCK]
                    wb = wrep[idx[i + 1], ph:ph + _BLOCK]
                    wc = wrep[idx[i + 2], ph:ph + _BLOCK]
                    wd = wrep[idx[i + 3], ph:ph + _BLOCK]
                    for k in range(_BLOCK):
                        acc[k] += ((wa[k] * _to_f32(a[k]) + wb[k] * _to_f32(b[k]))
                                   + (wc[k] * _to_f32(c[k]) + wd[k] * _to_f32(d[k])))
                    i += 4
                while i < g1:
                    a = B[idx[i], base:base + _BLOCK]
                    wa = wrep[idx[i], ph:ph + _BLOCK]
                    for k in range(_BLOCK):
                        acc[k] += wa[k] * _to_f32(a[k])
                    i += 1
                for k in range(_BLOCK):
                    dst[k] = acc[k]
        for j in range(j0 + (n_full if m else 0) * _BLOCK, j1):  # tail, or a tile with no light
            v = np.float32(0.0)
            for i in range(m):
                v += wrep[idx[i], j % C] * _to_f32(B[idx[i], j])
            out[j] = v


@nb.njit(parallel=True, fastmath=_FASTMATH, cache=_CACHE)
def _matrix_kernel(B, W, active, C, tile, out):
    """out[p, m] = Σ_n Σ_c W[n, m·C + c] · B[n, p·C + c] (general (M, C) module weights).

    Each light's tile is converted and de-interleaved into planes (one per band, in L2 cache) so
    that the M × C multiply-adds run over contiguous pixels; the result is interleaved once.
    """
    N, L = B.shape
    MC = W.shape[1]
    M = MC // C
    n_tiles = active.shape[1]
    for t in nb.prange(n_tiles):
        j0 = t * tile
        j1 = min(L, j0 + tile)
        p0 = j0 // C
        n_px = (j1 - j0) // C
        bp = n_px
        acc = np.zeros((M, n_px), np.float32)
        sc = np.empty(bp * C, np.float32)
        pl = np.empty((C, bp), np.float32)
        for n in range(N):
            if not active[n, t]:
                continue
            Wn = W[n]
            for pb in range(0, n_px, bp):
                npb = min(bp, n_px - pb)
                src = B[n, j0 + pb * C:j0 + (pb + npb) * C]
                for k in range(npb * C):
                    sc[k] = _to_f32(src[k])
                for c in range(C):
                    plc = pl[c]
                    for p in range(npb):
                        plc[p] = sc[p * C + c]
                for mm in range(M):
                    am = acc[mm, pb:pb + npb]
                    for c in range(C):
                        w = Wn[mm * C + c]
                        if w != 0:
                            plc = pl[c]
                            for p in range(npb):
                                am[p] += w * plc[p]
        dst = out[p0 * M:(p0 + n_px) * M]
        for p in range(n_px):
            for mm in range(M):
                dst[p * M + mm] = acc[mm, p]


def _as_kernel_input(images: np.ndarray) -> np.ndarray:
    if images.ndim != 4:
        raise ShapeError("basis must be (N, H, W, C)", expected="(N, H, W, C)",
                         actual=images.shape)
    if images.dtype not in (np.float32, np.float16):
        raise ShapeError("basis must be float32 or float16", expected="float32|float16",
                         actual=str(images.dtype))
    flat = np.ascontiguousarray(images).reshape(images.shape[0], -1)
    return kernel_view(flat)


def weighted_sum(
    images: np.ndarray,
    weights: np.ndarray,
    *,
    activity: np.ndarray | None = None,
    out: np.ndarray | None = None,
) -> np.ndarray:
    """Relit image ``Σ_n W_n · B_n`` (paper eq. 4 over the ring of matrices, §5.3).

    Parameters
    ----------
    images : (N, H, W, C) ndarray of float32 or float16
        The basis, linear.
    weights : (N, M, C) array_like
        One ``(M, C)`` matrix per light; scalars and RGB triples are (scaled) diagonal matrices
        and take a faster per-band path.
    activity : (N, n_tiles) ndarray of bool, optional
        From :func:`tile_activity`; tiles marked ``False`` are skipped for that light. It must
        describe ``images`` exactly (a stale map gives wrong results).
    out : (H, W, M) ndarray of float32, optional
        Where to write the result.

    Returns
    -------
    (H, W, M) ndarray of float32
    """
    B = _as_kernel_input(images)
    N, H, Wd, C = images.shape
    Wt = np.ascontiguousarray(weights, dtype=np.float64)
    if Wt.ndim != 3 or Wt.shape[0] != N or Wt.shape[2] != C:
        raise ShapeError("weights must be (N, M, C)", expected=(N, "M", C), actual=Wt.shape)
    if not Wt.flags.writeable:
        Wt = Wt.copy()                    # the one specialisation `rendspace warmup` compiles
    live = np.empty(N, np.bool_)
    form = _weight_form(Wt, live)
    if form < 0:
        raise ShapeError("weights must be finite", expected="finite", actual="NaN/Inf")
    M = Wt.shape[1]
    tile, n_tiles = -1, -1
    if activity is None:
        every = bool(form & _ALL_LIT)     # every light everywhere: the map is built only if used
        active = None
    else:
        tile, n_tiles = tile_layout(C, B.shape[1])
        if activity.shape != (N, n_tiles):
            raise ShapeError("activity map does not match the basis", expected=(N, n_tiles),
                             actual=activity.shape)
        active = np.asarray(activity, dtype=np.bool_) & live[:, None]   # a new array
        every = bool(active.all())
    if out is None:
        out = np.empty((H, Wd, M), np.float32)
    elif out.shape != (H, Wd, M) or out.dtype != np.float32 or not out.flags.c_contiguous:
        raise ShapeError("out must be C-contiguous float32", expected=(H, Wd, M),
                         actual=(out.shape, str(out.dtype)))
    flat_out = out.reshape(-1)
    diagonal, scalar = bool(form & _DIAGONAL), bool(form & _SCALAR)
    if scalar and B.dtype == np.float32 and every:
        # every light everywhere on float32: BLAS sgemv is the same read of the basis, and it
        # starts no thread pool for a small image (`rendspace bench`, scalar rows); as in the
        # numba kernels, an overflow is the caller's check
        with np.errstate(over="ignore", invalid="ignore"):
            np.dot(Wt[:, 0, 0].astype(np.float32), B, out=flat_out)
        return out
    if tile < 0:
        tile, n_tiles = tile_layout(C, B.shape[1])
    W32 = Wt.astype(np.float32)
    if diagonal:
        d = np.ascontiguousarray(W32.reshape(N, C * C)[:, ::C + 1])     # (N, C) diagonals
    if active is None:
        active = np.repeat(live[:, None], n_tiles, axis=1)
    stream = int(flat_out.size >= STREAM_VALUES)   # larger than the caches: non-temporal stores
    if scalar:
        # scalars: one register per light, tiles skipped (figures in `rendspace bench`)
        _scalar_kernel(B, np.ascontiguousarray(d[:, 0]), active, tile, _GROUP, flat_out)
    elif diagonal and C == 3:
        # RGB triples: period-3 weight rows against runs of 8 pixels (`rendspace bench`)
        _rgb3_kernel(B, diagonal_weights(d), 1, active, tile, _GROUP, flat_out, stream)
    elif diagonal:
        reps = -(-(_BLOCK + C) // C)
        wrep = np.ascontiguousarray(np.tile(d, (1, reps)))  # wrep[n, i] = d[n, i % C]
        _diag_kernel(B, wrep, active, C, tile, _GROUP, flat_out)
    elif M == C == 3:
        # 3×3 on RGB: rotated accumulators, three multiply-adds a value (`rendspace bench`)
        _rgb3_kernel(B, rotated_weights(W32.reshape(N, 9)), 3, active, tile, _GROUP, flat_out,
                     stream)
    else:
        _matrix_kernel(B, np.ascontiguousarray(W32.reshape(N, M * C)), active, C, tile, flat_out)
    return out
