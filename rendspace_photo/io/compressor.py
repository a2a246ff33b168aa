"""Writing a compressed space file (:mod:`rendspace_photo.io.compressed` holds its layout and
reads it): :func:`compress_space`, two passes over the source within the memory budget, each
tile of every light read in chunks of rows the budget allows (the Gram accumulated, or a chunked
QR; :func:`rendspace_photo.lowrank.factor_rows`)."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .. import lowrank
from ..blocks import PIZ_ROWS, read_overhead, read_rows
from ..budget import require
from ..gram import one_blas_thread
from ..colourspaces import chromaticities, is_rgb_space
from ..errors import InputError, param
from .atomic import atomic_output, check_not_input, check_output
from .compressed import (_EPS32, _HALF_FLOOR, _HALF_UNIT, _HEADER_KEY, _ROUTE_CODE,
                         COMPRESSED_FORMAT, COMPRESSED_VERSION, _component_names, _stored,
                         _tiles, compressed_report, load_compressed)
from .oiio_files import oiio as _oiio

__all__ = ["compress_space"]


def compress_space(space, path, *, rank=None, error=None, storage: str = "half",
                   force: bool = False, route: str = "auto",
                   tile_min_pixels: int = lowrank.TILE_PIXELS_MIN,
                   source=None) -> dict:
    """Write the truncated factorisation of ``space`` to ``path``, atomically.

    Parameters
    ----------
    space : RenderingSpace
        In memory or opened lazily; read twice, tile by tile, each tile of every light in
        chunks of rows within the memory budget (:func:`rendspace_photo.budget.current_budget`:
        the whole tile when it fits, which is the unchunked factorisation; the chunked one gives
        the same factors to float64 rounding, :func:`rendspace_photo.lowrank.factor_rows`).
    path : path-like
        Destination ``.exr``.
    rank : int, optional
        Keep ``k = rank`` components per tile (1 … N).
    error : float, optional
        Keep the fewest components with relative Frobenius error ``‖B_t − U_tV_tᵀ‖_F / ‖B_t‖_F
        ≤ error`` per tile (0 < error < 1). Exactly one of ``rank`` and ``error``.
    storage : {'half', 'float'}, optional
        Pixel type of the components. Half (default) halves the file and the bytes a relight
        reads; its rounding (relative 2⁻¹¹) is part of the stored residuals and of the error
        bound. A component value above 65504 is an error (use float).
    force : bool, optional
        Replace an existing file.
    route : {'auto', 'gram', 'svd'}, optional
        Factorisation route (:func:`rendspace_photo.lowrank.factor_tile`).
    tile_min_pixels : int, optional
        Pixels per tile at least (whole 32-row chunks).
    source : path-like, optional
        The file ``space`` came from: refused as the output.

    Returns
    -------
    dict
        :func:`compressed_report` of the file written, with ``path`` and ``bytes``.
    """
    if space.compressed is not None:
        raise InputError("the space is already compressed; compress the full space it came "
                         "from instead")
    N, (H, W), C = space.n_lights, space.shape, space.n_bands
    rank, error = lowrank.check_target(N, rank=rank, error=error)
    if storage not in ("half", "float"):
        raise InputError(f"unknown {param('storage')} {storage!r}; valid: half, float")
    if route not in lowrank.ROUTES:
        raise InputError(f"unknown {param('route')} {route!r}; valid: {', '.join(lowrank.ROUTES)}")
    p = Path(path)
    if p.suffix.lower() != ".exr":
        raise InputError(f"a compressed space is stored as .exr, got {str(p)!r}")
    if source is not None:
        check_not_input(p, [source])
    check_output(p, force=force)                  # before the work (again before the rename)
    rows = lowrank.tile_rows(H, W, min_pixels=tile_min_pixels)
    tiles = _tiles(H, rows)
    basis = space.basis
    what = f"compress of {N} lights × {W}×{H} px"
    # pass 1 holds the N × N Gram, its eigenvectors and LAPACK's workspace (or the chunked
    # QR's R), and streams each tile in chunks of rows (one row at least)
    fixed = 6 * N * N * 8
    row = N * W * C * (2 * np.dtype(basis.dtype).itemsize + _CHUNK_BYTES_PER_VALUE)
    avail = require(what, fixed, row + read_overhead(basis), advice="a space with fewer lights")
    read = _Reader(basis, avail, row)
    chunk = _chunk_rows(basis, rows, avail - read.held)
    factors = []                                          # pass 1: V_t, σ_t, k_t per tile
    with one_blas_thread():         # tall, skinny products: threaded BLAS only wakes threads
        for y0, y1 in tiles:
            factors.append(lowrank.factor_rows(read, y0, y1, chunk, rank=rank, error=error,
                                               route=route))
    kmax = max(1, max(f["rank"] for f in factors))
    # pass 2 also holds a tile of components (as stored, interleaved for the file, float64 for
    # their Gram) and the side parts
    per = kmax + 1 + C + 1
    w1 = max(N, 4)
    side = 4 * len(tiles) * (per * w1 + 2 * (kmax * C) ** 2)
    avail = require(what, fixed + side + 24 * kmax * rows * W * C, row + read_overhead(basis),
                    advice="a lower rank or a larger error")
    read = _Reader(basis, avail, row)
    chunk = _chunk_rows(basis, rows, avail - read.held)
    names = _component_names(kmax, space.bands)
    meta = space.metadata()
    meta.update({"format": COMPRESSED_FORMAT, "version": COMPRESSED_VERSION,
                 "storage": storage, "channels": names, "tile_rows": rows,
                 "ranks": [int(f["rank"]) for f in factors], "max_rank": kmax,
                 "target": {"rank": rank} if rank is not None else {"error": error},
                 "source_storage": space.storage})
    oiio = _oiio()
    half = storage == "half"
    spec0 = oiio.ImageSpec(W, H, len(names), oiio.HALF if half else oiio.FLOAT)
    spec0.channelnames = tuple(names)
    spec0.attribute("compression", "piz")
    spec0.attribute("oiio:subimagename", "components")
    spec0.attribute(_HEADER_KEY, json.dumps(meta, sort_keys=True))
    if is_rgb_space(space.colour_space):
        spec0.attribute("chromaticities", "float[8]", chromaticities(space.colour_space))
    spec1 = _side_spec(oiio, w1, len(tiles) * per, ("value",), "factors", W, H)
    spec2 = _side_spec(oiio, kmax * C, len(tiles) * kmax * C, ("hi", "lo"), "gram", W, H)
    part1 = np.zeros((len(tiles) * per, w1, 1), np.float32)
    part2 = np.zeros((len(tiles) * kmax * C, kmax * C, 2), np.float32)
    with atomic_output(p, force=force) as tmp, one_blas_thread():
        out = oiio.ImageOutput.create(str(tmp))
        if out is None or not out.open(str(tmp), (spec0, spec1, spec2)):
            raise OSError(f"cannot write {str(p)!r}: {oiio.geterror()}")
        try:
            for t, ((y0, y1), f) in enumerate(zip(tiles, factors)):   # pass 2: the components
                V, k = f["V"], f["rank"]
                Uk, resid, rfro, bfro = lowrank.tile_components(
                    read, y0, y1, chunk, V, lambda x: _stored(x, half))   # residual of stored U
                U = np.zeros((kmax, y1 - y0, W, C), np.float16 if half else np.float32)
                U[:k] = Uk
                del Uk
                _check(out, out.write_scanlines(y0, y1, 0, np.ascontiguousarray(
                    np.moveaxis(U, 0, 2).reshape(y1 - y0, W, kmax * C))), p)
                G = lowrank.tile_gram(U[:k])
                del U
                o = t * per
                part1[o:o + k, :N, 0] = V.T
                part1[o + kmax, :f["sigma"].size, 0] = f["sigma"]
                part1[o + kmax + 1:o + kmax + 1 + C, :N, 0] = _round_up(resid.T)
                bound = lowrank.spectral_bound(
                    f["sigma"], k, f["route"], rfro, unit=_HALF_UNIT if half else _EPS32,
                    floor=_HALF_FLOOR if half else 0.0, values=k * (y1 - y0) * W * C)
                part1[o + per - 1, :4, 0] = [_round_up(bound), _round_up(rfro), bfro,
                                             _ROUTE_CODE[f["route"]]]
                hi = G.astype(np.float32)
                g = t * kmax * C
                part2[g:g + k * C, :k * C, 0] = hi
                part2[g:g + k * C, :k * C, 1] = (G - hi).astype(np.float32)
            for spec, data in ((spec1, part1), (spec2, part2)):
                _check(out, out.open(str(tmp), spec, "AppendSubimage"), p)
                _check(out, out.write_image(data), p)
        finally:
            out.close()
    report = compressed_report(load_compressed(p))
    report.update({"path": str(p), "bytes": p.stat().st_size})
    return report


#: Bytes per basis value a chunk of compress holds besides the value as read (twice its
#: storage: a lazy read's buffer and block): its float64 copy, the reconstruction ``V U`` and
#: the residual (float64 each) — also what the chunked QR holds (the stacked matrix, numpy's
#: copy of it, R).
_CHUNK_BYTES_PER_VALUE = 3 * 8


class _Reader:
    """``read(a, b)`` → rows ``a … b − 1`` of every light as stored, for compress's chunks.

    A lazy file decodes whole 32-row chunks (:data:`~rendspace_photo.blocks.PIZ_ROWS`) whatever
    rows are asked for, so where the budget allows a float64 chunk of a few rows only, a read of
    the whole file chunk (as stored: half is a quarter of float64) is kept and sliced —
    measured 544 reads of 4 rows at 17 ms each against 64 of 32 rows, 24 lights × 256 px
    wide. ``held``: the bytes it keeps (0 in memory, or when the file chunks do not fit).
    """

    def __init__(self, basis, budget: int, row: int):
        from ..blocks import is_lazy, row_bytes

        self.basis = basis
        self.span = PIZ_ROWS
        # a lazy read holds its block twice (the file's interleaved buffer and the block)
        self.held = 2 * row_bytes(basis) * PIZ_ROWS if is_lazy(basis) else 0
        if self.held + read_overhead(basis) + row > budget:    # a float64 row at least beside
            self.held = 0
        self._cached: tuple[int, int, np.ndarray] | None = None

    def __call__(self, a: int, b: int) -> np.ndarray:
        if not self.held:
            return read_rows(self.basis, a, b)
        c = self._cached
        if c is None or not (c[0] <= a and b <= c[1]):
            H = self.basis.shape[1]
            a0 = a // self.span * self.span
            b0 = min(H, a0 + self.span)
            if b > b0:                             # beyond one file chunk: read directly
                self._cached = None
                return read_rows(self.basis, a, b)
            c = self._cached = (a0, b0, read_rows(self.basis, a0, b0))
        return c[2][:, a - c[0]:b - c[0]]


def _chunk_rows(basis, tile_rows: int, budget: int) -> int | None:
    """Rows per chunk of a tile for compress within ``budget`` (None: the whole tile fits,
    the unchunked factorisation); whole 32-row chunks of the file when they fit, else a power of
    two (tiles start at multiples of 32 rows, so a chunk lies in one file chunk)."""
    N, _, W, C = basis.shape
    per_row = N * W * C * (2 * np.dtype(basis.dtype).itemsize + _CHUNK_BYTES_PER_VALUE)
    rows = max(1, (int(budget) - read_overhead(basis)) // per_row)
    if rows >= tile_rows:
        return None
    if rows >= PIZ_ROWS:
        return rows // PIZ_ROWS * PIZ_ROWS
    return 1 << (int(rows).bit_length() - 1)     # divides 32: a chunk never spans two file chunks


def _side_spec(oiio, width, height, channels, name, W, H):
    spec = oiio.ImageSpec(width, height, len(channels), oiio.FLOAT)
    spec.channelnames = tuple(channels)
    spec.full_x, spec.full_y, spec.full_width, spec.full_height = 0, 0, W, H   # one frame
    spec.attribute("compression", "zip")
    spec.attribute("oiio:subimagename", name)
    return spec


def _check(out, ok, p) -> None:
    if not ok:
        raise OSError(f"cannot write {str(p)!r}: {out.geterror()}")


def _round_up(x):
    """float32 not below ``x`` (a stored bound stays a bound)."""
    a = np.asarray(x, dtype=np.float64)
    f = a.astype(np.float32)
    f = np.where(f.astype(np.float64) < a, np.nextafter(f, np.float32(np.inf)), f)
    return f if f.ndim else float(f)
