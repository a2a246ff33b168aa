"""The mixer's preview pyramid: the basis at every power-of-two reduction, as half floats.

The view never needs more pixels than the screen has (:func:`level_for`), so the mixer sums a
level of the pyramid, not the full-resolution basis. Level 0 is the stored basis; level ``k`` is
level 0 reduced ``k`` times by :func:`downsample`, a 2×2 box mean (edges replicated, so a level
of an odd size keeps its last row and column). Every level is computed in float32 from the
float32 level above it and rounded to half once, so its relative error against the exact
reduction is at most 2⁻¹¹ (the half rounding), whatever the level. Light adds linearly and the
box mean is linear, so a mix of level ``k`` equals level ``k`` of the full-resolution mix to that
rounding (tested in ``tests/mix/test_pyramid.py``).

The extra memory is a third of the half-float basis (¼ + ¹⁄₁₆ + …); building it reads the basis
once (in row blocks for a lazy space: then level 0 stays in the file).
"""
from __future__ import annotations

import math
import threading

import numba as nb
import numpy as np

from ..blocks import block_rows, block_share, is_lazy, read_threads, row_blocks
from ..budget import current_budget
from ..errors import InputError
from ..halfbits import kernel_view
from ..halfbits import to_f32 as _to_f32
from ..relight.kernel import tile_activity

__all__ = ["downsample", "level_shapes", "level_for", "check_region", "Pyramid",
           "MIN_LEVEL_SIZE", "REGION_CACHE_BYTES"]

#: The coarsest level is the first whose larger side is at most this many pixels.
MIN_LEVEL_SIZE = 64
#: Region copies kept per pyramid (a pan makes a new one; slider moves reuse it): at most this
#: many, and at most this many bytes beyond the newest.
_REGION_CACHE = 4
REGION_CACHE_BYTES = 1 << 30


def downsample(image) -> np.ndarray:
    """One 2×2 box reduction, the pyramid's filter (the reference the kernel is tested against).

    Parameters
    ----------
    image : (H, W, C) array_like
        Linear values.

    Returns
    -------
    (ceil(H/2), ceil(W/2), C) ndarray of float32
        ``((a + b) + (c + d)) · 0.25`` over each 2×2 block, with the last row and column
        replicated when ``H`` or ``W`` is odd (an edge pixel is the mean of the pixels it covers).
    """
    a = np.asarray(image, dtype=np.float32)
    if a.ndim != 3:
        raise InputError(f"downsample expects (H, W, C), got shape {a.shape}")
    H, W = a.shape[:2]
    if H % 2:
        a = np.concatenate([a, a[-1:]], axis=0)
    if W % 2:
        a = np.concatenate([a, a[:, -1:]], axis=1)
    top = a[0::2, 0::2] + a[0::2, 1::2]
    bottom = a[1::2, 0::2] + a[1::2, 1::2]
    return ((top + bottom) * np.float32(0.25)).astype(np.float32)


def level_shapes(height: int, width: int) -> list[tuple[int, int]]:
    """``(h, w)`` of every level, finest first, down to :data:`MIN_LEVEL_SIZE`."""
    shapes = [(int(height), int(width))]
    while max(shapes[-1]) > MIN_LEVEL_SIZE:
        h, w = shapes[-1]
        shapes.append(((h + 1) // 2, (w + 1) // 2))
    return shapes


def level_for(region_width: float, screen_width: float, n_levels: int) -> int:
    """The coarsest level that still has a pixel for every screen pixel of the view.

    Parameters
    ----------
    region_width : float
        Width of the viewed region in level-0 pixels.
    screen_width : float
        Width it is shown at, in device pixels.
    n_levels : int
    """
    if not (region_width > 0 and screen_width > 0):
        return 0
    k = int(math.floor(math.log2(max(region_width / screen_width, 1.0)) + 1e-9))
    return max(0, min(k, n_levels - 1))


@nb.njit(parallel=True, cache=True)
def _reduce_kernel(src, out, rowmax):  # pragma: no cover (compiled)
    # src (H, W, C) float32 or uint16 half bits; out (ceil(H/2), ceil(W/2), C) float32;
    # rowmax[y]: the largest |value| of the source rows that output row y reads (every source
    # value is read, so their maximum is the source's: no second pass for the overflow bound).
    H, W, C = src.shape
    h2, w2 = out.shape[0], out.shape[1]
    for y in nb.prange(h2):
        y0 = 2 * y
        y1 = min(y0 + 1, H - 1)
        m = np.float32(0.0)
        for x in range(w2):
            x0 = 2 * x
            x1 = min(x0 + 1, W - 1)
            for c in range(C):
                a = _to_f32(src[y0, x0, c])
                b = _to_f32(src[y0, x1, c])
                d = _to_f32(src[y1, x0, c])
                e = _to_f32(src[y1, x1, c])
                m = max(m, max(max(abs(a), abs(b)), max(abs(d), abs(e))))
                out[y, x, c] = ((a + b) + (d + e)) * np.float32(0.25)
        rowmax[y] = m


def _reduce(level: np.ndarray) -> tuple[np.ndarray, float]:
    """:func:`downsample` of one light (H, W, C) float32 or float16, compiled and threaded, and
    the largest |value| of ``level``."""
    H, W, C = level.shape
    out = np.empty(((H + 1) // 2, (W + 1) // 2, C), np.float32)
    rowmax = np.zeros(out.shape[0], np.float32)
    _reduce_kernel(kernel_view(np.ascontiguousarray(level)), out, rowmax)
    return out, float(rowmax.max()) if rowmax.size else 0.0


def check_region(shapes, level, region) -> tuple[int, int, int, int, int]:
    """Validate ``level`` (of the levels ``shapes``, :func:`level_shapes`) and ``region =
    (x, y, w, h)`` in that level's pixels (None: the whole level)."""
    n_levels = len(shapes)
    if isinstance(level, bool) or not isinstance(level, int) or not 0 <= level < n_levels:
        raise InputError(f"level must be an integer in 0…{n_levels - 1}, got {level!r}")
    lh, lw = shapes[level]
    if region is None:
        return level, 0, 0, lw, lh
    if (not isinstance(region, (list, tuple)) or len(region) != 4
            or not all(isinstance(v, int) and not isinstance(v, bool) for v in region)):
        raise InputError("region must be [x, y, width, height] in whole pixels of the level")
    x, y, w, h = region
    if w < 1 or h < 1 or x < 0 or y < 0 or x + w > lw or y + h > lh:
        raise InputError(f"region {list(region)} is outside level {level} ({lw}×{lh})")
    return level, x, y, w, h


class Pyramid:
    """Every level of a space's basis, and cached contiguous regions of them.

    Parameters
    ----------
    images : (N, H, W, C) ndarray of float16 or float32, or a lazy basis
        The basis (level 0; not copied). A lazy basis (``space.basis`` of a space opened by
        ``load_space``) is read once in row blocks to build the levels, and its level-0 regions
        are read from the file when asked for.

    Notes
    -----
    Levels ``k ≥ 1`` are float16 ``(N, h_k, w_k, C)`` arrays, built per light from a float32
    chain so each is rounded once. A *region* is a rectangle of one level copied contiguously
    with its tile-activity map, so the exact relight kernel (and WebGL) can read it directly;
    the last few are cached, so slider moves over a fixed view copy nothing.
    """

    def __init__(self, images: np.ndarray):
        if images.ndim != 4:
            raise InputError(f"a basis is (N, H, W, C), got shape {images.shape}")
        N, H, W, C = images.shape
        self.shapes = level_shapes(H, W)
        self.levels: list = [images]
        for h, w in self.shapes[1:]:
            self.levels.append(np.empty((N, h, w, C), np.float16))
        #: Largest |value| of each light at level 0 (the mixer's overflow bound).
        self.light_max = np.zeros(N)
        if is_lazy(images):
            self._build_streamed(images)
        else:
            for n in range(N):
                cur = images[n]
                if len(self.shapes) == 1:        # nothing to reduce: one pass for the maximum
                    self.light_max[n] = float(np.max(np.abs(cur.astype(np.float32)), initial=0))
                for k in range(1, len(self.shapes)):
                    cur, peak = _reduce(cur)     # float32, from the float32 level above
                    if k == 1:
                        self.light_max[n] = peak
                    self.levels[k][n] = cur      # rounded to half once
        self._regions: dict = {}
        self._order: list = []
        self._lock = threading.Lock()

    def _build_streamed(self, basis) -> None:
        """Levels 1… of a basis read in row blocks (a lazy space), equal to the in-memory build.

        Each block's rows go down the float32 chain; a level whose rows in a block are odd keeps
        its last row for the next block, so every 2×2 mean pairs the same rows as in memory.
        """
        N, H, W, C = basis.shape
        K = len(self.shapes)
        share = block_share(basis, current_budget(), 0.25)
        rows, _ = block_rows(basis, share)
        rows = max(2, rows - rows % 2)
        threads = read_threads(basis, share)      # the decoders block_rows sized the rows for
        carry = [[None] * N for _ in range(K)]    # carry[k][n]: a held row of level k, float32
        pos = np.zeros((K, N), np.int64)          # rows written per level and light
        for y0, y1, block in row_blocks(basis, rows, threads=threads):
            last = y1 == H
            for n in range(N):
                cur = block[n]
                if K == 1:
                    self.light_max[n] = max(self.light_max[n], float(
                        np.max(np.abs(cur.astype(np.float32)), initial=0)))
                for k in range(1, K):
                    held = carry[k - 1][n]
                    if held is not None:
                        cur = np.concatenate([held, cur.astype(np.float32)])
                        carry[k - 1][n] = None
                    if not last and cur.shape[0] % 2:
                        carry[k - 1][n] = cur[-1:].astype(np.float32)
                        cur = cur[:-1]
                    if cur.shape[0] == 0:
                        break
                    cur, peak = _reduce(np.ascontiguousarray(cur))
                    if k == 1:
                        self.light_max[n] = max(self.light_max[n], peak)
                    self.levels[k][n, pos[k, n]:pos[k, n] + cur.shape[0]] = cur
                    pos[k, n] += cur.shape[0]
            del block, cur                      # before the next block is read

    def level_array(self, k: int) -> np.ndarray:
        """Level ``k`` as an ndarray (level 0 of a lazy basis is read whole: the caller checks
        that it is small)."""
        lv = self.levels[k]
        return lv if isinstance(lv, np.ndarray) else self.region(k)[0]

    @property
    def n_levels(self) -> int:
        return len(self.shapes)

    def check_region(self, level: int, region) -> tuple[int, int, int, int, int]:
        """Validate ``level`` and ``region = (x, y, w, h)`` in that level's pixels."""
        return check_region(self.shapes, level, region)

    def region(self, level: int, region=None) -> tuple[np.ndarray, np.ndarray]:
        """The contiguous ``(N, h, w, C)`` block of a level region and its tile-activity map."""
        key = self.check_region(level, region)
        with self._lock:
            hit = self._regions.get(key)
            if hit is not None:
                return hit
        k, x, y, w, h = key
        full = (x, y, w, h) == (0, 0, self.shapes[k][1], self.shapes[k][0])
        if is_lazy(self.levels[k]):                # level 0 of a lazy basis: read the rows
            block = np.ascontiguousarray(self.levels[k].read_rows(y, y + h)[:, :, x:x + w])
        else:
            block = self.levels[k] if full else np.ascontiguousarray(
                self.levels[k][:, y:y + h, x:x + w])
        hit = (block, tile_activity(block))
        with self._lock:
            self._regions[key] = hit
            self._order.append(key)

            def held():
                return sum(self._regions[k][0].nbytes for k in self._order[:-1]
                           if self._regions[k][0] is not self.levels[k[0]])
            while len(self._order) > 1 and (len(self._order) > _REGION_CACHE
                                            or held() > REGION_CACHE_BYTES):
                self._regions.pop(self._order.pop(0), None)
        return hit

    def light_images(self, level: int, region=None) -> np.ndarray:
        """Every light over a level region, (N, h, w, C) float32 (the thumbnails)."""
        return self.region(level, region)[0].astype(np.float32)

    def light_means(self, level: int) -> np.ndarray:
        """Per-light band means over level ``level``: (N, C) float64."""
        lv = self.level_array(level).astype(np.float32)
        return lv.reshape(lv.shape[0], -1, lv.shape[-1]).mean(axis=1).astype(np.float64)

    @property
    def nbytes(self) -> int:
        """Bytes of levels 1 and coarser (level 0 is the space's own basis)."""
        return int(sum(lv.nbytes for lv in self.levels[1:]))
