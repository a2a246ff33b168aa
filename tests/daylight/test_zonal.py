"""Series of the clear-sky indicatrix L3 (paper §6.5) and zonal-harmonic basis illuminants."""
from dataclasses import dataclass

import numpy as np
import pytest

from rendspace_photo.daylight.sky import get_sky
from rendspace_photo.daylight.zonal import (PAPER_FOURIER_L3, PAPER_FOURIER_SAMPLES,
                                            l3_series, l3_truncation_error, series_polynomial,
                                            zonal_illuminants, zonal_weights)
from rendspace_photo.errors import InputError
from tests.helpers import fib, sky_scene

PRINTED = np.array([5e-4] * 6 + [5e-3])   # half a unit in the paper's last printed digit
EXACT = 1e-10


def test_paper_fourier_coefficients_reproduced():
    # the paper's 2.204, 1.925, … are a trapezoid sum over 32 intervals of [0, π] (a 64-point
    # FFT of the even extension): every one matches to its printed precision
    got = l3_series("clear", 6, samples=PAPER_FOURIER_SAMPLES)
    assert np.all(np.abs(got - PAPER_FOURIER_L3) <= PRINTED), got
    # the exact cosine series is about 0.015 lower (0.008 for a_0): the paper's numbers are
    # not the integrals, the coarse sum overweights the peak 10 e^{-3θ} at θ = 0
    exact = l3_series("clear", 6)
    np.testing.assert_allclose(exact, [2.1961, 1.9100, 1.6940, 1.0611, 0.7639, 0.5618, 0.4244],
                               atol=5e-5)
    diff = np.asarray(PAPER_FOURIER_L3) - exact
    assert 0.007 < diff[0] < 0.009 and np.all((diff[1:] > 0.014) & (diff[1:] < 0.017))


def test_paper_second_order_polynomial():
    # 2.204 + 1.925 cos θ + 1.709 cos 2θ = 0.495 + 1.925 cos θ + 3.418 cos² θ
    np.testing.assert_allclose(series_polynomial(PAPER_FOURIER_L3[:3]), [0.495, 1.925, 3.418],
                               atol=1e-12)


def test_legendre_beats_fourier_as_an_approximation():
    leg = [l3_truncation_error("clear", k) for k in range(1, 5)]
    fou = [l3_truncation_error("clear", k, kind="fourier") for k in range(1, 5)]
    np.testing.assert_allclose(leg, [0.47, 0.31, 0.22, 0.16], atol=0.01)
    np.testing.assert_allclose(fou, [0.62, 0.42, 0.31, 0.23], atol=0.01)
    assert l3_truncation_error("clear", 2, kind="fourier", coeffs=PAPER_FOURIER_L3[:3]) \
        == pytest.approx(0.42, abs=0.01)


@dataclass(frozen=True)
class PolySky:
    """A sky whose indicatrix is a polynomial of cos χ (coefficients p_0 … p_K)."""

    p: tuple

    def indicatrix(self, c):
        return np.polynomial.polynomial.polyval(np.clip(c, -1, 1), self.p)

    def gradation(self, uz):
        return np.where(np.asarray(uz) > 0, 0.5 + np.asarray(uz), 0.0)

    def l1(self, s):
        s = np.asarray(s, float)
        return 1.0 / (1.0 + s[..., 2] ** 2)


@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_polynomial_sky_reproduced_exactly(rng, order):
    sky = PolySky(tuple(rng.uniform(0.2, 1.0, order + 1)))
    u, T = sky_scene(rng)
    basis = T @ zonal_illuminants(u, order=order, sky=sky)           # rendered basis (P, n)
    suns = fib(20)
    w = zonal_weights(sky, order, suns)                               # (20, n)
    truth = np.stack([T @ (sky.l1(s) * sky.gradation(u[:, 2]) * sky.indicatrix(u @ s))
                      for s in suns])
    assert np.max(np.abs(w @ basis.T - truth)) / np.abs(truth).max() < EXACT
    # the illuminants themselves: exact on every direction
    L = zonal_illuminants(u, order=order, sky=sky) @ w[3]
    np.testing.assert_allclose(L, sky.l1(suns[3]) * sky.gradation(u[:, 2])
                               * sky.indicatrix(u @ suns[3]), atol=EXACT)


def test_cie_sky_with_polynomial_indicatrix():
    # c = 0: f = 1 + e cos²χ, degree 2; the Legendre series stops there
    sky = get_sky("clear").__class__("poly", a=-1, b=-0.32, c=0.0, d=-3, e=0.45)
    c = l3_series(sky, 4, kind="legendre")
    np.testing.assert_allclose(c, [1 + 0.45 / 3, 0, 0.45 * 2 / 3, 0, 0], atol=1e-12)


@pytest.mark.parametrize("call,needle", [
    (lambda: l3_series("clear", -1), "order"),
    (lambda: l3_series("clear", 2.5), "order"),
    (lambda: l3_series("clear", 2, kind="taylor"), "unknown series"),
    (lambda: l3_series("clear", 2, kind="legendre", samples=32), "samples"),
    (lambda: l3_series("clear", 2, samples=0), "samples"),
    (lambda: l3_series("sunny", 2), "unknown sky"),
    (lambda: zonal_weights("clear", 2, [0, 0, 0]), "non-zero"),
    (lambda: zonal_weights("clear", 2, [np.nan, 0, 1]), "finite"),
])
def test_bad_input(call, needle):
    with pytest.raises(InputError, match=needle):
        call()
