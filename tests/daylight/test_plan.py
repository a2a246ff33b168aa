"""Capture planning: better steering than a uniform spread in time, honest rank, clean errors."""
import json
from datetime import datetime, timedelta

import numpy as np
import pytest
from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere, make_sky_scene

from rendspace_photo.bench.dome import DOME_SIZE
from rendspace_photo.bench.plan import dome_steering_errors, fibonacci_reachable, steering_errors
from rendspace_photo.daylight import Site, sun_position
from rendspace_photo.daylight.plan import (MAX_SECONDS, candidate_times, estimate_cost,
                                           parse_zone, plan_captures, select_captures,
                                           steering_quality, uniform_in_time)
from rendspace_photo.daylight.sky import get_sky
from rendspace_photo.daylight.steer import design
from rendspace_photo.errors import InputError
from tests.helpers import assert_clean_error

PARIS = Site(latitude=48.85, longitude=2.35)
ZONE = parse_zone(tz="Europe/Paris")
STEP = 30.0   # [min] a coarse grid keeps the tests quick


@pytest.fixture(scope="module")
def season():
    """A plan for March–September and held-out suns of those dates, off the grid."""
    plan = plan_captures(PARIS, "2026-03-01", until="2026-09-30", zone=ZONE, count=10,
                         step_minutes=STEP)
    times, pos = candidate_times(PARIS, "2026-03-01", "2026-09-30", zone=ZONE,
                                 step_minutes=STEP)
    rng = np.random.default_rng(4)
    picks = rng.choice(len(times), 80, replace=False)
    held = sun_position([times[i] + timedelta(minutes=11) for i in picks], PARIS)
    return plan, pos, held.direction[held.zenith < 85]


def test_plan_beats_uniform_in_time_on_the_analytic_scene(season):
    plan, pos, targets = season
    scene = make_sky_scene(np.random.default_rng(9), n_px=300, n_dirs=2000)
    sky = get_sky("clear")
    mine = steering_errors(scene, sky, plan.direction, targets)
    naive = steering_errors(scene, sky, pos.direction[uniform_in_time(len(pos.zenith), 10)],
                            targets)
    assert mine["worst"] < naive["worst"] and mine["worst"] < 0.1
    assert plan.quality["lebesgue_max"] < plan.baseline["lebesgue_max"]
    assert plan.quality["design"]["rank"] == 9 and plan.target_rank == 9


@pytest.fixture(scope="module")
def dome():
    from rendspace_photo._fixtures.dome import render_dome

    return render_dome(width=DOME_SIZE[0], height=DOME_SIZE[1])   # the bench's cache entry


def _naive_spreads(pos):
    """Ten captures on a Fibonacci spiral: as such (partly unreachable) and moved to suns."""
    near = fibonacci_reachable(pos.direction, 10)
    assert len(set(near.tolist())) == 10
    return {"Fibonacci hemisphere": fibonacci_hemisphere(10),
            "Fibonacci → nearest sun": pos.direction[near]}


def test_plan_beats_fibonacci_on_the_dome(season, dome):
    # March–September: worst 2.6% planned against 7.2% / 8.8% (measured; uniform 8.2%)
    plan, pos, targets = season
    mine = dome_steering_errors(dome, plan.direction, targets)
    for name, caps in _naive_spreads(pos).items():
        naive = dome_steering_errors(dome, caps, targets)
        assert mine["worst"] < naive["worst"], (name, mine, naive)
    assert mine["worst"] < 0.05 and mine["worst_vs_oracle"] >= 1.0


def test_one_day_plan_beats_fibonacci_on_the_dome(dome):
    # 2026-06-21, 11 min after every grid time: worst 1.46% planned against 6.5% / 2.8%
    # (measured). Uniform in time, not asserted, is as good on one day (1.5% here; it depends
    # on the instants: 1.2–1.8% for offsets of 7–22 min, the plan 1.4–1.5%)
    plan = plan_captures(PARIS, "2026-06-21", zone=ZONE, count=10, step_minutes=STEP)
    times, pos = candidate_times(PARIS, "2026-06-21", zone=ZONE, step_minutes=STEP)
    held = sun_position([t + timedelta(minutes=11) for t in times], PARIS)
    targets = held.direction[held.zenith < 85]
    mine = dome_steering_errors(dome, plan.direction, targets)
    for name, caps in _naive_spreads(pos).items():
        naive = dome_steering_errors(dome, caps, targets)
        assert mine["worst"] < naive["worst"], (name, mine, naive)


def test_one_day_spans_rank_5_and_says_so():
    plan = plan_captures(PARIS, "2026-06-21", zone=ZONE, step_minutes=STEP)
    assert len(plan.times) == 10 and plan.target_rank == 5
    assert plan.quality["design"]["rank"] == 5
    assert plan.quality["outside_span_max"] < 1e-2
    assert any("rank 5 of the 9" in w for w in plan.warnings)
    # every time is on that day, zone-aware, with the sun above the minimum altitude
    for t, z in zip(plan.times, plan.zenith):
        dt = datetime.fromisoformat(t)
        assert dt.utcoffset() == timedelta(hours=2) and dt.date().isoformat() == "2026-06-21"
        assert 90 - z >= 5.0


def test_select_captures_on_plain_arrays(rng):
    cand = rng.normal(size=(200, 3))
    cand[:, 2] = np.abs(cand[:, 2])
    cand /= np.linalg.norm(cand, axis=1, keepdims=True)
    idx = select_captures(cand, cand, count=9, order=2)
    assert len(set(idx.tolist())) == 9
    with pytest.raises(InputError, match="at least 9"):
        select_captures(cand, cand, count=8, order=2)


def test_lebesgue_constant_is_that_of_the_pseudo_inverse(rng):
    from rendspace_photo.daylight.exchange import _lebesgue_many

    X = rng.normal(size=(6, 10, 9))
    X[2, :, 0] = X[2, :, 1]                           # rank 8: cannot steer everywhere
    Xt = rng.normal(size=(50, 9))
    lam = _lebesgue_many(X, np.ascontiguousarray(Xt.T))
    ref = np.abs(np.einsum("tr,brn->btn", Xt, np.linalg.pinv(X))).sum(axis=2).max(axis=1)
    assert lam[2] == np.inf
    keep = np.arange(6) != 2
    np.testing.assert_allclose(lam[keep], ref[keep], rtol=1e-9)


def test_cli_plan_json(cli):
    res = cli("plan", "--lat", "48.85", "--lon", "2.35", "--date", "2026-06-21", "--until",
              "2026-07-05", "--utc-offset", "+02:00", "--step", "30", "--order", "1",
              "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["count"] == 5 and len(rep["captures"]) == 5
    assert set(rep["captures"][0]) == {"time", "zenith", "azimuth", "elevation", "direction"}
    assert {"design", "lebesgue_max", "noise_gain_max", "noise_gain_median",
            "outside_span_max", "sky_error_worst", "sky_error_median", "baseline_uniform_time",
            "target_rank", "candidates", "targets", "dates", "site", "warnings"} <= set(rep)
    assert rep["design"]["rank"] == rep["target_rank"] == 4
    assert rep["dates"] == ["2026-06-21", "2026-07-05"]
    res = cli("plan", "--lat", "48.85", "--lon", "2.35", "--date", "2026-06-21", "--tz",
              "Europe/Paris", "--step", "30")
    assert res.code == 0, res.err
    assert "+02:00" in res.out and "uniform in time" in res.out


@pytest.mark.parametrize("argv,needle", [
    (["--lat", "48", "--lon", "2", "--date", "21/06/2026", "--utc-offset", "+02:00"],
     "YYYY-MM-DD"),
    (["--lat", "48", "--lon", "2", "--date", "2026-06-21", "--until", "2026-06-01",
      "--utc-offset", "+02:00"], "before"),
    (["--lat", "48", "--lon", "2", "--date", "2026-06-21", "--count", "5",
      "--utc-offset", "+02:00"], "at least 9"),
    (["--lon", "2", "--date", "2026-06-21", "--utc-offset", "+02:00"], "--lat"),
    (["--lat", "48", "--lon", "2", "--date", "2026-06-21"], "--utc-offset"),
    (["--lat", "48", "--lon", "2", "--date", "2026-06-21", "--tz", "Mars/Olympus"],
     "unknown time zone"),
    (["--lat", "48", "--lon", "2", "--date", "2026-06-21", "--utc-offset", "2h"], "offset"),
    (["--lat", "80", "--lon", "15", "--date", "2026-12-21", "--utc-offset", "+01:00"],
     "polar night"),
    (["--lat", "95", "--lon", "15", "--date", "2026-12-21", "--utc-offset", "+01:00"],
     "latitude"),
    (["--lat", "48", "--lon", "2", "--date", "2026-06-21", "--utc-offset", "+02:00",
      "--step", "0"], "--step"),
    (["--lat", "48", "--lon", "2", "--date", "2026-06-21", "--utc-offset", "+02:00",
      "--order", "-1"], "--order"),
])
def test_cli_plan_errors(cli, argv, needle):
    assert_clean_error(cli("plan", *argv), contains=needle)


# --- the fast planner (issue 12, item 14) -----------------------------------------------------
def _lebesgue_everywhere(plan, directions):
    """max Λ of a plan's captures over every given sun (not only the planner's 300 targets)."""
    return float(np.abs(design(plan.direction, order=plan.order).alpha(directions)).sum(1).max())


def test_fast_daylight_grid_is_that_of_the_spa():
    # interpolated sun path, decisions near the threshold by the SPA: the same times, with DST
    # (2026-03-29) and a horizon threshold (refraction switch) inside the range
    from rendspace_photo.daylight.plan_grid import _check_range, _daylight, _Grid

    zone = parse_zone(tz="Europe/Oslo")
    site = Site(latitude=69.6, longitude=18.9)
    times, pos = candidate_times(site, "2026-03-20", "2026-04-05", zone=zone, step_minutes=7,
                                 min_altitude=-1.0)
    d0, _, n_days = _check_range("2026-03-20", "2026-04-05", 7, -1.0)
    grid = _Grid(d0, n_days, 24 * 60 // 7, 7.0, zone)
    flat, secs, path = _daylight(grid, site, -1.0)
    assert [grid.time(f) for f in flat] == times
    angle = np.degrees(np.arccos(np.clip((path.direction(secs) * pos.direction).sum(1), -1, 1)))
    assert angle.max() < 1e-4                   # [°] measured 2.8e-5 (20-minute SPA nodes)


def test_fast_exchange_picks_the_same_captures_as_the_exact_one(rng):
    cand = rng.normal(size=(300, 3))
    cand[:, 2] = np.abs(cand[:, 2])
    cand /= np.linalg.norm(cand, axis=1, keepdims=True)
    for order in (2, 4):
        count = (order + 1) ** 2 + 2
        fast = select_captures(cand, cand[:200], count=count, order=order)
        exact = select_captures(cand, cand[:200], count=count, order=order, fast=False)
        assert sorted(fast.tolist()) == sorted(exact.tolist())


def test_fast_planner_equals_exhaustive_when_nothing_is_thinned():
    kw = {"until": "2026-06-30", "zone": ZONE, "step_minutes": 5.0}
    fast, full = (plan_captures(PARIS, "2026-06-01", exhaustive=e, **kw) for e in (False, True))
    assert fast.times == full.times
    np.testing.assert_allclose(fast.direction, full.direction, rtol=0, atol=1e-12)


@pytest.mark.parametrize("order", [2, 4])
@pytest.mark.slow
def test_thinned_planner_keeps_the_optimum(order):
    # January 2026 at a 1-minute grid (13,728 daylight times), the farthest-point sampling on
    # every 4th time of a day (4 minutes, as at the longest range and finest step) against the
    # exhaustive planner, on every daylight sun of the grid (max Λ) and on every 13th (sky
    # error). Measured thinned / exhaustive: max Λ 1.968 / 2.004 (order 2), 2.603 / 2.660
    # (order 4); sky error worst 18.3% / 17.0%, 10.3% / 10.3%, median 10.9% / 10.9%,
    # 5.2% / 5.2%. Every 3rd time: 2.138 / 2.004, 2.733 / 2.660 — within the planner's own
    # spread across grid steps (±15%, docs/daylight.md)
    kw = {"until": "2026-01-31", "zone": ZONE, "step_minutes": 1.0, "order": order}
    thin = plan_captures(PARIS, "2026-01-01", thin_limit=4000, **kw)
    full = plan_captures(PARIS, "2026-01-01", exhaustive=True, **kw)
    _, pos = candidate_times(PARIS, "2026-01-01", "2026-01-31", zone=ZONE, step_minutes=1.0)
    assert thin.candidates == full.candidates == len(pos.zenith)
    lam_thin, lam_full = (_lebesgue_everywhere(p, pos.direction) for p in (thin, full))
    assert lam_thin <= 1.10 * lam_full, (lam_thin, lam_full)
    sky_thin, sky_full = (steering_quality(p.direction, pos.direction[::13], order=order)
                          for p in (thin, full))
    assert sky_thin["sky_error_worst"] <= sky_full["sky_error_worst"] + 0.02
    assert sky_thin["sky_error_median"] <= 1.10 * sky_full["sky_error_median"]


@pytest.mark.slow
def test_longest_range_at_the_finest_step_runs():
    # the documented extreme range and step (1098 days, 0.5 min: 3.2 million grid times, 1.4
    # million in daylight; the order 8 took > 600 s, now seconds): order 2 here
    seen = []
    plan = plan_captures(PARIS, "2026-01-01", until="2029-01-02", zone=ZONE, step_minutes=0.5,
                         progress=lambda i, n, what: seen.append((i, n)))
    assert plan.candidates > 1_000_000 and plan.target_rank == 9
    assert plan.quality["design"]["rank"] == 9
    assert plan.quality["lebesgue_max"] < plan.baseline["lebesgue_max"]
    assert seen[-1][0] == seen[-1][1] and [i for i, _ in seen] == sorted(i for i, _ in seen)
    for t, z in zip(plan.times, plan.zenith):       # exact SPA positions of the printed times
        np.testing.assert_allclose(sun_position(t, PARIS).zenith[0], z, atol=1e-9)


def test_cost_estimate_accepts_every_documented_default():
    # the longest range at the finest step at every order with the default count
    for order in range(9):
        cost = estimate_cost(days=3 * 366, step_minutes=0.5, order=order,
                             count=(order + 1) ** 2 + 1)
        assert cost["seconds"] <= MAX_SECONDS, (order, cost)


def test_cli_refuses_an_absurd_plan_before_any_work(cli, monkeypatch):
    from rendspace_photo.daylight import plan as plan_module

    def no_work(*a, **k):
        raise AssertionError("the sun was positioned before the cost was checked")

    monkeypatch.setattr(plan_module, "_daylight", no_work)
    monkeypatch.setattr(plan_module, "candidate_times", no_work)
    res = cli("plan", "--lat", "48", "--lon", "2", "--date", "2026-01-01", "--until",
              "2029-01-02", "--utc-offset", "+01:00", "--step", "0.5", "--count", "5000")
    assert_clean_error(res, contains="lower --count to at most")


def test_cli_plan_progress_only_on_a_terminal(cli, monkeypatch):
    import sys

    argv = ("plan", "--lat", "48.85", "--lon", "2.35", "--date", "2026-06-01", "--until",
            "2026-06-30", "--utc-offset", "+02:00", "--step", "30")
    res = cli(*argv)
    assert res.code == 0 and "exchange pass" not in res.err and "[" not in res.err  # a pipe
    monkeypatch.setattr(sys.stderr, "isatty", lambda: True)
    res = cli(*argv)
    assert res.code == 0 and "exchange passes" in res.err and "done" in res.err
