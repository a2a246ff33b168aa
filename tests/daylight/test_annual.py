"""A weather file's hours as weights (daylight/annual.py) and the hourly statistics."""
from __future__ import annotations

import tracemalloc

import numpy as np
import pytest

from rendspace_photo.daylight.annual import hourly_statistics, weather_weights
from rendspace_photo.daylight.coefficients import sky_patch_weights
from rendspace_photo.daylight.patches import patch_index
from rendspace_photo.daylight.sky import get_sky
from rendspace_photo.daylight.weather import read_weather
from rendspace_photo.errors import InputError
from rendspace_photo.space import RenderingSpace
from tests.helpers import (fib, june_day, sensor_space, sky_images, sky_scene, sun_capture_space,
                           write_epw)


@pytest.fixture
def weather(tmp_path):
    return read_weather(write_epw(tmp_path / "w.epw", june_day()))


def test_patch_space_weights_are_the_hours_daylight_coefficients(weather):
    space, sub, E = sensor_space(lamp=True)
    ww = weather_weights(space, weather, units="radiance")
    assert ww.method == "daylight coefficients" and ww.W.shape == (24, 146)
    np.testing.assert_array_equal(ww.valid, weather.sun_up)
    assert not np.any(ww.W[~ww.valid]) and not np.any(ww.W[:, -1])       # night, the lamp
    for t in np.flatnonzero(ww.valid):
        sky = weather.sky(int(t), units="radiance")
        sky_only = sky_patch_weights(sky, np.array(sky.sun))
        sun = np.zeros(145)
        k = int(patch_index(np.array(sky.sun), sub))
        sun[k] = weather.direct_normal[t] / sub.solid_angles[k]
        np.testing.assert_allclose(ww.W[t, :145], sky_only + sun, rtol=1e-12)
        # the horizontal sensor: the sky gives the diffuse horizontal irradiance, up to the
        # covariance of L and cos ζ within the 12° patches (measured ≤ 1.1 %)
        assert sky_only @ E == pytest.approx(weather.diffuse_horizontal[t], rel=0.02)
        # the sun arrives through its patch: E_dn times the patch's mean cos ζ (gendaymtx
        # without -5: the sun moved to its patch)
        assert sun @ E == pytest.approx(weather.direct_normal[t] * E[k] / sub.solid_angles[k],
                                        rel=1e-12)


def test_luminance_units_follow_the_efficacies(weather):
    space, _, E = sensor_space()
    lum = weather_weights(space, weather, [12], units="luminance")
    rad = weather_weights(space, weather, [12], units="radiance")
    sky = lum.skies[0]
    k_dh = sky.diffuse_horizontal / weather.diffuse_horizontal[12]       # Perez 1990 [lm/W]
    assert 90 < k_dh < 160
    ratio_sky = (sky_patch_weights(sky, np.array(sky.sun)) @ E
                 / (sky_patch_weights(rad.skies[0], np.array(sky.sun)) @ E))
    assert ratio_sky == pytest.approx(k_dh, rel=1e-12)


def test_sky_steering_reproduces_perez_skies(tmp_path):
    """Sun captures under the clear sky steered to overcast Perez hours (no direct sun: the
    analytic scene has no sun transport). Truth: the transport applied to the Perez sky.
    Measured 0.60–0.64 % relative RMS with 12 captures, 0.30–0.31 % with 25 (seed 0)."""
    rng = np.random.default_rng(0)
    u, T = sky_scene(rng)
    rows = [r[:3] + (0.0,) + r[4:] for r in june_day()]
    w = read_weather(write_epw(tmp_path / "ov.epw", rows))
    for n, bound in ((12, 0.01), (25, 0.005)):
        caps = fib(n)
        imgs = sky_images(u, T, caps, get_sky("clear"))
        space = sun_capture_space(imgs, caps)
        ww = weather_weights(space, w, units="radiance")
        assert ww.method == "sky" and ww.steering["captures"] == n
        for t in np.flatnonzero(ww.valid):
            sky = ww.skies[t]
            truth = T @ sky.radiance(u, sky.sun)
            est = ww.W[t] @ imgs
            assert np.sqrt(np.mean((est - truth) ** 2) / np.mean(truth ** 2)) < bound
        # the captured skies' zenith radiance rescales the frames (one target instead of 13:
        # the solve's rounding, ~1e-16 × the Gram's condition, differs)
        half = weather_weights(space, w, [12], units="radiance", capture_zenith=2.0)
        np.testing.assert_allclose(half.W[0], ww.W[12] / 2, rtol=1e-8)


def test_steered_year_is_the_hours_one_by_one(weather):
    """One sky steering for all hours (the captures' expansion, prior and factorisation once,
    the suns' discs in one call) = each hour steered on its own, the sun's disc in the target."""
    rng = np.random.default_rng(3)
    u, T = sky_scene(rng)
    caps = fib(12)
    space = sun_capture_space(sky_images(u, T, caps, get_sky("clear")), caps)
    ww = weather_weights(space, weather, units="radiance", capture_zenith=3.0)
    good = np.flatnonzero(ww.valid)
    assert good.size > 5 and np.all(ww.W[~ww.valid] == 0.0)
    assert any(ww.skies[t].sun_irradiance > 0 for t in good)     # discs in the targets
    for t in good:
        one = weather_weights(space, weather, [t], units="radiance", capture_zenith=3.0)
        # float64 sums of (8+1)² = 81 products in another order; weights of order 1
        np.testing.assert_allclose(one.W[0], ww.W[t], rtol=0,
                                   atol=1e-12 * np.abs(ww.W[good]).max())


def test_weather_weights_bad_input(weather):
    space, _, _ = sensor_space()
    for rows in ([], [24], [-1], [1.5]):
        with pytest.raises(InputError, match="rows"):
            weather_weights(space, weather, rows)
    with pytest.raises(InputError, match="capture zenith"):
        weather_weights(space, weather, [12], capture_zenith=0.0)
    plain = RenderingSpace(np.ones((1, 2, 2, 3), np.float32), ["lamp"])
    with pytest.raises(InputError, match="nothing to weight"):
        weather_weights(plain, weather, [12])


def _brute(space, W, mask, y):
    out = []
    for w in W:
        img = np.tensordot(w, space.images.astype(np.float64), axes=1)     # (H, W, C)
        lum = img @ y
        out.append((lum[mask].mean(), lum[mask].min(), lum[mask].max()))
    return np.array(out).T


def test_hourly_statistics_against_every_frame(rng):
    from rendspace_photo.colourspaces import luminance_weights

    N, H, W = 5, 9, 11
    B = rng.uniform(0, 2, (N, H, W, 3)).astype(np.float32)
    space = RenderingSpace(B, [f"l{i}" for i in range(N)])
    Wt = rng.uniform(-0.5, 3, (23, N))
    mask = rng.random((H, W)) > 0.4
    valid = np.ones(23, bool)
    valid[[0, 7]] = False
    st = hourly_statistics(space, Wt, mask=mask, valid=valid, block_hours=4, chunk_pixels=7)
    ref = _brute(space, Wt, mask, luminance_weights(space.colour_space))
    assert st.pixels == int(mask.sum())
    # float32 products of N = 5 terms against float64: relative 2⁻²⁴ · N · |terms| per value
    scale = np.abs(Wt) @ np.full(N, 2.0)
    for got, want in zip((st.mean, st.minimum, st.maximum), ref):
        assert np.all(np.isnan(got[~valid]))
        np.testing.assert_allclose(got[valid], want[valid], rtol=0,
                                   atol=float(scale.max()) * N * 2.0 ** -22)


def test_hourly_statistics_memory_is_bounded(rng):
    """2000 hours of a 128 × 128 space: the frames would take 131 MB (float32 luminance);
    the statistics hold one light-luminance chunk and one (block, chunk) product."""
    N, H, W, T = 6, 128, 128, 2000
    space = RenderingSpace(rng.random((N, H, W, 3), dtype=np.float32),
                           [f"l{i}" for i in range(N)])
    Wt = rng.random((T, N))
    hourly_statistics(space, Wt[:1])          # imports (colour-science's tables) before tracing
    tracemalloc.start()
    hourly_statistics(space, Wt, block_hours=256, chunk_pixels=4096)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    frames = T * H * W * 4
    # (256 + 6) × 4096 float32 products, the float64 gathers of one light's chunk and the
    # (T, N) weights in two precisions, 1 MiB for numpy's temporaries: about 10 MB
    bound = (256 + N) * 4096 * 4 * 2 + 4096 * 3 * 8 * 2 + T * N * 12 + (1 << 20)
    assert peak < bound < frames / 10


def test_hourly_statistics_bad_input(rng):
    space = RenderingSpace(rng.random((2, 3, 4, 3), dtype=np.float32), ["a", "b"])
    W = np.ones((5, 2))
    cases = [(dict(W=np.ones((5, 3))), "weights must be"),
             (dict(W=np.array([[1.0, np.nan]])), "non-finite"),
             (dict(mask=np.ones((4, 3), bool)), "mask must be"),
             (dict(mask=np.ones((3, 4))), "mask must be"),
             (dict(mask=np.zeros((3, 4), bool)), "no pixel"),
             (dict(chunk_pixels=0), "chunk_pixels"), (dict(block_hours=True), "block_hours"),
             (dict(valid=np.ones(4, bool)), "valid")]
    for kw, match in cases:
        args = {"W": W} | kw
        with pytest.raises(InputError, match=match):
            hourly_statistics(space, args.pop("W"), **args)


def test_limited_hours_are_warned_once(tmp_path):
    from rendspace_photo.errors import RendspaceWarning

    rows = june_day()
    rows[12] = rows[12][:3] + (900.0, 1.0, 8.0)          # ε ≈ 10³, Δ ≈ 10⁻³: both outside
    w = read_weather(write_epw(tmp_path / "lim.epw", rows))
    space, _, _ = sensor_space()
    with pytest.warns(RendspaceWarning, match="1 of 24 hours"):
        ww = weather_weights(space, w)
    assert ww.skies[12].limited == ("epsilon", "delta") and ww.skies[12].delta == 0.01
    assert sum(1 for s in ww.skies if s is not None and s.limited) == 1
