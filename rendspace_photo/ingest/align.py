"""Align a frame to a reference frame lit by a different light, to sub-pixel accuracy.

A rendering space needs its frames pixel-registered: the camera may be bumped between exposures,
and every basis image must then be brought onto one grid. Frames are lit by *different* lights, so
raw intensities do not match; alignment therefore works on a lighting-robust image
(:func:`lighting_robust_image`): the log of the channel-mean luminance, locally normalised (subtract
the local mean, divide by the local standard deviation, both Gaussian-weighted and restricted to
usable pixels). A smooth change of illumination multiplies radiance, adds a smooth term to the log
and is removed by the local normalisation; what remains is texture and geometric edges, shared by
both frames. Dark (noise-dominated), clipped and non-finite pixels are masked out.

The estimate is made in two stages, each by a library:

1. an integer-plus-sub-pixel translation by phase correlation
   (:func:`skimage.registration.phase_cross_correlation` with upsampling), which gives a start
   inside the basin of the second stage for shifts of any size;
2. refinement of the requested motion model by maximising the enhanced correlation coefficient
   (ECC, Evangelidis & Psarakis 2008, :func:`cv2.findTransformECC` with an input mask and Gaussian
   pre-filter), coarse to fine over a ``cv2.pyrDown`` pyramid;
3. a few rounds of outlier rejection at full resolution: pixels whose residual exceeds
   ``OUTLIER_MADS`` robust standard deviations (structure one light shows and the other does not: a
   crease shaded differently, a shadow's detail) leave ECC's mask and the fit is repeated.

OpenCV ≥ 5 also has ``findTransformECCMultiScale``/``findTransformECCWithMask``; the project
supports OpenCV ≥ 4.8, so the pyramid loop is kept here and the reference mask is carried into
ECC's input mask through the current estimate.

Transform convention
--------------------
:attr:`Alignment.matrix` ``M`` (3×3 float64) maps **reference** pixel coordinates to **moving**
pixel coordinates: ``(x', y', w')ᵀ = M · (x, y, 1)ᵀ``, ``(x'/w', y'/w')``; x to the right, y down,
the centre of the pixel at row ``r``, column ``c`` at ``(x, y) = (c, r)``. The moving frame is put
on the reference grid by sampling it at ``M · p`` for every reference pixel ``p``
(:func:`apply_alignment`). This is OpenCV's convention for ``findTransformECC`` with the reference
as template, and that of :mod:`rendspace_photo._fixtures.motion`.

Where ECC fails (NaN, a correlation it would have to minimise, too few overlapping pixels at a
pyramid level, a degenerate transform) or does not converge, the phase-correlation translation is
the estimate instead, and :attr:`Alignment.fallback` says why; the uncertainty below then decides
about it like about any other estimate. A phase-correlation peak that correlates worse than no
motion is not used as ECC's start (the identity is).

Is the motion significant?
--------------------------
Resampling blurs (even Lanczos-4 attenuates the highest frequencies), and differently lit frames
of a static camera still give a nonzero estimate. A frame is resampled only when its motion is
*significant*: larger than ``SIGNIFICANCE`` times its standard uncertainty, at least the caller's
``skip_below_px``, and better than no motion (``correlation_after > correlation_before``).
Otherwise it is reported ``skipped`` and :func:`apply_alignment` leaves it as it is.

The uncertainty is that of the estimate as an M-estimator, by the sandwich (cluster-robust,
Liang–Zeger) covariance over image tiles. On ECC's images (the lighting-robust images ``a``
(reference) and ``b`` (the moving one warped by the estimate), both pre-filtered as ECC does and
standardised over the fitted pixels), ECC's optimum is, to first order, the least-squares fit of
``a ≈ β b(δ)`` over a small extra motion ``δ`` (k parameters, :func:`_displacements`: displacements
[px] at the frame's corners) and a gain ``β``. With ``G = ∇b · ∂u/∂δ`` (n × k, projected off the
constant and off ``b``, since ECC is invariant to offset and gain) and the residual
``e = a − β b``, one Gauss-Newton step is

.. math:: \\hat\\delta = \frac{1}{\beta} H^{-1} \\sum_t s_t, \\qquad
          H = G^\\mathsf{T} G, \\quad s_t = G_t^\\mathsf{T} e_t,

the sum over tiles ``t`` of ``UNCERTAINTY_TILE_PX``² pixels. If the tiles' scores ``s_t`` are
independent with mean zero (the disagreement between two lights — noise, shading, a shadow's
detail — points no consistent way), :math:`\\operatorname{Var}\\sum_t s_t = \\sum_t
E[s_t s_t^\\mathsf{T}]`,
estimated by the scores at the estimate (they sum to ~0 at ECC's optimum; a fallback that is not
one keeps its nonzero sum, which inflates the estimate), with the small-sample factor
``T / (T − k)`` for ``T`` tiles:

.. math:: \\operatorname{Cov}\\hat\\delta = \frac{T}{T-k}\\,\frac{1}{\beta^2}\\, H^{-1}
          \\Big(\\sum_t s_t s_t^\\mathsf{T}\\Big) H^{-1}.

This is, to first order, what a bootstrap over the tiles would give, without refitting. The
displacement at a point ``p`` has covariance :math:`J_p \\operatorname{Cov}\\hat\\delta\\,
J_p^\\mathsf{T}` (``J_p = L ∂u/∂δ(p)``, ``L`` the linear part of the estimate), and
:attr:`Alignment.uncertainty_px` is the square root of its largest eigenvalue, maximised over the
frame's corners and centre — the points ``shift_px`` is measured at, so ``shift_px >
SIGNIFICANCE · uncertainty_px`` means that the motion at its worst point exceeds ``SIGNIFICANCE``
standard uncertainties in its own direction. Fewer than ``k + 2`` tiles, a singular ``H``,
``β ≤ 0`` or too few pixels give ``inf`` (unmeasurable: never significant).

What the tiles cannot see is an error common to the whole frame — a light that moves every edge
the same way. The measured null distribution (static frames of the synthetic room, 10 albedo seeds
× 8 pairs of lights × 2 models, three noise levels) is therefore heavier-tailed than a Gaussian:
its largest ``shift_px / uncertainty_px`` above the ``skip_below_px`` floor was 4.0, and the
few above 5 (up to 6.9) were motions of 0.015–0.04 px, below the floor. ``SIGNIFICANCE = 5`` is
above the first; the floor (0.1 px, issue 3's accuracy between differently lit frames) covers the
second.
docs/capture.md has the figures.

References
----------
G. D. Evangelidis and E. Z. Psarakis, "Parametric image alignment using enhanced correlation
coefficient maximization", IEEE TPAMI 30(10), 1858–1865, 2008. doi:10.1109/TPAMI.2008.113
M. Guizar-Sicairos, S. T. Thurman and J. R. Fienup, "Efficient subpixel image registration
algorithms", Optics Letters 33(2), 156–158, 2008. doi:10.1364/OL.33.000156
"""
from __future__ import annotations

import math
import re
from dataclasses import dataclass

import numpy as np

from ..errors import AlignmentError, InputError, ShapeError

__all__ = [
    "ALIGNMENT_MODELS",
    "INTERPOLATIONS",
    "Alignment",
    "apply_alignment",
    "estimate_alignment",
    "lighting_robust_image",
]

#: Motion models of :func:`estimate_alignment`; ``auto`` is phase correlation refined as euclidean.
ALIGNMENT_MODELS = ("translation", "euclidean", "affine", "homography", "auto")
#: Default static threshold [px]: the accuracy the estimate reaches on differently lit frames
#: (0.1 px, issue 3), so motion below it cannot be told from estimation error and is not
#: corrected by resampling (which blurs).
SKIP_BELOW_PX = 0.1

#: Interpolators of :func:`apply_alignment` (OpenCV flags, by name).
INTERPOLATIONS = ("nearest", "linear", "cubic", "lanczos4")

#: σ [px] of the Gaussian window of the local normalisation.
LOCAL_SIGMA_PX = 1.5
#: Floor on the local standard deviation of log-luminance: flat areas stay near 0, not amplified
#: noise.
LOCAL_STD_FLOOR = 0.05
#: Side [px] of ECC's Gaussian pre-filter (``gaussFiltSize``).
ECC_GAUSS_SIZE = 5
#: Usable pixels needed in each frame, as a fraction of the frame and as a count.
MIN_VALID_FRACTION = 0.01
MIN_VALID_PIXELS = 256
#: Coarsest pyramid level keeps at least this many pixels on the shorter side.
PYRAMID_MIN_SIDE = 64
#: A final ECC step that moves a corner of the fitted pixels' bounding box by more than this
#: [px] means "not converged".
CONVERGED_STEP_PX = 0.05
#: Pyramid levels at most (full resolution included).
MAX_PYRAMID_LEVELS = 5
#: Rounds of outlier rejection at full resolution, and the threshold in robust σ (1.4826 MAD).
OUTLIER_ROUNDS = 3
OUTLIER_MADS = 2.5
#: Phase-correlation upsampling: the start is known to 1/PCC_UPSAMPLE px.
PCC_UPSAMPLE = 20
#: Side [px] of the tiles whose score contributions are taken as independent by the motion's
#: uncertainty: several times the reach of the residual's correlation (the local normalisation's
#: σ = 1.5 px, ECC's 5-px pre-filter, the lens's blur), small enough for dozens of tiles.
UNCERTAINTY_TILE_PX = 32
#: Motion is significant when it exceeds this many standard uncertainties
#: (:attr:`Alignment.uncertainty_px`); chosen from the measured null distribution (static
#: frames under different lights, docs/capture.md).
SIGNIFICANCE = 5.0


def _cv2():
    import cv2

    return cv2


def _motion_types():
    cv2 = _cv2()
    return {"translation": cv2.MOTION_TRANSLATION, "euclidean": cv2.MOTION_EUCLIDEAN,
            "affine": cv2.MOTION_AFFINE, "homography": cv2.MOTION_HOMOGRAPHY}


def _interpolation_flag(name: str) -> int:
    cv2 = _cv2()
    flags = {"nearest": cv2.INTER_NEAREST, "linear": cv2.INTER_LINEAR, "cubic": cv2.INTER_CUBIC,
             "lanczos4": cv2.INTER_LANCZOS4}
    if name not in flags:
        raise InputError(f"unknown interpolation {name!r}; valid: {', '.join(INTERPOLATIONS)}")
    return flags[name]


@dataclass(frozen=True)
class Alignment:
    """The estimated motion of a frame relative to the reference, and how well it fits.

    Attributes
    ----------
    matrix : (3, 3) ndarray of float64
        Reference pixel coordinates → moving pixel coordinates (module docstring: x right, y down,
        pixel centres at integers). Warping samples the moving frame at ``matrix · (x, y, 1)``.
    model : str
        The model fitted: ``translation``, ``euclidean``, ``affine`` or ``homography``
        (``auto`` fits ``euclidean``).
    requested_model : str
        The model asked for (may be ``auto``).
    shift_px : float
        Largest displacement [px] of the four corners and the centre of the frame under ``matrix``.
    rotation_deg : float
        Rotation [°] of the linear part (of its closest similarity, for affine and homography);
        positive turns the x axis towards +y (clockwise as displayed).
    initial_shift_px : (2,) tuple of float
        ``(dx, dy)`` [px] of the phase-correlation start.
    correlation_before, correlation_after : float
        Correlation coefficient (ECC, in [−1, 1]) of the lighting-robust images over the usable
        pixels, without warping and after warping by ``matrix``: the residual report.
    converged : bool
        One more ECC (Gauss-Newton) step from the result, on the same pixels, moves the corners and
        centre of the bounding box of the fitted pixels by at most ``CONVERGED_STEP_PX``.
    skipped : bool
        Not to be resampled (``reason`` says why): only a significant motion (``shift_px >
        SIGNIFICANCE · uncertainty_px``), at least ``skip_below_px``, that raises the correlation
        to ``min_correlation`` or more is resampled.
    valid_fraction : float
        Fraction of reference pixels that entered the final fit: usable in both frames, inside the
        overlap and not rejected as outliers.
    uncertainty_px : float
        Standard uncertainty [px] of the motion: the largest 1-σ displacement error (in its worst
        direction) at the corners and centre of the frame, from the tile-clustered sandwich
        covariance of the estimate (module docstring); ``inf`` where the frames cannot measure it.
    fallback : str or None
        Why ECC's result was not used (it failed or did not converge) and what was kept instead:
        the phase-correlation translation, or no motion where that correlated worse than none;
        None when ECC's result is the estimate.
    reason : str
        Why the frame is resampled (``"significant"``) or not: ``"not significant"``, ``"below
        the threshold"`` (``skip_below_px``), ``"no better than no motion"`` (the correlation
        does not rise) or ``"untrustworthy: …"`` (the correlation after alignment is below
        ``min_correlation``).
    """

    matrix: np.ndarray
    model: str
    requested_model: str
    shift_px: float
    rotation_deg: float
    initial_shift_px: tuple[float, float]
    correlation_before: float
    correlation_after: float
    converged: bool
    skipped: bool
    valid_fraction: float
    uncertainty_px: float = 0.0
    fallback: str | None = None
    reason: str = ""

    @property
    def significance(self) -> float:
        """``shift_px / uncertainty_px``: the motion in standard uncertainties (``inf`` for an
        exact, nonzero estimate; 0 for no motion or an unmeasurable one)."""
        if self.shift_px == 0 or math.isinf(self.uncertainty_px):
            return 0.0
        if self.uncertainty_px == 0:
            return math.inf
        return self.shift_px / self.uncertainty_px

    @property
    def significant(self) -> bool:
        """The motion exceeds ``SIGNIFICANCE`` standard uncertainties."""
        return self.significance > SIGNIFICANCE

    def to_json(self) -> dict:
        """JSON-compatible dict of every field (``matrix`` as a nested list, row-major)."""
        return {"matrix": [[float(v) for v in row] for row in self.matrix],
                "model": self.model, "requested_model": self.requested_model,
                "shift_px": float(self.shift_px), "rotation_deg": float(self.rotation_deg),
                "initial_shift_px": [float(v) for v in self.initial_shift_px],
                "correlation_before": float(self.correlation_before),
                "correlation_after": float(self.correlation_after),
                "converged": bool(self.converged), "skipped": bool(self.skipped),
                "valid_fraction": float(self.valid_fraction),
                "uncertainty_px": _json_number(self.uncertainty_px),
                "significance": _json_number(self.significance),
                "significance_threshold": SIGNIFICANCE, "significant": self.significant,
                "fallback": self.fallback, "reason": self.reason,
                "convention": "reference (x, y, 1) -> moving, x right, y down, pixel centres at "
                              "integers"}


def _json_number(value: float):
    """A float for JSON: infinity (an unmeasurable uncertainty) is ``None``."""
    return float(value) if math.isfinite(value) else None


def _as_frame(image, what: str) -> np.ndarray:
    arr = np.asarray(image)
    if arr.ndim not in (2, 3) or arr.ndim == 3 and arr.shape[2] < 1:
        raise ShapeError(f"{what} must be an (H, W) or (H, W, C) image", expected="(H, W[, C])",
                         actual=arr.shape)
    if not np.issubdtype(arr.dtype, np.floating):
        raise InputError(f"{what} must hold linear floats, got dtype {arr.dtype} (decode and "
                         f"linearise integer-coded images first)")
    if min(arr.shape[:2]) < 16:
        raise ShapeError(f"{what} is too small to align", expected="at least 16×16 pixels",
                         actual=arr.shape)
    return arr if arr.ndim == 3 else arr[..., None]


def lighting_robust_image(image, *, mask=None, dark_fraction: float = 0.01):
    """The lighting-robust image that alignment compares, and where it is usable.

    .. math:: r = \\frac{\\ell - \\langle \\ell \\rangle}{\\sqrt{\\langle (\\ell
              - \\langle\\ell\\rangle)^2 \\rangle + s_0^2}}, \\qquad \\ell = \\ln \\bar{I}

    where :math:`\\bar I` is the mean over channels (no colour space is assumed), :math:`\\langle
    \\cdot \\rangle` a Gaussian average (σ = ``LOCAL_SIGMA_PX``) over usable pixels only (normalised
    convolution), and :math:`s_0` = ``LOCAL_STD_FLOOR``.

    Parameters
    ----------
    image : (H, W) or (H, W, C) ndarray of float, linear
        Any scale.
    mask : (H, W) ndarray of bool, optional
        Pixels the caller allows (e.g. excluding something that moved in the scene).
    dark_fraction : float, optional
        Pixels with :math:`\\bar I` at or below ``dark_fraction`` × the 99th percentile of the
        positive finite :math:`\\bar I` are dark (noise-dominated) and unusable.

    Returns
    -------
    robust : (H, W) ndarray of float32
        0 where unusable.
    usable : (H, W) ndarray of bool
        Finite, not dark, not clipped, allowed by ``mask``, and with enough usable neighbours.
        Clipped pixels are those within 1e−4 (relative) of the frame's maximum of any channel when
        at least 0.1 % of the pixels sit there (a plateau; a lone maximum is not clipping).
    """
    cv2 = _cv2()
    img = _as_frame(image, "image")
    with np.errstate(invalid="ignore", over="ignore"):
        finite = np.isfinite(img).all(axis=2)
        lum = np.where(finite, img.mean(axis=2, dtype=np.float64), 0.0)
    usable = finite.copy()
    if mask is not None:
        m = np.asarray(mask)
        if m.shape != img.shape[:2]:
            raise ShapeError("mask must cover the frame", expected=img.shape[:2], actual=m.shape)
        usable &= m.astype(bool)
    positive = usable & (lum > 0)
    if np.count_nonzero(positive) == 0:
        return np.zeros(img.shape[:2], np.float32), np.zeros(img.shape[:2], bool)
    level = dark_fraction * float(np.percentile(lum[positive], 99))
    usable &= lum > level
    top = float(np.max(np.where(finite[..., None], img, -np.inf)))
    if top > 0:
        plateau = finite & (np.where(finite[..., None], img, 0) >= top * (1 - 1e-4)).any(axis=2)
        if np.count_nonzero(plateau) >= 1e-3 * plateau.size:
            usable &= ~plateau
    if not usable.any():
        return np.zeros(img.shape[:2], np.float32), usable
    ell = np.log(np.where(usable, lum, 1.0))  # usable pixels are > 0
    ell = np.where(usable, ell - ell[usable].mean(), 0.0).astype(np.float32)
    w = usable.astype(np.float32)

    def blur(a):
        return cv2.GaussianBlur(a, (0, 0), LOCAL_SIGMA_PX, borderType=cv2.BORDER_CONSTANT)

    wsum = blur(w)
    enough = wsum > 0.5 * float(blur(np.ones_like(w)).max())
    safe = np.maximum(wsum, 1e-6)
    mean = blur(ell * w) / safe
    dev = np.where(usable, ell - mean, 0.0).astype(np.float32)
    var = blur(dev * dev) / safe
    robust = dev / np.sqrt(var + LOCAL_STD_FLOOR ** 2)
    usable &= enough
    # One pixel off every boundary of the usable region: a shadow or cone edge is lit in one frame
    # only, and the pixels astride it belong to neither.
    usable = cv2.erode(usable.astype(np.uint8), np.ones((3, 3), np.uint8),
                       borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    return np.where(usable, robust, 0.0).astype(np.float32), usable


def _points(box) -> np.ndarray:
    x0, y0, x1, y1 = box
    return np.array([[x0, y0, 1], [x1, y0, 1], [x0, y1, 1], [x1, y1, 1],
                     [(x0 + x1) / 2, (y0 + y1) / 2, 1]], np.float64).T


def _frame_box(shape):
    return (0.0, 0.0, shape[1] - 1.0, shape[0] - 1.0)


def _max_move(a, b, box) -> float:
    """Largest distance [px] between where ``a`` and ``b`` send a box's corners and centre."""
    pts = _points(box)
    pa, pb = a @ pts, b @ pts
    return float(np.max(np.hypot(*(pa[:2] / pa[2] - pb[:2] / pb[2]))))


def _rotation_deg(m) -> float:
    return math.degrees(math.atan2(m[1, 0] - m[0, 1], m[0, 0] + m[1, 1]))


def _warp_mask_to_moving(mask_u8, m, shape):
    """Reference-grid mask → moving grid under ``m`` (nearest), so ECC's input mask covers both."""
    cv2 = _cv2()
    size = (shape[1], shape[0])
    if np.allclose(m[2], (0, 0, 1), rtol=0, atol=1e-12):
        return cv2.warpAffine(mask_u8, m[:2], size, flags=cv2.INTER_NEAREST,
                              borderMode=cv2.BORDER_CONSTANT, borderValue=0)
    return cv2.warpPerspective(mask_u8, m, size, flags=cv2.INTER_NEAREST,
                               borderMode=cv2.BORDER_CONSTANT, borderValue=0)


def _without_border(mask, ring: int):
    out = mask.copy()
    out[:ring], out[-ring:], out[:, :ring], out[:, -ring:] = False, False, False, False
    return out


def _input_mask(ref_ok, mov_ok, m):
    """ECC input mask (moving grid): usable in the moving frame and where usable reference maps."""
    cv2 = _cv2()
    # ECC blurs both images with a reflected border; pixels within the blur's reach of either
    # frame's edge are fabricated and excluded (this also avoids a known scale bias of ECC).
    ring = ECC_GAUSS_SIZE // 2 + 1
    ref_in_mov = _warp_mask_to_moving(_without_border(ref_ok, ring).astype(np.uint8), m,
                                      mov_ok.shape)
    ref_in_mov = cv2.erode(ref_in_mov, np.ones((3, 3), np.uint8))
    return (_without_border(mov_ok, ring) & ref_in_mov.astype(bool)).astype(np.uint8)


def _warp_to_reference(mov_r, mov_ok, m):
    """Robust moving image (bilinear) and its usable mask (nearest) on the reference grid."""
    cv2 = _cv2()
    size = (mov_r.shape[1], mov_r.shape[0])
    inv = cv2.WARP_INVERSE_MAP
    ok_u8 = mov_ok.astype(np.uint8)
    if np.allclose(m[2], (0, 0, 1), rtol=0, atol=1e-12):
        warped = cv2.warpAffine(mov_r, m[:2], size, flags=cv2.INTER_LINEAR | inv)
        ok = cv2.warpAffine(ok_u8, m[:2], size, flags=cv2.INTER_NEAREST | inv)
    else:
        warped = cv2.warpPerspective(mov_r, m, size, flags=cv2.INTER_LINEAR | inv)
        ok = cv2.warpPerspective(ok_u8, m, size, flags=cv2.INTER_NEAREST | inv)
    return warped, ok.astype(bool)


def _correlation(ref_r, mov_r, ref_ok, mov_ok, m) -> tuple[float, int]:
    """ECC of ``ref_r`` and ``mov_r`` warped by ``m``, over pixels usable in both; and their
    count."""
    cv2 = _cv2()
    warped, ok = _warp_to_reference(mov_r, mov_ok, m)
    both = (ref_ok & ok).astype(np.uint8)
    n = int(np.count_nonzero(both))
    if n < MIN_VALID_PIXELS:
        return float("nan"), n
    return float(cv2.computeECC(ref_r, warped, both)), n


def _outliers(ref_r, mov_r, ref_ok, mov_ok, m):
    """Pixels whose standardised residual exceeds ``OUTLIER_MADS`` robust σ, grown by 2 px."""
    cv2 = _cv2()
    warped, ok = _warp_to_reference(mov_r, mov_ok, m)
    both = ref_ok & ok
    a, b = ref_r[both].astype(np.float64), warped[both].astype(np.float64)
    if a.size < MIN_VALID_PIXELS or a.std() == 0 or b.std() == 0:
        return np.zeros(ref_ok.shape, bool)
    res = np.zeros(ref_ok.shape, np.float64)
    res[both] = (a - a.mean()) / a.std() - (b - b.mean()) / b.std()
    sigma = 1.4826 * np.median(np.abs(res[both]))
    out = (np.abs(res) > OUTLIER_MADS * sigma).astype(np.uint8)
    return cv2.dilate(out, np.ones((5, 5), np.uint8)).astype(bool)


def _cv_message(exc) -> str:
    """OpenCV's reason, without its version, source path and function: ``(-7:…) NaN …``."""
    text = str(exc).strip()
    last = text.splitlines()[-1] if text else type(exc).__name__
    m = re.search(r"error: \(-?\d+:([^)]*)\)\s*(.*?)(?: in function .*)?$", last)
    return f"{m.group(2).strip()} ({m.group(1).strip()})" if m else last


def _ecc(ref_r, mov_r, ref_ok, mov_ok, m, motion, criteria, mask=None):
    """One ``findTransformECC`` run from ``m``: the refined 3×3 matrix and the input mask used."""
    cv2 = _cv2()
    warp = (m if motion == cv2.MOTION_HOMOGRAPHY else m[:2]).astype(np.float32)
    if mask is None:
        mask = _input_mask(ref_ok, mov_ok, m)
    if np.count_nonzero(mask) < MIN_VALID_PIXELS:
        raise AlignmentError("too few usable pixels overlap between the frames "
                             f"({np.count_nonzero(mask)} < {MIN_VALID_PIXELS})")
    try:
        _, warp = cv2.findTransformECC(ref_r, mov_r, warp, motion, criteria, mask, ECC_GAUSS_SIZE)
    except cv2.error as exc:
        raise AlignmentError(f"ECC refinement failed: {_cv_message(exc)}") from None
    out = np.eye(3)
    out[: warp.shape[0]] = warp
    if not np.all(np.isfinite(out)) or abs(np.linalg.det(out)) < 1e-6:
        raise AlignmentError("ECC refinement gave a degenerate transform")
    return out, mask


def _pyramid(robust, usable, levels):
    cv2 = _cv2()
    out = [(robust, usable)]
    for _ in range(levels - 1):
        r, ok = out[-1]
        r2 = cv2.pyrDown(r)
        ok2 = cv2.pyrDown(ok.astype(np.float32)) > 0.999
        out.append((np.where(ok2, r2, 0.0).astype(np.float32), ok2))
    return out


def estimate_alignment(reference, moving, *, model: str = "auto",
                       skip_below_px: float = SKIP_BELOW_PX,
                       max_iterations: int = 100, eps: float = 1e-6, mask=None,
                       min_correlation: float = 0.3, dark_fraction: float = 0.01,
                       require_convergence: bool = True) -> Alignment:
    """Estimate the motion of ``moving`` relative to ``reference``, lit by different lights.

    Parameters
    ----------
    reference, moving : (H, W) or (H, W, C) ndarray of float, linear
        Frames of the same shape, any scale (exposure-normalised or not), lit differently.
        Non-finite pixels are masked out.
    model : {"auto", "translation", "euclidean", "affine", "homography"}, optional
        Motion model. Every model starts from a phase-correlation translation and is refined by
        ECC; ``auto`` refines a euclidean motion (rotation + shift), the usual case of a camera
        bumped on its tripod. Where ECC fails, the phase-correlation translation is the estimate
        (:attr:`Alignment.fallback`).
    skip_below_px : float, optional
        Motion [px] (largest displacement of a corner or the centre) below which the frame is
        reported ``skipped`` even when significant (default :data:`SKIP_BELOW_PX`): the floor for
        errors common to the whole frame, which the uncertainty cannot see (module docstring).
    max_iterations : int, optional
        ECC iterations per pyramid level.
    eps : float, optional
        ECC stops when the correlation coefficient rises by less than ``eps`` in an iteration.
    mask : (H, W) ndarray of bool, optional
        Reference pixels that may be used (True); e.g. exclude something that moved in the scene.
    min_correlation : float, optional
        Lowest trusted correlation of the robust images after alignment (``correlation_after``):
        a significant motion that correlates less is reported ``untrustworthy`` and skipped.
    dark_fraction : float, optional
        Dark-pixel level of :func:`lighting_robust_image`, per frame.
    require_convergence : bool, optional
        Fall back to the phase-correlation translation if ECC has not converged (see
        :attr:`Alignment.converged`); otherwise return ECC's result flagged ``converged=False``.

    Returns
    -------
    Alignment
        With its motion (``shift_px``), uncertainty (``uncertainty_px``) and whether to resample
        (``skipped``, ``reason``). A static pair of differently lit frames gives ``skipped``;
        ECC's failures and non-convergence are fallbacks, not errors.

    Raises
    ------
    ShapeError
        The frames differ in shape, or ``mask`` does not cover them.
    InputError
        Unknown ``model``, non-float frames, or a bad option.
    AlignmentError
        A frame has too few usable pixels (fewer than ``MIN_VALID_FRACTION`` of the frame:
        dark, clipped, masked or non-finite) — a broken capture, said before any work.
    """
    if model not in ALIGNMENT_MODELS:
        raise InputError(f"unknown alignment model {model!r}; valid: {', '.join(ALIGNMENT_MODELS)}")
    ref = _as_frame(reference, "reference")
    mov = _as_frame(moving, "moving")
    if ref.shape != mov.shape:
        raise ShapeError("reference and moving frames differ in shape", expected=ref.shape,
                         actual=mov.shape)
    if not (isinstance(max_iterations, (int, np.integer)) and max_iterations >= 1):
        raise InputError(f"max_iterations must be a positive integer, got {max_iterations!r}")
    for name, value in (("skip_below_px", skip_below_px), ("eps", eps)):
        if not (math.isfinite(value) and value >= 0):
            raise InputError(f"{name} must be finite and ≥ 0, got {value!r}")
    fitted = "euclidean" if model == "auto" else model
    motion = _motion_types()[fitted]
    shape = ref.shape[:2]

    ref_r, ref_ok = lighting_robust_image(ref, mask=mask, dark_fraction=dark_fraction)
    mov_r, mov_ok = lighting_robust_image(mov, dark_fraction=dark_fraction)
    need = max(MIN_VALID_PIXELS, MIN_VALID_FRACTION * ref_ok.size)
    for what, ok in (("reference", ref_ok), ("moving", mov_ok)):
        if np.count_nonzero(ok) < need:
            raise AlignmentError(f"the {what} frame has too few usable pixels "
                                 f"({np.count_nonzero(ok)} of {ok.size}; dark, clipped, masked or "
                                 f"non-finite)")

    from skimage.filters import window
    from skimage.registration import phase_cross_correlation

    hann = window("hann", shape).astype(np.float32)
    shift_yx, _, _ = phase_cross_correlation(ref_r * hann, mov_r * hann,
                                             upsample_factor=PCC_UPSAMPLE)
    start = np.eye(3)
    start[0, 2], start[1, 2] = -float(shift_yx[1]), -float(shift_yx[0])
    before, _ = _correlation(ref_r, mov_r, ref_ok, mov_ok, np.eye(3))
    at_start, _ = _correlation(ref_r, mov_r, ref_ok, mov_ok, start)
    kept = "the phase-correlation translation is used instead"
    if not at_start >= before:
        # A phase-correlation peak on the wrong structure (a frame lit in a small part) is worse
        # than no motion at all; the pyramid reaches a few pixels from the identity.
        start = np.eye(3)
        kept = ("no motion is kept instead (the phase-correlation peak correlated worse than no "
                "motion)")

    fallback = None
    try:
        m, use, converged, step = _refine(ref_r, mov_r, ref_ok, mov_ok, start, motion,
                                          max_iterations=max_iterations, eps=eps)
        if not converged and require_convergence:
            fallback = (f"ECC did not converge in {max_iterations} iterations (last step "
                        f"{step:.3g} px)")
    except AlignmentError as exc:
        fallback, converged = str(exc), False
    if fallback is not None:
        # The phase-correlation translation is the estimate that cannot fail; its uncertainty
        # (below) decides, like any other, whether it is worth resampling for.
        m, use, fitted = start, ref_ok, "translation"
        fallback += f"; {kept}"
    sigma = _uncertainty_px(ref_r, mov_r, use, mov_ok, m, fitted)
    after, _ = _correlation(ref_r, mov_r, ref_ok, mov_ok, m)
    shift = _max_move(m, np.eye(3), _frame_box(shape))
    reason = _verdict(shift, sigma, skip_below_px, before, after, min_correlation)
    _, used = _correlation(ref_r, mov_r, use, mov_ok, m)
    return Alignment(matrix=m, model=fitted, requested_model=model, shift_px=shift,
                     rotation_deg=_rotation_deg(m),
                     initial_shift_px=(float(start[0, 2]), float(start[1, 2])),
                     correlation_before=before, correlation_after=after, converged=converged,
                     skipped=reason != "significant", valid_fraction=used / ref_ok.size,
                     uncertainty_px=sigma, fallback=fallback, reason=reason)


def _verdict(shift, sigma, floor, before, after, min_correlation) -> str:
    """Why a frame is resampled (``significant``) or left as captured (:attr:`Alignment.reason`).

    Significant, above the caller's floor, better than no motion (a translation locked onto the
    wrong structure lowers the correlation) and trustworthy: a local uncertainty cannot see a
    second, unrelated optimum, which is what an estimate correlating below ``min_correlation``
    is taken to be.
    """
    if not shift > SIGNIFICANCE * sigma:
        return "not significant"
    if shift < floor:
        return "below the threshold"
    if not after > before:
        return "no better than no motion"
    if not after >= min_correlation:
        return (f"untrustworthy: correlation {after:.3f} after alignment < {min_correlation} "
                f"(before: {before:.3f})")
    return "significant"


def _refine(ref_r, mov_r, ref_ok, mov_ok, start, motion, *, max_iterations, eps):
    """ECC from ``start``, coarse to fine, then outlier rounds at full resolution.

    Returns the matrix, the reference pixels of the final fit, whether it converged and the
    last probe step [px]. Raises :class:`AlignmentError` where ECC fails (NaN, a correlation
    that would be minimised, too few overlapping pixels, a degenerate transform).
    """
    cv2 = _cv2()
    shape = ref_r.shape
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, int(max_iterations), float(eps))
    levels = 1
    while levels < MAX_PYRAMID_LEVELS and min(shape) / 2 ** levels >= PYRAMID_MIN_SIDE:
        levels += 1
    pyr_ref = _pyramid(ref_r, ref_ok, levels)
    pyr_mov = _pyramid(mov_r, mov_ok, levels)
    m = start
    for k in reversed(range(levels)):
        s = np.diag([2.0 ** k, 2.0 ** k, 1.0])  # pyrDown: coarse pixel i is centred on fine 2i
        (r_k, ok_k), (mr_k, mok_k) = pyr_ref[k], pyr_mov[k]
        m_k, _ = _ecc(r_k, mr_k, ok_k, mok_k, np.linalg.inv(s) @ m @ s, motion, criteria)
        m = s @ m_k @ np.linalg.inv(s)
    # Lighting-specific structure (a crease shaded differently by each light, a shadow detail)
    # is an outlier of the shared texture: drop pixels whose residual is large and refit.
    use = ref_ok
    for _ in range(OUTLIER_ROUNDS):
        use = ref_ok & ~_outliers(ref_r, mov_r, ref_ok, mov_ok, m)
        m, mask = _ecc(ref_r, mov_r, use, mov_ok, m, motion, criteria)
    # Converged means: one more Gauss-Newton step on the same pixels barely moves the estimate.
    probe, _ = _ecc(ref_r, mov_r, use, mov_ok, m, motion, (cv2.TERM_CRITERIA_COUNT, 1, 0.0),
                    mask=mask)
    ys, xs = np.nonzero(use)
    step = _max_move(probe, m, (xs.min(), ys.min(), xs.max(), ys.max()))
    return m, use, step <= CONVERGED_STEP_PX, step


def _displacements(xs, ys, shape, model):
    """Displacement fields of a model's small motions at pixels ``(xs, ys)``: k pairs
    ``(u_x, u_y)`` of arrays shaped like ``xs`` [px per unit parameter].

    Coordinates are centred on the frame and scaled by its half-diagonal ``s``, so every
    parameter is a displacement [px] at the frame's corners: translation ``(1, 0), (0, 1)``;
    euclidean adds the rotation ``(−ŷ, x̂)``; affine has ``x̂, ŷ`` in each coordinate; homography
    adds the first-order perspective terms ``(x̂, ŷ)·x̂`` and ``(x̂, ŷ)·ŷ``.
    """
    h, w = shape
    s = 0.5 * math.hypot(w - 1, h - 1)
    x, y = (xs - (w - 1) / 2) / s, (ys - (h - 1) / 2) / s
    one, zero = np.ones_like(x), np.zeros_like(x)
    cols = [(one, zero), (zero, one)]
    if model == "euclidean":
        cols.append((-y, x))
    elif model in ("affine", "homography"):
        cols += [(x, zero), (y, zero), (zero, x), (zero, y)]
        if model == "homography":
            cols += [(x * x, x * y), (x * y, y * y)]
    return cols


def _uncertainty_px(ref_r, mov_r, use, mov_ok, m, model) -> float:
    """Standard uncertainty [px] of the motion estimated as ``m`` (module docstring, *Is the
    motion significant?*): the largest 1-σ displacement error, in its worst direction, at the
    corners and centre of the frame, from the tile-clustered sandwich covariance.

    Memory: a few (H, W) float32 images and (n, k) float64 for the n fitted pixels.
    """
    cv2 = _cv2()
    shape = ref_r.shape
    warped, ok = _warp_to_reference(mov_r, mov_ok, m)

    def smooth(a):  # the pre-filter ECC applies (gaussFiltSize), so the model sees ECC's images
        return cv2.GaussianBlur(a, (ECC_GAUSS_SIZE, ECC_GAUSS_SIZE), 0)

    b_img = smooth(warped)
    ring = ECC_GAUSS_SIZE // 2 + 1
    both = cv2.erode((use & ok).astype(np.uint8), np.ones((2 * ring + 1,) * 2, np.uint8),
                     borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)
    ty, tx = np.nonzero(both)
    n = ty.size
    tiles_x = shape[1] // UNCERTAINTY_TILE_PX + 1
    tiles, tile = np.unique((ty // UNCERTAINTY_TILE_PX) * tiles_x + tx // UNCERTAINTY_TILE_PX,
                            return_inverse=True)
    k = len(_displacements(np.zeros(1), np.zeros(1), shape, model))
    if n < MIN_VALID_PIXELS or tiles.size <= k + 1:
        return math.inf
    av = smooth(ref_r)[both].astype(np.float64)
    bv = b_img[both].astype(np.float64)
    av, bv = av - av.mean(), bv - bv.mean()
    if av.std() == 0 or bv.std() == 0:
        return math.inf
    scale = 1.0 / bv.std()  # b is standardised below: so is its gradient
    av, bv = av / av.std(), bv * scale
    gy, gx = np.gradient(b_img)
    gx, gy = gx[both].astype(np.float64) * scale, gy[both].astype(np.float64) * scale
    del b_img, warped
    jac = np.empty((n, k))
    for j, (ux, uy) in enumerate(_displacements(tx.astype(np.float64), ty.astype(np.float64),
                                                shape, model)):
        jac[:, j] = gx * ux + gy * uy
    del gx, gy
    jac -= jac.mean(axis=0)
    along_b = (bv @ jac) / (bv @ bv)
    for j in range(k):                            # the gain is fitted: no motion along b
        jac[:, j] -= along_b[j] * bv
    beta = float(av @ bv) / float(bv @ bv)
    if not beta > 0:
        return math.inf
    resid = av - beta * bv
    del av, bv
    hess = jac.T @ jac
    scores = np.stack([np.bincount(tile, weights=jac[:, j] * resid, minlength=tiles.size)
                       for j in range(k)], axis=1)
    try:
        hinv = np.linalg.inv(hess)
    except np.linalg.LinAlgError:
        return math.inf
    # The scores' mean is the Gauss-Newton step still to go (~0 at ECC's optimum, not at a
    # fallback): its square is added as the known bias, the rest is the tiles' spread.
    step = hinv @ scores.sum(axis=0) / beta
    spread = scores - scores.mean(axis=0)
    meat = spread.T @ spread * tiles.size / (tiles.size - k)
    cov = hinv @ meat @ hinv / beta ** 2 + np.outer(step, step)
    if not np.all(np.isfinite(cov)):
        return math.inf
    px, py = _points(_frame_box(shape))[:2]
    cols = _displacements(px, py, shape, model)
    worst = 0.0
    for i in range(px.size):
        jp = m[:2, :2] @ np.array([[ux[i] for ux, _ in cols], [uy[i] for _, uy in cols]])
        c = jp @ cov @ jp.T
        worst = max(worst, float(np.linalg.eigvalsh(0.5 * (c + c.T))[-1]))
    return math.sqrt(max(worst, 0.0))


def apply_alignment(image, alignment: Alignment, *, interpolation: str = "lanczos4"):
    """Resample a moving frame onto the reference grid, once, from the original frame.

    ``warped(p) = image(M · p)`` for every reference pixel ``p``, ``M = alignment.matrix``. A
    ``skipped`` alignment returns the frame as it is (a float32 copy): resampling would only blur.

    Parameters
    ----------
    image : (H, W) or (H, W, C) ndarray of float, linear
        The original moving frame (any number of channels), not an already-resampled one.
    alignment : Alignment
        From :func:`estimate_alignment` on this frame.
    interpolation : {"lanczos4", "cubic", "linear", "nearest"}, optional
        OpenCV interpolator. Lanczos-4 (8×8 taps) keeps detail best.

    Returns
    -------
    warped : (H, W, C) ndarray of float32, linear
        Not clamped: Lanczos and cubic ringing can give small negative values near edges, kept as
        honest results of the interpolation. Invalid pixels are set to 0.
    valid : (H, W) ndarray of bool
        False where ``M · p`` falls outside the moving frame's pixel-centre rectangle
        ``[0, W − 1] × [0, H − 1]`` (the pixel came from outside the frame) or where the result is
        not finite (a non-finite input pixel within the kernel's reach). Near the frame's edge the
        kernel's missing taps are filled by reflection (``BORDER_REFLECT_101``).
    """
    cv2 = _cv2()
    img = _as_frame(image, "image").astype(np.float32, copy=False)
    if not isinstance(alignment, Alignment):
        raise InputError(f"alignment must be an Alignment, got {type(alignment).__name__}")
    flag = _interpolation_flag(interpolation)
    h, w, c = img.shape
    if alignment.skipped:
        out = img.copy()
        valid = np.isfinite(out).all(axis=2)
        out[~valid] = 0.0
        return out, valid
    m = np.asarray(alignment.matrix, np.float64)
    affine = np.allclose(m[2], (0, 0, 1), rtol=0, atol=1e-12)
    flags = flag | cv2.WARP_INVERSE_MAP
    parts = []
    for i in range(0, c, 4):  # OpenCV warps at most 4 channels at a time
        chunk = np.ascontiguousarray(img[..., i:i + 4])
        if affine:
            o = cv2.warpAffine(chunk, m[:2], (w, h), flags=flags, borderMode=cv2.BORDER_REFLECT_101)
        else:
            o = cv2.warpPerspective(chunk, m, (w, h), flags=flags,
                                    borderMode=cv2.BORDER_REFLECT_101)
        parts.append(o.reshape(h, w, -1))
    out = np.concatenate(parts, axis=2)
    ys, xs = np.mgrid[0:h, 0:w].astype(np.float64)
    q = np.tensordot(m, np.stack([xs, ys, np.ones_like(xs)]), axes=1)
    with np.errstate(divide="ignore", invalid="ignore"):
        qx, qy = q[0] / q[2], q[1] / q[2]
    tol = 1e-9
    valid = ((q[2] > 0) & (qx >= -tol) & (qx <= w - 1 + tol) & (qy >= -tol) & (qy <= h - 1 + tol)
             & np.isfinite(out).all(axis=2))
    out[~valid] = 0.0
    return out, valid
