"""The live display encoding against colour-science and the library's own display transform."""
import numpy as np

from rendspace_photo.display import to_display
from rendspace_photo.mix.encode import encode_lut, encode_rgba, srgb_encode


def test_lut_is_the_srgb_transfer_function_of_colour_science():
    import colour

    x = np.linspace(0, 1, 20001)
    np.testing.assert_allclose(srgb_encode(x), colour.cctf_encoding(x, function="sRGB"),
                               atol=1e-12)
    lut = encode_lut()
    assert lut[0] == 0 and lut[-1] == 255 and np.all(np.diff(lut.astype(int)) >= 0)


def test_encode_matches_to_display_within_one_code(rng):
    img = (rng.random((61, 47, 3)) * 1.4 - 0.1).astype(np.float32)
    for display in ("srgb", "display-p3"):
        for ev in (0.0, -1.0):
            from rendspace_photo.display import display_matrix as _display_matrix

            M = _display_matrix("linear-srgb", display) * 2.0 ** ev
            rgba, counts = encode_rgba(img, M)
            enc, rep = to_display(img, colour_space="linear-srgb", display=display, exposure=ev)
            ref = np.round(enc * 255).astype(int)
            assert np.max(np.abs(rgba[:, :, :3].astype(int) - ref)) <= 1
            assert np.all(rgba[:, :, 3] == 255)
            # a pixel over in one channel and under in another counts once in each, as there
            assert counts["over"] == rep.over and counts["under"] == rep.under
            assert counts["nonfinite"] == 0


def test_nonfinite_pixels_are_counted_and_black():
    img = np.full((4, 4, 3), 0.5, np.float32)
    img[1, 2, 0] = np.nan
    img[3, 3, 2] = np.inf
    rgba, counts = encode_rgba(img, np.eye(3))
    assert counts["nonfinite"] == 2
    assert rgba[1, 2, 0] == 0 and rgba[0, 0, 0] == encode_lut()[32768]
