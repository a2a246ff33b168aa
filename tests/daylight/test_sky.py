"""Sky models: the paper's equations, CIE reference values, edges (horizon, zenith, arccos)."""
import numpy as np
import pytest

from rendspace_photo.daylight.sky import CIE_SKIES, SKY_NAMES, get_sky
from rendspace_photo.errors import InputError


def _dirs(n, rng):
    u = rng.normal(size=(n, 3))
    u[:, 2] = np.abs(u[:, 2]) + 1e-3
    return u / np.linalg.norm(u, axis=1, keepdims=True)


def test_clear_sky_is_paper_eq6(rng):
    sky = get_sky("clear")
    s = np.array([0.3, -0.4, 0.8])
    s /= np.linalg.norm(s)
    u = _dirs(500, rng)
    us = u @ s
    paper = ((0.91 + 10 * np.exp(-3 * np.arccos(us)) + 0.45 * us ** 2)
             * (1 - np.exp(-0.32 / u[:, 2]))
             / (0.274 * (0.91 + 10 * np.exp(-3 * np.arccos(s[2])) + 0.45 * s[2] ** 2)))
    # the paper rounds 1 − 10 e^{−3π/2} = 0.91017 to 0.91 and φ(1) = 0.27385 to 0.274
    np.testing.assert_allclose(sky.radiance(u, s), paper, rtol=2e-3)


def test_zenith_is_unit_for_every_cie_sky(rng):
    for t in CIE_SKIES:
        sky = get_sky(f"cie:{t}")
        for s in _dirs(5, rng):
            assert sky.radiance([0, 0, 1], s) == pytest.approx(1.0, rel=1e-12)


def test_cie_overcast_horizon_ratio():
    """Type 1: horizon/zenith = 1 / (1 + 4 e^{−0.7}) = 0.33486 (daylight notes)."""
    sky = get_sky("cie:1")
    ratio = sky.radiance([1, 0, 1e-9], [0, 0, 1]) / sky.radiance([0, 0, 1], [0, 0, 1])
    assert ratio == pytest.approx(0.33486, abs=1e-5)
    assert not sky.sun_dependent


def test_paper_overcast_eq5():
    sky = get_sky("overcast")
    assert sky.radiance([0, 0, 1], [1, 0, 0]) == pytest.approx(1.0)
    assert sky.radiance([1, 0, 1e-12], [0, 0, 1]) == pytest.approx(1 / 3)
    np.testing.assert_allclose(sky.radiance([[0.6, 0, 0.8]], [0, 0.6, 0.8]), (1 + 1.6) / 3)


def test_below_horizon_zero_and_guards():
    sky = get_sky("clear")
    assert sky.radiance([0, 1, -0.2], [0, 0, 1]) == 0.0
    assert sky.radiance([0, 1, 0.0], [0, 0, 1]) == 0.0             # exactly on the horizon
    v = sky.indicatrix(np.array([1 + 1e-15, -1 - 1e-15]))             # arccos of 1+ε
    assert np.all(np.isfinite(v))
    s = np.array([0, 0, 1.0])
    assert np.isfinite(sky.radiance(s, s))                            # u = s: χ = 0
    lo = sky.radiance([0, 1, 1e-12], [0, 1, 1e-12])                   # horizon sun
    assert np.isfinite(lo) and lo >= 0


def test_names():
    assert len(SKY_NAMES) == 17
    assert get_sky("CIE:12") == get_sky("clear").__class__("cie:12", *CIE_SKIES[12])
    for bad in ("cie:0", "cie:16", "cie:x", "sunny"):
        with pytest.raises(InputError, match="valid"):
            get_sky(bad)
