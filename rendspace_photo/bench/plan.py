"""Capture-planner benchmark: planned sun captures against naive spreads, on the analytic sky.

Scene: ``synthetic_fixtures.analytic_sky`` (400 Lambertian points with random normals and
occluders, clear sky of paper eq. 6 on a dome). Site Paris (48.85° N, 2.35° E, Europe/Paris).
Ten captures, order-2 steering, chosen by

* ``plan_captures`` (minimax Lebesgue constant over the targets of the date range),
* uniform in time over the daylight grid of the same dates,
* a Fibonacci spiral on the hemisphere (the spread of the daylight notes; directions the sun may
  never reach there — a rendered basis could use them, a photographed one cannot).

Held-out targets are sun positions at random instants (off the planning grid) of the same dates.
For every target the relative RMS image error of eq. 11 is compared with the *oracle*: the
least-squares best combination of the same ten capture images against the true image (known on
the analytic fixture). Rows give the worst and median error and their ratios to the oracle's
worst and median; ``seconds`` is the planning time (``plan_captures``), 0 for the fixed spreads.
"""
from __future__ import annotations

import time
from datetime import timedelta

import numpy as np

from . import BenchConfig, register

__all__ = ["bench_plan", "steering_errors"]

N_CAPTURES = 10
ORDER = 2


def steering_errors(scene, sky, captures, targets, *, order: int = ORDER) -> dict:
    """Eq. 11 image errors at ``targets`` from ``captures`` on an analytic scene, and the oracle.

    Returns ``worst``, ``median`` (relative RMS per target), ``oracle_worst``,
    ``oracle_median``, and the ratios ``worst_vs_oracle``, ``median_vs_oracle``.
    """
    from ..daylight.steer import design

    caps = np.asarray(captures, dtype=np.float64)
    d = design(caps, order=order)
    imgs = scene.under(sky, caps)                                  # (n, P)
    truth = scene.under(sky, targets)                              # (T, P)
    w = sky.l1(targets)[:, None] * d.alpha(targets) / sky.l1(caps)[None, :]
    rms = np.sqrt(np.mean(truth ** 2, axis=1))
    err = np.sqrt(np.mean((w @ imgs - truth) ** 2, axis=1)) / rms
    best = np.linalg.lstsq(imgs.T, truth.T, rcond=None)[0].T       # oracle weights (T, n)
    orc = np.sqrt(np.mean((best @ imgs - truth) ** 2, axis=1)) / rms
    out = {"worst": float(err.max()), "median": float(np.median(err)),
           "oracle_worst": float(orc.max()), "oracle_median": float(np.median(orc))}
    out["worst_vs_oracle"] = out["worst"] / out["oracle_worst"]
    out["median_vs_oracle"] = out["median"] / out["oracle_median"]
    return out


@register("plan")
def bench_plan(cfg: BenchConfig, say) -> list[dict]:
    from synthetic_fixtures.analytic_sky import fibonacci_hemisphere, make_sky_scene

    from ..daylight import Site, sun_position
    from ..daylight.plan import candidate_times, parse_zone, plan_captures, uniform_in_time
    from ..daylight.sky import get_sky

    rng = np.random.default_rng(cfg.seed + 5)
    scene = make_sky_scene(rng, n_px=400, n_dirs=1500 if cfg.quick else 3000)
    sky = get_sky("clear")
    site = Site(latitude=48.85, longitude=2.35)
    zone = parse_zone(tz="Europe/Paris")
    step = 30.0 if cfg.quick else 10.0
    n_targets = 60 if cfg.quick else 300
    cases = [("year 2026", "2026-01-01", "2026-12-31"), ("one day 2026-06-21", "2026-06-21", None)]
    rows = []
    for case, d0, d1 in cases:
        times, pos = candidate_times(site, d0, d1, zone=zone, step_minutes=step)
        # held-out targets: random instants of the same dates, off the planning grid
        picks = rng.choice(len(times), n_targets, replace=len(times) < n_targets)
        jitter = rng.uniform(0.1, 0.9, n_targets) * step
        tt = [times[i] + timedelta(minutes=float(j)) for i, j in zip(picks, jitter)]
        tpos = sun_position(tt, site)
        targets = tpos.direction[90.0 - tpos.zenith >= 5.0]
        t0 = time.perf_counter()
        plan = plan_captures(site, d0, until=d1, zone=zone, order=ORDER, count=N_CAPTURES,
                             step_minutes=step)
        secs = time.perf_counter() - t0
        spreads = [("plan_captures (minimax Lebesgue)", plan.direction, secs),
                   ("uniform in time", pos.direction[uniform_in_time(len(times), N_CAPTURES)],
                    0.0),
                   ("Fibonacci hemisphere", fibonacci_hemisphere(N_CAPTURES), 0.0)]
        for method, caps, s in spreads:
            e = steering_errors(scene, sky, caps, targets)
            say(f"  plan, {case}, {method}: worst {100 * e['worst']:.2f}% "
                f"(×{e['worst_vs_oracle']:.2f} oracle), median {100 * e['median']:.2f}%")
            rows.append({"bench": "plan", "case": case, "storage": "", "method": method,
                         "seconds": s, "max_rel_error": None, "worst_error": e["worst"],
                         "median_error": e["median"], "oracle_worst": e["oracle_worst"],
                         "oracle_median": e["oracle_median"],
                         "worst_vs_oracle": e["worst_vs_oracle"],
                         "median_vs_oracle": e["median_vs_oracle"], "targets": len(targets),
                         "note": f"plan, {case}, {method}: steering error at {len(targets)} "
                                 f"held-out suns worst {100 * e['worst']:.2f}% / median "
                                 f"{100 * e['median']:.2f}% (oracle {100 * e['oracle_worst']:.2f}%"
                                 f" / {100 * e['oracle_median']:.2f}%: ×{e['worst_vs_oracle']:.2f}"
                                 f" / ×{e['median_vs_oracle']:.2f})"
                                 + (f", planned in {s:.2f} s" if s else "")})
    return rows
