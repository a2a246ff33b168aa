"""Partly cloudy skies (paper §6.7): the steering blends linearly from clear to overcast."""
import json

import numpy as np
import pytest

from rendspace_photo import relight
from rendspace_photo.daylight.animate import steering_matrix
from rendspace_photo.daylight.relight import daylight_weights
from rendspace_photo.daylight.sky import get_sky
from rendspace_photo.errors import InputError
from tests.helpers import assert_clean_error, read_pixels
from tests.helpers import fib, sky_images, sky_scene, sun_capture_space

EXACT = 1e-12        # identities of the weights (float64)
OVERCAST_RMS = 0.06  # steered overcast vs the true overcast image, order 2 with 12 captures


@pytest.fixture(scope="module")
def sky_space():
    rng = np.random.default_rng(7)
    u, T = sky_scene(rng, n_dirs=3000)
    caps = fib(12)
    return sun_capture_space(sky_images(u, T, caps, get_sky("clear")), caps), u, T


def _vec(dw):
    return np.array(list(dw.weights.values()))


def test_zero_is_clear_one_is_overcast_and_linear(sky_space):
    space, u, T = sky_space
    s = np.array([0.3, -0.4, 0.8])
    clear = _vec(daylight_weights(space, s))
    w0 = daylight_weights(space, s, cloudiness=0.0)
    assert w0.cloudiness == 0.0
    np.testing.assert_array_equal(_vec(w0), clear)
    w1 = _vec(daylight_weights(space, s, cloudiness=1.0))
    other = _vec(daylight_weights(space, [-0.5, 0.2, 0.4], cloudiness=1.0))
    np.testing.assert_allclose(w1, other, atol=EXACT)          # overcast: no sun dependence
    for b in (0.25, 0.5, 0.9):
        wb = _vec(daylight_weights(space, s, cloudiness=b))
        np.testing.assert_allclose(wb, (1 - b) * clear + b * w1, atol=EXACT)


@pytest.mark.slow
def test_overcast_end_matches_the_overcast_image(sky_space):
    space, u, T = sky_space
    truth = T @ get_sky("overcast").radiance(u, [0, 0, 1])
    out = relight(space, daylight_weights(space, [0.1, 0.2, 0.9], cloudiness=1.0).weights)
    err = np.sqrt(np.mean((out[:, :, 0].ravel() - truth) ** 2) / np.mean(truth ** 2))
    assert err < OVERCAST_RMS


def test_partly_cloudy_image_is_the_blend_of_the_skies(sky_space):
    space, u, T = sky_space
    s = np.array([0.2, -0.5, 0.7])
    s /= np.linalg.norm(s)
    b = 0.4
    truth = (1 - b) * (T @ get_sky("clear").radiance(u, s)) + b * (T @ get_sky("overcast")
                                                                   .radiance(u, s))
    out = relight(space, daylight_weights(space, s, cloudiness=b).weights)[:, :, 0].ravel()
    assert np.sqrt(np.mean((out - truth) ** 2) / np.mean(truth ** 2)) < OVERCAST_RMS


def test_steering_matrix_blends_per_frame(sky_space):
    space, _, _ = sky_space
    suns = np.array([[0.3, -0.4, 0.8], [-0.2, -0.6, 0.5]])
    W0, _ = steering_matrix(space, suns)
    W1, _ = steering_matrix(space, suns, cloudiness=1.0)
    Wb, _ = steering_matrix(space, suns, cloudiness=[0.0, 0.5])
    np.testing.assert_allclose(Wb[0], W0[0], atol=EXACT)
    np.testing.assert_allclose(Wb[1], 0.5 * (W0[1] + W1[1]), atol=EXACT)
    with pytest.raises(InputError, match="one per frame"):
        steering_matrix(space, suns, cloudiness=[0.1, 0.2, 0.3])


@pytest.mark.parametrize("bad", [-0.1, 1.01, float("nan"), float("inf"), "x", True, None])
def test_bad_cloudiness(sky_space, bad):
    space, _, _ = sky_space
    with pytest.raises(InputError, match=r"cloudiness"):
        daylight_weights(space, [0, 0, 1], cloudiness=bad)


def test_cli_cloudiness(tmp_path, cli, sun_space):  # noqa: F811
    space, (u, T, sky) = sun_space
    res = cli("daylight", space, "--direction=0.2,-0.3,0.9", "--cloudiness", "0.5", "-o",
              tmp_path / "c.exr", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["cloudiness"] == 0.5
    res = cli("daylight", space, "--frames", "2026-06-21T12:00:00+02:00",
              "2026-06-21T13:00:00+02:00", "1h", "--lat", "48.85", "--lon", "2.35",
              "--cloudiness", "1", "--frame-format", "exr", "-o", tmp_path / "anim", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["cloudiness"] == 1.0
    a, _ = read_pixels(tmp_path / "anim" / "frame_0000.exr")
    b, _ = read_pixels(tmp_path / "anim" / "frame_0001.exr")
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6)     # overcast: the sun does not matter
    for value in ("-0.5", "1.5", "cloudy", "nan"):
        out = tmp_path / "bad.exr"
        assert_clean_error(cli("daylight", space, "--direction=0,0,1", f"--cloudiness={value}",
                               "-o", out), contains="cloudiness")
        assert not out.exists()
