"""The captures' noise from the images, and the steering rank chosen by it."""
import numpy as np
import pytest
from rendspace_photo._fixtures.analytic_sky import fibonacci_hemisphere

from rendspace_photo.daylight import daylight_weights
from rendspace_photo.daylight.noise import estimate_noise, noise_rank
from rendspace_photo.daylight.sky import get_sky
from rendspace_photo.daylight.steer import design
from rendspace_photo.errors import InputError


def test_noise_of_a_noisy_ramp():
    rng = np.random.default_rng(4)
    y, x = np.mgrid[0:120, 0:160]
    ramp = (0.2 + 0.003 * x + 0.001 * y)[None, :, :, None].repeat(4, 0).repeat(3, 3)
    # a linear image: the kernel gives 0 but for float32 rounding, ≤ 16 · ½ ulp(0.8) / (6 · 0.6745)
    assert estimate_noise(ramp) < 16 * 2.0 ** -25 / (6 * 0.6745)
    noisy = ramp + rng.normal(scale=0.01, size=ramp.shape)
    # 4 × 3 medians of 18 644 values each: the median's relative spread is about 1%
    assert estimate_noise(noisy) == pytest.approx(0.01, rel=0.05)
    with pytest.raises(InputError, match="3 × 3"):
        estimate_noise(np.ones((2, 2, 2)))
    with pytest.raises(InputError, match="non-finite"):
        estimate_noise(np.full((1, 4, 4), np.nan))


@pytest.fixture(scope="module")
def dome_captures():
    from rendspace_photo._fixtures.dome import render_dome, sun_capture_space

    from rendspace_photo.bench.dome import held_out_suns

    dome = render_dome(width=96, height=72)
    caps = fibonacci_hemisphere(25)
    space = sun_capture_space(dome, caps)
    suns = held_out_suns(40)
    return dome, caps, space, suns, dome.under("clear", suns).reshape(len(suns), -1)


def _steered_error(space, caps, suns, truth, noisy, rank):
    from rendspace_photo.daylight.steer import basis_functions

    m = get_sky("clear")
    d = design(caps, order=4, rank=rank)
    W = m.l1(suns)[:, None] * (basis_functions(suns, order=4) @ d.pinv) / m.l1(caps)
    e = W @ noisy - truth
    return np.median(np.sqrt((e ** 2).mean(1) / (truth ** 2).mean(1)))


def test_rank_by_noise_beats_the_fixed_tolerance(dome_captures):
    dome, caps, space, suns, truth = dome_captures
    C = space.images.reshape(25, -1).astype(np.float64)
    m = get_sky("clear")
    clean = noise_rank(caps, C, order=4, sigma=0.0, l1=m.l1(caps))
    assert clean.rank == 25                    # no noise: every dimension is signal
    sigma = 0.02 * np.sqrt(np.mean(C ** 2))
    noisy = C + np.random.default_rng(2).normal(scale=sigma, size=C.shape)
    nr = noise_rank(caps, noisy, order=4, sigma=sigma, l1=m.l1(caps))
    fixed = design(caps, order=4).rank
    assert nr.rank < fixed == 25
    e_noise = _steered_error(space, caps, suns, truth, noisy, nr.rank)
    e_fixed = _steered_error(space, caps, suns, truth, noisy, None)
    assert e_noise < 0.85 * e_fixed            # measured 0.026 against 0.038 (0.70×)
    assert nr.to_json()["rank_by"] == "noise" and len(nr.expected_rms) == 25


def test_daylight_weights_paper_with_noise(dome_captures):
    dome, caps, space, suns, truth = dome_captures
    s = suns[3]
    dw = daylight_weights(space, s, order=4, noise="estimate")
    assert dw.design["rank_by"] == "noise" and dw.design["noise_rms"] > 0
    given = daylight_weights(space, s, order=4, noise=0.0)
    assert given.design["rank"] == 25 and given.design["noise_rms"] == 0.0
    plain = daylight_weights(space, s, order=4)
    assert "rank_by" not in plain.design
    np.testing.assert_allclose(list(given.weights.values()), list(plain.weights.values()),
                               atol=1e-9)      # the same rank: the same weights
    for bad in (-1.0, float("nan"), "lots", True):
        with pytest.raises(InputError, match="noise"):
            daylight_weights(space, s, order=4, noise=bad)
    with pytest.raises(InputError, match="noise"):
        noise_rank(caps, space.images, order=4, sigma=-1.0)


def test_design_rank_override():
    caps = fibonacci_hemisphere(12)
    assert design(caps, order=2, rank=5).rank == 5
    assert design(caps, order=2, rank=50).rank == 9      # capped by the structural rank
    assert design(caps, order=2, rank=0).rank == 1


def test_captures_are_read_one_at_a_time():
    """The estimators index captures singly: a list of views works, nothing is stacked."""
    from rendspace_photo.daylight.skymatch import sample_captures

    rng = np.random.default_rng(9)
    imgs = [rng.normal(scale=0.02, size=(30, 40, 3)).astype(np.float32) for _ in range(3)]
    assert estimate_noise(imgs, [0, 2]) == pytest.approx(0.02, rel=0.1)
    s = sample_captures(imgs, [1, 2], values=100)
    assert s.shape == (2, 100) and s.dtype == np.float64
    np.testing.assert_array_equal(s[0], imgs[1].reshape(-1)[::36][:100])
