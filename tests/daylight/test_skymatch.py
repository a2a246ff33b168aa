"""Sky-aware steering: the skies' SH expansion, the likelihood prior, the dome against eq. 11."""
import numpy as np
import pytest
from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere

from rendspace_photo.daylight import daylight_weights
from rendspace_photo.daylight.animate import steering_matrix
from rendspace_photo.daylight.skymatch import (RIDGES, SkyPrior, frequency_weights, select_prior,
                                               sky_alpha, sky_coefficients, sky_steering)
from rendspace_photo.daylight.steer import basis_functions
from rendspace_photo.errors import InputError
from tests.helpers import held_out_suns, rel_rms

QUAD = 1e-12     # Gauss–Legendre in u_z × uniform azimuth: exact for these low-degree integrands
EXACT = 1e-10    # identities of the weights (float64, eigen-solve of a ≤ 25 × 25 system)
FLOOR = SkyPrior(power=3.0, ridge=RIDGES[0], noise_rms=0.0, log_likelihood=0.0, chosen="given")


@pytest.fixture(scope="module")
def dome():
    from rendspace_photo._fixtures.dome import render_dome

    return render_dome(width=96, height=72)      # the bench's size: one cache entry


def test_coefficients_of_the_overcast_sky_and_the_sun():
    ell = sky_coefficients("overcast", [0.3, 0.1, 0.9], degree=2)[0]
    # ∫ (1 + 2 u_z)/3 Y_00 dω over the upper hemisphere = (2π + 2π)/3 · 1/(2√π)
    assert ell[0] == pytest.approx(2 * np.sqrt(np.pi) / 3, abs=QUAD)
    # Y_10 = √(3/4π) u_z: ∫ (u_z + 2 u_z²)/3 dω = (π + 4π/3)/3
    assert ell[2] == pytest.approx(np.sqrt(3 / (4 * np.pi)) * (np.pi + 4 * np.pi / 3) / 3,
                                   abs=QUAD)
    s = np.array([0.3, -0.4, 0.5])
    s /= np.linalg.norm(s)
    sky = sky_coefficients("clear", s, degree=4)
    both = sky_coefficients("clear", s, degree=4, sun_irradiance=7.0)
    np.testing.assert_allclose(both - sky, 7.0 * basis_functions(s, order=4)[None], atol=QUAD)
    below = sky_coefficients(None, [0.0, 0.6, -0.8], degree=3, sun_irradiance=7.0)
    assert np.all(below == 0)          # a sun below the horizon lights nothing


def test_cloudiness_is_a_linear_blend_of_the_target_sky():
    caps = fibonacci_hemisphere(12)
    A = sky_coefficients("clear", caps)
    s = np.array([0.2, -0.5, 0.7])
    a0, a1 = (sky_alpha(A, sky_coefficients("clear", s, cloudiness=c), FLOOR)[0] for c in (0, 1))
    other = sky_alpha(A, sky_coefficients("clear", [-0.6, 0.1, 0.4], cloudiness=1.0), FLOOR)[0]
    np.testing.assert_allclose(a1, other, atol=EXACT)     # the overcast end has no sun
    for c in (0.25, 0.5):
        ac = sky_alpha(A, sky_coefficients("clear", s, cloudiness=c), FLOOR)[0]
        np.testing.assert_allclose(ac, (1 - c) * a0 + c * a1, atol=EXACT)


@pytest.mark.parametrize("sky,sun", [("clear", 0.0), ("cie:9", 0.0), ("clear", 30.0),
                                     ("sun", 30.0)])
def test_a_capture_sun_gives_that_capture(sky, sun):
    """λ → 0: the posterior mean interpolates the captures (b = G e_k, so α = e_k)."""
    caps = fibonacci_hemisphere(16)
    st = sky_steering(caps, sky=sky, sun_irradiance=sun)
    A = st.coeffs
    alpha = sky_alpha(A, A[[3, 11]], FLOOR)
    # conditioning of G (smallest/largest eigenvalue 1e-8 for 16 clear captures) bounds it
    np.testing.assert_allclose(alpha, np.eye(16)[[3, 11]], atol=1e-5)


def test_overcast_captures_give_the_overcast_image(dome):
    from rendspace_photo._fixtures.dome import sun_capture_space

    caps = fibonacci_hemisphere(10)
    space = sun_capture_space(dome, caps, sky="overcast")
    st = sky_steering(caps, space.images, sky="overcast")
    alpha = st.alpha([0.4, 0.2, 0.8])[0]
    np.testing.assert_allclose(alpha, np.full(10, 0.1), atol=EXACT)   # minimum norm
    out = alpha @ space.images.reshape(10, -1).astype(np.float64)
    truth = dome.under("overcast", [0, 0, 1]).reshape(-1)
    assert np.max(np.abs(out - truth)) < 1e-6 * truth.max()          # float32 captures


@pytest.mark.parametrize("n,order", [(16, 3), (25, 4)])
def test_beats_the_paper_on_the_dome(dome, n, order):
    from rendspace_photo._fixtures.dome import sun_capture_space

    caps = fibonacci_hemisphere(n)
    space = sun_capture_space(dome, caps)
    suns = held_out_suns()
    truth = dome.under("clear", suns)
    C = space.images.reshape(n, -1).astype(np.float64)
    W, _ = steering_matrix(space, suns, order=order)
    paper = rel_rms(W @ C, truth)
    st = sky_steering(caps, space.images)
    sky = rel_rms(st.alpha(suns) @ C, truth)
    # the goal of issue 14; measured 0.48 (16) and 0.64 (25) on the bench's 60 suns
    assert np.median(sky) <= 0.7 * np.median(paper)
    # never worse at any sun (bench: at most 0.93 (16) and 0.87 (25) of the paper's best order)
    assert np.all(sky < paper)
    # the likelihood sees the clamped cosine's spectrum: little variance at odd l ≥ 3
    assert st.prior.odd < 0.1


def test_daylight_weights_method_sky(dome):
    from rendspace_photo._fixtures.dome import sun_capture_space

    caps = fibonacci_hemisphere(16)
    space = sun_capture_space(dome, caps)
    s = np.array([0.3, -0.5, 0.7])
    dw = daylight_weights(space, s, method="sky", cloudiness=0.3)
    st = sky_steering(caps, space.images)
    np.testing.assert_allclose(list(dw.weights.values()), st.alpha(s, cloudiness=0.3)[0],
                               atol=EXACT)
    assert dw.method == "sky" and dw.design["degree"] == 8 and dw.design["chosen"] == "likelihood"
    assert 0 <= dw.outside_span < 1e-2 and not dw.warnings
    assert daylight_weights(space, s).method == "paper"       # the library default is unchanged
    with pytest.raises(InputError, match="unknown steering method"):
        daylight_weights(space, s, method="magic")
    with pytest.raises(InputError, match="method 'sky'"):
        daylight_weights(space, s, sun_irradiance=3.0)


def test_noise_is_estimated_and_damped(dome):
    """The likelihood's ridge: noise estimated within the grid's resolution, error reduced."""
    from rendspace_photo._fixtures.dome import sun_capture_space

    caps = fibonacci_hemisphere(25)
    space = sun_capture_space(dome, caps)
    C = space.images.reshape(25, -1).astype(np.float64)
    sigma = 0.02 * np.sqrt(np.mean(C ** 2))
    noisy = C + np.random.default_rng(3).normal(scale=sigma, size=C.shape)
    st = sky_steering(caps, noisy)
    # λ on a grid of decades: σ̂ = √(λ σ̂_T²) is within √10 of the truth
    assert sigma / np.sqrt(10) < st.prior.noise_rms < sigma * np.sqrt(10)
    suns = held_out_suns()
    truth = dome.under("clear", suns)
    bare = sky_steering(caps, power=st.prior.power, odd=st.prior.odd)   # float32 floor ridge
    e_est = np.median(rel_rms(st.alpha(suns) @ noisy, truth))
    e_bare = np.median(rel_rms(bare.alpha(suns) @ noisy, truth))
    assert e_est < 0.7 * e_bare                                # measured 0.44
    known = sky_steering(caps, noisy, noise_rms=sigma)
    assert known.prior.chosen == "likelihood, noise given"
    assert np.median(rel_rms(known.alpha(suns) @ noisy, truth)) < 0.7 * e_bare


def test_frequency_weights():
    w = frequency_weights(3, 2.0)
    assert w.shape == (16,)
    np.testing.assert_array_equal(w[[0, 1, 3, 4, 8, 9, 15]], [1, 1 / 4, 1 / 4, 1 / 9, 1 / 9,
                                                            1 / 16, 1 / 16])
    # the odd share γ scales w_l² of the odd degrees l ≥ 3 only (l = 1 is the cosine's own)
    g = frequency_weights(3, 2.0, 0.25)
    np.testing.assert_array_equal(g[:9], w[:9])
    np.testing.assert_array_equal(g[9:], 0.5 * w[9:])
    np.testing.assert_array_equal(frequency_weights(3, 2.0, 0.0)[9:], 0.0)


@pytest.mark.parametrize("call,needle", [
    (lambda: sky_steering(fibonacci_hemisphere(4), sky="sun"), "irradiance"),
    (lambda: sky_coefficients(None, [0, 0, 1], sun_irradiance=1.0, cloudiness=0.5), "needs a sky"),
    (lambda: sky_coefficients("clear", [0, 0, 1], degree=-1), "degree"),
    (lambda: sky_coefficients("clear", [0, 0, 1], degree=2.5), "degree"),
    (lambda: sky_coefficients("clear", [0, 0, 1], sun_irradiance=-1.0), "irradiance"),
    (lambda: sky_coefficients("clear", [0, 0, 1], cloudiness=1.5), "cloudiness"),
    (lambda: sky_coefficients("clear", [0, 0, 0]), "zero vector"),
    (lambda: sky_coefficients("clear", [[0, 0, np.nan]]), "finite"),
    (lambda: sky_steering(fibonacci_hemisphere(4), np.ones((3, 5))), "3 capture images"),
    (lambda: sky_steering(fibonacci_hemisphere(4), np.ones((4, 5)), noise_rms=-1.0), "noise"),
    (lambda: select_prior(np.ones((2, 9)), None, noise_rms=0.1), "needs the capture"),
    (lambda: select_prior(np.ones((2, 9)), np.ones((2, 5)), powers=()), "one power"),
    (lambda: select_prior(np.ones((2, 9)), None, ridges=[]), "one ridge"),
    (lambda: sky_steering(fibonacci_hemisphere(2), np.full((2, 5), np.inf)), "non-finite"),
    (lambda: frequency_weights(2, -1.0), "power"),
    (lambda: frequency_weights(2, 1.0, 1.5), "odd-degree"),
    (lambda: select_prior(np.ones((2, 9)), np.ones((2, 5)), odds=()), "one odd share"),
])
def test_bad_input(call, needle):
    with pytest.raises(InputError, match=needle):
        call()


def test_known_zero_noise_takes_the_float_floor(dome):
    from rendspace_photo._fixtures.dome import sun_capture_space

    caps = fibonacci_hemisphere(16)
    space = sun_capture_space(dome, caps)
    st = sky_steering(caps, space.images, noise_rms=0.0)
    assert st.prior.ridge == RIDGES[0] and st.prior.noise_rms < 1e-6
