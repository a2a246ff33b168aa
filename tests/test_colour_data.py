"""The stored colour-science results (rendspace_photo.colour_data) equal colour-science's own.

The package never imports colour-science at run time; these tests do, and fail when a stored
value, or a formula that re-derives colour-science's matrices from them, drifts from the
library (regenerate with ``scripts/make_colour_data.py``).
"""
from __future__ import annotations

import numpy as np
import pytest

colour = pytest.importorskip("colour")

from colour.temperature import CCT_to_uv_Ohno2013  # noqa: E402

from rendspace_photo import colour_data  # noqa: E402
from rendspace_photo.colourspaces import (COLOUR_SPACES, chromaticities, is_rgb_space,  # noqa: E402
                                          rgb_to_xyz, srgb_eotf, srgb_eotf_inverse,
                                          srgb_to_working_matrix)

RGB_SPACES = [n for n in COLOUR_SPACES if is_rgb_space(n)]


def _ohno(kelvin):
    k = np.atleast_1d(np.asarray(kelvin, np.float64))
    uv = CCT_to_uv_Ohno2013(np.stack([k, np.zeros_like(k)], axis=1))
    return np.asarray(colour.UCS_uv_to_xy(uv)).reshape(-1, 2)


def test_primaries_whitepoints_bradford_and_illuminants_are_colour_sciences():
    for name, key in COLOUR_SPACES.items():
        if key is None:
            continue
        cs = colour.RGB_COLOURSPACES[key]
        np.testing.assert_array_equal(colour_data.PRIMARIES[key], cs.primaries)
        np.testing.assert_array_equal(colour_data.WHITEPOINTS[key], cs.whitepoint)
        assert chromaticities(name) == tuple(np.r_[cs.primaries.ravel(), cs.whitepoint])
    np.testing.assert_array_equal(
        colour_data.BRADFORD, colour.adaptation.CHROMATIC_ADAPTATION_TRANSFORMS["Bradford"])
    table = colour.CCS_ILLUMINANTS["CIE 1931 2 Degree Standard Observer"]
    assert list(colour_data.ILLUMINANTS_XY) == list(table)
    for k, v in table.items():
        np.testing.assert_array_equal(colour_data.ILLUMINANTS_XY[k], v)


@pytest.mark.parametrize("name", RGB_SPACES)
def test_matrices_equal_colour_sciences(name):
    cs = colour.RGB_COLOURSPACES[COLOUR_SPACES[name]]
    # colour-science's formula on the stored primaries: equal to a few ulp (float64 rounding of
    # the white point's XYZ and one 3×3 inverse)
    np.testing.assert_allclose(rgb_to_xyz(name),
                               colour.normalised_primary_matrix(cs.primaries, cs.whitepoint),
                               rtol=0, atol=1e-15)
    srgb = colour.RGB_COLOURSPACES["sRGB"]
    cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(
        colour.xy_to_XYZ(srgb.whitepoint), colour.xy_to_XYZ(cs.whitepoint), transform="Bradford")
    ref = (np.eye(3) if name == "linear-srgb" else
           np.linalg.solve(rgb_to_xyz(name), cat @ rgb_to_xyz("linear-srgb")))
    # 3×3 products and one solve in float64: a few ulp
    np.testing.assert_allclose(srgb_to_working_matrix(name), ref, rtol=0, atol=1e-15)


def test_planckian_table_is_ohno_2013():
    first, last, n = colour_data.PLANCKIAN_MIRED
    mired = np.linspace(first, last, n)
    # the stored table against colour-science today: equal to the last few float64 ulp (the
    # CIE 1931 CMFs' integration sums in another order in numpy/colour-science releases since
    # the table was written moved values by up to 16 ulp, 2.4e-15 relative; kelvin_xy's own
    # interpolation error is 1e-9)
    np.testing.assert_allclose(np.asarray(colour_data.PLANCKIAN_XY), _ohno(1e6 / mired),
                               rtol=1e-14, atol=0)


def test_kelvin_xy_interpolates_within_1e9():
    from rendspace_photo.relight.weights import KELVIN_RANGE, kelvin_xy

    ks = np.r_[np.random.default_rng(7).uniform(*KELVIN_RANGE, 300), KELVIN_RANGE,
               1001.0, 1500, 2700, 2856, 3200, 4000, 5600, 6500, 10000, 24999]
    got = np.array([kelvin_xy(k) for k in ks])
    # 4-point Lagrange in mired at step h ≈ 1.9 mired: error ~h⁴·|f⁗|/24, measured < 3e-10;
    # float32 resolution of the resulting weights is ~6e-8
    np.testing.assert_allclose(got, _ohno(ks), rtol=0, atol=1e-9)


def test_srgb_transfer_functions_are_colour_sciences():
    v = np.r_[np.linspace(0, 1, 4097), 0.0031308, 0.0031308 * 12.92, 0.04045,
              np.nextafter(0.0031308, 1), np.nextafter(0.0031308 * 12.92, 0)]
    np.testing.assert_array_equal(srgb_eotf_inverse(v),
                                  np.asarray(colour.cctf_encoding(v, function="sRGB"), np.float32))
    np.testing.assert_array_equal(srgb_eotf(v),
                                  np.asarray(colour.models.eotf_sRGB(v), np.float32))


@pytest.mark.parametrize("display", ["srgb", "display-p3"])
@pytest.mark.parametrize("name", RGB_SPACES)
def test_display_matrix_is_colour_sciences(name, display):
    from rendspace_photo.display import DISPLAYS
    from rendspace_photo.display import display_matrix as _display_matrix

    src = colour.RGB_COLOURSPACES[COLOUR_SPACES[name]]
    dst = colour.RGB_COLOURSPACES[COLOUR_SPACES[DISPLAYS[display][0]]]
    if src.name == dst.name:
        ref = np.eye(3)
    else:
        npm = colour.normalised_primary_matrix
        ref = np.linalg.solve(npm(dst.primaries, dst.whitepoint),
                              npm(src.primaries, src.whitepoint))
        ref[np.abs(ref) < 1e-12] = 0.0
    np.testing.assert_allclose(_display_matrix(name, display), ref, rtol=0, atol=1e-15)


@pytest.mark.parametrize("name", RGB_SPACES)
def test_chromaticities_matrix_is_colour_sciences(name):
    from rendspace_photo.colourspaces import chromaticities_matrix

    dst_cs = colour.RGB_COLOURSPACES[COLOUR_SPACES[name]]
    dst = colour.RGB_Colourspace(name, dst_cs.primaries, dst_cs.whitepoint,
                                 use_derived_matrix_RGB_to_XYZ=True,
                                 use_derived_matrix_XYZ_to_RGB=True)
    for c in [(0.7, 0.3, 0.2, 0.75, 0.14, 0.05, 0.33, 0.34),      # a wide camera-like gamut
              (1, 0, 0, 1, 0, 0, 1 / 3, 1 / 3)]:                  # XYZ primaries, white E
        c = np.asarray(c, np.float64)
        src = colour.RGB_Colourspace("file", c[:6].reshape(3, 2), c[6:],
                                     use_derived_matrix_RGB_to_XYZ=True,
                                     use_derived_matrix_XYZ_to_RGB=True)
        ref = colour.matrix_RGB_to_RGB(src, dst, chromatic_adaptation_transform="Bradford")
        # products of a few 3×3 float64 matrices and one inverse: ~1e-15
        np.testing.assert_allclose(chromaticities_matrix(c, name), ref, rtol=0, atol=1e-14)


def test_tables_are_read_from_the_package_data_on_first_use():
    """Importing the module reads no file; the first use of a table reads its file only, and
    the values are the types the tables had as constants (tuples, dicts of tuples)."""
    import subprocess
    import sys

    code = (
        "import builtins\n"
        "opened = []\n"
        "real_open = builtins.open\n"
        "builtins.open = lambda f, *a, **k: (opened.append(str(f)), real_open(f, *a, **k))[1]\n"
        "from rendspace_photo import colour_data as c\n"
        "def ours():\n"
        "    return [f.rsplit('/', 1)[-1] for f in opened if 'colour_data' in f]\n"
        "assert ours() == [], opened\n"
        "assert type(c.PRIMARIES['sRGB'][0]) is tuple and type(c.BRADFORD) is tuple\n"
        "assert ours() == ['colour_data.json'], opened\n"
        "assert type(c.PLANCKIAN_XY[0]) is tuple and len(c.PLANCKIAN_XY) == c.PLANCKIAN_MIRED[2]\n"
        "c.WHITEPOINTS, c.ILLUMINANTS_XY, c.PLANCKIAN_XY\n"
        "assert ours() == ['colour_data.json', 'colour_data_planckian.npy'], opened\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr[-2000:]
    with pytest.raises(AttributeError, match="no attribute 'NOPE'"):
        colour_data.NOPE  # noqa: B018
    assert set(colour_data.__all__) <= set(dir(colour_data))
