"""The Perez all-weather sky (daylight/perez.py) against Radiance's gendaylit; independent checks.

Reference values (``GENDAYLIT``) are the output of Radiance's ``gendaylit`` (src/gen/gendaylit.c,
version 2.6, github.com/NREL/Radiance at its newest stored snapshot), compiled from that file with
``gcc gendaylit.c sun.c -lm`` and run as ``gendaylit M D H -a LAT -o LON -m MER -W DNI DHI -d TD
-O 1`` (W/m²/sr) and ``-O 2`` (cd/m²). Printed: ε, Δ and W (4 decimals), the sun direction and the
coefficients a … e (6 decimals), the diffuse normalisation A1 and the solar radiance (4 significant
digits). The cases cover all eight ε bins.
"""
import warnings

import numpy as np
import pytest

from rendspace_photo.daylight import perez as pz
from rendspace_photo.daylight.coefficients import sky_patch_weights
from rendspace_photo.daylight.patches import get_subdivision
from rendspace_photo.daylight.skymatch import sky_coefficients
from rendspace_photo.errors import InputError, RendspaceWarning

_MONTH_START = (0, 31, 59, 90, 120, 151, 181, 212, 243, 273, 304, 334)   # gendaylit jdate

# (month, day, DNI, DHI, Td, sun direction, ε, Δ, W, (a … e), A1 [W/m²/sr], A1 [cd/m²],
#  solar radiance [W/m²/sr], solar luminance [cd/m²])
GENDAYLIT = [
    (6, 21, 850, 90, 5, (0.005614, -0.284825, 0.958563), 10.2132, 0.0709, 1.3165,
     (-1.004070, -0.236350, 24.736928, -6.154280, 1.457622), 36.43, 4751, 1.251e7, 1.284e9),
    (3, 15, 500, 150, 12, (0.639231, -0.530977, 0.556281), 2.6814, 0.1945, 2.1490,
     (-0.993671, -0.432625, 13.429474, -3.292955, 0.039831), 44.19, 6173, 7.357e6, 6.869e8),
    (12, 1, 40, 140, -3, (-0.664292, -0.740616, 0.101016), 1.0664, 0.6000, 0.7520,
     (-0.537675, -1.691802, 10.995078, -3.299997, -0.148079), 34.73, 3826, 5.885e5, 3.931e7),
    (9, 10, 0, 60, 8, (-0.957108, -0.175581, 0.230467), 1.0000, 0.1897, 1.6242,
     (0.592098, -0.555831, 0.867159, -0.646842, 0.012655), 11.10, 1266, 0.0, 0.0),
    (7, 4, 200, 200, 15, (0.914397, 0.265048, 0.305987), 1.3245, 0.4896, 2.6512,
     (-0.968939, -1.427524, 11.275919, -2.778441, 0.048109), 38.92, 4569, 2.943e6, 2.260e8),
    (1, 20, 700, 60, 0, (0.391854, -0.860070, 0.326695), 4.9213, 0.1288, 0.9277,
     (-0.990784, -0.231813, 12.665754, -3.877172, 0.495749), 31.49, 4881, 1.030e7, 9.455e8),
    (5, 5, 120, 300, 22, (-0.229946, 0.261197, 0.937497), 1.3821, 0.2381, 4.3275,
     (-0.974943, -0.757992, 14.045389, -3.746888, 0.094065), 58.62, 7338, 1.766e6, 1.526e8),
    (10, 30, 300, 250, 10, (0.407278, 0.279473, 0.869494), 2.0494, 0.2071, 1.8682,
     (-1.053261, -0.660373, 14.841635, -3.246340, 0.015338), 48.78, 6313, 4.414e6, 4.301e8),
    (4, 12, 350, 170, 3, (-0.491701, -0.441477, 0.750552), 2.4794, 0.1663, 1.1445,
     (-1.021746, -0.540858, 14.288235, -3.273364, 0.026695), 39.44, 5247, 5.150e6, 5.152e8),
    (8, 2, 600, 130, 14, (-0.755345, -0.196394, 0.625207), 3.6414, 0.1564, 2.4719,
     (-0.989763, -0.319093, 13.044762, -3.444754, 0.271739), 45.68, 6705, 8.828e6, 8.669e8),
    (11, 5, 250, 200, 6, (-0.068634, -0.832755, 0.549372), 1.6226, 0.2609, 1.4120,
     (-1.092638, -0.695358, 12.435930, -3.171563, 0.108518), 47.59, 5772, 3.678e6, 3.569e8),
]


def _gendaylit_integral(sky):
    """gendaylit's integ_lv: Σ l_v cos θ · 2π/145 over its 145 directions (θ, φ from the sun)."""
    counts = (30, 30, 24, 24, 18, 12, 6, 1)
    th = np.radians(np.repeat([84.0, 72, 60, 48, 36, 24, 12, 0], counts))
    ph = np.radians(np.concatenate([np.arange(k) * 360.0 / k for k in counts]))
    Z = np.radians(sky.zenith)
    cg = np.cos(Z) * np.cos(th) + np.sin(Z) * np.sin(th) * np.cos(ph)
    lv = pz.relative_luminance(np.array(sky.coefficients), np.cos(th), cg)
    return float((lv * np.cos(th)).sum() * 2 * np.pi / 145)


def _sky(case, units):
    m, d, dn, dh, td, s = case[:6]
    return pz.perez_sky(dn, dh, s, day_of_year=_MONTH_START[m - 1] + d, dew_point=td,
                        units=units, warn=False)


@pytest.mark.parametrize("case", GENDAYLIT, ids=[f"eps{c[6]}" for c in GENDAYLIT])
def test_against_gendaylit(case):
    eps, delta, water, coef, a1, a1_lum, sol, sol_lum = case[6:]
    sky = _sky(case, "radiance")
    # ε, Δ, W printed to 4 decimals: half a unit of the last place
    assert sky.epsilon == pytest.approx(eps, abs=5e-5)
    assert sky.delta == pytest.approx(delta, abs=5e-5)
    assert sky.water == pytest.approx(water, abs=5e-5)
    # coefficients printed to 6 decimals (5e-7); the sun's zenith comes from a 6-decimal
    # direction, so the tolerance adds what moving s_z by its rounding (±5e-7) does to them
    m, d, dn, dh, td, s = case[:6]
    moved = []
    for dz in (-5e-7, 5e-7):
        sz = np.array(s) + [0, 0, dz]
        moved.append(pz.perez_sky(dn, dh, sz, day_of_year=_MONTH_START[m - 1] + d,
                                  dew_point=td, units="radiance", warn=False).coefficients)
    tol = 5e-7 + np.abs(np.array(moved) - sky.coefficients).max(axis=0) + 1e-7
    assert np.all(np.abs(np.array(sky.coefficients) - coef) <= tol)
    # A1 = E_dh / (gendaylit's 145-point integral), 4 significant digits printed
    assert case[3] / _gendaylit_integral(sky) == pytest.approx(a1, rel=6e-4)
    lum = _sky(case, "luminance")
    assert lum.diffuse_horizontal / _gendaylit_integral(lum) == pytest.approx(a1_lum, rel=6e-4)
    # the solar source: normal irradiance (illuminance) spread over the 0.533° disc
    disc = 2 * np.pi * (1 - np.cos(np.radians(pz.SUN_HALF_ANGLE)))
    assert sky.sun_irradiance / disc == pytest.approx(sol, rel=6e-4, abs=1e-9)
    assert lum.sun_irradiance / disc == pytest.approx(sol_lum, rel=6e-4, abs=1e-9)


def test_bins_cover_all_eight():
    """The references reach every ε bin (otherwise a table row would go unchecked)."""
    assert sorted({int(pz.epsilon_bin(c[6])) for c in GENDAYLIT}) == list(range(8))


@pytest.mark.parametrize("case", GENDAYLIT[::3], ids=lambda c: f"eps{c[6]}")
def test_normalisation_reproduces_diffuse_horizontal(case):
    """∫ L cos ζ dω = E_dh by an independent rule: a 1200 × 2400 midpoint grid in (ζ, φ)."""
    sky = _sky(case, "radiance")
    nz, nphi = 1200, 2400
    zeta = (np.arange(nz) + 0.5) * (np.pi / 2 / nz)
    phi = (np.arange(nphi) + 0.5) * (2 * np.pi / nphi)
    total = 0.0
    for zr in np.array_split(np.arange(nz), 12):
        z = zeta[zr][:, None]
        u = np.stack(np.broadcast_arrays(np.sin(z) * np.sin(phi), np.sin(z) * np.cos(phi),
                                         np.cos(z)), axis=-1)
        L = sky.radiance(u, sky.sun)
        total += float((L * (np.cos(z) * np.sin(z))).sum())
    total *= (np.pi / 2 / nz) * (2 * np.pi / nphi)
    # midpoint rule error O(h²) with h = 7.5e-4 rad on a function with a kink at the sun: < 1e-4
    assert total == pytest.approx(case[3], rel=2e-4)


def test_daylight_coefficients_take_the_perez_sky():
    """Σ L̄_i Ω_i cos(centre) over the Tregenza patches ≈ E_dh (patch-centre cosine: ≈ 1 %)."""
    sky = _sky(GENDAYLIT[1], "radiance")
    sub = get_subdivision("tregenza")
    w = sky_patch_weights(sky, sky.sun)
    approx = float((w * sub.solid_angles * sub.directions[:, 2]).sum())
    # cos ζ taken at the patch centres: rows 12° high, error of order (6°)²/2 ≈ 0.5 %
    assert approx == pytest.approx(GENDAYLIT[1][3], rel=1e-2)
    # exact flux through the horizontal: the sky's SH l=0,1 (m=0) coefficient gives ∫ L cos ζ
    c = sky_coefficients(sky, sky.sun, degree=1)[0]
    y10 = np.sqrt(3 / (4 * np.pi))
    assert c[2] / y10 == pytest.approx(GENDAYLIT[1][3], rel=1e-3)


def _almucantar(coef, zenith_sun=45.0, altitude=45.0):
    """l_v around the almucantar at ``altitude`` for a sun due north at ``zenith_sun``."""
    zs, alt = np.radians(zenith_sun), np.radians(altitude)
    s = np.array([0, np.sin(zs), np.cos(zs)])
    ph = np.linspace(0, 2 * np.pi, 361)
    u = np.stack([np.cos(alt) * np.sin(ph), np.cos(alt) * np.cos(ph),
                  np.full_like(ph, np.sin(alt))], -1)
    return pz.relative_luminance(coef, u[:, 2], u @ s), s


def test_limiting_bins_have_cie_like_shapes():
    """Perez 1993 §4: bin 1 is overcast-like, bin 8 clear-like (CIE types 1 and 12).

    Overcast (CIE 1, Moon & Spencer): the zenith brighter than the horizon, little dependence
    on the sun; clear (CIE 12): the horizon brighter than the zenith away from the sun, a
    strong circumsolar peak.
    """
    ov = pz.perez_coefficients(1.0, 0.15, 45.0)
    cl = pz.perez_coefficients(10.0, 0.1, 45.0)
    L_ov, s = _almucantar(ov)
    L_cl, _ = _almucantar(cl)
    spread = [(L.max() - L.min()) / L.mean() for L in (L_ov, L_cl)]
    assert spread[0] < 0.25 * spread[1]
    zen = [pz.relative_luminance(c, 1.0, s[2]) for c in (ov, cl)]
    hor = [pz.relative_luminance(c, 1e-6, 0.0) for c in (ov, cl)]      # 90° from the sun
    assert zen[0] > hor[0] and zen[1] < hor[1]


def test_clear_bin_brightens_the_circumsolar_region():
    """Bin 8 (ε > 6.2): near the sun ≫ opposite it, like the CIE clear sky (type 12)."""
    sky = _sky(GENDAYLIT[0], "radiance")
    s = np.array(sky.sun)
    near = s + np.array([0.1, 0, 0])
    far = np.array([-s[0], -s[1], s[2]])
    assert sky.relative(near / np.linalg.norm(near)) > 5 * sky.relative(far)


def test_limits_are_warned_and_recorded():
    with pytest.warns(RendspaceWarning, match="limited"):
        sky = pz.perez_sky(1000, 0.5, (0, 0.5, 0.8), day_of_year=100)
    assert set(sky.limited) == {"epsilon", "delta"}
    assert sky.epsilon == pytest.approx(12.009) and sky.delta == pytest.approx(0.01)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sky = pz.perez_sky(500, 150, (0, 0.5, 0.8), day_of_year=100)
    assert sky.limited == ()


@pytest.mark.parametrize("kwargs, match", [
    (dict(direct_normal=-1), "≥ 0"), (dict(diffuse_horizontal=float("nan")), "finite"),
    (dict(direct_normal=1400), "solar constant"), (dict(sun_direction=(0, 1, -0.1)), "horizon"),
    (dict(day_of_year=0), "day of year"), (dict(units="lux"), "units"),
    (dict(dew_point=3, water=1), "not both"), (dict(sun_direction=(0, 0, 0)), "non-zero"),
])
def test_bad_input(kwargs, match):
    args = dict(direct_normal=500, diffuse_horizontal=150, sun_direction=(0, 0.5, 0.8),
                day_of_year=100) | kwargs
    with pytest.raises(InputError, match=match):
        pz.perez_sky(args.pop("direct_normal"), args.pop("diffuse_horizontal"),
                     args.pop("sun_direction"), **args)


def test_sky_belongs_to_its_sun():
    sky = _sky(GENDAYLIT[1], "radiance")
    with pytest.raises(InputError, match="belongs to its sun"):
        sky.radiance([0, 0, 1], [0, 0, 1])
    assert float(sky.radiance([0, 0, 1], sky.sun)) == pytest.approx(
        sky.scale * float(sky.relative([0, 0, 1])))
