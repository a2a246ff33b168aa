"""A weather file's hours as frames and statistics (daylight/year.py)."""
from __future__ import annotations

import csv
import json
import tracemalloc

import numpy as np
import pytest

from rendspace_photo.daylight.annual import hourly_statistics, weather_weights
from rendspace_photo.daylight.weather import read_weather
from rendspace_photo.daylight.year import (YEAR_VIDEO, check_mask, plan_year, rectangle_mask,
                                           render_year, select_hours)
from rendspace_photo.errors import (InputError, NonFiniteError, OutputExistsError,
                                    RendspaceWarning, ShapeError)
from rendspace_photo.space import RenderingSpace
from tests.helpers import (fib, june_day, read_pixels, sensor_space, sky_images, sky_scene,
                           sun_capture_space, write_epw, year_rows)

H, W = 4, 6
# float32 weighted sum of 146 positive terms against float64: relative 146 · 2⁻²⁴
RTOL_PATCHES = 146 * 2.0 ** -24


@pytest.fixture
def weather(tmp_path):
    return read_weather(write_epw(tmp_path / "w.epw", june_day()))


def gain_space():
    """The horizontal sensor's patch images times a gain that varies over a 4 × 6 image (every
    band equal, so the luminance is the value), and a lamp of 0.5 everywhere."""
    space, _, _ = sensor_space(lamp=True)
    g = 1.0 + np.arange(W)[None, :] / W + 2.0 * np.arange(H)[:, None] / H
    B = space.images[:, 0, 0, :][:, None, None, :] * g[None, :, :, None]
    B[-1] = 0.5
    return RenderingSpace(B.astype(np.float32), space.names, lights=space.lights), g


def test_select_hours_by_hour_date_and_step(weather):
    np.testing.assert_array_equal(select_hours(weather), np.arange(24))
    np.testing.assert_array_equal(select_hours(weather, 7, 12, "2h"), [6, 8, 10])
    np.testing.assert_array_equal(select_hours(weather, "06-21", "06-21", 6), [0, 6, 12, 18])
    np.testing.assert_array_equal(select_hours(weather, "3", None, 10), [2, 12, 22])


@pytest.mark.parametrize("args,needle", [
    ((0, 5, 1), "outside 1 … 24"),
    ((3, 25, 1), "outside 1 … 24"),
    ((5, 3, 1), "before first"),
    ((1, 5, 0), "step"),
    ((1, 5, "1.5"), "step"),
    ((1, 5, True), "step"),
    (("07-01", None, 1), "no such date"),
    (("June", None, 1), "MM-DD"),
])
def test_select_hours_refuses(weather, args, needle):
    with pytest.raises(InputError, match=needle):
        select_hours(weather, *args)


def test_plan_refuses_a_range_without_daylight(weather):
    with pytest.raises(InputError, match="no daylight hour"):
        plan_year(weather, select_hours(weather, 1, 6))
    with pytest.raises(InputError, match="night"):
        plan_year(weather, select_hours(weather), night="black")


def test_masks():
    m = rectangle_mask((H, W), 1, 2, 3, 2)
    assert m.sum() == 6 and m[2:4, 1:4].all()
    for bad in ((0, 0, 0, 1), (4, 0, 3, 1), (0, 3, 1, 2), (-1, 0, 1, 1), (0.5, 0, 1, 1)):
        with pytest.raises(InputError, match="rectangle"):
            rectangle_mask((H, W), *bad)
    with pytest.raises(ShapeError, match="mask size"):
        check_mask(np.ones((H, W + 1)), (H, W))
    with pytest.raises(InputError, match="no pixel"):
        check_mask(np.zeros((H, W)), (H, W))
    with pytest.raises(InputError, match="finite"):
        check_mask(np.full((H, W), np.nan), (H, W))


def test_patch_space_frames_and_statistics_are_exact(tmp_path, weather):
    """Every hour a frame (night: the lamp only); the EXR frames are the daylight coefficients'
    sum, the statistics those of the frames over the mask and those of hourly_statistics."""
    space, g = gain_space()
    plan = plan_year(weather, select_hours(weather))
    mask = rectangle_mask((H, W), 1, 1, 4, 2)
    mask[0, 0] = 0.5                                   # a grey pixel weighs half
    res = render_year(space, weather, plan, tmp_path / "f", statistics=tmp_path / "s.csv",
                      mask=mask, frame_format="exr", video=False, units="radiance",
                      weights={"lamp": 2.0})
    assert res.frames == 24 and res.method == "daylight coefficients" and res.video is None
    ww = weather_weights(space, weather, units="radiance")
    Wt = ww.W.copy()
    Wt[:, -1] = 2.0
    B = space.images.astype(np.float64)
    with open(tmp_path / "s.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["hour_of_year"]) for r in rows] == list(range(1, 25))
    st = hourly_statistics(space, Wt, mask=mask > 0)
    for t, r in enumerate(rows):
        img, _ = read_pixels(tmp_path / "f" / f"hour_{t + 1:04d}.exr")
        want = np.tensordot(Wt[t], B, axes=1)
        np.testing.assert_allclose(img, want, rtol=RTOL_PATCHES)
        Y = want[..., 0]
        assert r["frame"] == f"hour_{t + 1:04d}.exr"
        assert r["daylight"] == ("true" if weather.sun_up[t] else "false")
        assert float(r["mean"]) == pytest.approx((mask * Y).sum() / mask.sum(), rel=RTOL_PATCHES)
        assert float(r["minimum"]) == pytest.approx(Y[mask > 0].min(), rel=RTOL_PATCHES)
        assert float(r["maximum"]) == pytest.approx(st.maximum[t], rel=RTOL_PATCHES)
        if not weather.sun_up[t]:
            assert float(r["maximum"]) == pytest.approx(1.0, rel=1e-7)     # 2 × the lamp


def test_night_skip_and_json_table(tmp_path, weather):
    space, _ = gain_space()
    plan = plan_year(weather, select_hours(weather), night="skip")
    res = render_year(space, weather, plan, tmp_path / "f", statistics=tmp_path / "s.json",
                      frame_format="png", fps=10)
    day = np.flatnonzero(weather.sun_up)
    assert res.frames == day.size
    files = sorted(p.name for p in (tmp_path / "f").iterdir())
    assert files == sorted([f"hour_{r + 1:04d}.png" for r in day] + [YEAR_VIDEO])
    rep = json.loads((tmp_path / "s.json").read_text())
    assert rep["method"] == "daylight coefficients" and rep["mask_pixels"] == H * W
    assert len(rep["hours"]) == 24
    for r in rep["hours"]:
        lit = r["hour_of_year"] - 1 in day
        assert (r["mean"] is not None) == lit and (r["frame"] != "") == lit


def test_sun_captures_are_steered(tmp_path, rng, weather):
    from rendspace_photo.daylight.sky import get_sky

    u, T = sky_scene(rng)
    caps = fib(12)
    space = sun_capture_space(sky_images(u, T, caps, get_sky("clear")), caps)
    plan = plan_year(weather, select_hours(weather, 8, 18, 1))
    res = render_year(space, weather, plan, tmp_path / "f", video=False, frame_format="exr",
                      capture_zenith=4000.0)
    assert res.method == "sky" and res.frames == 11
    ww = weather_weights(space, weather, plan.rows, capture_zenith=4000.0)
    st = hourly_statistics(space, ww.W)
    scale = np.tensordot(np.abs(ww.W), space.images.astype(np.float64), axes=1).max()
    for t, r in enumerate(res.table):
        # 12 float32 terms of either sign: absolute 12 · 2⁻²⁴ of the largest |term| sum
        assert r["mean"] == pytest.approx(st.mean[t], abs=12 * 2.0 ** -24 * scale)


def test_outputs_are_checked_before_work_and_written_all_or_none(tmp_path, weather):
    space, _ = gain_space()
    plan = plan_year(weather, select_hours(weather))
    out = tmp_path / "f"
    (tmp_path / "s.csv").write_text("keep")
    with pytest.raises(OutputExistsError):
        render_year(space, weather, plan, out, statistics=tmp_path / "s.csv")
    assert not out.exists() and (tmp_path / "s.csv").read_text() == "keep"
    with pytest.raises(InputError, match="csv or .json"):
        render_year(space, weather, plan, out, statistics=tmp_path / "s.txt")
    with pytest.raises(ShapeError):
        render_year(space, weather, plan, out, mask=np.ones((H + 1, W)))
    assert not out.exists()
    # a frame that overflows float32 (basis near its maximum × a sky of W/m²/sr) abandons all
    big = RenderingSpace(np.full(space.images.shape, 3e38, np.float32), space.names,
                         lights=space.lights)
    with pytest.raises(NonFiniteError, match="non-finite"):
        render_year(big, weather, plan, out, statistics=tmp_path / "t.csv", frame_format="exr",
                    video=False)
    assert not out.exists() and not (tmp_path / "t.csv").exists()
    assert not any(p.name.endswith(".partial") for p in tmp_path.rglob("*"))


@pytest.mark.slow
def test_a_year_of_8760_frames_in_bounded_memory(tmp_path):
    """8,760 hourly frames of a full-year EPW (daylight every 30th day): every hour a frame,
    the traced peak far below the frames' bytes (they never accumulate)."""
    weather = read_weather(write_epw(tmp_path / "y.epw", year_rows()))
    assert weather.hours == 8760
    space, _ = gain_space()
    big = np.repeat(np.repeat(space.images, 8, axis=1), 8, axis=2)      # 32 × 48 px
    space = RenderingSpace(big, space.names, lights=space.lights)
    plan = plan_year(weather, select_hours(weather))
    budget = 4 * 2 ** 20                                    # frames computed at once: 227
    tracemalloc.start()
    try:   # the low suns of the bell's first hours are outside Perez's ε/Δ bins: said once
        with pytest.warns(RendspaceWarning, match="limited to it"):
            res = render_year(space, weather, plan, tmp_path / "f",
                              statistics=tmp_path / "s.csv", units="radiance",
                              weights={"lamp": 0.01}, threads=2, budget_bytes=budget)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert res.frames == 8760 and len(list((tmp_path / "f").iterdir())) == 8761
    frames_bytes = 8760 * big[0].nbytes                     # 161 MB if the frames were kept
    weights_bytes = 8760 * space.n_lights * 8               # one (T, N) float64 matrix
    # the group of frames, a few copies of the weights, the basis and its float32 chunks, the
    # threads' frames in flight and the video encoder's
    assert peak < budget + 5 * weights_bytes + 3 * big.nbytes + 16 * 2 ** 20 < frames_bytes / 2
    with open(tmp_path / "s.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == 8760 and sum(r["daylight"] == "true" for r in rows) == weather.sun_up.sum()
