"""Sun direction and time recovery (paper §7, last paragraph) on the analytic sky scene."""
import json

import numpy as np
import pytest

from rendspace_photo import save_space
from rendspace_photo.daylight import Site, sun_position
from rendspace_photo.daylight.sky import get_sky
from rendspace_photo.errors import InputError
from rendspace_photo.inverse.sun import recover_sun, sun_times
from tests.helpers import assert_clean_error, write_exr
from tests.helpers import fib, sky_images, sky_scene, sun_capture_space

SITE = Site(latitude=48.85, longitude=2.35)
TRUE_TIME = "2026-06-21T15:20:00+02:00"
ANGLE_TOL = 1.0   # [°] the tolerance at realistic noise


@pytest.fixture(scope="module")
def scene():
    rng = np.random.default_rng(7)
    u, T = sky_scene(rng, n_dirs=3000)
    sky = get_sky("clear")
    caps = fib(16)
    space = sun_capture_space(sky_images(u, T, caps, sky), caps)
    s = sun_position([TRUE_TIME], SITE).direction[0]
    truth = (T @ sky.radiance(u, s)).reshape(20, 20, 1).repeat(3, axis=2)
    return space, s, truth


def _angle(a, b):
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1, 1))))


@pytest.mark.parametrize("noise", [0.0, 0.01, 0.03])
def test_direction_within_one_degree(scene, noise):
    space, s, truth = scene
    rng = np.random.default_rng(1)
    tgt = 2.5 * truth + rng.normal(0, noise * 2.5 * truth.mean(), truth.shape)
    r = recover_sun(space, tgt.astype(np.float32), order=3)
    assert _angle(r.direction, s) < ANGLE_TOL
    assert r.intensity == pytest.approx(2.5, rel=0.05)      # the target's unknown exposure
    assert np.isfinite(r.uncertainty_deg) and r.uncertainty_deg < ANGLE_TOL
    assert set(r.weights) == set(space.names)


def test_time_of_day_within_minutes(scene):
    space, s, truth = scene
    r = recover_sun(space, truth.astype(np.float32), order=3)
    times = sun_times(r.direction, "2026-06-21", SITE, utc_offset="+02:00",
                      uncertainty_deg=r.uncertainty_deg)
    assert 1 <= len(times) <= 2
    from datetime import datetime

    got = datetime.fromisoformat(times[0]["time"])
    want = datetime.fromisoformat(TRUE_TIME)
    # 1° of sun travel is about 4 minutes: the direction error bounds the time error
    assert abs((got - want).total_seconds()) / 60 < 4 * ANGLE_TOL
    assert times[0]["mismatch_deg"] < ANGLE_TOL


def test_bad_sun_input(scene, rng):
    space, s, truth = scene
    from rendspace_photo import RenderingSpace

    with pytest.raises(InputError, match="sun captures"):
        recover_sun(RenderingSpace(truth[None].astype(np.float32), ["lamp"]), truth)
    with pytest.raises(InputError, match="shape"):
        recover_sun(space, truth[:10])
    with pytest.raises(InputError, match="UTC offset|--date"):
        sun_times(s, "2026-06-21", SITE, utc_offset="")


def test_fit_cli_sun(tmp_path, cli, scene):
    space, s, truth = scene
    save_space(space, tmp_path / "sun.exr", storage="float")
    tgt = write_exr(tmp_path / "t.exr", truth)
    res = cli("fit", tmp_path / "sun.exr", tgt, "-o", tmp_path / "fit.json", "--sun",
              "--order", "3", "--date", "2026-06-21", "--utc-offset", "+02:00",
              "--lat", "48.85", "--lon", "2.35", "--json")
    assert res.code == 0, res.err
    sun = json.loads(res.out)["sun"]
    assert set(sun) >= {"direction", "zenith", "azimuth", "cloudiness", "times",
                        "uncertainty_deg"}
    assert _angle(sun["direction"], s) < ANGLE_TOL and sun["times"]
    assert json.loads((tmp_path / "fit.json").read_text())["sun"]["zenith"] == sun["zenith"]
    for argv, needle in ((["--sun", "--date", "2026-06-21"], "--lat"),
                         (["--date", "2026-06-21", "--lat", "1", "--lon", "1",
                           "--utc-offset", "+00:00"], "goes with --sun")):
        assert_clean_error(cli("fit", tmp_path / "sun.exr", tgt, "-o", tmp_path / "f2.json",
                               *argv), contains=needle)
        assert not (tmp_path / "f2.json").exists()


CLOUD_TOL = 0.05   # recovered cloudiness (the tolerance)


def _cloudy_truth(s, b):
    rng = np.random.default_rng(7)
    u, T = sky_scene(rng, n_dirs=3000)
    img = (1 - b) * (T @ get_sky("clear").radiance(u, s)) + b * (T @ get_sky("overcast")
                                                                 .radiance(u, s))
    return img.reshape(20, 20, 1).repeat(3, axis=2)


@pytest.mark.parametrize("b", [0.3, 0.6])
@pytest.mark.parametrize("noise", [0.0, 0.01])
def test_cloudiness_and_direction_recovered(scene, b, noise):
    space, s, _ = scene
    truth = _cloudy_truth(s, b)
    rng = np.random.default_rng(2)
    tgt = 2.5 * truth + rng.normal(0, noise * 2.5 * truth.mean(), truth.shape)
    r = recover_sun(space, tgt.astype(np.float32), order=3, cloudiness="fit")
    assert r.cloudiness_fitted and abs(r.cloudiness - b) < CLOUD_TOL
    assert _angle(r.direction, s) < ANGLE_TOL
    assert r.intensity == pytest.approx(2.5, rel=0.05)
    assert 0 < r.cloudiness_uncertainty < CLOUD_TOL


def test_cloudiness_fit_stays_in_bounds_and_fixed_value(scene):
    space, s, truth = scene
    r = recover_sun(space, truth.astype(np.float32), order=3, cloudiness="fit")
    assert 0.0 <= r.cloudiness < CLOUD_TOL                       # a clear target
    cloudy = _cloudy_truth(s, 0.5)
    fixed = recover_sun(space, cloudy.astype(np.float32), order=3, cloudiness=0.5)
    assert fixed.cloudiness == 0.5 and not fixed.cloudiness_fitted
    assert _angle(fixed.direction, s) < ANGLE_TOL
    wrong = recover_sun(space, cloudy.astype(np.float32), order=3)
    assert fixed.relative_residual < wrong.relative_residual
    for bad in (-0.2, 1.5, "cloudy"):
        with pytest.raises(InputError, match="cloudiness"):
            recover_sun(space, truth, cloudiness=bad)


def test_fit_cli_cloudiness(tmp_path, cli, scene):
    space, s, _ = scene
    save_space(space, tmp_path / "sun.exr", storage="float")
    tgt = write_exr(tmp_path / "t.exr", _cloudy_truth(s, 0.4))
    res = cli("fit", tmp_path / "sun.exr", tgt, "-o", tmp_path / "fit.json", "--sun",
              "--order", "3", "--cloudiness", "fit", "--json")
    assert res.code == 0, res.err
    sun = json.loads((tmp_path / "fit.json").read_text())["sun"]
    assert sun["cloudiness_fitted"] and abs(sun["cloudiness"] - 0.4) < CLOUD_TOL
    res = cli("fit", tmp_path / "sun.exr", tgt, "-o", tmp_path / "f1.json", "--sun",
              "--order", "3", "--cloudiness", "0.4", "--json")
    assert res.code == 0 and json.loads(res.out)["sun"]["cloudiness"] == 0.4
    for argv, needle in ((["--sun", "--cloudiness", "2"], "[0, 1]"),
                         (["--sun", "--cloudiness", "some"], "fit or"),
                         (["--cloudiness", "fit"], "goes with --sun")):
        assert_clean_error(cli("fit", tmp_path / "sun.exr", tgt, "-o", tmp_path / "f2.json",
                               *argv), contains=needle)
        assert not (tmp_path / "f2.json").exists()


@pytest.fixture(scope="module")
def dome():
    from rendspace_photo._fixtures.dome import render_dome

    return render_dome(width=96, height=72)      # the bench's size: one cache entry


def test_sky_steering_recovers_the_sun_better_on_the_dome(dome):
    """Same search, sky-aware model: closer to the true sun than the paper's order 4."""
    from rendspace_photo.bench.sun import dome_sun_errors

    from rendspace_photo.bench.dome import held_out_suns

    suns = held_out_suns(24)[[4, 8, 18]]
    res = dome_sun_errors(dome, suns, methods=(("paper", {"order": 4}),
                                               ("sky", {"method": "sky"})))
    # measured 0.06 / 0.15 / 0.01° (sky) against 0.23 / 0.41 / 0.30° (K = 4) at 0.5% noise
    assert np.median(res["sky"][0]) <= 0.7 * np.median(res["paper"][0])
    assert res["sky"][0].max() < 0.5


def test_sun_steering_option(tmp_path, cli, scene):
    space, s, truth = scene
    with pytest.raises(InputError, match="unknown steering method"):
        recover_sun(space, truth.astype(np.float32), method="polynomial")
    save_space(space, tmp_path / "sun.exr", storage="float")
    tgt = write_exr(tmp_path / "t.exr", truth)
    res = cli("fit", tmp_path / "sun.exr", tgt, "-o", tmp_path / "fit.json", "--sun", "--json")
    assert res.code == 0, res.err
    sun = json.loads(res.out)["sun"]
    assert sun["steering"] == "sky" and _angle(sun["direction"], s) < ANGLE_TOL
    assert_clean_error(cli("fit", tmp_path / "sun.exr", tgt, "-o", tmp_path / "f2.json",
                           "--sun", "--steering", "magic"), contains="--steering")
