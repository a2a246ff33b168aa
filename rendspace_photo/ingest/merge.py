"""HDR merge of an exposure bracket in the linear domain.

The frames of a bracket are linear images already brought to one scene-referred scale (divided by
their relative exposure), so each is an estimate of the same radiance; they differ in noise and in
where they clip. :func:`merge_bracket` averages them per pixel with weights

.. math::  w_k(p) = e_k \\; h\\big(\\ell_k(p)\\big)

where ``e_k`` is the frame's relative exposure (``t · ISO / N²``) and ``ℓ_k(p)`` the pixel's raw
signal as a fraction of full scale, taken as the *maximum over channels* so that one weight serves
all channels of a pixel (mixing frames differently per channel would shift colours). ``h`` is a
trapezoid: 0 at or below ``black_level`` and at or above ``clip_level``, 1 in between except for a
linear shoulder of width ``shoulder`` below ``clip_level``, which avoids seams where a frame
drops out. For photon-noise-limited frames the variance of frame ``k`` in scene units is
∝ 1/e_k, so ``w ∝ e_k`` is the inverse-variance (SNR-optimal) weight.

Pixels that no frame measures are filled and counted in the :class:`MergeReport`:

* clipped in every frame (*unrecovered*): the shortest exposure's value — a lower bound;
* at or below ``black_level`` in every frame: the longest exposure's value (its best estimate);
* clipped in the longer frames and black in the shorter ones (a *gap* in the bracket): the value
  of the shortest frame in which it clipped, its tightest lower bound.
"""
from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from ..errors import InputError, NonFiniteError, ShapeError

__all__ = ["MergeReport", "merge_bracket", "flicker_gains", "ALL_CLIPPED_FRACTION"]

#: A bracket is refused when more than this fraction of its pixels is clipped in every frame.
ALL_CLIPPED_FRACTION = 0.999


@dataclass(frozen=True)
class MergeReport:
    """What :func:`merge_bracket` did.

    Attributes
    ----------
    exposures : tuple of float
        Relative exposure of each frame, in input order.
    clipped_fraction : tuple of float
        Fraction of pixels clipped (any channel ≥ ``clip_level``) in each frame.
    unrecovered_fraction : float
        Fraction clipped in every frame (filled with the shortest exposure's value).
    black_fraction : float
        Fraction at or below ``black_level`` in every frame (longest exposure's value).
    gap_fraction : float
        Fraction with no usable frame that is neither (bracket gap).
    clip_level, black_level, shoulder : float
        The thresholds used.
    """

    exposures: tuple
    clipped_fraction: tuple
    unrecovered_fraction: float
    black_fraction: float
    gap_fraction: float
    clip_level: float
    black_level: float
    shoulder: float

    def to_json(self) -> dict:
        """JSON-compatible dict."""
        return {"frames": len(self.exposures), "exposures": list(self.exposures),
                "clipped_fraction": list(self.clipped_fraction),
                "unrecovered_fraction": self.unrecovered_fraction,
                "black_fraction": self.black_fraction, "gap_fraction": self.gap_fraction,
                "clip_level": self.clip_level, "black_level": self.black_level,
                "shoulder": self.shoulder}


def _validate(frames, levels, exposures, clip_level, black_level, shoulder):
    fr = [np.asarray(f) for f in frames]
    lv = [np.asarray(v) for v in levels]
    e = np.asarray(exposures, dtype=np.float64).reshape(-1)
    if not fr:
        raise InputError("a bracket needs at least one frame")
    if len(lv) != len(fr) or e.size != len(fr):
        raise InputError(f"bracket counts differ: {len(fr)} frames, {len(lv)} level arrays, "
                         f"{e.size} exposures")
    if not (np.isfinite(e).all() and (e > 0).all()):
        raise InputError(f"exposures must be finite and > 0, got {e.tolist()}")
    for name, v in (("clip_level", clip_level), ("black_level", black_level),
                    ("shoulder", shoulder)):
        if not math.isfinite(v):
            raise InputError(f"{name} must be finite, got {v!r}")
    if not 0.0 <= black_level < clip_level <= 1.0:
        raise InputError(f"need 0 ≤ black_level < clip_level ≤ 1, got {black_level}, "
                         f"{clip_level}")
    if not 0.0 <= shoulder < clip_level - black_level:
        raise InputError(f"shoulder must be ≥ 0 and < clip_level − black_level, got {shoulder}")
    shape = fr[0].shape
    if len(shape) != 3:
        raise ShapeError("frames must be (H, W, C)", expected="(H, W, C)", actual=shape)
    for k, (f, v) in enumerate(zip(fr, lv)):
        if f.shape != shape:
            raise ShapeError(f"frame {k} differs in shape from frame 0", expected=shape,
                             actual=f.shape)
        if v.shape not in (shape, shape[:2]):
            raise ShapeError(f"levels {k} must match its frame", expected=f"{shape} or {shape[:2]}",
                             actual=v.shape)
        if not np.isfinite(f).all():
            raise NonFiniteError(f"frame {k} holds NaN or infinite values")
        if not np.isfinite(v).all():
            raise NonFiniteError(f"levels {k} hold NaN or infinite values")
    return fr, lv, e


def merge_bracket(frames: Sequence, levels: Sequence, exposures, *, clip_level: float = 0.98,
                  black_level: float = 0.002, shoulder: float = 0.1
                  ) -> tuple[np.ndarray, MergeReport]:
    """Merge an exposure bracket of linear, exposure-normalised frames into one HDR frame.

    Parameters
    ----------
    frames : sequence of N (H, W, C) ndarray of float32, linear
        The frames on a common scene-referred scale (already divided by exposure).
    levels : sequence of N (H, W, C) or (H, W) ndarray
        Each pixel's raw signal as a fraction of the sensor's full scale, 0…1 (before
        exposure normalisation); the maximum over channels decides clipping and black.
    exposures : (N,) array_like of float
        Relative exposure of each frame (``t · ISO / N²``; larger = more light), > 0.
    clip_level : float, optional
        Level at or above which a pixel is clipped (all its channels dropped).
    black_level : float, optional
        Level at or below which a pixel carries no usable signal.
    shoulder : float, optional
        Width of the weight's linear ramp to 0 below ``clip_level``.

    Returns
    -------
    merged : (H, W, C) ndarray of float32, linear, same scale as ``frames``
    report : MergeReport

    Raises
    ------
    InputError
        Counts differ, exposures not > 0, thresholds out of order, or the bracket is all clipped
        (more than :data:`ALL_CLIPPED_FRACTION` of the pixels clipped in every frame).
    ShapeError
        Frames differ in shape, or levels do not match them.
    NonFiniteError
        NaN or infinite frames or levels.
    """
    fr, lv, e = _validate(frames, levels, exposures, float(clip_level), float(black_level),
                          float(shoulder))
    H, W, _ = fr[0].shape
    n_px = H * W
    acc = np.zeros(fr[0].shape, dtype=np.float32)
    wsum = np.zeros((H, W), dtype=np.float32)
    all_clipped = np.ones((H, W), dtype=bool)
    all_black = np.ones((H, W), dtype=bool)
    clipped_frac = []
    lo, hi, sh = np.float32(black_level), np.float32(clip_level), np.float32(shoulder)
    for f, v, ek in zip(fr, lv, e):
        lev = np.asarray(v, dtype=np.float32)
        if lev.ndim == 3:
            lev = lev.max(axis=2)
        clipped = lev >= hi
        black = lev <= lo
        clipped_frac.append(float(clipped.mean()))
        all_clipped &= clipped
        all_black &= black
        w = np.ones((H, W), dtype=np.float32) if sh == 0 else np.clip((hi - lev) / sh, 0, 1)
        w[clipped | black] = 0
        w *= np.float32(ek)
        acc += w[:, :, None] * np.asarray(f, dtype=np.float32)
        wsum += w
    unrecovered = float(all_clipped.mean())
    if unrecovered > ALL_CLIPPED_FRACTION:
        raise InputError(
            f"the bracket is all clipped: {100 * unrecovered:.2f}% of pixels are clipped in every "
            f"frame (clip level {clip_level:g} of full scale); add a shorter exposure")
    good = wsum > 0
    merged = np.zeros_like(acc)
    np.divide(acc, wsum[:, :, None], out=merged, where=good[:, :, None])
    empty = ~good
    gap = empty & ~all_clipped & ~all_black
    if empty.any():
        order = np.argsort(e, kind="stable")
        merged[all_black] = np.asarray(fr[order[-1]], dtype=np.float32)[all_black]
        merged[all_clipped] = np.asarray(fr[order[0]], dtype=np.float32)[all_clipped]
        if gap.any():
            todo = gap.copy()
            for k in order:  # shortest first: the first frame in which it clipped
                lev = np.asarray(lv[k], dtype=np.float32)
                if lev.ndim == 3:
                    lev = lev.max(axis=2)
                hit = todo & (lev >= hi)
                merged[hit] = np.asarray(fr[k], dtype=np.float32)[hit]
                todo &= ~hit
    report = MergeReport(exposures=tuple(float(x) for x in e),
                         clipped_fraction=tuple(clipped_frac),
                         unrecovered_fraction=unrecovered,
                         black_fraction=float(all_black.mean()),
                         gap_fraction=float(gap.sum() / n_px),
                         clip_level=float(clip_level), black_level=float(black_level),
                         shoulder=float(shoulder))
    return merged, report


def flicker_gains(frames, levels, *, lo=0.05, hi=0.9) -> list[float]:
    """Flicker gains of the frames of a bracket.

    The gain of each frame against the best-exposed one is the median ratio on pixels well
    exposed in both; which frame got its nominal exposure is unknowable, so the gains are
    divided by their median (one frame off is corrected, the bracket's scale kept).
    """
    counts = [np.count_nonzero((lv > lo) & (lv < hi)) for lv in levels]
    ref = int(np.argmax(counts))
    gains = []
    for i, (f, lv) in enumerate(zip(frames, levels)):
        if i == ref:
            gains.append(1.0)
            continue
        ok = (lv > lo) & (lv < hi) & (levels[ref] > lo) & (levels[ref] < hi)
        a, b = f[ok].mean(axis=-1), frames[ref][ok].mean(axis=-1)
        good = a > 0
        gains.append(float(np.median(b[good] / a[good])) if np.count_nonzero(good) > 100 else 1.0)
    mid = float(np.median(gains))
    return [g / mid for g in gains]
