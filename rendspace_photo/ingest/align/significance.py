"""Is an estimated motion significant: its uncertainty, and the decision to resample.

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

.. math:: \\hat\\delta = \\frac{1}{\\beta} H^{-1} \\sum_t s_t, \\qquad
          H = G^\\mathsf{T} G, \\quad s_t = G_t^\\mathsf{T} e_t,

the sum over tiles ``t`` of ``UNCERTAINTY_TILE_PX``² pixels. If the tiles' scores ``s_t`` are
independent with mean zero (the disagreement between two lights — noise, shading, a shadow's
detail — points no consistent way), :math:`\\operatorname{Var}\\sum_t s_t = \\sum_t
E[s_t s_t^\\mathsf{T}]`,
estimated by the scores at the estimate (they sum to ~0 at ECC's optimum; a fallback that is not
one keeps its nonzero sum, which inflates the estimate), with the small-sample factor
``T / (T − k)`` for ``T`` tiles:

.. math:: \\operatorname{Cov}\\hat\\delta = \\frac{T}{T-k}\\,\\frac{1}{\\beta^2}\\, H^{-1}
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
"""
from __future__ import annotations

import math

import numpy as np

from .frames import (ECC_GAUSS_SIZE, MIN_VALID_PIXELS, _cv2, _frame_box, _points,
                     _warp_to_reference)

__all__ = ["SIGNIFICANCE", "UNCERTAINTY_TILE_PX"]

#: Side [px] of the tiles whose score contributions are taken as independent by the motion's
#: uncertainty: several times the reach of the residual's correlation (the local normalisation's
#: σ = 1.5 px, ECC's 5-px pre-filter, the lens's blur), small enough for dozens of tiles.
UNCERTAINTY_TILE_PX = 32
#: Motion is significant when it exceeds this many standard uncertainties
#: (:attr:`Alignment.uncertainty_px`); chosen from the measured null distribution (static
#: frames under different lights, docs/capture.md).
SIGNIFICANCE = 5.0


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
