"""Capture-planner benchmark: planned sun captures against naive spreads, on two scenes.

Site Paris (48.85° N, 2.35° E, Europe/Paris); date ranges: the year 2026, March–September 2026
(full run only) and the single day 2026-06-21. Ten captures, order-2 steering (the full run adds
order 3 with 17 captures, ``(K+1)² + 1``), chosen by

* ``plan_captures`` (minimax Lebesgue constant over the targets of the date range),
* uniform in time over the daylight grid of the same dates,
* a Fibonacci spiral on the hemisphere (the spread of the daylight notes; directions the sun may
  never reach there — a rendered basis could use them, a photographed one cannot; the lowest
  point is at 2.9° altitude),
* the same spiral made reachable: each point replaced by the nearest sun of the planning grid
  not taken yet (:func:`fibonacci_reachable`). On one day every point lands on that day's arc,
  where the points of the spiral nearest to it are: a naive spread a photographer could follow.

Held-out targets are sun positions at random instants (off the planning grid, at least 5° up)
of the same dates. Each set of captures is evaluated on two scenes:

* ``analytic`` — ``rendspace_photo._fixtures.analytic_sky`` (400 Lambertian points with random
  normals
  and occluders, clear sky of paper eq. 6 on a dome of directions), :func:`steering_errors`;
* ``dome`` — the pyrender dome ground truth (``rendspace_photo._fixtures.dome``, 145 shadowed patch
  renders at :data:`.dome.DOME_SIZE`, clear sky; loaded from the fixture cache, rendered once
  if absent), :func:`dome_steering_errors` through :func:`.dome.steering_vs_dome`.

For every target the relative RMS image error of eq. 11 is compared with the *oracle*: the
least-squares best combination of the same capture images against the true image (known on a
fixture). Rows give the worst and median error and their ratios to the oracle's worst and
median; ``seconds`` is the planning time (``plan_captures``), 0 for the fixed spreads.

Sky-plan rows (:func:`sky_plan_rows`, dome only): the plan for sky-aware steering
(``plan_captures(method='sky')``) by the sky method, against the paper's plan by the sky method
and by eq. 11 — the measured error beside the plan's expected one.

Speed rows (:func:`speed_rows`, :data:`SPEED_CASES`): the fast planner against the exhaustive
one it replaced (SPA at every grid time, farthest-point sampling over all of them, every
exchange by a batched pseudo-inverse) — time, max Λ over every daylight sun of the grid and the
sky error; quick run January 2026 on a 1-minute grid at order 2, full run the year 2026 on a
2-minute grid at order 4.
"""
from __future__ import annotations

import time
from datetime import timedelta

import numpy as np

from . import BenchConfig, register

__all__ = ["bench_plan", "steering_errors", "dome_steering_errors", "error_summary",
           "fibonacci_reachable", "speed_rows", "sky_plan_rows", "CASES", "SPEED_CASES"]

N_CAPTURES = 10
ORDER = 2
#: (name, first day, last day or None); the quick run takes the first and the last.
CASES = (("year 2026", "2026-01-01", "2026-12-31"),
         ("March–September 2026", "2026-03-01", "2026-09-30"),
         ("one day 2026-06-21", "2026-06-21", None))


def error_summary(error, oracle_error) -> dict:
    """Worst and median of per-target relative errors (T,) and of the oracle's, and the ratios.

    Returns ``worst``, ``median``, ``oracle_worst``, ``oracle_median``, ``worst_vs_oracle``,
    ``median_vs_oracle``.
    """
    e, o = np.asarray(error, float), np.asarray(oracle_error, float)
    out = {"worst": float(e.max()), "median": float(np.median(e)),
           "oracle_worst": float(o.max()), "oracle_median": float(np.median(o))}
    out["worst_vs_oracle"] = out["worst"] / out["oracle_worst"]
    out["median_vs_oracle"] = out["median"] / out["oracle_median"]
    return out


def steering_errors(scene, sky, captures, targets, *, order: int = ORDER, truth=None) -> dict:
    """Eq. 11 image errors at ``targets`` from ``captures`` on an analytic scene, and the oracle.

    ``truth`` is ``scene.under(sky, targets)`` when already computed. Returns
    :func:`error_summary` of the relative RMS error per target.
    """
    from ..daylight.steer import design

    caps = np.asarray(captures, dtype=np.float64)
    d = design(caps, order=order)
    imgs = scene.under(sky, caps)                                  # (n, P)
    truth = scene.under(sky, targets) if truth is None else truth  # (T, P)
    w = sky.l1(targets)[:, None] * d.alpha(targets) / sky.l1(caps)[None, :]
    rms = np.sqrt(np.mean(truth ** 2, axis=1))
    err = np.sqrt(np.mean((w @ imgs - truth) ** 2, axis=1)) / rms
    best = np.linalg.lstsq(imgs.T, truth.T, rcond=None)[0].T       # oracle weights (T, n)
    orc = np.sqrt(np.mean((best @ imgs - truth) ** 2, axis=1)) / rms
    return error_summary(err, orc)


def dome_steering_errors(dome, captures, targets, *, sky="clear", order: int = ORDER,
                         truth=None) -> dict:
    """The same on the dome ground truth (:func:`.dome.steering_vs_dome`).

    ``truth`` is ``dome.under(sky, targets)`` when already computed. Returns
    :func:`error_summary` of the relative RMS image error per target.
    """
    from .dome import steering_vs_dome

    res = steering_vs_dome(dome, sky=sky, orders=(order,), captures=captures, suns=targets,
                           truth=truth)
    return error_summary(res["error"][order], res["oracle_error"])


def fibonacci_reachable(directions, count: int) -> np.ndarray:
    """Indices of ``count`` distinct ``directions`` (C, 3) nearest to the points of a
    ``count``-point Fibonacci spiral on the hemisphere, taken in the spiral's order (each point
    gets the nearest direction not taken by an earlier one)."""
    from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere

    D = np.asarray(directions, dtype=np.float64)
    taken = np.zeros(len(D), bool)
    idx = []
    for f in fibonacci_hemisphere(count):
        c = D @ f
        c[taken] = -np.inf
        j = int(np.argmax(c))
        taken[j] = True
        idx.append(j)
    return np.array(idx)


@register("plan")
def bench_plan(cfg: BenchConfig, say) -> list[dict]:
    from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere, make_sky_scene
    from rendspace_photo._fixtures.dome import render_dome

    from ..daylight import Site, sun_position
    from ..daylight.plan import candidate_times, parse_zone, plan_captures, uniform_in_time
    from ..daylight.sky import get_sky
    from .dome import DOME_SIZE

    rng = np.random.default_rng(cfg.seed + 5)
    scene = make_sky_scene(rng, n_px=400, n_dirs=1500 if cfg.quick else 3000)
    sky = get_sky("clear")
    dome = render_dome(width=DOME_SIZE[0], height=DOME_SIZE[1])
    site = Site(latitude=48.85, longitude=2.35)
    zone = parse_zone(tz="Europe/Paris")
    step = 30.0 if cfg.quick else 10.0
    n_targets = 60 if cfg.quick else 300
    cases = (CASES[0], CASES[-1]) if cfg.quick else CASES
    orders = (ORDER,) if cfg.quick else (ORDER, 3)
    rows = []
    for case, d0, d1 in cases:
        times, pos = candidate_times(site, d0, d1, zone=zone, step_minutes=step)
        # held-out targets: random instants of the same dates, off the planning grid
        picks = rng.choice(len(times), n_targets, replace=len(times) < n_targets)
        jitter = rng.uniform(0.1, 0.9, n_targets) * step
        tt = [times[i] + timedelta(minutes=float(j)) for i, j in zip(picks, jitter)]
        tpos = sun_position(tt, site)
        targets = tpos.direction[90.0 - tpos.zenith >= 5.0]
        truth = {"analytic": scene.under(sky, targets), "dome": dome.under("clear", targets)}
        for order in orders:
            count = N_CAPTURES if order == ORDER else (order + 1) ** 2 + 1
            t0 = time.perf_counter()
            plan = plan_captures(site, d0, until=d1, zone=zone, order=order, count=count,
                                 step_minutes=step)
            secs = time.perf_counter() - t0
            spreads = [("plan_captures (minimax Lebesgue)", plan.direction, secs),
                       ("uniform in time", pos.direction[uniform_in_time(len(times), count)],
                        0.0),
                       ("Fibonacci hemisphere", fibonacci_hemisphere(count), 0.0),
                       ("Fibonacci → nearest sun",
                        pos.direction[fibonacci_reachable(pos.direction, count)], 0.0)]
            for scene_name in ("analytic", "dome"):
                label = case if order == ORDER else f"{case}, K={order}"
                label = label if scene_name == "analytic" else f"dome, {label}"
                for method, caps, s in spreads:
                    if scene_name == "analytic":
                        e = steering_errors(scene, sky, caps, targets, order=order,
                                            truth=truth[scene_name])
                    else:
                        e = dome_steering_errors(dome, caps, targets, order=order,
                                                 truth=truth[scene_name])
                    rows.append(_row(label, scene_name, method, order, count, s, e,
                                     len(targets)))
                    say("  " + rows[-1]["note"])
                if scene_name == "dome":
                    rows += sky_plan_rows(dome, plan, site, d0, d1, zone=zone, order=order,
                                          count=count, step_minutes=step, targets=targets,
                                          label=label)
                    for r in rows[-3:]:
                        say("  " + r["note"])
    for case, d0, d1, step_s, order in SPEED_CASES[:1] if cfg.quick else SPEED_CASES[1:]:
        rows += speed_rows(site, zone, case, d0, d1, step_minutes=step_s, order=order)
        for r in rows[-2:]:
            say("  " + r["note"])
    return rows


def sky_plan_rows(dome, paper_plan, site, d0, d1, *, zone, order, count, step_minutes, targets,
                  label) -> list[dict]:
    """The plan for sky-aware steering against the paper's plan on the dome, by both methods.

    Rows: the sky plan (``plan_captures(method='sky')``) steered by the sky method, the paper's
    plan (``paper_plan``, the same arguments with ``method='paper'``) by the sky method and by
    eq. 11 of ``order``: relative RMS image error at the held-out ``targets`` (the metric of
    ``bench dome``, sky prior chosen by likelihood from the images as in ``sky vs paper``), the
    oracle of each capture set, and the planner's expected figures (``comparison``: the
    transport prior at its fixed ``p``, before any image) beside them.
    """
    from ..daylight.plan import plan_captures
    from .dome import sky_vs_paper

    t0 = time.perf_counter()
    plan = plan_captures(site, d0, until=d1, zone=zone, order=order, count=count,
                         step_minutes=step_minutes, method="sky")
    secs = time.perf_counter() - t0
    mine = sky_vs_paper(dome, captures=plan.direction, suns=targets)
    theirs = sky_vs_paper(dome, captures=paper_plan.direction, suns=targets)
    exp = plan.comparison
    paper_err = theirs["paper"][order]
    rows = []
    for method, e, eo, key, s in (
            ("sky plan, sky method", mine["sky"], mine["oracle"], "sky_plan_sky_method", secs),
            ("paper plan, sky method", theirs["sky"], theirs["oracle"], "paper_plan_sky_method",
             0.0),
            (f"paper plan, paper method K={order}", paper_err, theirs["oracle"],
             "paper_plan_paper_method", 0.0)):
        row = _row(label, "dome", method, order, count, s, error_summary(e, eo), len(targets))
        row.update({"expected_median": exp[key]["median"], "expected_worst": exp[key]["worst"],
                    "over_paper_median": float(np.median(e) / np.median(paper_err)),
                    "over_paper_worst": float(e.max() / paper_err.max()),
                    "worst_target_ratio": float(np.max(e / paper_err))})
        row["note"] += (f"; over the paper's plan and method: median ×"
                        f"{row['over_paper_median']:.2f}, worst ×{row['over_paper_worst']:.2f}, "
                        f"worst target ×{row['worst_target_ratio']:.2f} (expected by the plan: "
                        f"median {100 * row['expected_median']:.2f}%, worst "
                        f"{100 * row['expected_worst']:.2f}%)")
        rows.append(row)
    return rows


#: (name, first day, last day, step [min], order) of the speed rows; quick run: the first.
SPEED_CASES = (("January 2026, 1-min grid", "2026-01-01", "2026-01-31", 1.0, 2),
               ("2026, 2-min grid, K=4", "2026-01-01", "2026-12-31", 2.0, 4))


def speed_rows(site, zone, case, d0, d1, *, step_minutes: float, order: int) -> list[dict]:
    """The fast planner against the exhaustive one (the method before it) on one case.

    Rows give the planning time [s], ``lebesgue_all`` (max Λ of the captures over every
    daylight sun of the grid, not only the planner's targets) and the sky error worst / median
    at every 13th of those suns.
    """
    from ..daylight.plan import candidate_times, plan_captures, steering_quality
    from ..daylight.steer import design

    _, pos = candidate_times(site, d0, d1, zone=zone, step_minutes=step_minutes)
    rows = []
    for method, exhaustive in (("plan_captures (fast)", False),
                               ("plan_captures (exhaustive, before)", True)):
        t0 = time.perf_counter()
        plan = plan_captures(site, d0, until=d1, zone=zone, order=order,
                             step_minutes=step_minutes, exhaustive=exhaustive)
        secs = time.perf_counter() - t0
        lam = float(np.abs(design(plan.direction, order=order).alpha(pos.direction))
                    .sum(axis=1).max())
        q = steering_quality(plan.direction, pos.direction[::13], order=order)
        rows.append({"bench": "plan", "case": case, "storage": "", "method": method,
                     "seconds": secs, "max_rel_error": None, "order": order,
                     "captures": len(plan.times), "daylight_times": len(pos.zenith),
                     "lebesgue_all": lam, "sky_error_worst": q["sky_error_worst"],
                     "sky_error_median": q["sky_error_median"],
                     "note": f"plan speed, {case}, {method} ({len(plan.times)} captures, order "
                             f"{order}): {secs:.2f} s; max Λ over all {len(pos.zenith)} "
                             f"daylight suns {lam:.3f}, sky error worst "
                             f"{100 * q['sky_error_worst']:.1f}% / median "
                             f"{100 * q['sky_error_median']:.1f}%"})
    return rows


def _row(case, scene, method, order, count, secs, e, n_targets) -> dict:
    return {"bench": "plan", "case": case, "storage": "", "method": method, "seconds": secs,
            "max_rel_error": None, "scene": scene, "order": order, "captures": count,
            "worst_error": e["worst"], "median_error": e["median"],
            "oracle_worst": e["oracle_worst"], "oracle_median": e["oracle_median"],
            "worst_vs_oracle": e["worst_vs_oracle"], "median_vs_oracle": e["median_vs_oracle"],
            "targets": n_targets,
            "note": f"plan, {case}, {method} ({count} captures, order {order}): steering error "
                    f"at {n_targets} held-out suns worst {100 * e['worst']:.2f}% / median "
                    f"{100 * e['median']:.2f}% (oracle {100 * e['oracle_worst']:.2f}% / "
                    f"{100 * e['oracle_median']:.2f}%: ×{e['worst_vs_oracle']:.2f} / "
                    f"×{e['median_vs_oracle']:.2f})" + (f", planned in {secs:.2f} s" if secs
                                                        else "")}
