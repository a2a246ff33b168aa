"""Fit module weights so that the basis matches a target image (paper §7; Schoeneman et al. 1993).

.. math::

    \\hat x = \\arg\\min_x \\sum_p w_p \\Big\\| T_p - \\sum_n W_n(x) B_{n,p} \\Big\\|^2
    \\quad\\text{(optionally } x \\ge 0,\\ lo \\le x \\le hi,\\ + \\lambda\\|x\\|^2)

solved through the Gram matrix ``G_ij = I_i · I_j`` and ``c_i = I · I_i`` (paper §7,
``β = B⁻¹ c``), column-scaled, with a QR fallback for ill-conditioned bases (see
:mod:`rendspace_photo.inverse.solve`). The result's ``weights`` use the look-file schema, so
``rendspace relight SPACE --look FIT.json`` reproduces the fitted image.
"""
from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..blocks import row_bytes
from ..budget import require
from ..cluster import scheduled
from ..errors import InputError, ShapeError
from ..relight.kernel import weighted_sum
from ..relight.stream import streamed_sum
from .cache import stored_gram
from .normal import MODES, chunk_pixels, gram_pass, qr_pass
from .solve import RANK_RTOL, Constraints, solve_problem
from .target import TargetImage

__all__ = ["FitResult", "fit", "fit_memory", "read_mask", "HUBER_K", "TargetImage",
           "target_array"]

#: Huber threshold in units of the robust residual scale (95% efficiency for Gaussian noise).
HUBER_K = 1.345
_ROBUST = ("huber",)


@dataclass
class FitResult:
    """Fitted weights and diagnostics.

    Attributes
    ----------
    weights : dict
        Look-file mapping, every light listed (scalar, per-band list or ``{"matrix": …}``).
    matrices : (N, M, C) ndarray
        The same weights as matrices.
    image : (H, W, M) ndarray of float32
        The fitted image ``Σ W_n B_n`` (computed on first access).
    residual : (H, W, M) ndarray of float32
        ``target − image`` (0 where the target is NaN/Inf; computed on first access).
    residual_rms : float
        ``√(Σ w_p ‖r_p‖² / (M Σ w_p))`` in the target's units.
    relative_residual : float
        ``‖r‖_w / ‖T‖_w``.
    rank, condition : int, float
        Of the column-scaled design (worst sub-problem for ``rgb``).
    contribution : dict
        Per light, its share ``⟨W_n B_n, fit⟩_w / ‖fit‖²_w`` of the fitted image (sums to 1).
    target_info : dict or None
        How a target file was decoded (:attr:`~rendspace_photo.inverse.target.TargetImage.info`:
        white balance, exposure scale, clipped pixels of a RAW target); ``None`` for an array.
    excluded : list of str
        Lights left out of the fit (``leave_out``): weight 0 in ``weights`` (so the look relights
        without them), absent from ``matrices`` and ``image``, which are those of the others.
    """

    weights: dict
    matrices: np.ndarray
    mode: str
    constraints: Constraints
    residual_rms: float
    relative_residual: float
    rank: int
    condition: float
    contribution: dict
    dead: list
    path: str
    ridge_abs: float
    pixels_used: int
    nonfinite_target_pixels: int
    robust: dict | None = None
    warnings: list = field(default_factory=list)
    target_info: dict | None = None
    excluded: list = field(default_factory=list)
    _space: object = field(default=None, repr=False)
    _target: np.ndarray | None = field(default=None, repr=False)
    _image: np.ndarray | None = field(default=None, repr=False)

    @property
    def image(self) -> np.ndarray:
        if self._image is None:
            self._image = _weighted(self._space, self.matrices)
        return self._image

    @property
    def residual(self) -> np.ndarray:
        r = self._target - self.image
        return np.where(np.isfinite(self._target), r, 0.0).astype(np.float32)

    def to_json(self) -> dict:
        """FIT.json: a look file (``weights``) plus the diagnostics."""
        return {
            "weights": self.weights, "mode": self.mode,
            "constraints": self.constraints.to_json(),
            "residual_rms": self.residual_rms, "relative_residual": self.relative_residual,
            "rank": self.rank, "condition": self.condition, "solver": self.path,
            "ridge_absolute": self.ridge_abs, "contribution": self.contribution,
            "dead": self.dead, "pixels_used": self.pixels_used,
            "nonfinite_target_pixels": self.nonfinite_target_pixels, "robust": self.robust,
            "warnings": self.warnings, "target_read": self.target_info,
            **({"excluded": self.excluded} if self.excluded else {}),
        }


def target_array(target):
    """``target`` itself, refusing a file name: files are decoded by the ingest layer.

    Raises
    ------
    InputError
        For a path: decode it with :func:`rendspace_photo.ingest.target.load_target` first.
    """
    if isinstance(target, (str, bytes)) or hasattr(target, "__fspath__"):
        raise InputError(f"a fit target is an image array or a TargetImage, got the file name "
                         f"{str(target)!r}: decode it with rendspace_photo.ingest.target."
                         "load_target(path, colour_space=space.colour_space, "
                         "provenance=space.provenance)")
    return target


def read_mask(path) -> np.ndarray:
    """Per-pixel weights from a mask image: white (1) fits, black (0) is ignored, grey weighs.

    Integer files give ``code / (2^bits − 1)`` (no transfer function: a mask is not a picture);
    several channels are averaged.
    """
    from ..io.oiio_files import open_input

    inp = open_input(path)
    try:
        spec = inp.spec()
        data = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if data is None:
            raise InputError(f"cannot read mask {str(path)!r}: {inp.geterror()}")
    finally:
        inp.close()
    data = np.asarray(data, np.float32).reshape(spec.height, spec.width, spec.nchannels)
    ch = [i for i, c in enumerate(spec.channelnames) if c not in ("A", "alpha")] or [0]
    return data[:, :, ch].mean(axis=2)


def _pixel_weights(space, target, mask, exclude=None):
    H, W = space.shape
    if np.isfinite(np.max(target)) and np.isfinite(np.min(target)):
        # two reductions without a temporary (NaN propagates, ±inf is an extreme): all finite
        bad = 0
        w = np.ones(target.shape[:2])
    else:
        finite = np.all(np.isfinite(target), axis=2)
        bad = int(finite.size - np.count_nonzero(finite))
        w = finite.astype(np.float64)
    if exclude is not None:
        w[exclude] = 0.0
    if mask is not None:
        m = np.asarray(mask, dtype=np.float64)
        if m.ndim == 3:
            m = m.mean(axis=2)
        if m.shape != (H, W):
            raise ShapeError("mask size differs from the space", expected=(H, W), actual=m.shape)
        if not np.all(np.isfinite(m)) or m.min() < 0:
            raise InputError("mask weights must be finite and ≥ 0")
        w *= m
    if not np.any(w > 0):
        raise InputError("the mask (with the target's NaN/Inf pixels removed) selects no pixel")
    return w, bad


def _matrices(mode, sols, N, C):
    M = C
    W = np.zeros((N, M, C))
    if mode == "scalar":
        for n in range(N):
            W[n] = sols[0].x[n, 0] * np.eye(C)
    elif mode == "rgb":
        for c, s in enumerate(sols):
            W[:, c, c] = s.x[:, 0]
    else:
        x = sols[0].x  # (N·C, M): W_n[m, c] = x[n·C + c, m]
        for n in range(N):
            W[n] = x[n * C:(n + 1) * C, :].T
    return W


def _look_weights(mode, W, names):
    out = {}
    for n, name in enumerate(names):
        if mode == "scalar":
            out[name] = float(W[n, 0, 0])
        elif mode == "rgb":
            out[name] = [float(v) for v in np.diag(W[n])]
        else:
            out[name] = {"matrix": W[n].tolist()}
    return out


def _fit_leaving_out(space, target, leave_out, **options) -> FitResult:
    """:func:`fit` on the space without the lights ``leave_out``; they get weight 0."""
    from ..space import RenderingSpace

    unknown = [n for n in leave_out if n not in space.names]
    if unknown:
        raise InputError(f"cannot leave out unknown light(s) {', '.join(unknown)}; lights: "
                         f"{', '.join(space.names)}")
    gone = set(leave_out)
    keep = [i for i, n in enumerate(space.names) if n not in gone]
    if not keep:
        raise InputError("every light is left out: nothing remains to fit with")
    sub = RenderingSpace(space.images[keep], [space.names[i] for i in keep],
                         lights=[space.lights[i] for i in keep], colour_space=space.colour_space,
                         bands=space.bands, provenance=space.provenance)
    res = fit(sub, target, **options)
    C = space.n_bands
    zero = {"scalar": 0.0, "rgb": [0.0] * C, "matrix": {"matrix": np.zeros((C, C)).tolist()}}
    res.weights = {n: res.weights[n] if n not in gone else zero[res.mode] for n in space.names}
    res.contribution = {n: res.contribution.get(n, 0.0) for n in space.names}
    res.excluded = [n for n in space.names if n in gone]
    return res


def _solve_all(space, mode, target, w, cons, gram):
    names = list(space.names)
    N, C = space.n_lights, space.n_bands
    probs = gram_pass(mode, space.basis, target, w, gram=gram)
    col_names = names if mode != "matrix" else [f"{n}.{b}" for n in names for b in space.bands]
    # a singular value below the storage's epsilon (relative) is rounding, not a distinct light
    rtol = max(RANK_RTOL, float(np.finfo(space.basis.dtype).eps))
    sols = []
    for i, prob in enumerate(probs):
        def factory(scale, i=i):
            return qr_pass(mode, space.basis, target, w, scale=[scale] * len(probs), only=i)[i]
        sols.append(solve_problem(prob, cons, qr_factory=factory, names=col_names,
                                  rank_rtol=rtol))
    return probs, sols, _matrices(mode, sols, N, C)


#: Below this ``‖r‖²/‖T‖²`` the residual from the normal equations is recomputed from the pixels.
_NORMAL_RESIDUAL_MIN = 1e-8


def _normal_residual(probs, sols) -> tuple[float, float]:
    """``‖r‖²_w = tᵀWt − 2 xᵀb + xᵀGx`` and ``‖T‖²_w`` from the compressed problems."""
    res2 = tnorm = 0.0
    for p, sol in zip(probs, sols):
        x = sol.x
        res2 += float(np.sum(p.tt) - 2 * np.sum(x * p.b) + np.sum(x * (p.G @ x)))
        tnorm += float(np.sum(p.tt))
    return max(res2, 0.0), tnorm


def _residual(space, W, target, w):
    """Fitted image, per-pixel squared residual norm (float64) and ‖T‖²_w."""
    img = _weighted(space, W.astype(np.float64))
    t64 = target.astype(np.float64)
    rr = np.sum((t64 - img) ** 2, axis=2)
    return img, rr, float(np.sum(w * np.sum(t64 ** 2, axis=2)))


def fit_memory(H: int, W: int, C: int) -> int:
    """Bytes a fit holds besides its blocks: the target and its cleaned copy, the fitted image
    (float32), the pixel weights and squared residuals (float64)."""
    return H * W * (3 * C * 4 + 3 * 8)


def _weighted(space, W):
    """``Σ W_n B_n``: the kernel on an in-memory basis, row blocks of a lazy one."""
    if space.is_lazy:
        return streamed_sum(space.basis, W, what="fitted image")
    return weighted_sum(space.images, W)


def _cached_gram(space, mode):
    stored_gram(space)   # a Gram matrix read lazily from the file: checked on this first use
    cache = space.derived.setdefault("gram", {})
    if mode not in cache:
        cache[mode] = [p.G for p in gram_pass(mode, space.basis, None)]
    return cache[mode]


@scheduled
def fit(space, target, *, mode: str = "scalar", nonneg: bool = False, bounds=None,
        ridge: float = 0.0, mask=None, robust: str | None = None, max_iter: int = 20,
        tol: float = 1e-6, leave_out: Sequence[str] = ()) -> FitResult:
    """Fit module weights of ``space`` to a target image.

    Parameters
    ----------
    space : RenderingSpace
    target : (H, W, C) array_like or TargetImage
        Linear target in the space's colour space. A file is decoded first with
        :func:`rendspace_photo.ingest.target.load_target` and the space's provenance (a RAW
        target with the space's white balance, brought to its reference exposure, so the weights
        are in the space's units). NaN/Inf pixels, and the clipped pixels of a RAW target, are
        left out of the fit and counted.
    mode : {'scalar', 'rgb', 'matrix'}, optional
        One weight per light; one per light and band; or a 3×3 matrix per light (RGB spaces).
    nonneg : bool, optional
        Non-negative weights (lights cannot emit negative light).
    bounds : (float, float), optional
        Box bounds on every weight.
    ridge : float, optional
        Ridge parameter ``λ`` relative to the Gram's scale (mean of its diagonal); ≥ 0.
    mask : (H, W) array_like or path-like, optional
        Per-pixel weights ≥ 0 (white fits, black ignores).
    robust : {'huber'}, optional
        Iteratively reweighted least squares with Huber weights on the per-pixel residual norm,
        threshold ``HUBER_K · √C · σ̂`` with the per-band noise
        ``σ̂² = median(‖r_p‖²) / median(χ²_C)`` (classical Huber for one band): pixels that moved
        between frames stop pulling. The reported residuals are then the Huber-weighted ones.
    max_iter, tol : optional
        IRLS iterations and the relative weight-change that stops them.
    leave_out : sequence of str, optional
        Lights to leave out of the basis (leave-one-out evaluation: how well do the others
        explain a target?). They get weight 0 in the result's look; memory: a copy of the
        other lights' images for the duration of the fit.
    scheduler : str or distributed.Client, optional
        Run the Gram pass, the right-hand sides and the fitted image on Dask (``'threads'``,
        ``'processes'``, a scheduler address: :func:`rendspace_photo.cluster.use_scheduler`;
        default the one in force, else local). The compressed problems equal the local ones to
        float64 rounding (the blocks' sums are added in a tree).

    Returns
    -------
    FitResult
    """
    if leave_out:
        return _fit_leaving_out(space, target, list(leave_out), mode=mode, nonneg=nonneg,
                                bounds=bounds, ridge=ridge, mask=mask, robust=robust,
                                max_iter=max_iter, tol=tol)
    if mode not in MODES:
        raise InputError(f"unknown fit mode {mode!r}; valid: {', '.join(MODES)}")
    if robust is not None and robust not in _ROBUST:
        raise InputError(f"unknown robust loss {robust!r}; valid: {', '.join(_ROBUST)}")
    cons = Constraints(nonneg=nonneg, bounds=None if bounds is None else tuple(bounds),
                       ridge=ridge)
    N, C = space.n_lights, space.n_bands
    H, Wd = space.shape
    if mode == "matrix" and C != 3:
        raise InputError(f"matrix mode fits 3×3 colour matrices and needs a 3-band space; this "
                         f"one has {C} bands (use scalar or rgb)")
    target = target_array(target)
    target_info, exclude, warnings = None, None, []
    if isinstance(target, TargetImage):
        target_info, exclude, warnings = target.info, target.clipped, list(target.warnings)
        target = target.image
    target = np.asarray(target, dtype=np.float32)
    if target.ndim == 2:
        target = target[:, :, None]
    if target.shape[:2] != (H, Wd):
        raise ShapeError("target size differs from the space", expected=(H, Wd),
                         actual=target.shape[:2])
    if target.shape[2] != C:
        raise ShapeError("target bands differ from the space's", expected=C,
                         actual=target.shape[2])
    if isinstance(mask, (str, Path)):
        mask = read_mask(mask)
    require(f"fit of {N} lights × {Wd}×{H} px", fit_memory(H, Wd, C),
            N * chunk_pixels(N) * C * 8 * 3 + (row_bytes(space.basis) if space.is_lazy else 0),
            advice="fit a crop of the space, or use fewer lights",
            held_name="target, weights and fitted image")
    w, bad = _pixel_weights(space, target, mask, exclude)
    if bad:
        warnings.append(f"{bad} target pixel(s) with NaN/Inf left out of the fit")
    tclean = (target if not bad else
              np.where(np.isfinite(target), target, 0.0).astype(np.float32))
    plain = mask is None and bad == 0 and exclude is None
    wpass = None if plain else w
    gram = _cached_gram(space, mode) if plain else None
    probs, sols, W = _solve_all(space, mode, tclean, wpass, cons, gram)
    img = None
    res2, tnorm = _normal_residual(probs, sols)
    if robust is not None or not res2 > _NORMAL_RESIDUAL_MIN * tnorm:
        # robust weights need per-pixel residuals; a near-perfect fit loses the residual to
        # cancellation in tᵀt − 2xᵀb + xᵀGx: both take one explicit pass
        img, rr, tnorm = _residual(space, W, tclean, w)
        res2 = float(np.sum(w * rr))
    robust_info = None
    if robust == "huber":
        from scipy.stats import chi2

        base = w
        it, converged = 0, False
        chi_med = float(chi2.ppf(0.5, C))
        for it in range(1, max_iter + 1):
            sel = base > 0
            # per-band noise σ from the median squared residual norm (χ²_C for Gaussian noise)
            sigma = float(np.sqrt(np.median(rr[sel]) / chi_med))
            sigma = sigma if sigma > 0 else float(np.sqrt(np.mean(rr[sel]) / C)) or 1.0
            thresh = HUBER_K * np.sqrt(C) * sigma
            hub = np.minimum(1.0, thresh / np.maximum(np.sqrt(rr), 1e-300))
            w_new = base * hub
            change = float(np.abs(w_new - w).max() / max(w.max(), 1e-300))
            w = w_new
            probs, sols, W = _solve_all(space, mode, tclean, w, cons, None)
            img, rr, tnorm = _residual(space, W, tclean, w)
            res2 = float(np.sum(w * rr))
            if change < tol:
                converged = True
                break
        if not converged:
            warnings.append(f"robust fit stopped after {max_iter} iterations without converging "
                            f"(last relative weight change {change:.2e})")
        robust_info = {"loss": "huber", "k": HUBER_K, "iterations": it, "converged": converged,
                       "sigma": sigma, "threshold": float(thresh),
                       "downweighted_pixels": int(np.count_nonzero(w < base * (1 - 1e-12)))}
    wsum = float(w.sum())
    residual_rms = float(np.sqrt(res2 / (wsum * C)))
    relative = float(np.sqrt(res2 / tnorm)) if tnorm > 0 else float("inf")
    if not tnorm > 0:
        warnings.append("the target is zero wherever it is fitted: the relative residual is "
                        "undefined (reported as inf, null in JSON)")
    # contributions from the Gram: share_n = x_nᵀ (G x)_n / xᵀ G x, summed over sub-problems
    shares = np.zeros(N)
    total = 0.0
    for prob, sol in zip(probs, sols):
        Gx = prob.G @ sol.x
        per = np.sum(sol.x * Gx, axis=1)
        if mode == "matrix":
            per = per.reshape(N, C).sum(axis=1)
        shares += per
        total += float(np.sum(per))
    contribution = {n: float(shares[i] / total) if total > 0 else 0.0
                    for i, n in enumerate(space.names)}
    dead = sorted({space.names[i // (C if mode == "matrix" else 1)]
                   for s in sols for i in np.flatnonzero(s.dead)})
    for s in sols:
        warnings.extend(x for x in s.warnings if x not in warnings)
    worst = max(sols, key=lambda s: s.condition)
    return FitResult(
        weights=_look_weights(mode, W, space.names), matrices=W, mode=mode,
        constraints=cons, residual_rms=residual_rms, relative_residual=relative,
        rank=min(s.rank for s in sols), condition=worst.condition, contribution=contribution,
        dead=dead, path="qr" if any(s.path == "qr" for s in sols) else "gram",
        ridge_abs=max(s.ridge_abs for s in sols), pixels_used=int(np.count_nonzero(w > 0)),
        nonfinite_target_pixels=bad, robust=robust_info, warnings=warnings,
        target_info=target_info, _space=space,
        _target=target, _image=img)
