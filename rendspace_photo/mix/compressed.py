"""The mixer's preview pyramid of a compressed space: the components, not the lights.

A compressed space (:mod:`rendspace_photo.io.compressed`) stores per tile ``t`` (a band of rows
``y0 … y1 − 1``) the ``k_t`` component images ``U_t`` and the ``N × k_t`` factor ``V_t``; its
basis is ``B_n = Σ_t M_t Σ_j V_t[n, j] U_{t,j}`` with ``M_t`` the mask of the tile's rows. The
pyramid's reduction ``D`` (:func:`.pyramid.downsample`, a 2×2 box mean with the last row and
column replicated) is linear, so level ``k`` of a mix with weights ``W`` is

.. math::  D^k\\Big(\\sum_n W_n B_n\\Big) = \\sum_t \\sum_j W'_{t,j}\\, D^k(M_t U_{t,j}),
           \\qquad W'_t = V_t^{\\mathsf T} W \\;(k_t × M × C)

— a ``k_t``-term weighted sum per tile over that tile's reduced, masked components
(:class:`CompressedPyramid`), so a pyramid holds ``k_max`` images per level instead of ``N`` and a
slider move costs the projection ``N → k_t`` per tile (a few µs) plus ``Σ_t k_t`` image reads,
not ``N``. ``D^k(M_t U_t)`` is non-zero only on the level's rows that meet the tile (one more row
where a 2×2 block straddles a tile boundary, from level 6 on for 32-row tiles): those *pieces* of
adjacent tiles overlap by a row, and their sums add there. Each piece is computed in float32
from the float32 piece above it and rounded to half once, as :class:`.pyramid.Pyramid` does for a
light, so a mix equals the reduction of the full-resolution mix of the components to the half
rounding of the components (2⁻¹¹ relative per term).
"""
from __future__ import annotations

import threading

import numpy as np

from ..budget import require
from ..relight.kernel import tile_activity, weighted_sum
from .pyramid import _REGION_CACHE, REGION_CACHE_BYTES, _reduce, check_region, level_shapes

__all__ = ["CompressedPyramid", "is_compressed_basis"]


def is_compressed_basis(basis) -> bool:
    """True for the basis of a compressed space (:class:`~rendspace_photo.io.compressed.
    CompressedBasis`)."""
    return bool(getattr(basis, "is_compressed", False))


def _halve_rows(piece: np.ndarray, a: int, h: int) -> tuple[np.ndarray, int]:
    """One reduction of a masked piece: rows ``a … a + len − 1`` of a level of ``h`` rows, zero
    elsewhere (the other tiles' rows), (k, rows, w, C) float32 → the piece of the next level and
    its first row.

    A 2×2 block that pairs a row of the piece with one outside it (``a`` odd, or the end odd
    before the last row) pairs it with a zero row; the level's last row, when ``h`` is odd, is
    paired with itself (the replicated edge of :func:`.pyramid.downsample`).
    """
    k, r, w, C = piece.shape
    b = a + r
    top = a % 2
    if b % 2 and b == h:                            # the level's odd last row: replicated
        bottom = piece[:, -1:]
    elif b % 2:
        bottom = np.zeros((k, 1, w, C), np.float32)
    else:
        bottom = None
    parts = ([np.zeros((k, 1, w, C), np.float32)] if top else []) + [piece] + (
        [bottom] if bottom is not None else [])
    full = np.concatenate(parts, axis=1) if len(parts) > 1 else piece
    out = [_reduce(np.ascontiguousarray(full[j]))[0] for j in range(k)]
    return (np.stack(out) if out else np.zeros((0, full.shape[1] // 2, (w + 1) // 2, C),
                                               np.float32)), a // 2


class CompressedPyramid:
    """Every level of a compressed space's components, per tile, and cached regions of them.

    Parameters
    ----------
    cb : CompressedBasis
        ``space.compressed``; its components are read once, one tile at a time, to build levels
        1 and coarser (float16, ``k_t`` images per tile), and its level-0 regions are read from
        the file when asked for.

    Attributes
    ----------
    shapes : list of (h, w)
        As :class:`.pyramid.Pyramid`: the level sizes, finest first.
    pieces : list (levels) of list (tiles) of (first row, (k_t, rows, w, C) float16)
        Levels 1…; level 0's entries hold no array (read on demand).
    light_max : (N,) float64
        An upper bound of every light's largest |value| at level 0 (``max_t Σ_j |V_t[n, j]| ·
        max|U_{t,j}|``), the mixer's overflow bound.
    """

    def __init__(self, cb):
        N, H, W, C = cb.shape
        self.cb = cb
        self.shapes = level_shapes(H, W)
        K = len(self.shapes)
        level_values = sum(h * w for h, w in self.shapes[1:]) * C
        require(f"the mixer's pyramid of the compressed {N} lights × {W}×{H} px",
                int(level_values * cb.kmax * 2 * 1.1),
                4 * cb.kmax * cb.tile_rows * W * C * 3, held_name="its levels",
                advice="a space compressed to a lower rank")
        self.pieces: list[list] = [[(y0, None) for y0, _ in cb.tiles]]
        self.pieces += [[] for _ in range(1, K)]
        self.light_max = np.zeros(N)
        self.comp_max = []                          # per tile: (k_t,) largest |U_{t,j}|
        with cb.opened() as inp:
            for t, (y0, y1) in enumerate(cb.tiles):
                k = int(cb.ranks[t])
                cur = cb.read_components(y0, y1, k, inp=inp)             # float32
                peak = np.abs(cur).reshape(k, -1).max(axis=1) if k else np.zeros(0)
                self.comp_max.append(peak)
                if k:
                    self.light_max = np.maximum(self.light_max, np.abs(cb.V[t]) @ peak)
                a = y0
                for lv in range(1, K):
                    cur, a = _halve_rows(cur, a, self.shapes[lv - 1][0])
                    self.pieces[lv].append((a, cur.astype(np.float16)))
                del cur
        self._regions: dict = {}
        self._order: list = []
        self._lock = threading.Lock()

    @property
    def n_levels(self) -> int:
        return len(self.shapes)

    def max_slots(self, level: int) -> int:
        """The most pieces of a level that share a row: the slots of the WebGL factors of any
        region of it (:meth:`.session.MixSession.factors` packs pieces first-fit in row order,
        which for intervals uses no more slots than the most that overlap)."""
        if level == 0:
            return int(bool((np.asarray(self.cb.ranks) > 0).any()))   # tiles are row bands
        edges = sorted(e for a, P in self.pieces[level] if P.shape[0]
                       for e in ((a + P.shape[1], -1), (a, 1)))      # an end before a start
        most = cur = 0
        for _, step in edges:
            cur += step
            most = max(most, cur)
        return most

    @property
    def nbytes(self) -> int:
        """Bytes of levels 1 and coarser."""
        return int(sum(p.nbytes for lv in self.pieces[1:] for _, p in lv))

    def check_region(self, level: int, region) -> tuple[int, int, int, int, int]:
        """Validate ``level`` and ``region = (x, y, w, h)`` (:func:`.pyramid.check_region`)."""
        return check_region(self.shapes, level, region)

    def region(self, level: int, region=None) -> list[tuple[int, int, np.ndarray, np.ndarray]]:
        """The pieces of a level region: ``(tile, first row in the region, (k_t, rows, w, C)
        contiguous components, tile-activity map)`` for every tile with rows in it (cached)."""
        key = check_region(self.shapes, level, region)
        with self._lock:
            hit = self._regions.get(key)
            if hit is not None:
                return hit
        k, x, y, w, h = key
        out = []
        cb = self.cb
        if k == 0:
            with cb.opened() as inp:
                for t, a, b in cb.tiles_in(y, y + h):
                    U = cb.read_components(a, b, int(cb.ranks[t]), inp=inp, as_stored=True)
                    U = np.ascontiguousarray(U[:, :, x:x + w])
                    if U.shape[0]:
                        out.append((t, a - y, U, tile_activity(U)))
        else:
            for t, (a, P) in enumerate(self.pieces[k]):
                r0, r1 = max(a, y), min(a + P.shape[1], y + h)
                if r0 < r1 and P.shape[0]:
                    U = np.ascontiguousarray(P[:, r0 - a:r1 - a, x:x + w])
                    out.append((t, r0 - y, U, tile_activity(U)))
        with self._lock:
            self._regions[key] = out
            self._order.append(key)

            def held():
                return sum(U.nbytes for key_ in self._order[:-1]
                           for _, _, U, _ in self._regions[key_])
            while len(self._order) > 1 and (len(self._order) > _REGION_CACHE
                                            or held() > REGION_CACHE_BYTES):
                self._regions.pop(self._order.pop(0), None)
        return out

    def projected(self, W) -> list[np.ndarray]:
        """``W'_t = V_tᵀ W`` per tile: (N, M, C) weights → (k_t, M, C) float64 each."""
        W = np.asarray(W, dtype=np.float64)
        return [np.tensordot(V.T, W, axes=1) for V in self.cb.V]

    def mix(self, level: int, region, W) -> np.ndarray:
        """``Σ_t Σ_j W'_{t,j} D^k(M_t U_{t,j})`` over a level region: (h, w, M) float32.

        Each piece is summed by the relight kernel (:func:`~rendspace_photo.relight.weighted_sum`,
        float32, its activity map); overlapping rows of adjacent pieces add.
        """
        k, x, y, w, h = check_region(self.shapes, level, region)
        Wp = self.projected(W)
        M = Wp[0].shape[1] if Wp else 3
        out = np.zeros((h, w, M), np.float32)
        for t, r0, U, act in self.region(k, [x, y, w, h]):
            part = weighted_sum(U, Wp[t][:U.shape[0]], activity=act)
            out[r0:r0 + U.shape[1]] += part
        return out

    def light_images(self, level: int, region=None, lights=None) -> np.ndarray:
        """The reconstruction of ``lights`` (default all) over a level region: (n, h, w, C)
        float32 (thumbnails, and the WebGL path's basis)."""
        k, x, y, w, h = check_region(self.shapes, level, region)
        N, C = self.cb.shape[0], self.cb.shape[3]
        idx = np.arange(N) if lights is None else np.asarray(lights, dtype=np.int64)
        require(f"{idx.size} lights of level {k} of the compressed space",
                idx.size * h * w * C * 4, 0, held_name="the images")
        out = np.zeros((idx.size, h, w, C), np.float32)
        for t, r0, U, _ in self.region(k, [x, y, w, h]):
            kt, r = U.shape[:2]
            V = self.cb.V[t][idx].astype(np.float32)
            out[:, r0:r0 + r] += (V @ U.reshape(kt, -1).astype(np.float32)).reshape(
                idx.size, r, w, C)
        return out

    def light_means(self, level: int) -> np.ndarray:
        """Per-light band means over level ``level``: (N, C) float64, from the components'
        sums tile by tile (no reconstruction, nothing cached)."""
        h, w = self.shapes[level]
        cb = self.cb
        N, C = cb.shape[0], cb.shape[3]
        total = np.zeros((N, C))
        with cb.opened() as inp:
            for t, (a, P) in enumerate(self.pieces[level]):
                k = int(cb.ranks[t])
                if level == 0:
                    P = cb.read_components(a, cb.tiles[t][1], k, inp=inp)
                if k:
                    total += cb.V[t] @ P[:k].astype(np.float64).reshape(k, -1, C).sum(axis=1)
        return total / float(h * w)
