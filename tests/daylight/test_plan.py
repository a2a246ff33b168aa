"""Capture planning: better steering than a uniform spread in time, honest rank, clean errors."""
import json
from datetime import datetime, timedelta

import numpy as np
import pytest
from synthetic_fixtures.analytic_sky import fibonacci_hemisphere, make_sky_scene

from rendspace_photo.bench.dome import DOME_SIZE
from rendspace_photo.bench.plan import dome_steering_errors, fibonacci_reachable, steering_errors
from rendspace_photo.daylight import Site, sun_position
from rendspace_photo.daylight.plan import (candidate_times, parse_zone, plan_captures,
                                           select_captures, uniform_in_time)
from rendspace_photo.daylight.sky import get_sky
from rendspace_photo.errors import InputError
from tests.conftest import assert_clean_error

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
    from synthetic_fixtures.dome import render_dome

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
    from rendspace_photo.daylight.plan import _lebesgue_many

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
