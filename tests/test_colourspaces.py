"""Cached colour conversions equal colour-science's own."""
import numpy as np
import pytest

from rendspace_photo.errors import InputError


@pytest.mark.parametrize("name", ["linear-srgb", "acescg", "linear-rec2020", "linear-p3"])
def test_xy_to_rgb_is_colour_sciences_conversion(name):
    import colour

    from rendspace_photo.colourspaces import colourspace, rgb_to_xyz, xy_to_rgb
    from rendspace_photo.relight.weights import kelvin_xy

    cs = colourspace(name)
    npm = colour.normalised_primary_matrix(cs.primaries, cs.whitepoint)
    for xy in (kelvin_xy(3200), kelvin_xy(6500.5), np.array([0.3127, 0.3290])):
        ref = np.linalg.solve(npm, colour.xy_to_XYZ(xy))
        np.testing.assert_allclose(xy_to_rgb(xy, name), ref, rtol=1e-14, atol=1e-15)
    m = rgb_to_xyz(name)
    m[:] = 0                                    # a copy: the cache cannot be changed from outside
    np.testing.assert_allclose(rgb_to_xyz(name), npm, rtol=0, atol=1e-15)  # a few ulp


def test_kelvin_cache_returns_fresh_arrays():
    from colour import UCS_uv_to_xy
    from colour.temperature import CCT_to_uv_Ohno2013

    from rendspace_photo.relight.weights import kelvin_xy

    a = kelvin_xy(2700)
    a[:] = 0
    # the interpolated Planckian table is within 1e-9 of colour-science (tests/test_colour_data.py)
    np.testing.assert_allclose(kelvin_xy(2700),
                               UCS_uv_to_xy(CCT_to_uv_Ohno2013(np.array([2700.0, 0.0]))),
                               rtol=0, atol=1e-9)


def test_chromaticities_matrix_converts_foreign_primaries_and_keeps_the_working_ones():
    from rendspace_photo.colourspaces import chromaticities_matrix, colourspace, \
        srgb_to_working_matrix

    srgb = list(np.ravel(colourspace("linear-srgb").primaries)) + list(
        colourspace("linear-srgb").whitepoint)
    assert chromaticities_matrix(srgb, "linear-srgb") is None
    # sRGB-tagged frames into ACEScg: the same matrix as every other sRGB input (RAW, 8-bit)
    np.testing.assert_allclose(chromaticities_matrix(srgb, "acescg"),
                               srgb_to_working_matrix("acescg"), atol=1e-9)
    m = chromaticities_matrix((1, 0, 0, 1, 0, 0, 1 / 3, 1 / 3), "linear-srgb")
    np.testing.assert_allclose(m @ np.ones(3), 1.0, atol=1e-9)     # white E → D65 white


@pytest.mark.parametrize("bad", [(1, 0, 0, 1, 0, 0, 0.3), (0.3, 0.3) * 4,
                                 (1, 0, 0, 1, 0, 0, 0.3, float("nan"))])
def test_chromaticities_matrix_refuses_malformed_attributes(bad):
    from rendspace_photo.colourspaces import chromaticities_matrix

    with pytest.raises(InputError):
        chromaticities_matrix(bad, "linear-srgb")
