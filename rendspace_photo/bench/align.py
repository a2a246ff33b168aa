"""Alignment benchmark: does ``--align auto`` resample the frames that moved, and only those?

The ground truth is :mod:`rendspace_photo._fixtures.motion` on the synthetic room (256×192
renders, cropped by 16 px), textured by :func:`~rendspace_photo._fixtures.motion.albedo_texture`
(one seed per case), as pairs of frames lit by *different* lights: the reference is the broad
ambient or fill light (what ingest picks), the moving frame another light. A **static** pair has
no motion; a **moved** pair a shift of 0.15–2 px in a random direction (and a rotation of up to
±0.5° on odd seeds). Gaussian noise of 0, 0.5 or 2 % of the 99th percentile is added by seed.

Two decisions on the same estimates (:func:`~rendspace_photo.ingest.align.estimate_alignment`,
``auto``):

- ``significance``: what ingest does now — resample only a motion of more than ``SIGNIFICANCE``
  standard uncertainties, at least 0.1 px, that raises the correlation (``skipped`` is False);
- ``0.1 px threshold``: the rule before — resample every estimate of 0.1 px or more; where ECC
  failed or did not converge it raised instead (``errors``, counted, not resampled).

Each row gives ``resampled_fraction`` (static: the false-resample rate; moved: the detection
rate), ``errors``, ``max_corner_error_px`` (moved frames that were resampled: the worst error left
after the correction, against the truth), ``max_uncertainty_px``, the distribution of the
significance ``shift_px / uncertainty_px`` (``significance_median``, ``significance_p99``,
``significance_max_above_floor``: the largest among estimates of 0.1 px or more — on static pairs
the null distribution ``SIGNIFICANCE`` is chosen from) and ``seconds`` per frame (the mean time
of one estimate). ``max_rel_error`` is left empty.
"""
from __future__ import annotations

import time

import numpy as np

from . import BenchConfig, register

__all__ = ["bench_align", "PAIRS"]

#: (reference, moving) lights of the room.
PAIRS = (("ambient", "fill"), ("fill", "key"), ("ambient", "key"), ("ambient", "rim"),
         ("fill", "rim"), ("ambient", "lamp"))
#: The rule before: every estimate of at least this much [px] was resampled.
THRESHOLD_PX = 0.1


def _finite(value: float):
    """JSON has no infinity: an unmeasurable uncertainty is None."""
    return float(value) if np.isfinite(value) else None


def _cases(cfg: BenchConfig):
    """(seed, reference, moving, noise) of every case."""
    seeds = range(2) if cfg.quick else range(10)
    pairs = PAIRS[:2] if cfg.quick else PAIRS
    return [(seed, ref, mov, (0.0, 0.005, 0.02)[seed % 3]) for seed in seeds
            for ref, mov in pairs]


@register("align")
def bench_align(cfg: BenchConfig, say) -> list[dict]:
    from rendspace_photo._fixtures import render_room
    from rendspace_photo._fixtures.motion import (albedo_texture, corner_error_px,
                                                  euclidean_matrix, moved_pair)

    from ..ingest.align import SIGNIFICANCE, estimate_alignment

    width, height, margin = 256, 192, 16
    centre = ((width - 2 * margin - 1) / 2, (height - 2 * margin - 1) / 2)
    room = render_room(width=width, height=height)
    frames = dict(zip(room.names, room.images))
    rng = np.random.default_rng(cfg.seed + 17)
    rows = []
    for kind in ("static", "moved"):
        results = []
        for seed, ref, mov, noise in _cases(cfg):
            truth = np.eye(3)
            if kind == "moved":
                mag, ang = rng.uniform(0.15, 2.0), rng.uniform(0, 2 * np.pi)
                truth = euclidean_matrix(angle_deg=rng.uniform(-0.5, 0.5) if seed % 2 else 0.0,
                                         shift=(mag * np.cos(ang), mag * np.sin(ang)),
                                         centre=centre)
            p = moved_pair(frames[ref], frames[mov], truth, margin=margin, noise_sigma=noise,
                           texture=albedo_texture((height, width), seed=seed), seed=seed)
            t0 = time.perf_counter()
            a = estimate_alignment(p.reference, p.moving)
            secs = time.perf_counter() - t0
            results.append((a, secs, corner_error_px(a.matrix, truth, p.reference.shape)))
        n = len(results)
        secs = float(np.mean([s for _, s, _ in results]))
        z = np.array([a.significance for a, _, _ in results])
        above = [a.significance for a, _, _ in results if a.shift_px >= THRESHOLD_PX]
        spread = {"significance_median": float(np.median(z)),
                  "significance_p99": float(np.percentile(z, 99)),
                  "significance_max_above_floor": max(above) if above else None}
        decisions = {
            f"significance ({SIGNIFICANCE:g}σ, {THRESHOLD_PX:g} px floor)":
                ([not a.skipped for a, _, _ in results], 0),
            f"{THRESHOLD_PX:g} px threshold (before)":
                ([a.fallback is None and a.shift_px >= THRESHOLD_PX for a, _, _ in results],
                 sum(a.fallback is not None for a, _, _ in results)),
        }
        for method, (resampled, errors) in decisions.items():
            errs = [e for (_, _, e), r in zip(results, resampled) if r]
            rate = sum(resampled) / n
            what = "false-resample rate" if kind == "static" else "detection rate"
            say(f"  align {kind}, {method}: {what} {rate:.0%} of {n}")
            worst = max(errs) if errs and kind == "moved" else None
            rows.append({
                "bench": "align", "case": f"{kind}, {n} pairs", "storage": "float32",
                "method": method, "seconds": secs, "max_rel_error": None,
                "resampled_fraction": rate, "errors": errors,
                "max_corner_error_px": worst,
                "max_uncertainty_px": _finite(max(a.uncertainty_px for a, _, _ in results)),
                **spread,
                "note": f"align, {kind} pairs of differently lit frames: {method} resamples "
                        f"{sum(resampled)} of {n} ({what}), {errors} errors"
                        + (f", worst corner error after correction {worst:.3f} px"
                           if worst is not None else "")
                        + f"; {secs:.2f} s per frame"})
    return rows
