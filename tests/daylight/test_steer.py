"""Steering: exact for polynomial skies, bases agree, honest rank for same-day captures."""
import numpy as np
import pytest

from rendspace_photo.daylight import Site, sun_position
from rendspace_photo.daylight.steer import basis_functions, basis_size, design
from rendspace_photo.errors import InputError
from tests.helpers import fib, render_polynomial_sky, sky_scene

EXACT = 1e-9   # steering of an exactly polynomial sky, relative to the image max


@pytest.mark.parametrize("basis", ["sh", "monomial"])
@pytest.mark.parametrize("order", [1, 2, 3, 4])
def test_polynomial_sky_is_steered_exactly(rng, order, basis):
    u, T = sky_scene(rng)
    coeffs = rng.uniform(0.2, 1.0, order + 1)
    caps = fib((order + 1) ** 2 + 2)
    d = design(caps, order=order, basis=basis)
    assert d.rank == (order + 1) ** 2 and d.full_rank
    imgs = render_polynomial_sky(u, T, caps, coeffs)
    test = fib(37) @ np.diag([1, -1, 1])                                  # held-out directions
    truth = render_polynomial_sky(u, T, test, coeffs)
    steered = d.alpha(test) @ imgs
    assert np.max(np.abs(steered - truth)) / np.abs(truth).max() < EXACT
    np.testing.assert_allclose(d.outside_span(test), 0.0, atol=1e-9)


def test_bases_agree(rng):
    caps = rng.normal(size=(12, 3))
    caps[:, 2] = np.abs(caps[:, 2])
    s = rng.normal(size=(20, 3))
    a = design(caps, order=2, basis="sh").alpha(s)
    b = design(caps, order=2, basis="monomial").alpha(s)
    np.testing.assert_allclose(a, b, atol=1e-10)


def test_basis_sizes_and_paper_monomials():
    assert [basis_size(k, "sh") for k in range(5)] == [1, 4, 9, 16, 25]
    assert basis_size(2, "monomial") == 10
    s = np.array([0.2, 0.3, np.sqrt(1 - 0.13)])
    x, y, z = s
    np.testing.assert_allclose(basis_functions(s, order=2, basis="monomial"),
                               [1, x, y, z, x * x, x * y, x * z, y * y, y * z, z * z])
    # 10 monomials, rank 9 on the sphere (paper footnote 3: M9#)
    assert design(fib(14), order=2, basis="monomial").rank == 9


def test_sh_are_orthonormal_on_the_sphere():
    n = 20000
    i = np.arange(n) + 0.5
    z = 1 - 2 * i / n
    r = np.sqrt(1 - z ** 2)
    a = np.pi * (3 - np.sqrt(5)) * i
    s = np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)
    Y = basis_functions(s, order=3, basis="sh")
    G = Y.T @ Y * (4 * np.pi / n)
    np.testing.assert_allclose(G, np.eye(16), atol=2e-3)


def test_same_day_captures_have_rank_5_and_flag_other_days():
    site = Site(latitude=48.85, longitude=2.35)
    day = [f"2026-06-21T{h:02d}:00:00+02:00" for h in range(7, 21)]
    p = sun_position(day, site)
    caps = p.direction[p.zenith < 85]
    d = design(caps, order=2)
    assert d.rank == 5 and not d.full_rank
    same = sun_position(["2026-06-21T10:30:00+02:00"], site).direction
    other = sun_position(["2026-12-21T12:00:00+01:00"], site).direction
    assert d.outside_span(same)[0] < 1e-3       # off the cone only by refraction and drift
    assert d.outside_span(other)[0] > 0.05


def test_zenith_and_horizon_directions():
    v = basis_functions([[0, 0, 1], [1, 0, 0], [0, 0, 1 + 1e-16]], order=3)
    assert np.all(np.isfinite(v))


@pytest.mark.parametrize("caps,order,needle", [
    (fib(3), 1, "at least 4"),
    (np.vstack([fib(8), fib(8)[:1]]), 1, "same sun direction"),
    (np.array([[0, 0, 1.0], [0, 0, -1], [0, 0, 2], [0, 0, 0.5]]), 1, "same sun direction"),
    (np.array([[0, 0, 1.0], [0, 0, -1], [0, 0, 3], [0, 0.0, -2]]), 1, "same sun direction"),
    (fib(9), -1, "order"),
    (fib(9), 1.5, "order"),
    (np.zeros((5, 3)), 1, "zero"),
])
def test_bad_designs(caps, order, needle):
    with pytest.raises(InputError, match=needle):
        design(caps, order=order)


@pytest.mark.parametrize("order", [2.0, np.float64(2.0), np.int64(2)])
def test_an_integral_order_of_another_type_is_that_order(order):
    # basis_functions takes an order equal to an integer; design once crashed on 2.0 (TypeError
    # comparing the capture count with None)
    d, ref = design(fib(12), order=order), design(fib(12), order=2)
    assert d.order == 2 and d.needed == 9 and d.rank == ref.rank
    np.testing.assert_array_equal(d.pinv, ref.pinv)


def test_antiparallel_only_is_refused():
    with pytest.raises(InputError, match="parallel"):
        design(np.array([[0, 0, 1.0], [0, 0, -1]]), order=0)
