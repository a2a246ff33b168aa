"""Estimate the motion of a frame relative to a reference lit by a different light.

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

Where ECC fails (NaN, a correlation it would have to minimise, too few overlapping pixels at a
pyramid level, a degenerate transform) or does not converge, the phase-correlation translation is
the estimate instead, and :attr:`Alignment.fallback` says why; its uncertainty
(:mod:`.significance`) then decides about it like about any other estimate. A phase-correlation
peak that correlates worse than no motion is not used as ECC's start (the identity is).

Whether the motion is then worth resampling for is :mod:`.significance`'s decision; the
resampling is :mod:`.warp`'s.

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

import numpy as np

from ...errors import AlignmentError, InputError, ShapeError
from .alignment import Alignment
from .frames import (ECC_GAUSS_SIZE, MIN_VALID_PIXELS, _as_frame, _cv2, _frame_box, _max_move,
                     _rotation_deg, _warp_to_reference)
from .significance import _uncertainty_px, _verdict

__all__ = ["ALIGNMENT_MODELS", "SKIP_BELOW_PX", "estimate_alignment", "lighting_robust_image"]

#: Motion models of :func:`estimate_alignment`; ``auto`` is phase correlation refined as euclidean.
ALIGNMENT_MODELS = ("translation", "euclidean", "affine", "homography", "auto")
#: Default static threshold [px]: the accuracy the estimate reaches on differently lit frames
#: (0.1 px, issue 3), so motion below it cannot be told from estimation error and is not
#: corrected by resampling (which blurs).
SKIP_BELOW_PX = 0.1

#: σ [px] of the Gaussian window of the local normalisation.
LOCAL_SIGMA_PX = 1.5
#: Floor on the local standard deviation of log-luminance: flat areas stay near 0, not amplified
#: noise.
LOCAL_STD_FLOOR = 0.05
#: Usable pixels needed in each frame, as a fraction of the frame (and at least
#: ``MIN_VALID_PIXELS``).
MIN_VALID_FRACTION = 0.01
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


def _motion_types():
    cv2 = _cv2()
    return {"translation": cv2.MOTION_TRANSLATION, "euclidean": cv2.MOTION_EUCLIDEAN,
            "affine": cv2.MOTION_AFFINE, "homography": cv2.MOTION_HOMOGRAPHY}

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
