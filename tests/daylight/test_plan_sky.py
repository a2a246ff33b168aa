"""Planning for sky-aware steering (daylight/plan_sky.py) and the plan's expected figures."""
from __future__ import annotations

import itertools
import json
from datetime import timedelta

import numpy as np
import pytest

from rendspace_photo.bench.dome import DOME_SIZE, sky_vs_paper
from rendspace_photo.daylight import Site, sun_position
from rendspace_photo.daylight.plan import candidate_times, parse_zone, plan_captures
from rendspace_photo.daylight.plan_sky import (expected_errors, select_sky_captures,
                                               sky_weights, weighted_skies)
from rendspace_photo.errors import InputError
from tests.helpers import assert_clean_error

PARIS = Site(latitude=48.85, longitude=2.35)
ZONE = parse_zone(tz="Europe/Paris")


def _posterior_errors(A, B, lam):
    """e(t) from the Gaussian-process posterior variance, written out directly."""
    K = A @ A.T + lam * np.eye(len(A))
    kb = A @ B.T
    v = np.einsum("ij,ij->i", B, B) - np.einsum("ji,ji->i", kb, np.linalg.solve(K, kb))
    return np.sqrt(v / np.einsum("ij,ij->i", B, B))


def test_the_sky_weights_minimise_the_expected_error(rng):
    suns = sun_position([f"2026-06-21T{h:02d}:10:00+02:00" for h in range(7, 21)], PARIS)
    caps = suns.direction[::2]
    tgt = suns.direction[1::2]
    A, B = weighted_skies(caps), weighted_skies(tgt)
    e = expected_errors(A, B, noise=0.01)
    lam = 0.01 ** 2 * np.mean(np.einsum("ij,ij->i", A, A))
    np.testing.assert_allclose(e, _posterior_errors(A, B, lam), rtol=1e-6)
    al = sky_weights(A, B, noise=0.01)
    for _ in range(5):   # any other weights do worse, target by target
        other = al + rng.normal(scale=1e-2 * np.abs(al).max(), size=al.shape)
        assert np.all(expected_errors(A, B, other, noise=0.01) > e)
    with pytest.raises(InputError, match="noise"):
        expected_errors(A, B, noise=-1.0)


def test_exchange_beats_its_starts_and_ends_where_no_exchange_helps(rng):
    """12 candidates, 3 captures: the result's worst target is not above its start's, and no
    single exchange of one capture for another candidate lowers it (a local optimum of the
    search; the best of all 220 sets is reported by the assertion message)."""
    suns = sun_position([f"2026-{m:02d}-21T{h:02d}:00:00+01:00" for m in (3, 6, 12)
                         for h in (9, 12, 15, 17)], PARIS)
    keep = suns.zenith < 85
    C = weighted_skies(suns.direction[keep])
    tgt = sun_position([f"2026-{m:02d}-05T{h:02d}:30:00+01:00" for m in (4, 8, 11)
                        for h in (8, 10, 13, 16)], PARIS)
    T = weighted_skies(tgt.direction[tgt.zenith < 85])

    lam = 0.005 ** 2 * np.mean(np.einsum("ij,ij->i", C, C))     # the search's one λ

    def worst(S):
        return expected_errors(C[list(S)], T, ridge=lam).max()

    start = np.array([0, 1, 2])
    got = select_sky_captures(C, T, count=3, starts=(start,))
    best = min(worst(S) for S in itertools.combinations(range(len(C)), 3))
    assert worst(got) <= worst(start)
    for i, c in itertools.product(range(3), range(len(C))):
        if c not in got:
            trial = np.concatenate([np.delete(got, i), [c]])
            assert worst(trial) >= worst(got) * (1 - 1e-9), (i, c, worst(got), best)
    with pytest.raises(InputError, match="count"):
        select_sky_captures(C, T, count=0)
    with pytest.raises(InputError, match="distinct"):
        select_sky_captures(C, T, count=3, starts=([0, 0, 1],))


@pytest.fixture(scope="module")
def plans():
    kw = dict(until="2026-09-30", zone=ZONE, count=10, step_minutes=60.0)
    return (plan_captures(PARIS, "2026-03-01", method="sky", **kw),
            plan_captures(PARIS, "2026-03-01", method="paper", **kw))


def test_sky_plan_is_at_least_the_papers_plan_under_the_sky_method(plans):
    sky, paper = plans
    assert sky.method == "sky" and paper.method == "paper" and len(sky.times) == 10
    assert sky.paper_times == paper.times               # its start is the paper's plan
    c = sky.comparison
    assert c["sky_plan_sky_method"]["worst"] <= c["paper_plan_sky_method"]["worst"]
    assert c["ratio_worst"] < 1 and c["ratio_median"] < 1
    # the paper's plan: the sky method on the same captures, expected to do better than eq. 11
    cp = paper.comparison
    assert cp["sky_plan_sky_method"] == cp["paper_plan_sky_method"] and cp["ratio_median"] < 1
    rep = sky.to_json()
    assert rep["method"] == "sky" and rep["expected"]["noise"] == 0.005
    with pytest.raises(InputError, match="unknown steering method"):
        plan_captures(PARIS, "2026-03-01", zone=ZONE, method="best")
    with pytest.raises(InputError, match="noise"):
        plan_captures(PARIS, "2026-03-01", zone=ZONE, noise=float("nan"))


@pytest.mark.slow
def test_sky_plan_on_the_dome(plans):
    """The prior's prediction on the rendered dome: held-out suns of the same dates, the sky
    plan steered by the sky method against the paper's plan steered by eq. 11 (order 2)."""
    from rendspace_photo._fixtures.dome import render_dome

    dome = render_dome(width=DOME_SIZE[0], height=DOME_SIZE[1])
    sky, paper = plans
    times, _ = candidate_times(PARIS, "2026-03-01", "2026-09-30", zone=ZONE, step_minutes=60.0)
    picks = np.random.default_rng(4).choice(len(times), 60, replace=False)
    held = sun_position([times[i] + timedelta(minutes=23) for i in picks], PARIS)
    suns = held.direction[held.zenith < 85]
    mine = sky_vs_paper(dome, captures=sky.direction, suns=suns)
    theirs = sky_vs_paper(dome, captures=paper.direction, suns=suns)
    assert np.median(mine["sky"]) < np.median(theirs["paper"][2])
    assert mine["sky"].max() < theirs["paper"][2].max()


def test_cli_plan_method_sky_reports_the_expected_errors(cli):
    base = ["plan", "--lat", "48.85", "--lon", "2.35", "--date", "2026-06-21", "--tz",
            "Europe/Paris", "--step", "60"]
    res = cli(*base, "--method", "sky", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["method"] == "sky" and len(rep["paper_plan_times"]) == 10
    e = rep["expected"]
    assert e["sky_plan_sky_method"]["worst"] <= e["paper_plan_sky_method"]["worst"]
    text = cli(*base)
    assert text.code == 0 and "expected image error" in text.out
    assert_clean_error(cli(*base, "--noise", "-1"), contains="--noise")
    assert_clean_error(cli(*base, "--method", "best"), contains="--method")
