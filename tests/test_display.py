"""Display encoding: sRGB/Display P3 transfer, gamut conversion, clip report, refusals."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo import InputError
from rendspace_photo.display import DISPLAYS, ClipReport, to_display

H, W = 8, 12


def test_srgb_encoding_equals_colour(rng):
    import colour

    img = rng.uniform(0, 1, (H, W, 3)).astype(np.float32)
    img[0, 0] = [0.0, 0.0031308, 1.0]  # black, the linear/power joint, white
    enc, rep = to_display(img, colour_space="linear-srgb")
    assert enc.dtype == np.float32 and enc.shape == (H, W, 3)
    np.testing.assert_allclose(enc, colour.cctf_encoding(img.astype(np.float64), function="sRGB"),
                               rtol=1e-6, atol=1e-7)
    assert tuple(enc[0, 0]) == pytest.approx((0.0, 0.0031308 * 12.92, 1.0), abs=1e-6)
    assert rep == ClipReport(pixels=H * W, over=0, under=0, over_fraction=0.0,
                             under_fraction=0.0)


def test_exposure_is_applied_before_clipping(rng):
    import colour

    img = rng.uniform(0, 0.4, (H, W, 3)).astype(np.float32)
    enc, rep = to_display(img, colour_space="linear-srgb", exposure=1.0)
    np.testing.assert_allclose(enc, colour.cctf_encoding(2.0 * img, function="sRGB"), rtol=1e-6)
    assert rep.over == 0
    enc, rep = to_display(img + 0.3, colour_space="linear-srgb", exposure=2.0)
    assert rep.over == H * W and np.all(enc == 1.0)


def test_clip_report_counts_pixels_over_and_under():
    img = np.full((H, W, 3), 0.25, np.float32)
    img[0, 0] = [1.5, 0.2, 0.2]      # over
    img[0, 1] = [1.01, 1.2, 3.0]     # over (one pixel, three channels)
    img[1, 0] = [0.2, -0.01, 0.2]    # under
    img[1, 1] = [2.0, -1.0, 0.5]     # both
    img[2, 2] = [1.0, 1.0, 0.0]      # at the limits: neither
    enc, rep = to_display(img, colour_space="linear-srgb")
    assert (rep.pixels, rep.over, rep.under) == (H * W, 3, 2)
    assert rep.over_fraction == pytest.approx(3 / (H * W))
    assert rep.under_fraction == pytest.approx(2 / (H * W))
    assert rep.to_json() == {"pixels": H * W, "over": 3, "under": 2,
                             "over_fraction": rep.over_fraction,
                             "under_fraction": rep.under_fraction}
    assert enc.min() >= 0.0 and enc.max() <= 1.0
    import colour

    half_code = float(colour.cctf_encoding(0.5, function="sRGB"))
    assert tuple(enc[1, 1]) == pytest.approx((1.0, 0.0, half_code), abs=1e-6)
    assert enc[0, 0, 0] == 1.0 and enc[1, 0, 1] == 0.0


def test_srgb_white_stays_white_in_p3():
    img = np.ones((H, W, 3), np.float32)
    enc, rep = to_display(img, colour_space="linear-srgb", display="display-p3")
    np.testing.assert_allclose(enc, 1.0, atol=1e-6)
    assert rep.over == 0 and rep.under == 0
    grey = np.full((H, W, 3), 0.18, np.float32)
    enc, _ = to_display(grey, colour_space="linear-srgb", display="display-p3")
    np.testing.assert_allclose(enc, np.broadcast_to(enc[..., :1], enc.shape), atol=1e-6)


def test_p3_conversion_matches_colour():
    import colour

    rgb = np.array([[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [0.2, 0.5, 0.7]]],
                   np.float32)
    enc, rep = to_display(rgb, colour_space="linear-srgb", display="display-p3")
    # colour-science's own conversion with matrices derived from the primaries (its stock sRGB
    # XYZ→RGB matrix is the rounded IEC one, off by ~4e-5)
    src, dst = (colour.RGB_COLOURSPACES[n].copy() for n in ("sRGB", "Display P3"))
    for cs in (src, dst):
        cs.use_derived_transformation_matrices(True)
    ref = colour.RGB_to_RGB(rgb.astype(np.float64), src, dst, chromatic_adaptation_transform=None)
    assert rep.over == 0 and rep.under == 0  # sRGB lies inside P3
    np.testing.assert_allclose(enc, colour.cctf_encoding(np.clip(ref, 0, 1), function="sRGB"),
                               atol=1e-6)
    assert enc[0, 0, 0] < 1.0  # sRGB red is not P3's red
    assert tuple(enc[0, 2]) == (0.0, 0.0, pytest.approx(float(enc[0, 2, 2])))  # shared blue


def test_p3_green_is_out_of_srgb_gamut():
    img = np.zeros((1, 2, 3), np.float32)
    img[0, 0] = [0.0, 1.0, 0.0]
    img[0, 1] = [0.5, 0.5, 0.5]
    enc, rep = to_display(img, colour_space="linear-p3", display="srgb")
    assert rep.under == 1 and rep.over == 1  # R and B go negative, G above 1
    np.testing.assert_allclose(enc[0, 1], np.full(3, enc[0, 1, 0]), atol=1e-6)


@pytest.mark.parametrize("cs", ["spectral", "camera"])
@pytest.mark.parametrize("display", list(DISPLAYS))
def test_spaces_without_primaries_refused(cs, display):
    with pytest.raises(InputError, match="primaries"):
        to_display(np.ones((H, W, 3), np.float32), colour_space=cs, display=display)


@pytest.mark.parametrize("shape", [(H, W, 5), (H, W, 1), (H, W), (2, H, W, 3)])
def test_three_bands_needed(shape):
    with pytest.raises(InputError, match="3 bands"):
        to_display(np.ones(shape, np.float32), colour_space="linear-srgb")


def test_unknown_display_and_colour_space():
    img = np.ones((H, W, 3), np.float32)
    with pytest.raises(InputError, match="unknown display 'cmyk'"):
        to_display(img, colour_space="linear-srgb", display="cmyk")
    with pytest.raises(InputError, match="unknown colour space"):
        to_display(img, colour_space="sRGB")
