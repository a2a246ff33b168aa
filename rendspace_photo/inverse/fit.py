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

from ..blocks import read_overhead, row_bytes
from ..budget import require
from ..cluster import scheduled
from ..errors import InputError, ShapeError
from .cache import stored_gram
from .normal import (MODES, NUMPY_VALUES, Problem, chunk_pixels, gram_pass, qr_pass,
                     residual_pass)
from .solve import RANK_RTOL, Constraints, Solution, solve_problem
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
        t = self._target
        if t is None:
            raise InputError("this fit no longer holds its target (fit_many keeps targets only "
                             "with keep_targets=True): no residual image")
        return np.where(np.isfinite(t), t - self.image, 0.0).astype(np.float32)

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


def _without(space, leave_out: Sequence[str]):
    """The space without the lights ``leave_out`` (their images copied out once)."""
    from ..space import RenderingSpace

    unknown = [n for n in leave_out if n not in space.names]
    if unknown:
        raise InputError(f"cannot leave out unknown light(s) {', '.join(unknown)}; lights: "
                         f"{', '.join(space.names)}")
    gone = set(leave_out)
    keep = [i for i, n in enumerate(space.names) if n not in gone]
    if not keep:
        raise InputError("every light is left out: nothing remains to fit with")
    return RenderingSpace(space.images[keep], [space.names[i] for i in keep],
                          lights=[space.lights[i] for i in keep], colour_space=space.colour_space,
                          bands=space.bands, provenance=space.provenance)


def _with_left_out(res: FitResult, space, leave_out: Sequence[str]) -> FitResult:
    """A fit of the sub-space of :func:`_without` in terms of ``space``: weight 0 for the
    lights left out."""
    gone = set(leave_out)
    C = space.n_bands
    zero = {"scalar": 0.0, "rgb": [0.0] * C, "matrix": {"matrix": np.zeros((C, C)).tolist()}}
    res.weights = {n: res.weights[n] if n not in gone else zero[res.mode] for n in space.names}
    res.contribution = {n: res.contribution.get(n, 0.0) for n in space.names}
    res.excluded = [n for n in space.names if n in gone]
    return res


def _fit_leaving_out(space, target, leave_out, **options) -> FitResult:
    """:func:`fit` on the space without the lights ``leave_out``; they get weight 0."""
    return _with_left_out(fit(_without(space, leave_out), target, **options), space, leave_out)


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
    """Fitted image, per-pixel squared residual norm (float64) and ‖T‖²_w: one float64 pass
    (:func:`~rendspace_photo.inverse.normal.residual_pass`), the same for a lazy and an
    in-memory basis."""
    return residual_pass(space.basis, W, target, w)


def fit_memory(H: int, W: int, C: int) -> int:
    """Bytes a fit holds besides its blocks: the target and its cleaned copy, the fitted image
    (float32), the pixel weights and squared residuals (float64)."""
    return H * W * (3 * C * 4 + 3 * 8)


def _weighted(space, W):
    """``Σ W_n B_n``: the kernel on an in-memory basis, row blocks of a lazy one; numpy for a
    basis of at most :data:`~rendspace_photo.inverse.normal.NUMPY_VALUES` values (no numba); the
    factors of a compressed one (its cost grows with the rank)."""
    if space.compressed is not None:   # fitted to the compressed basis itself: nothing to refuse
        from ..relight.compressed import compressed_sum

        return compressed_sum(space.compressed, W, check=False)
    if space.is_lazy:
        from ..relight.stream import streamed_sum

        return streamed_sum(space.basis, W, what="fitted image")
    if space.images.size <= NUMPY_VALUES:
        from ..relight.small import numpy_weighted_sum

        return numpy_weighted_sum(space.images, W)
    from ..relight.kernel import weighted_sum

    return weighted_sum(space.images, W)


def _cached_gram(space, mode):
    """The space's Gram matrices of ``mode`` (unit pixel weights), or None when not known yet:
    the fit then computes them in its own pass, with the right-hand sides, and keeps them
    (:func:`_keep_gram`)."""
    stored_gram(space)   # a Gram matrix read lazily from the file: checked on this first use
    cache = space.derived.setdefault("gram", {})
    if mode not in cache and space.compressed is not None:   # V·(UᵀU)·Vᵀ: no pixel pass
        from ..gram import grams_from_cross

        cache.update(grams_from_cross(space.compressed.cross_gram(), space.n_bands))
    return cache.get(mode)


def _keep_gram(space, mode, probs) -> None:
    """Cache the Gram matrices of a plain fit's pass for the next target."""
    space.derived.setdefault("gram", {})[mode] = [p.G.copy() for p in probs]


# --- the stages of a fit ------------------------------------------------------------------------
@dataclass
class _Job:
    """A validated fit: the options and the target as every later stage reads them."""

    mode: str
    cons: Constraints
    robust: str | None
    max_iter: int
    tol: float
    target: np.ndarray            # (H, W, C) float32 as given (NaN kept: FitResult.residual)
    clean: np.ndarray             # the same with NaN/Inf set to 0
    w: np.ndarray                 # (H, W) float64 pixel weights (mask × finite × not clipped)
    bad: int                      # target pixels with NaN/Inf
    masked: bool                  # a mask was given
    clipped: bool                 # the target marks pixels to leave out (RAW clipping)
    target_info: dict | None
    warnings: list[str]

    @property
    def plain(self) -> bool:
        """Every pixel weighs 1: the space's cached Gram matrices apply."""
        return not (self.masked or self.bad or self.clipped)


def _check_options(space, *, mode: str, nonneg: bool, bounds, ridge: float,
                   robust: str | None) -> Constraints:
    """The options that do not depend on the target: refused before any target is read."""
    if mode not in MODES:
        raise InputError(f"unknown fit mode {mode!r}; valid: {', '.join(MODES)}")
    if robust is not None and robust not in _ROBUST:
        raise InputError(f"unknown robust loss {robust!r}; valid: {', '.join(_ROBUST)}")
    cons = Constraints(nonneg=nonneg, bounds=None if bounds is None else tuple(bounds),
                       ridge=ridge)
    if mode == "matrix" and space.n_bands != 3:
        raise InputError(f"matrix mode fits 3×3 colour matrices and needs a 3-band space; this "
                         f"one has {space.n_bands} bands (use scalar or rgb)")
    return cons


def _validate(space, target, *, mode: str, nonneg: bool, bounds, ridge: float, mask,
              robust: str | None, max_iter: int, tol: float) -> _Job:
    """Stage 1: check the options and the target against the space, before any pass."""
    cons = _check_options(space, mode=mode, nonneg=nonneg, bounds=bounds, ridge=ridge,
                          robust=robust)
    N, C = space.n_lights, space.n_bands
    H, Wd = space.shape
    target = target_array(target)
    target_info, exclude, warnings = None, None, []
    if isinstance(target, TargetImage):
        target_info, exclude, warnings = target.info, target.clipped, list(target.warnings)
        target = target.image
    image = np.asarray(target, dtype=np.float32)
    if image.ndim == 2:
        image = image[:, :, None]
    if image.shape[:2] != (H, Wd):
        raise ShapeError("target size differs from the space", expected=(H, Wd),
                         actual=image.shape[:2])
    if image.shape[2] != C:
        raise ShapeError("target bands differ from the space's", expected=C,
                         actual=image.shape[2])
    if isinstance(mask, (str, Path)):
        mask = read_mask(mask)
    reader = (row_bytes(space.basis) + read_overhead(space.basis)) if space.is_lazy else 0
    require(f"fit of {N} lights × {Wd}×{H} px", fit_memory(H, Wd, C),
            N * chunk_pixels(N) * C * 8 * 3 + reader,
            advice="fit a crop of the space, or use fewer lights",
            held_name="target, weights and fitted image")
    w, bad = _pixel_weights(space, image, mask, exclude)
    if bad:
        warnings.append(f"{bad} target pixel(s) with NaN/Inf left out of the fit")
    clean = image if not bad else np.where(np.isfinite(image), image, 0.0).astype(np.float32)
    return _Job(mode=mode, cons=cons, robust=robust, max_iter=max_iter, tol=tol, target=image,
                clean=clean, w=w, bad=bad, masked=mask is not None, clipped=exclude is not None,
                target_info=target_info, warnings=warnings)


@dataclass(frozen=True)
class _Design:
    """Stage 2: the unknowns of the mode (paper §7's columns) and the rank tolerance."""

    columns: list[str]            # one name per unknown of a sub-problem
    rank_rtol: float


def _design(space, mode: str) -> _Design:
    names = list(space.names)
    columns = names if mode != "matrix" else [f"{n}.{b}" for n in names for b in space.bands]
    # a singular value below the storage's epsilon (relative) is rounding, not a distinct light
    return _Design(columns, max(RANK_RTOL, float(np.finfo(space.basis.dtype).eps)))


def _normal_equations(space, job: _Job, weights, gram) -> list[Problem]:
    """Stage 3: the Gram matrices (or the cached ones) and right-hand sides, one pass."""
    return gram_pass(job.mode, space.basis, job.clean, weights, gram=gram)


def _solve(space, job: _Job, design: _Design, probs: list[Problem], weights
           ) -> tuple[list[Solution], np.ndarray]:
    """Stage 4: each sub-problem solved under the constraints (a QR pass where the Gram is too
    ill-conditioned); the weights as (N, M, C) matrices."""
    sols = []
    for i, prob in enumerate(probs):
        def factory(scale, i=i) -> Problem:
            qprob = qr_pass(job.mode, space.basis, job.clean, weights,
                            scale=[scale] * len(probs), only=i)[i]
            assert qprob is not None    # the pass returns the sub-problem it was asked for
            return qprob
        sols.append(solve_problem(prob, job.cons, qr_factory=factory, names=design.columns,
                                  rank_rtol=design.rank_rtol))
    return sols, _matrices(job.mode, sols, space.n_lights, space.n_bands)


@dataclass
class _Fitted:
    """A solved fit and its residual: what the report reads."""

    w: np.ndarray                 # the pixel weights it was solved with
    probs: list[Problem]
    sols: list[Solution]
    W: np.ndarray                 # (N, M, C) weight matrices
    res2: float                   # ‖r‖²_w
    tnorm: float                  # ‖T‖²_w
    img: np.ndarray | None = None
    rr: np.ndarray | None = None  # (H, W) per-pixel ‖r_p‖² (float64), where computed

    def explicit_residual(self, space, job: _Job) -> None:
        """One pass for the fitted image and the per-pixel residuals."""
        self.img, self.rr, self.tnorm = _residual(space, self.W, job.clean, self.w)
        self.res2 = float(np.sum(self.w * self.rr))


def _least_squares(space, job: _Job, design: _Design, w: np.ndarray, *, weights, gram
                   ) -> _Fitted:
    """Stages 3 and 4 for pixel weights ``w`` (passed to the passes as ``weights``: ``None``
    when they are all 1)."""
    probs = _normal_equations(space, job, weights, gram)
    sols, W = _solve(space, job, design, probs, weights)
    return _Fitted(w, probs, sols, W, *_normal_residual(probs, sols))


def _huber(space, job: _Job, design: _Design, fitted: _Fitted) -> tuple[_Fitted, dict]:
    """Stage 5: iteratively reweighted least squares with Huber weights (see :func:`fit`)."""
    from scipy.stats import chi2

    C = space.n_bands
    base, w, rr = fitted.w, fitted.w, fitted.rr
    assert rr is not None               # the robust fit starts from the explicit residual
    it, converged, change = 0, False, float("inf")
    sigma = thresh = 0.0
    chi_med = float(chi2.ppf(0.5, C))
    for it in range(1, job.max_iter + 1):
        sel = base > 0
        # per-band noise σ from the median squared residual norm (χ²_C for Gaussian noise)
        sigma = float(np.sqrt(np.median(rr[sel]) / chi_med))
        sigma = sigma if sigma > 0 else float(np.sqrt(np.mean(rr[sel]) / C)) or 1.0
        thresh = float(HUBER_K * np.sqrt(C) * sigma)
        hub = np.minimum(1.0, thresh / np.maximum(np.sqrt(rr), 1e-300))
        w_new = base * hub
        change = float(np.abs(w_new - w).max() / max(w.max(), 1e-300))
        w = w_new
        fitted = _least_squares(space, job, design, w, weights=w, gram=None)
        fitted.explicit_residual(space, job)
        rr = fitted.rr
        assert rr is not None
        if change < job.tol:
            converged = True
            break
    if not converged:
        job.warnings.append(f"robust fit stopped after {job.max_iter} iterations without "
                            f"converging (last relative weight change {change:.2e})")
    info = {"loss": "huber", "k": HUBER_K, "iterations": it, "converged": converged,
            "sigma": sigma, "threshold": thresh,
            "downweighted_pixels": int(np.count_nonzero(w < base * (1 - 1e-12)))}
    return fitted, info


def _report(space, job: _Job, fitted: _Fitted, robust_info: dict | None) -> FitResult:
    """Stage 6: residuals, contributions, dead lights and warnings as a :class:`FitResult`."""
    N, C = space.n_lights, space.n_bands
    mode, sols, warnings = job.mode, fitted.sols, job.warnings
    res2, tnorm = fitted.res2, fitted.tnorm
    residual_rms = float(np.sqrt(res2 / (float(fitted.w.sum()) * C)))
    relative = float(np.sqrt(res2 / tnorm)) if tnorm > 0 else float("inf")
    if not tnorm > 0:
        warnings.append("the target is zero wherever it is fitted: the relative residual is "
                        "undefined (reported as inf, null in JSON)")
    # contributions from the Gram: share_n = x_nᵀ (G x)_n / xᵀ G x, summed over sub-problems
    shares = np.zeros(N)
    total = 0.0
    for prob, sol in zip(fitted.probs, sols):
        per = np.sum(sol.x * (prob.G @ sol.x), axis=1)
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
        weights=_look_weights(mode, fitted.W, space.names), matrices=fitted.W, mode=mode,
        constraints=job.cons, residual_rms=residual_rms, relative_residual=relative,
        rank=min(s.rank for s in sols), condition=worst.condition, contribution=contribution,
        dead=dead, path="qr" if any(s.path == "qr" for s in sols) else "gram",
        ridge_abs=max(s.ridge_abs for s in sols),
        pixels_used=int(np.count_nonzero(fitted.w > 0)), nonfinite_target_pixels=job.bad,
        robust=robust_info, warnings=warnings, target_info=job.target_info, _space=space,
        _target=job.target, _image=fitted.img)


def _fit_job(space, job: _Job, *, gram=None) -> FitResult:
    """Stages 2–6 of a validated fit. ``gram``: the Gram matrices of ``job.w`` when the caller
    has them (:func:`fit` passes the space's cached ones for a plain fit; a plain fit without
    them computes them with its right-hand sides, in one pass, and caches them)."""
    design = _design(space, job.mode)
    weights = None if job.plain else job.w
    fitted = _least_squares(space, job, design, job.w, weights=weights, gram=gram)
    if job.plain and gram is None:      # one pass gave the Gram and the right-hand sides
        _keep_gram(space, job.mode, fitted.probs)
    if job.robust is not None or not fitted.res2 > _NORMAL_RESIDUAL_MIN * fitted.tnorm:
        # robust weights need per-pixel residuals; a near-perfect fit loses the residual to
        # cancellation in tᵀt − 2xᵀb + xᵀGx: both take one explicit pass
        fitted.explicit_residual(space, job)
    robust_info = None
    if job.robust == "huber":
        fitted, robust_info = _huber(space, job, design, fitted)
    return _report(space, job, fitted, robust_info)


@scheduled
def fit(space, target, *, mode: str = "scalar", nonneg: bool = False, bounds=None,
        ridge: float = 0.0, mask=None, robust: str | None = None, max_iter: int = 20,
        tol: float = 1e-6, leave_out: Sequence[str] = ()) -> FitResult:
    """Fit module weights of ``space`` to a target image.

    The stages, one function each: validate the options and the target; the design (the
    unknowns of ``mode``); the Gram matrices and right-hand sides (one pass, or the cached Gram);
    the constrained solve; the robust reweighting; the report.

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
    job = _validate(space, target, mode=mode, nonneg=nonneg, bounds=bounds, ridge=ridge,
                    mask=mask, robust=robust, max_iter=max_iter, tol=tol)
    return _fit_job(space, job, gram=_cached_gram(space, mode) if job.plain else None)
