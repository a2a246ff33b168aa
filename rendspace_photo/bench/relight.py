"""Relight benchmarks: the kernel against numpy, OpenCV, OpenImageIO and the memory-read bound.

For each storage (float32, half) the basis is read once by the fastest plain reader available
in the same run — a threaded numba sum over the same bytes, numpy's ``sum`` and (float32) a
BLAS ``gemv`` with unit weights, whichever is fastest: that time is the *bound*, and
``fraction_of_bound = bound_seconds / seconds``. Errors are against a float64 reference of the
stored values (``max_rel_error``) and, for half, also against the float32 original
(``error_vs_float32_source``: half rounding included).
"""
from __future__ import annotations

import numba as nb
import numpy as np

from ..relight.kernel import tile_activity, weighted_sum
from . import BenchConfig, best_time, register
from .before import general_matrix, rgb_before, stride3

__all__ = ["read_bound", "make_basis"]

_BLK = 96


@nb.njit(parallel=True, cache=True)
def _sum_f32(B, group):
    N, L = B.shape
    n_tiles = (L + 9216 - 1) // 9216
    part = np.zeros(n_tiles, np.float64)
    for t in nb.prange(n_tiles):
        j0 = t * 9216
        j1 = min(L, j0 + 9216)
        acc = np.zeros(_BLK, np.float32)
        for g0 in range(0, N, group):
            g1 = min(N, g0 + group)
            for base in range(j0, j1 - _BLK + 1, _BLK):
                n = g0
                while n + 4 <= g1:
                    a, b, c, d = B[n, base:base + _BLK], B[n + 1, base:base + _BLK], \
                        B[n + 2, base:base + _BLK], B[n + 3, base:base + _BLK]
                    for k in range(_BLK):
                        acc[k] += (a[k] + b[k]) + (c[k] + d[k])
                    n += 4
                while n < g1:
                    a = B[n, base:base + _BLK]
                    for k in range(_BLK):
                        acc[k] += a[k]
                    n += 1
        part[t] = acc.sum()
    return part.sum()


@nb.njit(parallel=True, cache=True)
def _sum_u16(B, group):
    N, L = B.shape
    n_tiles = (L + 9216 - 1) // 9216
    part = np.zeros(n_tiles, np.uint64)
    for t in nb.prange(n_tiles):
        j0 = t * 9216
        j1 = min(L, j0 + 9216)
        acc = np.zeros(_BLK, np.uint32)
        for g0 in range(0, N, group):
            g1 = min(N, g0 + group)
            for base in range(j0, j1 - _BLK + 1, _BLK):
                n = g0
                while n + 4 <= g1:
                    a, b, c, d = B[n, base:base + _BLK], B[n + 1, base:base + _BLK], \
                        B[n + 2, base:base + _BLK], B[n + 3, base:base + _BLK]
                    for k in range(_BLK):
                        acc[k] += ((np.uint32(a[k]) + np.uint32(b[k]))
                                   + (np.uint32(c[k]) + np.uint32(d[k])))
                    n += 4
                while n < g1:
                    a = B[n, base:base + _BLK]
                    for k in range(_BLK):
                        acc[k] += np.uint32(a[k])
                    n += 1
        s = np.uint64(0)
        for k in range(_BLK):
            s += np.uint64(acc[k])
        part[t] = s
    return part.sum()


@nb.njit(parallel=True, fastmath=True, cache=True)
def _sum_run(x, zero):
    """Sum of a 1-D run (float32, or half bits as uint16 summed as ``zero``'s uint32), in long
    contiguous pieces spread over the threads."""
    n = x.size
    T = 1 << 16
    nt = (n + T - 1) // T
    part = np.zeros(nt, np.float64)
    for t in nb.prange(nt):
        s = zero
        for j in range(t * T, min(n, (t + 1) * T)):
            s += x[j]
        part[t] = s
    return part.sum()


def read_bound(B: np.ndarray, repeats: int) -> tuple[float, str]:
    """Fastest time [s] to read every byte of ``B`` once, and which reader achieved it.

    The candidates: threaded numba sums over blocks of every light side by side, and of a
    group of lights at a time as the kernels read them (:data:`rendspace_photo.relight.kernel.
    _GROUP`), numpy's ``sum``, BLAS ``gemv``, and a threaded sum of the whole basis as one
    contiguous run. The fastest of them is the bound: the kernels cannot read faster than a
    reader that does nothing else.
    """
    from ..relight.kernel import _GROUP as G

    N = B.shape[0]
    flat = B.reshape(N, -1)
    cands = {}
    zero: np.generic
    if B.dtype == np.float32:
        ones = np.ones(B.shape[0], np.float32)
        cands["numba threaded sum"] = best_time(lambda: _sum_f32(flat, N), repeats)
        cands[f"numba threaded sum, {G} lights at a time"] = best_time(
            lambda: _sum_f32(flat, G), repeats)
        cands["numpy sum"] = best_time(lambda: flat.sum(), repeats)
        cands["BLAS gemv (unit weights)"] = best_time(lambda: ones @ flat, repeats)
        run, zero = np.ascontiguousarray(flat).reshape(-1), np.float32(0)
    else:
        u = flat.view(np.uint16)
        cands["numba threaded sum"] = best_time(lambda: _sum_u16(u, N), repeats)
        cands[f"numba threaded sum, {G} lights at a time"] = best_time(
            lambda: _sum_u16(u, G), repeats)
        run, zero = np.ascontiguousarray(u).reshape(-1), np.uint32(0)
    cands["numba threaded sum, one run"] = best_time(lambda: _sum_run(run, zero), repeats)
    name = min(cands, key=lambda k: cands[k])
    return cands[name], name


def make_basis(cfg: BenchConfig, *, sparse: bool = False) -> np.ndarray:
    """A smooth positive random basis ``(N, H, W, 3)`` float32 of ``cfg`` size.

    With ``sparse`` each light is a soft spot lighting a disc of ~1/5 of the frame and exactly
    zero elsewhere, like real one-light-per-frame captures of lamps.
    """
    rng = np.random.default_rng(cfg.seed)
    W = int(round(np.sqrt(cfg.megapixels * 1e6 * 4 / 3)))
    H = int(round(cfg.megapixels * 1e6 / W))
    N = cfg.lights
    B = np.empty((N, H, W, 3), np.float32)
    y = np.linspace(-1, 1, H, dtype=np.float32)[:, None]
    x = np.linspace(-1, 1, W, dtype=np.float32)[None, :]
    for n in range(N):
        cx, cy = rng.uniform(-0.7, 0.7, 2)
        r2 = (x - cx) ** 2 + (y - cy) ** 2
        base = np.float32(rng.uniform(0.2, 2.0)) / (1 + 4 * r2)
        if sparse:
            base = np.where(r2 < 0.35, base * (1 - r2 / 0.35), np.float32(0))
        noise = rng.random((H, W, 3), dtype=np.float32) * np.float32(0.1)
        B[n] = (base[:, :, None] * (np.float32(0.9) + noise)
                * rng.uniform(0.5, 1.0, 3).astype(np.float32))
        if sparse:
            B[n][base == 0] = 0
    return B


def _reference(B: np.ndarray, Wt: np.ndarray, rows: int = 64) -> np.ndarray:
    N, H, W, C = B.shape
    M = Wt.shape[1]
    out = np.empty((H, W, M))
    for y in range(0, H, rows):
        out[y:y + rows] = np.einsum("nhwc,nmc->hwm", B[:, y:y + rows].astype(np.float64), Wt)
    return out


def _err(out, ref) -> float:
    return float(np.max(np.abs(np.asarray(out, np.float64) - ref)) / np.max(np.abs(ref)))


def _numpy_loop(B, w):
    out = np.zeros(B.shape[1:], np.float32)
    for n in range(B.shape[0]):
        out += B[n] * w[n].astype(np.float32)
    return out


def _opencv_chain(B, w, scalar: bool):
    import cv2

    conv = (lambda a: a) if B.dtype == np.float32 else (lambda a: a.astype(np.float32))
    if scalar:
        acc = cv2.addWeighted(conv(B[0]), float(w[0, 0]), conv(B[1]), float(w[1, 0]), 0.0)
        for n in range(2, B.shape[0]):
            acc = cv2.addWeighted(acc, 1.0, conv(B[n]), float(w[n, 0]), 0.0)
        return acc
    acc = cv2.multiply(conv(B[0]), tuple(float(v) for v in w[0]) + (0.0,))
    for n in range(1, B.shape[0]):
        acc = cv2.add(acc, cv2.multiply(conv(B[n]), tuple(float(v) for v in w[n]) + (0.0,)))
    return acc


def _oiio_chain(bufs, w, shape):
    import OpenImageIO as oiio

    acc = oiio.ImageBuf(np.zeros(shape, np.float32))
    for n, b in enumerate(bufs):
        oiio.ImageBufAlgo.mad(acc, b, tuple(float(v) for v in w[n]), acc)
    return acc


def _scalar_sizes(cfg: BenchConfig, rng) -> list[dict]:
    """Scalar float32 weights from 0.01 MP up: weighted_sum (BLAS where every light is lit
    everywhere, else the numba kernel), the numba kernel alone, and numpy's tensordot."""
    from ..relight.kernel import _scalar_kernel, tile_layout

    rows = []
    sizes = (0.01, cfg.megapixels) if cfg.quick else (0.01, 0.25, 1.0, cfg.megapixels)
    for mp in dict.fromkeys(sizes):
        c = BenchConfig(lights=cfg.lights, megapixels=mp, seed=cfg.seed)
        B = make_basis(c)
        N, H, W, C = B.shape
        flat = B.reshape(N, -1)
        ws = rng.uniform(-0.5, 1.5, N)
        Wt = np.stack([np.eye(C) * x for x in ws])
        ref = _reference(B, Wt)
        out = np.empty((H, W, C), np.float32)
        bound, _ = read_bound(B, cfg.repeats)
        tile, n_tiles = tile_layout(C, flat.shape[1])
        act = np.ones((N, n_tiles), np.bool_)
        w32 = ws.astype(np.float32)
        case = f"scalar {N}×{H * W / 1e6:.2g}MP"
        reps = cfg.repeats if mp >= 0.25 else 20 * cfg.repeats   # tiny sizes: more repeats
        res: dict = {}
        for method, fn in (
                ("weighted_sum (dispatch)", lambda: weighted_sum(B, Wt, out=out)),
                ("numba scalar kernel (before)",
                 lambda: _scalar_kernel(flat, w32, act, tile, N, out.reshape(-1))),
                ("numpy tensordot", lambda: res.__setitem__("o", np.tensordot(w32, flat, 1)))):
            t = best_time(fn, reps)
            o = res.pop("o").reshape(H, W, C) if "o" in res else out
            rows.append(_row(case, "float32", method, t, B.nbytes, bound, _err(o, ref)))
        blas = rows[-1]["seconds"]
        for r in rows[-3:]:
            r["ratio_to_blas"] = blas / r["seconds"]
    return rows


def _spectral(cfg: BenchConfig, rng) -> list[dict]:
    """M×N weights: a 31-band basis to XYZ (3 × 31 per light), at a tenth of the pixels."""
    c = BenchConfig(lights=cfg.lights, megapixels=cfg.megapixels / 10, seed=cfg.seed)
    B3 = make_basis(c)
    N, H, W, _ = B3.shape
    B = np.repeat(B3, 11, axis=3)[..., :31] * np.linspace(0.5, 1.5, 31, dtype=np.float32)
    Wt = rng.uniform(0, 1, (N, 3, 31))
    ref = _reference(B, Wt)
    out = np.empty((H, W, 3), np.float32)
    bound, _ = read_bound(B, cfg.repeats)
    case = f"31-band → 3 {N}×{H * W / 1e6:.2g}MP"
    rows = [_row(case, "float32", "rendspace kernel (M×N)", best_time(
        lambda: weighted_sum(B, Wt, out=out), cfg.repeats), B.nbytes, bound, _err(out, ref))]
    res: dict = {}
    t = best_time(lambda: res.__setitem__("o", np.einsum("nhwc,nmc->hwm", B, Wt.astype(
        np.float32), dtype=np.float32)), max(1, min(cfg.repeats, 2)))
    rows.append(_row(case, "float32", "numpy einsum", t, B.nbytes, bound, _err(res["o"], ref)))
    flat = B.reshape(N, H * W, 31)
    t = best_time(lambda: res.__setitem__("o", np.tensordot(flat, Wt.astype(np.float32),
                                                           axes=([0, 2], [0, 2]))),
                  max(1, min(cfg.repeats, 2)))
    rows.append(_row(case, "float32", "numpy tensordot (BLAS)", t, B.nbytes, bound,
                     _err(res["o"].reshape(H, W, 3), ref)))
    return rows


def _many_lights(cfg: BenchConfig, rng, say) -> list[dict]:
    """Half bases of many lights (a stage, sky patches): the kernel sweeping each tile once per
    group of lights against one sweep of every light (the kernel before), RGB and scalar
    weights, against the read bound."""
    from ..relight._rot3 import STREAM_VALUES, diagonal_weights
    from ..relight.kernel import _as_kernel_input, _rgb3_kernel, _scalar_kernel, tile_layout

    rows = []
    counts, mp = ((24,), cfg.megapixels) if cfg.quick else ((64, 145), 1.0)
    for N in counts:
        say(f"  many lights: {N} × {mp:g} MP half …")
        B = make_basis(BenchConfig(lights=N, megapixels=mp, seed=cfg.seed)).astype(np.float16)
        _, H, W, C = B.shape
        bound, bound_by = read_bound(B, cfg.repeats)
        flat = _as_kernel_input(B)
        tile, n_tiles = tile_layout(C, flat.shape[1])
        act = np.ones((N, n_tiles), np.bool_)
        case = f"many lights {N}×{H * W / 1e6:.2g}MP"
        rows.append({"bench": "relight", "case": case, "storage": "half", "method": bound_by,
                     "seconds": bound, "gb_per_s": B.nbytes / bound / 1e9,
                     "fraction_of_bound": 1.0, "max_rel_error": None})
        w_rgb = rng.uniform(-0.5, 1.5, (N, 3))
        for kind, Wt in (("rgb", np.stack([np.diag(x) for x in w_rgb])),
                         ("scalar", np.stack([np.eye(3) * x for x in w_rgb[:, 0]]))):
            ref = _reference(B, Wt)
            out = np.empty((H, W, 3), np.float32)
            t = best_time(lambda: weighted_sum(B, Wt, out=out), cfg.repeats)
            rows.append(_row(f"{case} {kind}", "half", "rendspace kernel (light groups)", t,
                             B.nbytes, bound, _err(out, ref)))
            if kind == "rgb":
                w3 = diagonal_weights(w_rgb)
                fn = lambda: _rgb3_kernel(flat, w3, 1, act, tile, N, out.reshape(-1),  # noqa: E731
                                          int(out.size >= STREAM_VALUES))
            else:
                w1 = np.ascontiguousarray(w_rgb[:, 0], np.float32)
                fn = lambda: _scalar_kernel(flat, w1, act, tile, N, out.reshape(-1))  # noqa: E731
            t = best_time(fn, cfg.repeats)
            rows.append(_row(f"{case} {kind}", "half", "one sweep of every light (before)", t,
                             B.nbytes, bound, _err(out, ref)))
    return rows


def _first_relight(cfg: BenchConfig, B16) -> list[dict]:
    """The first relight of a space (its tile-activity map built) against a repeat."""
    import time

    from ..relight import relight
    from ..space import RenderingSpace

    N = B16.shape[0]
    names = [f"l{i}" for i in range(N)]
    w = {n: [1.0, 0.8, 0.5] for n in names}
    first, again = float("inf"), float("inf")
    relight(RenderingSpace(B16.copy(), names), w)   # compiled and warm
    for _ in range(cfg.repeats):
        sp = RenderingSpace(B16.copy(), names)
        t0 = time.perf_counter()
        relight(sp, w)
        t1 = time.perf_counter()
        relight(sp, w)
        t2 = time.perf_counter()
        first, again = min(first, t1 - t0), min(again, t2 - t1)
    case = f"first relight {N}×{B16[0, ..., 0].size / 1e6:.2g}MP"
    return [{"bench": "relight", "case": case, "storage": "half", "method": "relight, first call",
             "seconds": first, "max_rel_error": None, "ratio_to_repeat": first / again,
             "note": f"the first relight of a space (tile-activity map built) takes "
                     f"{first / again:.2f}× a repeat ({1e3 * first:.1f} against "
                     f"{1e3 * again:.1f} ms)"},
            {"bench": "relight", "case": case, "storage": "half", "method": "relight, repeat",
             "seconds": again, "max_rel_error": None, "ratio_to_repeat": 1.0}]


def _row(case, storage, method, seconds, nbytes, bound, err, **extra):
    row = {"bench": "relight", "case": case, "storage": storage, "method": method,
           "seconds": seconds, "gb_per_s": nbytes / seconds / 1e9,
           "fraction_of_bound": bound / seconds, "max_rel_error": err}
    row.update(extra)
    return row


@register("relight")
def bench_relight(cfg: BenchConfig, say) -> list[dict]:
    """Per-band (RGB), scalar and 3×3 weights on float32 and half bases, plus tile skipping."""
    import OpenImageIO as oiio

    rng = np.random.default_rng(cfg.seed + 1)
    B32 = make_basis(cfg)
    N, H, W, C = B32.shape
    B16 = B32.astype(np.float16)
    w_rgb = rng.uniform(-0.5, 1.5, (N, 3))
    w_sc = np.repeat(rng.uniform(-0.5, 1.5, (N, 1)), 3, axis=1)
    W_rgb = np.stack([np.diag(x) for x in w_rgb])
    W_sc = np.stack([np.diag(x) for x in w_sc])
    W_mat = rng.uniform(-0.3, 1.0, (N, 3, 3))
    rows: list[dict] = []
    R = cfg.repeats
    mp = f"{N}×{W * H / 1e6:.2f}MP"
    for storage, B in (("float32", B32), ("half", B16)):
        say(f"  {storage}: read bound …")
        bound, bound_by = read_bound(B, R)
        nbytes = B.nbytes
        rows.append({"bench": "relight", "case": f"read bound {mp}", "storage": storage,
                     "method": bound_by, "seconds": bound, "gb_per_s": nbytes / bound / 1e9,
                     "fraction_of_bound": 1.0, "max_rel_error": None})
        ref_src = {}
        for case, Wt, w in (("rgb weights", W_rgb, w_rgb), ("scalar weights", W_sc, w_sc),
                            ("3x3 matrix weights", W_mat, None)):
            say(f"  {storage}: {case} …")
            ref = _reference(B, Wt)
            if storage == "half":
                ref_src[case] = _reference(B32, Wt)
            out = np.empty((H, W, Wt.shape[1]), np.float32)
            t = best_time(lambda: weighted_sum(B, Wt, out=out), R)
            extra = {}
            if storage == "half":
                extra["error_vs_float32_source"] = _err(out, ref_src[case])
            rows.append(_row(case, storage, "rendspace kernel", t, nbytes, bound, _err(out, ref),
                             **extra))
            slow = max(1, min(R, 2))
            if w is not None and case == "rgb weights":
                t = best_time(lambda: rgb_before(B, w, out), R)
                rows.append(_row(case, storage, "RGB kernel (before)", t, nbytes, bound,
                                 _err(out, ref)))
                res: dict = {}
                t = best_time(lambda: res.setdefault("o", np.einsum(
                    "nhwc,nc->hwc", B, w.astype(np.float32), dtype=np.float32)), slow)
                rows.append(_row(case, storage, "numpy einsum", t, nbytes, bound,
                                 _err(res["o"], ref)))
                res.clear()
                t = best_time(lambda: res.__setitem__("o", _numpy_loop(B, w)), slow)
                rows.append(_row(case, storage, "numpy loop out += w*B[n]", t, nbytes, bound,
                                 _err(res["o"], ref)))
                t = best_time(lambda: res.__setitem__("o", _opencv_chain(B, w, False)), slow)
                rows.append(_row(case, storage, "OpenCV multiply+add chain", t, nbytes, bound,
                                 _err(res["o"], ref)))
                bufs = [oiio.ImageBuf(np.ascontiguousarray(B[n])) for n in range(N)]
                t = best_time(lambda: res.__setitem__("o", _oiio_chain(bufs, w, (H, W, 3))), slow)
                rows.append(_row(case, storage, "OpenImageIO mad chain", t, nbytes, bound,
                                 _err(res["o"].get_pixels(oiio.FLOAT), ref)))
                del bufs
            if case == "scalar weights":
                assert w is not None
                res = {}
                flat = B.reshape(N, -1)
                ws = w[:, 0].astype(np.float32)
                t = best_time(lambda: res.__setitem__("o", np.tensordot(ws, flat, axes=1)), slow)
                rows.append(_row(case, storage, "numpy tensordot", t, nbytes, bound,
                                 _err(res["o"].reshape(H, W, C), ref)))
                t = best_time(lambda: res.__setitem__("o", _opencv_chain(B, w, True)), slow)
                rows.append(_row(case, storage, "OpenCV addWeighted chain", t, nbytes, bound,
                                 _err(res["o"], ref)))
            if case == "3x3 matrix weights":
                t = best_time(lambda: stride3(B, Wt, out), R)
                rows.append(_row(case, storage, "stride-3 3×3 kernel (before)", t, nbytes, bound,
                                 _err(out, ref)))
                t = best_time(lambda: general_matrix(B, Wt, out), R)
                rows.append(_row(case, storage, "general M×N kernel (before)", t, nbytes, bound,
                                 _err(out, ref)))
                res = {}
                t = best_time(lambda: res.__setitem__("o", np.einsum(
                    "nhwc,nmc->hwm", B, Wt.astype(np.float32), dtype=np.float32)), slow)
                rows.append(_row(case, storage, "numpy einsum", t, nbytes, bound,
                                 _err(res["o"], ref)))
        del ref_src

    rows += _scalar_sizes(cfg, rng)
    rows += _spectral(cfg, rng)
    rows += _first_relight(cfg, B16)
    rows += _many_lights(cfg, rng, say)
    say("  sparse lights: tile skipping …")
    Bs = make_basis(cfg, sparse=True).astype(np.float16)
    act = tile_activity(Bs)
    ref = _reference(Bs, W_rgb)
    out = np.empty((H, W, 3), np.float32)
    bound, _ = read_bound(Bs, R)
    t_full = best_time(lambda: weighted_sum(Bs, W_rgb, out=out), R)
    e_full = _err(out, ref)
    t_act = best_time(lambda: tile_activity(Bs), R)
    t_skip = best_time(lambda: weighted_sum(Bs, W_rgb, activity=act, out=out), R)
    frac = float(act.mean())
    rows.append(_row("sparse rgb (spots)", "half", "rendspace kernel, no skipping", t_full,
                     Bs.nbytes, bound, e_full))
    rows.append(_row("sparse rgb (spots)", "half", "rendspace kernel, tile skipping",
                     t_skip, Bs.nbytes, bound, _err(out, ref), active_tiles=frac,
                     activity_seconds=t_act,
                     note=f"tile skipping: {100 * frac:.0f}% of (light, tile) pairs active; the "
                          f"activity map is built once per space ({t_act:.4f} s here)"))
    return rows
