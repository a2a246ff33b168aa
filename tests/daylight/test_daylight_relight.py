"""Daylight relighting (paper eq. 11) on an analytic scene: exact for polynomial skies, and the
measured approximation error of the clear sky falls with the order."""
import numpy as np
import pytest

from rendspace_photo import RenderingSpace, relight
from rendspace_photo.daylight.relight import daylight_weights
from rendspace_photo.daylight.sky import get_sky
from rendspace_photo.errors import InputError
from tests.helpers import fib, render_polynomial_sky, sky_images, sky_scene, sun_capture_space


def test_polynomial_sky_exact_through_relight(rng):
    u, T = sky_scene(rng)
    caps = fib(11)
    coeffs = [0.5, 1.0, 0.7]
    space = sun_capture_space(render_polynomial_sky(u, T, caps, coeffs), caps)
    s = np.array([0.3, -0.5, 0.8])
    dw = daylight_weights(space, s, sky="overcast", order=2)   # overcast: L1 ≡ 1
    out = relight(space, dw.weights)
    truth = render_polynomial_sky(u, T, s / np.linalg.norm(s), coeffs).reshape(20, 20)
    assert np.max(np.abs(out[:, :, 0] - truth)) / truth.max() < 1e-5      # float32 basis
    assert dw.outside_span < 1e-9 and not dw.warnings


def test_clear_sky_error_falls_with_order(rng):
    u, T = sky_scene(rng, n_dirs=3000)
    sky = get_sky("clear")
    test = fib(40)[5:] @ np.diag([-1, 1, 1])
    truth = sky_images(u, T, test, sky)
    errs = {}
    for order, n in ((2, 12), (3, 25), (4, 30)):
        caps = fib(n)
        space = sun_capture_space(sky_images(u, T, caps, sky), caps)
        e = []
        for s, t in zip(test, truth):
            out = relight(space, daylight_weights(space, s, order=order).weights)[:, :, 0]
            e.append(np.sqrt(np.mean((out.ravel() - t) ** 2)) / np.sqrt(np.mean(t ** 2)))
        errs[order] = float(np.median(e))
    assert errs[2] < 0.08 and errs[4] < errs[2]


def test_artificial_lights_mix_in_and_bad_input(rng):
    u, T = sky_scene(rng)
    caps = fib(10)
    lamp = rng.random((20, 20, 3)).astype(np.float32)
    space = sun_capture_space(render_polynomial_sky(u, T, caps, [1, 1]), caps, extra=lamp)
    dw = daylight_weights(space, [0, 0, 1], order=1)
    assert set(dw.weights) == {f"sun{i}" for i in range(10)}
    out = relight(space, {**dw.weights, "lamp": 2.0})
    out0 = relight(space, {**dw.weights, "lamp": 0.0})
    np.testing.assert_allclose(out - out0, 2 * lamp, atol=1e-5)
    with pytest.raises(InputError, match="no sun"):
        daylight_weights(RenderingSpace(lamp[None], ["lamp"]), [0, 0, 1])
    with pytest.raises(InputError, match="unknown sky"):
        daylight_weights(space, [0, 0, 1], sky="sunny")
    with pytest.raises(InputError, match="basis"):
        daylight_weights(space, [0, 0, 1], basis="fourier")
    with pytest.raises(InputError, match="at least 16"):
        daylight_weights(space, [0, 0, 1], order=3)
    w = daylight_weights(space, [0.1, 0.2, -1], order=1).warnings
    assert any("below the horizon" in x for x in w)
