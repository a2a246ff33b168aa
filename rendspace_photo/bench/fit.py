"""Fit benchmarks: :func:`rendspace_photo.inverse.fit` against numpy/scipy on the full design.

The basis is :func:`~rendspace_photo.bench.relight.make_basis` with ``cfg.lights`` lights, at
``cfg.megapixels`` capped at :data:`MAX_MEGAPIXELS` (``QUICK_MEGAPIXELS`` with ``--quick``) so
the dense references fit in memory and time. Targets are relit images with known weights, plus
Gaussian noise (σ = :data:`NOISE` × mean of the target) and a *model mismatch*: a smooth
coloured pattern (amplitude :data:`MISMATCH` × mean) that no combination of the lights makes,
so every fit leaves a real residual. The references solve the same problem on the full float64
design ``A = basis.reshape(N, H·W·C).T`` (one column per light; per band for ``rgb``):

* ``scalar`` — ``numpy.linalg.lstsq(A, t)``; ``rendspace fit`` timed per target with the Gram
  matrix already cached on the space (one fit of another target warms the cache; the first call,
  Gram pass included, is a row of its own);
* ``rgb`` — one ``lstsq`` per band;
* ``nonneg`` — ``scipy.optimize.nnls(A, t)`` against ``fit(nonneg=True)``; some true weights are
  0 so the bound is active;
* ``robust`` — 3 % of the pixels replaced by bright blobs (people that moved between frames):
  plain ``fit``, ``fit(robust="huber")`` and, as the floor, a plain fit with the blobs masked.

Row keys beyond the harness's (``bench``, ``case``, ``method``, ``seconds``,
``max_rel_error``):

``max_rel_error``
    ``max_n |x_n − x_ref,n| / max_n |x_ref,n|`` over every fitted weight, with ``x_ref`` the
    weights of the reference solver of the case (lstsq / nnls); ``None`` on the reference rows
    and on the robust rows, which have no exact reference (their error against the *true*
    weights is ``weight_error_vs_true``).
``relative_residual``
    ``‖A x − t‖ / ‖t‖`` of the row's weights, computed the same way (float64, full design) for
    every method.
``residual_rel_diff``
    ``|‖r_fit‖ − ‖r_ref‖| / ‖r_ref‖``: how far the fit's residual norm is from the reference
    optimum's (0 = the same optimum).
``speedup``
    reference seconds / fit seconds (Gram-cached rows); ``first_call_speedup`` for the first
    call. The reference time excludes building the float64 design (``design_seconds``).
``weight_error_vs_true``
    ``max_n |x_n − x_true,n| / max_n |x_true,n|`` against the weights the target was made with.
``condition``, ``solver``, ``rank``; robust rows also ``iterations``, ``downweighted_pixels``.

``residual`` rows (:func:`residual_rows`): the fit's float64 residual pass
(:func:`~rendspace_photo.inverse.normal.residual_pass`: the fitted image and ``‖T − f‖²`` per
pixel) with 3×3 weights, by the RGB kernel and by the general (M, C) kernel it replaced,
beside the relight kernel's 3×3 path (float32, the same reads) and numpy (``einsum`` of the
float64 basis), interleaved; ``vs_relight`` is the time over the relight kernel's,
``max_rel_error`` the image's against float64.

Timings use :func:`~rendspace_photo.bench.best_time` (one warm-up call, then the best of
``cfg.repeats``; the slow dense references and the IRLS fits the best of 1).
"""
from __future__ import annotations

import dataclasses
import time

import numpy as np

from ..inverse import fit
from ..space import RenderingSpace
from . import BenchConfig, best_time, register
from .relight import make_basis

__all__ = ["residual_rows", "MAX_MEGAPIXELS", "QUICK_MEGAPIXELS", "NOISE", "MISMATCH",
           "OUTLIER_FRACTION", "make_target"]

#: Image size cap of the fit bench [MP] (the float64 design of 16 lights × 1 MP is 384 MB).
MAX_MEGAPIXELS = 1.0
#: Image size cap with ``--quick``.
QUICK_MEGAPIXELS = 0.05
#: Gaussian noise σ relative to the target's mean.
NOISE = 0.01
#: Amplitude of the smooth out-of-span pattern relative to the target's mean.
MISMATCH = 0.02
#: Fraction of the pixels replaced by bright blobs in the robust case.
OUTLIER_FRACTION = 0.03


def make_target(B: np.ndarray, W: np.ndarray, rng, *, noise: float = NOISE,
                mismatch: float = MISMATCH) -> np.ndarray:
    """``Σ_n W_n B_n`` (``W`` of shape (N, C)) plus Gaussian noise and a smooth off-span pattern."""
    N, H, Wd, C = B.shape
    clean = np.einsum("nhwc,nc->hwc", B, W.astype(np.float32), dtype=np.float32)
    level = float(np.abs(clean).mean())
    y = np.linspace(0, 1, H, dtype=np.float32)[:, None, None]
    x = np.linspace(0, 1, Wd, dtype=np.float32)[None, :, None]
    phase = rng.uniform(0, 2 * np.pi, (1, 1, C)).astype(np.float32)
    pattern = np.sin(5 * np.pi * x + phase) * np.cos(3 * np.pi * y - phase)
    out = clean + np.float32(mismatch * level) * pattern
    out += rng.normal(0.0, noise * level, out.shape).astype(np.float32)
    return out.astype(np.float32)


def _blobs(shape, fraction, rng, n=12):
    """Boolean mask of ``n`` discs covering about ``fraction`` of the frame."""
    H, W = shape
    r = np.sqrt(fraction * H * W / (n * np.pi))
    yy, xx = np.mgrid[0:H, 0:W]
    m = np.zeros((H, W), bool)
    for _ in range(n):
        cy, cx = rng.uniform(r, H - r), rng.uniform(r, W - r)
        m |= (yy - cy) ** 2 + (xx - cx) ** 2 <= r * r
    return m


def _rel(x, ref) -> float:
    return float(np.max(np.abs(x - ref)) / np.max(np.abs(ref)))


def _fresh(B, names, count):
    """``count`` spaces over the same array (no copy), each with an empty Gram cache."""
    return [RenderingSpace(B, names) for _ in range(count)]


def _weights(res, names):
    """Fitted weights in basis order: (N,) for scalar, (N, C) for rgb fits."""
    return np.array([res.weights[n] for n in names], np.float64)


def _row(case, method, seconds, err, **extra):
    row = {"bench": "fit", "case": case, "storage": "float32", "method": method,
           "seconds": seconds, "max_rel_error": err}
    row.update(extra)
    return row


def residual_rows(B, rng, repeats: int) -> list[dict]:
    """The residual pass against the relight kernel and numpy on one basis (N, H, W, 3)."""
    from ..inverse import kernels
    from ..inverse.normal import residual_pass, rhs_chunk_pixels
    from ..relight.kernel import weighted_sum

    N, H, W, C = B.shape
    Wt = rng.uniform(0.2, 1.5, (N, C, C))
    T = np.einsum("nmc,nhwc->hwm", Wt.astype(np.float32), B).astype(np.float32)
    T += np.float32(0.01) * rng.standard_normal(T.shape, dtype=np.float32)
    flat = B.reshape(N, -1)
    Tf = T.reshape(-1, C)
    W9 = np.ascontiguousarray(Wt.reshape(N, 9))
    step = rhs_chunk_pixels(N)

    def per_chunk(kernel):                          # a call per chunk, as for a lazy basis
        img, rr = np.empty((H * W, C), np.float32), np.empty(H * W)
        for p0 in range(0, H * W, step):
            p1 = min(H * W, p0 + step)
            if kernel == "rgb":
                kernels.residual_rgb_kernel(flat, p0 * C, W9, Tf[p0:p1], img[p0:p1],
                                            rr[p0:p1], 16, p1 - p0)
            else:
                kernels.residual_general_kernel(flat, p0 * C, Wt, Tf[p0:p1], img[p0:p1],
                                                rr[p0:p1], C, 16, p1 - p0)
        return img.reshape(H, W, C)

    runs = {"pass": lambda: residual_pass(B, Wt, T, engine="kernel")[0],
            "rgb_chunks": lambda: per_chunk("rgb"),
            "general": lambda: per_chunk("general"),
            "relight": lambda: weighted_sum(B, Wt),
            "numpy": lambda: np.einsum("nmc,nhwc->hwm", Wt, B.astype(np.float64),
                                       optimize=True)}
    times: dict = {k: [] for k in runs}
    out: dict = {}
    for _ in range(max(2, repeats)):                # interleaved: the load moves between runs
        for name, fn in runs.items():
            t0 = time.perf_counter()
            out[name] = fn()
            times[name].append(time.perf_counter() - t0)
    best = {k: min(v[1:]) for k, v in times.items()}          # the first round: a warm-up
    ref = out["numpy"]
    size = f"{N}×{H * W / 1e6:.2f}MP"
    rows = []
    for name, method in (("pass", "residual pass, 3×3 RGB kernel, one call"),
                         ("rgb_chunks", "3×3 RGB kernel, a call per chunk (a lazy basis)"),
                         ("general", "general (M, C) kernel, a call per chunk (before)"),
                         ("relight", "relight kernel 3×3 (float32)"),
                         ("numpy", "numpy einsum float64")):
        err = (float(np.max(np.abs(out[name] - ref)) / np.max(np.abs(ref)))
               if name in ("pass", "rgb_chunks", "general") else None)
        rows.append(_row(f"residual {size}", method, best[name], err,
                         vs_relight=best[name] / best["relight"]))
    rows[0]["note"] = (f"fit residual pass, 3×3 weights, {size} float32: "
                       f"{best['pass'] * 1e3:.1f} ms = {best['pass'] / best['relight']:.1f}× the "
                       f"relight kernel ({best['relight'] * 1e3:.1f} ms); a call per chunk "
                       f"{best['rgb_chunks'] * 1e3:.1f} ms; before {best['general'] * 1e3:.1f} "
                       f"ms ({best['general'] / best['relight']:.1f}×); numpy float64 "
                       f"{best['numpy'] * 1e3:.1f} ms")
    return rows


@register("fit")
def bench_fit(cfg: BenchConfig, say) -> list[dict]:
    """Scalar, per-band, non-negative and robust fits against lstsq / nnls on the full design."""
    from scipy.optimize import nnls

    mp = min(cfg.megapixels, QUICK_MEGAPIXELS if cfg.quick else MAX_MEGAPIXELS)
    B = make_basis(dataclasses.replace(cfg, megapixels=mp))
    N, H, W, C = B.shape
    names = [f"light{n:02d}" for n in range(N)]
    rng = np.random.default_rng(cfg.seed + 2)
    R = cfg.repeats
    slow = 1
    size = f"{N}×{H * W / 1e6:.2f}MP"
    rows: list[dict] = []
    space = RenderingSpace(B, names)

    # --- scalar -------------------------------------------------------------------------------
    say(f"  fit scalar ({size}) …")
    x_true = np.asarray(rng.uniform(0.2, 1.5, N))
    warm = make_target(B, np.repeat(rng.uniform(0.2, 1.5, (N, 1)), C, axis=1), rng)
    T = make_target(B, np.repeat(x_true[:, None], C, axis=1), rng)
    fit(space, warm)                                         # fills the scalar Gram cache
    res: dict = {}
    t_fit = best_time(lambda: res.__setitem__("r", fit(space, T)), R)
    r = res["r"]
    x_fit = _weights(r, names)
    spaces = _fresh(B, names, R + 1)
    t_first = best_time(lambda: fit(spaces.pop(), T), R)
    t0 = time.perf_counter()
    A = B.reshape(N, -1).T.astype(np.float64)
    t_design = time.perf_counter() - t0
    t = T.reshape(-1).astype(np.float64)
    t_lstsq = best_time(lambda: res.__setitem__("x", np.linalg.lstsq(A, t, rcond=None)[0]), slow)
    x_ref = res["x"]
    tn = float(np.linalg.norm(t))
    r_fit = float(np.linalg.norm(A @ x_fit - t))
    r_ref = float(np.linalg.norm(A @ x_ref - t))
    diff = abs(r_fit - r_ref) / r_ref
    err = _rel(x_fit, x_ref)
    case = f"scalar {size}"
    rows.append(_row(case, "rendspace fit, Gram cached", t_fit, err, relative_residual=r_fit / tn,
                     residual_rel_diff=diff, speedup=t_lstsq / t_fit,
                     first_call_seconds=t_first, first_call_speedup=t_lstsq / t_first,
                     weight_error_vs_true=_rel(x_fit, x_true), condition=r.condition,
                     solver=r.path, rank=r.rank,
                     note=f"fit scalar: Gram-cached fit {t_lstsq / t_fit:.1f}× faster than "
                          f"numpy.linalg.lstsq ({t_fit:.3g} s vs {t_lstsq:.3g} s; first call "
                          f"with the Gram pass {t_first:.3g} s, {t_lstsq / t_first:.1f}×); "
                          f"residual norms differ by {diff:.1e} (relative)"))
    rows.append(_row(case, "rendspace fit, first call", t_first, err,
                     speedup=t_lstsq / t_first))
    rows.append(_row(case, "numpy.linalg.lstsq", t_lstsq, None, relative_residual=r_ref / tn,
                     design_seconds=t_design, weight_error_vs_true=_rel(x_ref, x_true)))

    # --- nonneg (same design) -----------------------------------------------------------------
    say(f"  fit nonneg ({size}) …")
    x_nn = np.asarray(rng.uniform(0.2, 1.5, N))
    x_nn[rng.choice(N, max(1, N // 4), replace=False)] = 0.0   # lights that are off
    Tn = make_target(B, np.repeat(x_nn[:, None], C, axis=1), rng)
    tv = Tn.reshape(-1).astype(np.float64)
    t_fitn = best_time(lambda: res.__setitem__("r", fit(space, Tn, nonneg=True)), R)
    rn = res["r"]
    xf = _weights(rn, names)
    t_nnls = best_time(lambda: res.__setitem__("x", nnls(A, tv)[0]), slow)
    xr = res["x"]
    x_ls = np.linalg.lstsq(A, tv, rcond=None)[0]
    tn = float(np.linalg.norm(tv))
    r_fit = float(np.linalg.norm(A @ xf - tv))
    r_ref = float(np.linalg.norm(A @ xr - tv))
    diff = abs(r_fit - r_ref) / r_ref
    case = f"nonneg {size}"
    active = int(np.count_nonzero(xr == 0))
    rows.append(_row(case, "rendspace fit nonneg=True", t_fitn, _rel(xf, xr),
                     relative_residual=r_fit / tn, residual_rel_diff=diff,
                     speedup=t_nnls / t_fitn, active_bounds=active,
                     weight_error_vs_true=_rel(xf, x_nn),
                     unconstrained_negative=int(np.count_nonzero(x_ls < 0)),
                     condition=rn.condition, solver=rn.path, rank=rn.rank,
                     note=f"fit nonneg: {t_nnls / t_fitn:.1f}× faster than scipy.optimize.nnls "
                          f"({t_fitn:.3g} s vs {t_nnls:.3g} s), {active} of {N} weights at the "
                          f"bound 0; residual norms differ by {diff:.1e} (relative)"))
    rows.append(_row(case, "scipy.optimize.nnls", t_nnls, None, relative_residual=r_ref / tn,
                     design_seconds=t_design, weight_error_vs_true=_rel(xr, x_nn)))
    A, t, tv = np.empty((0, 0)), np.empty(0), np.empty(0)  # free the float64 design (8·N·H·W·C B)

    # --- rgb ----------------------------------------------------------------------------------
    say(f"  fit rgb ({size}) …")
    w_true = rng.uniform(0.2, 1.5, (N, C))
    warm = make_target(B, rng.uniform(0.2, 1.5, (N, C)), rng)
    T = make_target(B, w_true, rng)
    fit(space, warm, mode="rgb")
    t_fit = best_time(lambda: res.__setitem__("r", fit(space, T, mode="rgb")), R)
    r = res["r"]
    x_fit = _weights(r, names)
    spaces = _fresh(B, names, R + 1)
    t_first = best_time(lambda: fit(spaces.pop(), T, mode="rgb"), R)
    t0 = time.perf_counter()
    As = [B[:, :, :, c].reshape(N, -1).T.astype(np.float64) for c in range(C)]
    t_design = time.perf_counter() - t0
    ts = [T[:, :, c].reshape(-1).astype(np.float64) for c in range(C)]

    def per_band():
        res["x"] = np.stack([np.linalg.lstsq(a, b, rcond=None)[0] for a, b in zip(As, ts)], 1)

    t_lstsq = best_time(per_band, slow)
    x_ref = res["x"]
    tn = float(np.sqrt(sum(float(b @ b) for b in ts)))
    r_fit = float(np.sqrt(sum(np.linalg.norm(a @ x_fit[:, c] - b) ** 2
                              for c, (a, b) in enumerate(zip(As, ts)))))
    r_ref = float(np.sqrt(sum(np.linalg.norm(a @ x_ref[:, c] - b) ** 2
                              for c, (a, b) in enumerate(zip(As, ts)))))
    As, ts = [], []   # free the per-band designs
    diff = abs(r_fit - r_ref) / r_ref
    err = _rel(x_fit, x_ref)
    case = f"rgb {size}"
    rows.append(_row(case, "rendspace fit, Gram cached", t_fit, err, relative_residual=r_fit / tn,
                     residual_rel_diff=diff, speedup=t_lstsq / t_fit,
                     first_call_seconds=t_first, first_call_speedup=t_lstsq / t_first,
                     weight_error_vs_true=_rel(x_fit, w_true), condition=r.condition,
                     solver=r.path, rank=r.rank,
                     note=f"fit rgb: Gram-cached fit {t_lstsq / t_fit:.1f}× faster than "
                          f"lstsq per band ({t_fit:.3g} s vs {t_lstsq:.3g} s; first call "
                          f"{t_first:.3g} s, {t_lstsq / t_first:.1f}×); residual norms differ "
                          f"by {diff:.1e} (relative)"))
    rows.append(_row(case, "rendspace fit, first call", t_first, err,
                     speedup=t_lstsq / t_first))
    rows.append(_row(case, "numpy.linalg.lstsq per band", t_lstsq, None,
                     relative_residual=r_ref / tn, design_seconds=t_design,
                     weight_error_vs_true=_rel(x_ref, w_true)))

    # --- robust -------------------------------------------------------------------------------
    say(f"  fit robust ({size}) …")
    x_true = np.asarray(rng.uniform(0.2, 1.5, N))
    T = make_target(B, np.repeat(x_true[:, None], C, axis=1), rng)
    moved = _blobs((H, W), OUTLIER_FRACTION, rng)
    bright = np.float32(3.0 * np.percentile(T, 99))
    T[moved] = bright * np.array([1.0, 0.8, 0.6], np.float32)[:C] if C == 3 else bright
    case = f"robust {size}"
    t_plain = best_time(lambda: res.__setitem__("r", fit(space, T)), slow)
    e_plain = _rel(_weights(res["r"], names), x_true)
    t_hub = best_time(lambda: res.__setitem__("r", fit(space, T, robust="huber")), slow)
    rh = res["r"]
    e_hub = _rel(_weights(rh, names), x_true)
    keep = (~moved).astype(np.float32)
    t_mask = best_time(lambda: res.__setitem__("r", fit(space, T, mask=keep)), slow)
    e_mask = _rel(_weights(res["r"], names), x_true)
    frac = float(moved.mean())
    rows.append(_row(case, "rendspace fit, plain", t_plain, None, weight_error_vs_true=e_plain,
                     outlier_fraction=frac))
    rows.append(_row(case, "rendspace fit, robust=huber", t_hub, None,
                     weight_error_vs_true=e_hub, outlier_fraction=frac,
                     iterations=rh.robust["iterations"],
                     downweighted_pixels=rh.robust["downweighted_pixels"],
                     note=f"fit robust: {100 * frac:.1f}% of pixels replaced by bright blobs; max "
                          f"relative weight error vs the true weights {e_plain:.2e} plain, "
                          f"{e_hub:.2e} with robust=huber ({rh.robust['iterations']} IRLS "
                          f"iterations, {t_hub:.3g} s), {e_mask:.2e} with the blobs masked out"))
    rows.append(_row(case, "rendspace fit, blobs masked", t_mask, None,
                     weight_error_vs_true=e_mask, outlier_fraction=frac))
    say(f"  fit residual pass ({size}) …")
    rows += residual_rows(B, rng, R + 1)
    return rows
