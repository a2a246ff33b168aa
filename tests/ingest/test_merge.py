"""HDR merge of linear brackets: clipped highlights recovered, noise not worsened, fills counted.

Ground truth: the room render (×2, peak ≈ 1.27) with a hot patch (radiance 3, clipped in every
frame) through a simulated linear sensor (:func:`rendspace_photo._fixtures.jpeg.linear_bracket`) at
exposures 0.5, 2 and 8 (2-stop steps), with shot noise (full well 20 000 e⁻) and read noise.
The room's background is black (zero radiance).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.errors import InputError, NonFiniteError, ShapeError
from rendspace_photo.ingest.merge import merge_bracket
from rendspace_photo._fixtures.jpeg import linear_bracket

#: Median relative error of the merge in the region clipped in the longest exposure (noisy).
RTOL_CLIPPED = 0.02
#: Noiseless bracket: the merge equals the truth wherever a frame measured it (float32).
RTOL_EXACT = 1e-5
#: Median bias of the merge in well-exposed regions (noisy).
RTOL_BIAS = 0.005

EXPOSURES = (0.5, 2.0, 8.0)
HOT = (slice(50, 54), slice(70, 74))


@pytest.fixture(scope="module")
def radiance():
    from rendspace_photo._fixtures import render_room

    rad = render_room(width=160, height=120).all_on * 2.0
    rad[HOT] = 3.0
    return rad


@pytest.fixture(scope="module")
def noisy(radiance):
    return linear_bracket(radiance, EXPOSURES, full_well=20000.0, read_noise=2e-4, seed=7)


def merge(b, **kw):
    return merge_bracket(b.frames, b.levels, b.exposures, **kw)


def lit(radiance):
    return radiance.min(axis=-1) > 0


def test_clipped_highlights_are_recovered(noisy, radiance):
    merged, report = merge(noisy)
    region = noisy.clipped[-1] & ~noisy.clipped[0]
    assert region.mean() > 0.2  # a real part of the image is clipped in the longest frame
    rel = np.abs(merged[region] / radiance[region] - 1)
    assert np.median(rel) < RTOL_CLIPPED
    longest = np.abs(noisy.frames[-1][region] / radiance[region] - 1)
    assert np.median(longest) > 0.3  # the longest frame alone is badly wrong there


def test_well_exposed_region_is_within_noise(noisy, radiance):
    """Unbiased, and never noisier than the best single frame (the longest one below the
    weight's shoulder, at a level above 0.05) — inverse-variance weights can only help."""
    merged, report = merge(noisy)
    best = np.full(radiance.shape, np.nan, np.float32)
    for f, v in zip(noisy.frames, noisy.levels):  # shortest to longest
        ok = (v.max(axis=-1) > 0.05) & (v.max(axis=-1) < report.clip_level - report.shoulder)
        best[ok] = f[ok]
    region = lit(radiance) & np.isfinite(best[..., 0])
    assert region.mean() > 0.5
    rel_merged = merged[region] / radiance[region] - 1
    rel_best = best[region] / radiance[region] - 1
    assert abs(np.median(rel_merged)) < RTOL_BIAS
    assert np.sqrt(np.mean(rel_merged ** 2)) <= np.sqrt(np.mean(rel_best ** 2))


def test_noiseless_merge_is_exact_where_measured(radiance):
    b = linear_bracket(radiance, EXPOSURES)
    merged, report = merge(b)
    measured = lit(radiance) & ~b.clipped[0]
    np.testing.assert_allclose(merged[measured], radiance[measured], rtol=RTOL_EXACT)
    assert merged.dtype == np.float32 and merged.shape == radiance.shape


def test_clipped_everywhere_takes_shortest_and_is_counted(noisy, radiance):
    merged, report = merge(noisy)
    hot = np.zeros(radiance.shape[:2], bool)
    hot[HOT] = True
    assert report.unrecovered_fraction == pytest.approx(hot.mean())
    np.testing.assert_array_equal(merged[hot], noisy.frames[0][hot])


def test_clipped_fraction_per_frame(radiance):
    _, report = merge(linear_bracket(radiance, EXPOSURES))
    expected = [(radiance * e >= report.clip_level).any(axis=-1).mean() for e in EXPOSURES]
    assert report.clipped_fraction == pytest.approx(expected)


def test_near_black_takes_longest_and_is_counted(noisy, radiance):
    merged, report = merge(noisy)
    black = np.ones(radiance.shape[:2], bool)
    for lev in noisy.levels:
        black &= lev.max(axis=-1) <= report.black_level
    assert black.mean() > 0.1  # the background
    assert report.black_fraction == pytest.approx(black.mean())
    np.testing.assert_array_equal(merged[black], noisy.frames[-1][black])


def test_bracket_gap_takes_tightest_lower_bound():
    rad = np.full((4, 4, 3), 0.01, np.float32)
    b = linear_bracket(rad, (0.1, 1000.0))  # 0.001 of full scale (black) or clipped
    merged, report = merge(b)
    assert report.gap_fraction == 1.0
    assert report.unrecovered_fraction == 0.0 and report.black_fraction == 0.0
    np.testing.assert_array_equal(merged, b.frames[1])


def test_one_clipped_channel_drops_the_whole_pixel():
    rad = np.array([[[0.2, 0.05, 0.02]]], np.float32)  # only R clips at exposure 8
    b = linear_bracket(rad, (1.0, 8.0))
    merged, _ = merge(b)
    np.testing.assert_allclose(merged, rad, rtol=RTOL_EXACT)


def test_frame_order_does_not_matter(noisy):
    merged, report = merge(noisy)
    order = [2, 0, 1]
    shuffled, rep2 = merge_bracket([noisy.frames[k] for k in order],
                                   [noisy.levels[k] for k in order], noisy.exposures[order])
    np.testing.assert_allclose(shuffled, merged, rtol=RTOL_EXACT)
    assert rep2.unrecovered_fraction == report.unrecovered_fraction


def test_report_to_json(noisy):
    _, report = merge(noisy)
    d = json.loads(json.dumps(report.to_json()))
    assert d["frames"] == 3 and d["exposures"] == list(EXPOSURES)
    assert len(d["clipped_fraction"]) == 3 and d["clip_level"] == report.clip_level


def test_single_channel_levels_accepted(noisy):
    merged, _ = merge(noisy)
    lv = [v.max(axis=-1) for v in noisy.levels]
    merged2, _ = merge_bracket(noisy.frames, lv, noisy.exposures)
    np.testing.assert_array_equal(merged2, merged)


def test_all_clipped_bracket_raises():
    rad = np.full((8, 8, 3), 5.0, np.float32)
    b = linear_bracket(rad, (1.0, 4.0))
    with pytest.raises(InputError, match="all clipped.*shorter exposure"):
        merge(b)


@pytest.mark.parametrize("case", ["frame-shape", "levels-shape", "counts", "exposure",
                                  "order", "nonfinite", "2d"])
def test_bad_brackets(noisy, case):
    f, lv, e = list(noisy.frames), list(noisy.levels), list(noisy.exposures)
    err, msg, kw = ShapeError, None, {}
    if case == "frame-shape":
        f[1] = f[1][:, :-1]
        msg = "frame 1 differs in shape"
    elif case == "levels-shape":
        lv[2] = lv[2][:-1]
        msg = "levels 2 must match"
    elif case == "counts":
        err, msg, e = InputError, "counts differ", e[:2]
    elif case == "exposure":
        err, msg = InputError, "> 0"
        e[0] = 0.0
    elif case == "order":
        err, msg, kw = InputError, "black_level < clip_level", {"black_level": 0.99}
    elif case == "nonfinite":
        f[0] = f[0].copy()
        f[0][0, 0, 0] = np.nan
        err, msg = NonFiniteError, "frame 0"
    elif case == "2d":
        f = [x[..., 0] for x in f]
        msg = r"\(H, W, C\)"
    with pytest.raises(err, match=msg):
        merge_bracket(f, lv, e, **kw)
