"""Sun recovery benchmark: angular error of the recovered sun against noise, with run time.

The ground truth is the analytic sky scene (``rendspace_photo._fixtures.analytic_sky``): 400
Lambertian
points under the clear sky of paper eq. 6 on a 3000-direction dome, 25 sun captures on a
Fibonacci spiral, order-3 steering (16 captures gave up to 1.03° here); targets are the exact
image for a held-out sun times an unknown exposure (2.5) plus Gaussian noise of the given fraction
of the mean. ``max_rel_error`` is left empty; ``angle_error_deg`` is the angle between the
recovered and the true direction and ``uncertainty_deg`` what the fit estimated.

The ``dome`` bench (it needs the renderer) adds ``sun recovery, noise 0.5%, …`` rows made here
(:func:`dome_sun_rows`): the rendered dome (``rendspace_photo._fixtures.dome``, clear sky, 25
Fibonacci captures), targets at held-out suns (:func:`~rendspace_photo.bench.dome.held_out_suns`)
times 2.5 plus Gaussian noise of 0.5% of the mean; the same search over the paper's model
(orders 3 and 4) and over sky-aware steering (``method='sky'``): median and worst angle error.
"""
from __future__ import annotations

import time

import numpy as np

from . import BenchConfig, register

__all__ = ["bench_sun", "dome_sun_errors", "dome_sun_rows", "DOME_SUN_NOISE"]

#: Noise of the dome sun-recovery rows, a fraction of the target's mean.
DOME_SUN_NOISE = 0.005
#: (label, recover_sun options) of the dome rows.
_DOME_METHODS = (("paper K=3", {"order": 3}), ("paper K=4", {"order": 4}),
                 ("sky", {"method": "sky"}))


def dome_sun_errors(dome, suns, *, seed: int = 5, methods=_DOME_METHODS) -> dict:
    """Angle errors [°] and seconds of ``recover_sun`` per method on noisy dome targets.

    Returns ``{label: (errors (T,), seconds (T,))}``; every method sees the same targets.
    """
    from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere
    from rendspace_photo._fixtures.dome import sun_capture_space

    from ..inverse.sun import recover_sun

    space = sun_capture_space(dome, fibonacci_hemisphere(25))
    rng = np.random.default_rng(seed)
    out: dict[str, tuple[list[float], list[float]]] = {label: ([], []) for label, _ in methods}
    for s in suns:
        truth = dome.under("clear", s)
        tgt = (2.5 * truth + rng.normal(0, DOME_SUN_NOISE * 2.5 * truth.mean(), truth.shape))
        for label, kw in methods:
            t0 = time.perf_counter()
            r = recover_sun(space, tgt.astype(np.float32), **kw)
            out[label][1].append(time.perf_counter() - t0)
            out[label][0].append(float(np.degrees(np.arccos(np.clip(np.dot(r.direction, s),
                                                                    -1, 1)))))
    return {k: (np.array(e), np.array(t)) for k, (e, t) in out.items()}


@register("sun")
def bench_sun(cfg: BenchConfig, say) -> list[dict]:
    from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere, make_sky_scene

    from ..daylight import Site, sun_position
    from ..daylight.sky import get_sky
    from ..inverse.sun import recover_sun
    from ..space import LightInfo, RenderingSpace

    rng = np.random.default_rng(cfg.seed + 3)
    scene = make_sky_scene(rng, n_px=400, n_dirs=3000)
    sky = get_sky("clear")
    n_caps = 25
    caps = fibonacci_hemisphere(n_caps)
    imgs = scene.under(sky, caps).reshape(n_caps, 20, 20, 1).repeat(3, axis=3).astype(np.float32)
    space = RenderingSpace(imgs, [f"sun{i}" for i in range(n_caps)],
                           lights=[LightInfo(kind="sun", direction=tuple(c)) for c in caps])
    site = Site(latitude=48.85, longitude=2.35)
    times = ["2026-06-21T09:10:00+02:00", "2026-06-21T15:20:00+02:00",
             "2026-12-21T12:30:00+01:00"]
    suns = sun_position(times, site).direction
    rows = []
    for noise in ((0.0, 0.01) if cfg.quick else (0.0, 0.01, 0.03, 0.1)):
        errs, uncs, secs = [], [], []
        for s in suns:
            truth = scene.image(sky.radiance(scene.u, s)).reshape(20, 20, 1).repeat(3, axis=2)
            tgt = 2.5 * truth + rng.normal(0, noise * 2.5 * truth.mean(), truth.shape)
            t0 = time.perf_counter()
            r = recover_sun(space, tgt.astype(np.float32), order=3)
            secs.append(time.perf_counter() - t0)
            errs.append(float(np.degrees(np.arccos(np.clip(np.dot(r.direction, s), -1, 1)))))
            uncs.append(r.uncertainty_deg)
        say(f"  sun recovery, noise {noise:g}: worst error {max(errs):.3f}°")
        rows.append({"bench": "sun", "case": f"noise {100 * noise:g}% of mean",
                     "storage": "float32",
                     "method": f"recover_sun (order 3, {n_caps} captures)",
                     "seconds": float(np.mean(secs)),
                     "max_rel_error": None, "angle_error_deg": max(errs),
                     "uncertainty_deg": max(uncs),
                     "note": f"sun recovery at noise {100 * noise:g}%: worst angle error "
                             f"{max(errs):.3f}° over {len(suns)} suns "
                             f"(estimated ±{max(uncs):.3f}°), "
                             f"{np.mean(secs):.2f} s per target"})
    return rows


def dome_sun_rows(dome, cfg, say) -> list[dict]:
    """The ``dome`` bench's sun-recovery rows (module docstring)."""
    from .dome import held_out_suns

    suns = held_out_suns(24)
    suns = suns[[3, 12]] if cfg.quick else suns
    methods = _DOME_METHODS[1:] if cfg.quick else _DOME_METHODS
    res = dome_sun_errors(dome, suns, methods=methods)
    paper = min((k for k in res if k.startswith("paper")), key=lambda k: np.median(res[k][0]))
    rows = []
    for label, (e, t) in res.items():
        ratio = float(np.median(e) / np.median(res[paper][0]))
        say(f"  dome sun recovery, {label}: median {np.median(e):.3f}°, worst {e.max():.3f}°")
        rows.append({"bench": "dome",
                     "case": f"sun recovery, noise {100 * DOME_SUN_NOISE:g}%, {label}",
                     "storage": "float32", "method": f"recover_sun ({label}, 25 captures)",
                     "seconds": float(np.mean(t)), "max_rel_error": None,
                     "angle_error_deg": float(e.max()), "angle_error_median_deg": float(
                         np.median(e)), "over_best_paper": ratio,
                     "note": f"dome sun recovery ({label}) at {100 * DOME_SUN_NOISE:g}% noise, "
                             f"{len(suns)} suns: median {np.median(e):.3f}°, worst "
                             f"{e.max():.3f}° ({ratio:.2f}× the paper's {paper} median), "
                             f"{np.mean(t):.1f} s per target"})
    return rows
