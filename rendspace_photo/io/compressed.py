"""The compressed space file: a truncated factorisation per tile (:mod:`rendspace_photo.lowrank`).

One multi-part OpenEXR file (docs/file-format.md, "Compressed spaces"):

* part 0 ``components``: the ``k_max`` component images as layers ``c000.R``, ``c000.G`` … (float,
  PIZ), over the image's display window — what an EXR tool shows; the ``rendspace/space`` header
  holds the space's metadata with ``format: rendspace-compressed``, the tile rows, the rank of
  every tile and the target (``rank`` or ``error``);
* part 1 ``factors``: float, ``max(N, 4)`` wide, ``k_max + 1 + C + 1`` rows per tile: ``V_tᵀ``
  (``k_max`` rows, zero beyond the tile's rank), every singular value, the residual norm of every
  light per band, and ``[spectral bound, ‖B_t − U_tV_tᵀ‖_F, ‖B_t‖_F, route]``;
* part 2 ``gram``: the components' cross-band Gram per tile (``k_max·C`` square, stacked), as
  two float channels ``hi`` + ``lo`` (``G = hi + lo`` to ~2⁻⁴⁸ relative).

:func:`~rendspace_photo.io.compressor.compress_space` writes it in two passes over the
source within the memory budget (each tile of every light read in chunks of rows that the
budget allows: the Gram accumulated, or a chunked QR; :func:`rendspace_photo.lowrank.\
factor_rows`); :func:`load_compressed` opens it as a
:class:`CompressedBasis`, a lazy basis whose row blocks are the reconstruction ``U_t V_tᵀ``, so
every streaming pass reads it unchanged, and ``relight/compressed.py`` relights it at a cost
that grows with the rank, after checking that the weights are representable
(:func:`check_weights`).
"""
from __future__ import annotations

import contextlib
import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from .. import lowrank
from ..budget import format_bytes, require
from ..errors import FormatError, InputError, NonFiniteError, WeightError, param
from ..space import HALF_MAX, HALF_RELATIVE_ERROR
from .oiio_files import oiio as _oiio
from .oiio_files import open_input

__all__ = ["load_compressed", "CompressedBasis", "compressed_frames",
           "check_weights", "compressed_report", "describe", "is_compressed_header",
           "COMPRESSED_FORMAT", "COMPRESSED_VERSION"]

COMPRESSED_FORMAT = "rendspace-compressed"
COMPRESSED_VERSION = 1
_HEADER_KEY = "rendspace/space"
_ROUTE_CODE = {"gram": 0.0, "svd": 1.0}
_EPS32 = float(np.finfo(np.float32).eps)
_HALF_UNIT = HALF_RELATIVE_ERROR            # half rounding, normal values (relative)
_HALF_FLOOR = 2.0 ** -25                    # half rounding, subnormal values (absolute)


def _component_names(kmax: int, bands) -> list[str]:
    digits = max(3, len(str(max(kmax - 1, 0))))
    return [f"c{j:0{digits}d}.{b}" for j in range(kmax) for b in bands]


def _tiles(H: int, rows: int) -> list[tuple[int, int]]:
    return [(y0, min(H, y0 + rows)) for y0 in range(0, H, rows)]


def _stored(U, half: bool) -> np.ndarray:
    """The components as stored: float32, or half (refused above the half maximum); never a
    non-finite value."""
    if not half:
        with np.errstate(over="ignore"):
            out = U.astype(np.float32)
        if not np.isfinite(out).all():
            raise NonFiniteError("a component overflows float32 (basis values near the float32 "
                                 "limit): scale the space down before compressing it")
        return out
    top = float(np.abs(U).max(initial=0.0))
    if top > HALF_MAX:
        raise InputError(f"component value {top:.6g} exceeds the half-float maximum "
                         f"{HALF_MAX:g}: compress with {param('storage', 'float')}")
    return U.astype(np.float16)


def is_compressed_header(meta) -> bool:
    """True for the ``rendspace/space`` JSON of a compressed space file."""
    return isinstance(meta, dict) and meta.get("format") == COMPRESSED_FORMAT


class CompressedBasis:
    """The basis of a compressed space file: row blocks are ``U_t V_tᵀ``, read on demand.

    A lazy basis (:mod:`rendspace_photo.blocks`: ``read_rows``, ``row_bytes``, ``read_all``) of
    float32 values, plus the per-tile factors. ``is_compressed`` tells the relight and the fit
    to use the factors directly (:func:`rendspace_photo.relight.compressed.compressed_sum`).

    Attributes
    ----------
    shape : (N, H, W, C)
    tile_rows : int
    ranks : (T,) int
    V : list of (N, k_t) float64
    sigma : (T, N) float64 (zero-padded singular values)
    residual : (T, N, C) float64 residual norm per light and band
    bound : (T,) float64 upper bound of ``‖B_t − U_tV_tᵀ‖₂``
    residual_fro, norm_fro : (T,) float64
    gram : list of (k_t·C, k_t·C) float64 component Grams
    target : dict, ``{"rank": k}`` or ``{"error": E}``
    """

    is_compressed = True
    ndim = 4

    def __init__(self, path, meta, spec):
        self.path = Path(path)
        names, bands = list(meta["names"]), list(meta["bands"])
        N, C, H, W = len(names), len(bands), spec.height, spec.width
        self.shape = (N, H, W, C)
        self.dtype = np.dtype(np.float32)
        self.allow_nonfinite = False
        self.tile_rows = int(meta["tile_rows"])
        self.kmax = int(meta["max_rank"])
        self.ranks = np.asarray(meta["ranks"], dtype=np.int64)
        self.target = dict(meta["target"])
        self.source_storage = meta.get("source_storage", "half")
        self.storage = meta.get("storage", "float")
        self.tiles = _tiles(H, self.tile_rows)
        if len(self.tiles) != self.ranks.size or self.ranks.max(initial=0) > self.kmax:
            raise FormatError(f"{str(self.path)!r}: tile ranks do not match the image")
        pos = {c: i for i, c in enumerate(spec.channelnames)}
        want = _component_names(self.kmax, bands)
        if any(c not in pos for c in want):
            raise FormatError(f"{str(self.path)!r}: component channels are missing")
        self.channels = np.asarray([pos[c] for c in want], np.int64).reshape(self.kmax, C)
        self._read_side(N, C)

    def _read_side(self, N: int, C: int) -> None:
        from .exr_parts import read_part_channels

        T, kmax, per = len(self.tiles), self.kmax, self.kmax + 1 + C + 1
        f = read_part_channels(self.path, 1, ["value"])[:, :, 0].astype(np.float64)
        g = read_part_channels(self.path, 2, ["hi", "lo"]).astype(np.float64)
        if f.shape != (T * per, max(N, 4)) or g.shape[:2] != (T * kmax * C, kmax * C):
            raise FormatError(f"{str(self.path)!r}: factor parts do not match the header")
        f = f.reshape(T, per, -1)
        self.V = [np.ascontiguousarray(f[t, :k, :N].T) for t, k in enumerate(self.ranks)]
        self.sigma = f[:, kmax, :N]
        self.residual = f[:, kmax + 1:kmax + 1 + C, :N].transpose(0, 2, 1)
        self.bound, self.residual_fro, self.norm_fro = (f[:, per - 1, i] for i in range(3))
        self.routes = ["gram" if r == 0 else "svd" for r in f[:, per - 1, 3]]
        G = (g[:, :, 0] + g[:, :, 1]).reshape(T, kmax * C, kmax * C)
        self.gram = [G[t, :k * C, :k * C] for t, k in enumerate(self.ranks)]
        if not all(np.isfinite(x).all() for x in (f, g)):
            raise FormatError(f"{str(self.path)!r}: non-finite factors")

    @property
    def itemsize(self) -> int:
        return 4

    @property
    def nbytes(self) -> int:
        N, H, W, C = self.shape
        return N * H * W * C * 4

    @property
    def tolerance(self) -> float:
        """The stated error weights are checked against: the ``error`` target; with a ``rank``
        target the largest bound of relighting one light alone (:meth:`light_errors`) or the
        scene as shot (every weight ``I_C``), so those are representable and a mix is refused
        only when its bound is worse than the worst of them."""
        if "error" in self.target:
            return float(self.target["error"])
        if "_tolerance" not in self.__dict__:
            e = self.light_errors()
            N, C = self.shape[0], self.shape[3]
            shot = check_weights(self, np.broadcast_to(np.eye(C), (N, C, C)),
                                 tolerance=float("inf"))["relative_error_bound"]
            self._tolerance = float(max(e[np.isfinite(e)].max(initial=0.0),
                                        shot if np.isfinite(shot) else 0.0))
        return self._tolerance

    def light_errors(self) -> np.ndarray:
        """(N,) the :func:`check_weights` bound of every light alone (weight ``I_C``), inf for a
        light whose reconstruction is black; vectorised over lights."""
        N, _, _, C = self.shape
        e2, a2 = np.zeros(N), np.zeros(N)
        for t, k in enumerate(self.ranks):
            e2 += (np.minimum(self.bound[t], self.residual[t]) ** 2).sum(axis=1)
            if k:
                G = self.gram[t].reshape(k, C, k, C)
                Gcc = np.einsum("jclc->cjl", G)
                a2 += np.einsum("nj,cjl,nl->n", self.V[t], Gcc, self.V[t])
        e, a = np.sqrt(e2), np.sqrt(np.maximum(a2, 0.0))
        with np.errstate(divide="ignore", invalid="ignore"):
            rel = np.where(e == 0, 0.0, np.where(a > e, e / (a - e), np.inf))
        return rel + self.kmax * C * _EPS32

    def tile_errors(self) -> np.ndarray:
        """(T,) relative Frobenius error per tile (0 for a black tile)."""
        with np.errstate(invalid="ignore", divide="ignore"):
            e = self.residual_fro / self.norm_fro
        return np.where(self.norm_fro > 0, e, 0.0)

    def row_bytes(self, lights=None) -> int:
        """Bytes per scanline of a :meth:`read_rows`: the components read and the output."""
        N, _, W, C = self.shape
        n = N if lights is None else len(lights)
        return (2 * self.kmax + n) * W * C * 4

    def read_overhead(self, lights=None) -> int:
        """Bytes a read holds besides its rows (:func:`rendspace_photo.blocks.read_overhead`):
        the EXR chunks of every component channel that OpenEXR decodes at once — up to one per
        OpenImageIO thread for a read of many chunks — at the decoder's measured factor
        (:data:`rendspace_photo.io.lazy.DECODE_FACTOR`), as float32 at most."""
        from .lazy import DECODE_FACTOR
        from .oiio_files import _oiio

        _, H, W, C = self.shape
        threads = max(1, int(_oiio().get_int_attribute("threads", 1) or 1))
        return DECODE_FACTOR * min(H, 32 * threads) * W * self.kmax * C * 4

    @contextlib.contextmanager
    def opened(self) -> Iterator:
        """The file open for several :meth:`read_components` (one open per pass)."""
        inp = open_input(self.path, streamed=True)
        try:
            yield inp
        finally:
            inp.close()

    def read_components(self, y0: int, y1: int, k: int, *, inp=None, as_stored: bool = False
                        ) -> np.ndarray:
        """Components ``0 … k − 1`` of rows ``y0 … y1 − 1``: (k, rows, W, C) float32 (or as
        stored, float16 for half files, with ``as_stored``). ``inp``: the file from
        :meth:`opened` (default: opened for this read)."""
        _, H, W, C = self.shape
        dtype = np.float16 if as_stored and self.storage == "half" else np.float32
        if k == 0:
            return np.zeros((0, y1 - y0, W, C), dtype)
        if inp is None:
            with self.opened() as inp:
                return self.read_components(y0, y1, k, inp=inp, as_stored=as_stored)
        want = self.channels[:k]
        ch0, ch1 = int(want.min()), int(want.max()) + 1
        oiio = _oiio()
        data = inp.read_scanlines(0, 0, y0, y1, 0, ch0, ch1,
                                  oiio.HALF if dtype == np.float16 else oiio.FLOAT)
        if data is None:
            raise FormatError(f"cannot read rows {y0}…{y1} of {str(self.path)!r}: "
                              f"{inp.geterror()}")
        data = np.asarray(data, dtype).reshape(y1 - y0, W, ch1 - ch0)
        return np.ascontiguousarray(np.moveaxis(data[:, :, want - ch0], 2, 0))

    def tiles_in(self, y0: int, y1: int):
        """``(t, a, b)`` for the tiles meeting rows ``y0 … y1 − 1`` (``a … b − 1`` of them)."""
        for t, (t0, t1) in enumerate(self.tiles):
            a, b = max(y0, t0), min(y1, t1)
            if a < b:
                yield t, a, b

    def read_rows(self, y0: int, y1: int, lights=None, *, check_finite: bool = True
                  ) -> np.ndarray:
        """Rows ``y0 … y1 − 1`` of the reconstruction ``U_t V_tᵀ``: (n, rows, W, C) float32."""
        N, H, W, C = self.shape
        y0, y1 = int(y0), int(y1)
        if not 0 <= y0 < y1 <= H:
            raise FormatError(f"row range {y0}…{y1} outside the basis (0…{H})")
        idx = np.arange(N) if lights is None else np.asarray(lights, dtype=np.int64)
        out = np.empty((idx.size, y1 - y0, W, C), np.float32)
        with self.opened() as inp:
            for t, a, b in self.tiles_in(y0, y1):
                U = self.read_components(a, b, int(self.ranks[t]), inp=inp)
                out[:, a - y0:b - y0] = lowrank.reconstruct(U, self.V[t][idx])
        return out

    def read_all(self, *, check_finite: bool = True) -> np.ndarray:
        """The whole reconstruction (N, H, W, C) float32."""
        return self.read_rows(0, self.shape[1])

    def project_target(self, target, weights=None) -> np.ndarray:
        """``D[n, c, m] = Σ_p B̃_n[p, c] w_p T[p, m]`` of the reconstruction, from the factors:
        per tile ``V_t · (U_tᵀ (w T))`` — the fit's right-hand sides at a cost that grows with
        the rank. ``target`` (H·W, M) float, ``weights`` (H·W,) or None; (N, C, M) float64."""
        N, H, W, C = self.shape
        T = np.asarray(target).reshape(H * W, -1)
        w = None if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
        D = np.zeros((N, C, T.shape[1]))
        with self.opened() as inp:
            for t, (y0, y1) in enumerate(self.tiles):
                k = int(self.ranks[t])
                if k == 0:
                    continue
                U = self.read_components(y0, y1, k, inp=inp).astype(np.float64).reshape(k, -1, C)
                Tt = T[y0 * W:y1 * W].astype(np.float64)
                if w is not None:
                    Tt = Tt * w[y0 * W:y1 * W, None]
                D += np.tensordot(self.V[t], np.einsum("jpc,pm->jcm", U, Tt), axes=1)
        return D

    def report(self) -> dict:
        """:func:`compressed_report` of this basis (what ``info`` prints)."""
        return compressed_report(self)

    def cross_gram(self) -> np.ndarray:
        """(N·C, N·C) cross-band Gram of the reconstruction, from the factors (no pixel read)."""
        return lowrank.compressed_cross_gram(self.V, self.gram, self.shape[3])

    def __repr__(self) -> str:
        N, H, W, C = self.shape
        return (f"CompressedBasis({str(self.path)!r}, {N}×{H}×{W}×{C}, rank ≤ {self.kmax} in "
                f"{len(self.tiles)} tiles)")


def load_compressed(path, meta=None, spec=None) -> CompressedBasis:
    """Open the factors of a compressed space file (the header and the side parts)."""
    if meta is None or spec is None:
        inp = open_input(path, streamed=True)
        try:
            spec = inp.spec()
            raw = spec.getattribute(_HEADER_KEY)
        finally:
            inp.close()
        meta = json.loads(raw) if raw else None
        if not is_compressed_header(meta):
            raise FormatError(f"{str(path)!r} is not a compressed space")
    if meta.get("version") != COMPRESSED_VERSION:
        raise FormatError(f"{str(path)!r}: unsupported compressed format version "
                          f"{meta.get('version')!r}")
    for key in ("tile_rows", "ranks", "max_rank", "target"):
        if key not in meta:
            raise FormatError(f"{str(path)!r}: compressed header lacks {key!r}")
    return CompressedBasis(path, meta, spec)


def check_weights(cb: CompressedBasis, W, *, tolerance: float | None = None) -> dict:
    """Bound the relative error of relighting ``cb`` with the (N, M, C) weights ``W``.

    ``‖I − Ĩ‖ ≤ e = √(Σ_{t,m} e_{t,m}²)`` with :func:`rendspace_photo.lowrank.weight_error` per
    tile, and ``‖I‖ ≥ ‖Ĩ‖ − e`` with ``‖Ĩ‖² = Σ_t Σ_m W'_tᵀ G_t W'_t`` from the stored Grams, so
    the relative error is at most ``e / (‖Ĩ‖ − e)`` — computed from the factors alone — plus
    ``k_max·C·ε₃₂`` for the float32 sum itself (as for the kernel).

    Raises
    ------
    WeightError
        When that bound exceeds ``tolerance`` (default the file's stated error,
        :attr:`CompressedBasis.tolerance`).
    """
    W = np.asarray(W, dtype=np.float64)
    tol = cb.tolerance if tolerance is None else float(tolerance)
    e2 = a2 = 0.0
    for t in range(len(cb.tiles)):
        e2 += float((lowrank.weight_error(W, cb.bound[t], cb.residual[t]) ** 2).sum())
        if cb.ranks[t]:
            a2 += float(lowrank.output_norm2(lowrank.project_weights(cb.V[t], W),
                                             cb.gram[t]).sum())
    e, a = np.sqrt(e2), np.sqrt(a2)
    rel = 0.0 if e == 0 else (e / (a - e) if a > e else float("inf"))
    rel += cb.kmax * cb.shape[3] * _EPS32     # the float32 sum over k·C terms, as the kernel's
    if rel > tol * (1 + 1e-9):
        raise WeightError(
            f"the compressed space cannot represent these weights within its stated error "
            f"{tol:.3g}: their relative error may reach {rel:.3g} (bound from the discarded "
            f"singular values); relight the full space, or compress it with a smaller "
            f"{param('error')} or a larger {param('rank')}")
    return {"error_bound": float(e), "relative_error_bound": float(rel), "tolerance": tol}


def compressed_frames(cb: CompressedBasis, W, *, budget_bytes: int) -> Iterator[np.ndarray]:
    """The frames ``Ω · B`` of scalar weights ``W`` (T, N) from the factors, one at a time.

    Per tile and group of frames one product ``(Ω V_t) · U_t`` — ``T × k_t`` times
    ``k_t × (rows·W·C)`` — so the cost grows with the rank. Every frame's weights are checked
    first (:func:`check_weights`), before any pixel is read. Frames are computed in groups of
    at most ``budget_bytes`` (and half the memory budget), each group reading the components
    once.
    """
    W = np.asarray(W, dtype=np.float64)
    N, H, Wd, C = cb.shape
    eye = np.eye(C)
    for w in W:                                   # scalar weights: W_n = w_n · I
        check_weights(cb, w[:, None, None] * eye[None])
    L = H * Wd * C
    avail = require(f"daylight frames of the compressed {N} lights × {Wd}×{H} px", 4 * L,
                    cb.row_bytes([]) * cb.tile_rows, held_name="one frame")
    group = max(1, int(min(budget_bytes, avail // 2) // (4 * L)))
    for g0 in range(0, W.shape[0], group):
        Wg = W[g0:g0 + group]
        out = np.empty((Wg.shape[0], H, Wd, C), np.float32)
        with cb.opened() as inp:
            for t, (y0, y1) in enumerate(cb.tiles):
                k = int(cb.ranks[t])
                U = cb.read_components(y0, y1, k, inp=inp).reshape(k, -1)
                out[:, y0:y1] = ((Wg @ cb.V[t]).astype(np.float32) @ U).reshape(
                    -1, y1 - y0, Wd, C)
        yield from out


def compressed_report(cb: CompressedBasis, *, source_bytes: int | None = None) -> dict:
    """What ``info`` says of a compressed basis: rank per tile, error per tile and overall,
    storage against the full basis."""
    N, H, W, C = cb.shape
    errs = cb.tile_errors()
    total = float(np.sqrt((cb.norm_fro ** 2).sum()))
    overall = float(np.sqrt((cb.residual_fro ** 2).sum()) / total) if total > 0 else 0.0
    full_values = N * H * W * C
    stored = cb.kmax * H * W * C + len(cb.tiles) * (cb.kmax + 2 + C) * max(N, 4)
    out = {"compressed": True, "target": cb.target, "tile_rows": cb.tile_rows,
           "tiles": len(cb.tiles), "max_rank": cb.kmax,
           "ranks": [int(k) for k in cb.ranks],
           "tile_errors": [float(e) for e in errs],
           "max_tile_error": float(errs.max(initial=0.0)), "overall_error": overall,
           "stated_error": cb.tolerance,
           "routes": {r: cb.routes.count(r) for r in ("gram", "svd")},
           "values_full": full_values, "values_stored": stored,
           "value_ratio": stored / full_values,
           "full_bytes_in_memory": full_values * (2 if cb.source_storage == "half" else 4),
           "components_bytes_in_memory": cb.kmax * H * W * C * 4,
           "storage": cb.storage}
    out["file_bytes"] = cb.path.stat().st_size
    if source_bytes is not None:
        out["source_file_bytes"] = int(source_bytes)
    return out


def describe(report: dict) -> str:
    """One line for ``info``'s text output."""
    return (f"compressed: rank ≤ {report['max_rank']} in {report['tiles']} tiles of "
            f"{report['tile_rows']} rows (ranks {min(report['ranks'])}…{max(report['ranks'])}),"
            f" error {report['overall_error']:.3g} overall, ≤ {report['max_tile_error']:.3g} "
            f"per tile; {report['value_ratio']:.1%} of the values "
            f"({format_bytes(report['file_bytes'])} on disk)")
