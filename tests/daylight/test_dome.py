"""The dome ground truth: daylight coefficients reproduce it, steering approaches it with order."""
import numpy as np
import pytest
from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere

from rendspace_photo.daylight import daylight_weights
from rendspace_photo.daylight.animate import steering_matrix
from rendspace_photo.daylight.coefficients import relight_sky
from rendspace_photo.daylight.patches import get_subdivision
from rendspace_photo.daylight.sky import SKY_NAMES
from rendspace_photo.errors import InputError
from rendspace_photo.relight import relight
from tests.helpers import held_out_suns, rel_rms

KERNEL = 145 * 2.0 ** -24   # float32 kernel over 145 patch images vs the float64 truth (of max)
EXACT = 1e-6                # float32 rounding of a steering that is exact (of the image max)
SUNS = np.array([[0.3, -0.5, 0.7], [-0.8, 0.1, 0.25], [0.05, 0.02, 0.99], [0.6, 0.6, 0.1]])
ORDERS = (1, 2, 3, 4)


@pytest.fixture(scope="module")
def dome():
    from rendspace_photo._fixtures.dome import render_dome

    return render_dome(width=96, height=72)      # the bench's size: one cache entry


@pytest.fixture(scope="module")
def patches(dome):
    from rendspace_photo._fixtures.dome import patch_space

    return patch_space(dome)


def test_dome_images_and_geometry(dome):
    sub = get_subdivision("tregenza")
    assert dome.images.shape == (145, 72, 96, 3) and dome.images.dtype == np.float32
    assert not dome.images.flags.writeable
    assert np.all(np.isfinite(dome.images)) and dome.images.min() >= 0
    np.testing.assert_array_equal(dome.directions, sub.directions)
    np.testing.assert_array_equal(dome.solid_angles, sub.solid_angles)
    assert dome.names == sub.patch_names() and dome.subdivision == "tregenza"
    # every patch lights the scene, and low patches cast shadows where the zenith lights
    assert np.all(dome.images.reshape(145, -1).max(axis=1) > 0)
    lit = dome.images[144, ..., 1] > 0.05 * dome.images[144, ..., 1].max()
    for i in (0, 8, 15, 22):                    # the horizon row: N, E, S, W
        assert np.count_nonzero(lit & (dome.images[i, ..., 1] == 0)) > 100


def test_dome_under_is_the_weighted_sum(dome):
    w = dome.sky_weights("clear", SUNS)
    ref = np.einsum("tp,phwc->thwc", w, dome.images.astype(np.float64))
    np.testing.assert_allclose(dome.under("clear", SUNS), ref, rtol=1e-12)
    np.testing.assert_allclose(dome.under("clear", SUNS[1]), ref[1], rtol=1e-12)


@pytest.mark.parametrize("sky", SKY_NAMES)
def test_coefficients_reproduce_the_dome(dome, patches, sky):
    for s in SUNS:
        truth = dome.under(sky, s)
        out = relight_sky(patches, sky, s)
        assert np.max(np.abs(out - truth)) < KERNEL * np.abs(truth).max(), (sky, s)


def test_coefficients_with_the_direct_sun(dome, patches):
    s = SUNS[0]
    truth = dome.under("clear", s, sun_irradiance=20.0)
    out = relight_sky(patches, "clear", s, sun_irradiance=20.0)
    assert np.max(np.abs(out - truth)) < KERNEL * np.abs(truth).max()
    assert truth.max() > 1.5 * dome.under("clear", s).max()   # the sun dominates


def test_sun_capture_space(dome):
    from rendspace_photo._fixtures.dome import sun_capture_space

    caps = fibonacci_hemisphere(9)
    space = sun_capture_space(dome, caps, sky="cie:7")
    assert space.kinds == ("sun",) * 9 and space.names[0] == "sun00"
    np.testing.assert_allclose([lt.direction for lt in space.lights], caps, atol=1e-15)
    np.testing.assert_allclose(space.images, dome.under("cie:7", caps).astype(np.float32))


@pytest.fixture(scope="module")
def steering(dome):
    """Order 1…4 steering from 25 Fibonacci captures of the clear sky, at held-out suns."""
    from rendspace_photo._fixtures.dome import sun_capture_space

    caps = fibonacci_hemisphere(25)
    space = sun_capture_space(dome, caps, sky="clear")
    suns = held_out_suns()
    truth = dome.under("clear", suns)
    C = space.images.reshape(25, -1).astype(np.float64)
    coef, *_ = np.linalg.lstsq(C.T, truth.reshape(len(suns), -1).T, rcond=None)
    oracle = rel_rms((coef.T @ C).reshape(truth.shape), truth)
    err = {}
    for k in ORDERS:
        W, _ = steering_matrix(space, suns, sky="clear", order=k)
        err[k] = rel_rms((W @ C).reshape(truth.shape), truth)
    return space, caps, err, oracle


def test_steering_error_falls_with_order(steering):
    _, _, err, oracle = steering
    med = [np.median(err[k]) for k in ORDERS]
    assert all(a > b for a, b in zip(med, med[1:])), med
    # nothing built from these captures beats the least-squares oracle, sun by sun
    for k in ORDERS:
        assert np.all(err[k] >= oracle * (1 - 1e-9))
    assert np.median(err[4] / oracle) < 3.0     # order 4 comes within 3× of the oracle (1.7×)


def test_order4_interpolates_its_25_captures(steering):
    space, caps, _, _ = steering
    for n in (0, 7, 24):
        dw = daylight_weights(space, caps[n], sky="clear", order=4)
        out = relight(space, dw.weights)
        ref = space.images[n].astype(np.float64)
        assert np.max(np.abs(out - ref)) < EXACT * ref.max()


def test_overcast_is_steered_exactly(dome):
    from rendspace_photo._fixtures.dome import sun_capture_space

    space = sun_capture_space(dome, fibonacci_hemisphere(25), sky="overcast")
    truth = dome.under("overcast", None)
    for k in ORDERS:
        out = relight(space, daylight_weights(space, SUNS[0], sky="overcast", order=k).weights)
        assert np.max(np.abs(out - truth)) < EXACT * truth.max(), k


def test_bad_input(dome):
    from rendspace_photo._fixtures.dome import render_dome

    with pytest.raises(InputError, match="below the horizon"):
        dome.under("clear", [0.0, 1.0, -0.2])
    with pytest.raises(InputError, match="unknown sky"):
        dome.under("sunny", SUNS[0])
    with pytest.raises(InputError, match="unknown sky subdivision"):
        render_dome(width=8, height=6, subdivision="klems")
    with pytest.raises(ValueError, match="width"):
        render_dome(width=0, height=6)
