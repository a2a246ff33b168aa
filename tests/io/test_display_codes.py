"""io.display_codes: the fused 8-bit display encoding equals the float64 formula, exactly."""
import numpy as np
import pytest

from rendspace_photo.display import display_matrix, to_display
from rendspace_photo.errors import InputError, NonFiniteError
from rendspace_photo.io.display_codes import code_boundaries, display_codes, srgb_encode


def _reference(img, colour_space="linear-srgb", display="srgb", exposure=0.0):
    """round(255 · encode(clip(M · rgb))) with the matrix product in float32, as the kernel."""
    M = (display_matrix(colour_space, display) * 2.0 ** exposure).astype(np.float32)
    lin = (img.reshape(-1, 3).astype(np.float32) @ M.T).astype(np.float64)
    return np.round(255.0 * srgb_encode(lin)).astype(np.uint8).reshape(img.shape)


@pytest.fixture(params=["numpy", "kernel"])
def path(request, monkeypatch):
    """Both encoders: numpy (images of ≤ SMALL_PIXELS) and the compiled pass (larger ones)."""
    from rendspace_photo.io import display_codes as dc

    if request.param == "kernel":
        monkeypatch.setattr(dc, "SMALL_PIXELS", -1)
    return request.param


def test_both_encoders_give_the_same_codes_and_counts(rng, path):
    from rendspace_photo.io.display_codes import encode_into

    _, edges = code_boundaries()
    e = edges[1:256]
    v = np.concatenate([rng.uniform(-0.5, 1.5, 3 * 4000).astype(np.float32), e,
                        np.nextafter(e, np.float32(-1)), [np.nan, np.inf, -np.inf, 0.0, 1.0]])
    px = np.ascontiguousarray(np.resize(v, (len(v) // 3 + 1) * 3).reshape(-1, 3), np.float32)
    M = np.array([[0.9, 0.1, 0.0], [0.05, 0.9, 0.05], [0.0, 0.1, 0.9]], np.float32)
    a = np.zeros((len(px), 4), np.uint8)
    got = encode_into(px, M, a, compiled=path == "kernel")
    from rendspace_photo.io.display_codes import _encode_numpy
    b = np.zeros_like(a)
    ref = _encode_numpy(px, M, edges, b)
    np.testing.assert_array_equal(a, b)
    assert got == ref and ref[2] > 0 and a[:, 3].min() == 255


def test_codes_equal_the_formula(rng, path):
    img = rng.uniform(-0.2, 1.3, (64, 96, 3)).astype(np.float32)
    img[0, :10] = rng.uniform(0, 0.004, (10, 3))       # the linear segment of the curve
    codes, rep = display_codes(img, colour_space="linear-srgb")
    np.testing.assert_array_equal(codes, _reference(img))
    _, ref = to_display(img, colour_space="linear-srgb")
    assert rep == ref


@pytest.mark.parametrize("cs,display,ev", [("linear-p3", "srgb", 0.0),
                                           ("acescg", "display-p3", -1.5)])
def test_codes_other_spaces_and_exposure(rng, cs, display, ev):
    img = rng.uniform(0, 1.0, (32, 32, 3)).astype(np.float32)
    codes, rep = display_codes(img, colour_space=cs, display=display, exposure=ev)
    np.testing.assert_array_equal(codes, _reference(img, cs, display, ev))
    _, ref = to_display(img, colour_space=cs, display=display, exposure=ev)
    assert (rep.over, rep.under) == (ref.over, ref.under)


def test_every_code_boundary_and_its_neighbour(path):
    """At each float32 where the code steps, and one ulp below, the code is the formula's."""
    _, edges = code_boundaries()
    e = edges[1:256]
    for v in (e, np.nextafter(e, np.float32(-1)), np.nextafter(e, np.float32(2))):
        img = np.repeat(v[:, None, None], 3, axis=2).astype(np.float32)
        codes, _ = display_codes(img, colour_space="linear-srgb")
        np.testing.assert_array_equal(codes, _reference(img))
    below = np.repeat(np.nextafter(e, np.float32(-1))[:, None, None], 3, axis=2)
    codes, _ = display_codes(below, colour_space="linear-srgb")
    np.testing.assert_array_equal(codes[:, 0, 0], np.arange(255))  # one below code k is k − 1


def test_non_finite_refused_and_bad_shapes(rng):
    img = rng.uniform(0, 1, (8, 8, 3)).astype(np.float32)
    img[3, 4, 1] = np.nan
    with pytest.raises(NonFiniteError, match="in 1 pixel"):
        display_codes(img, colour_space="linear-srgb")
    with pytest.raises(InputError, match="3 bands"):
        display_codes(np.zeros((4, 4, 2), np.float32), colour_space="linear-srgb")
    with pytest.raises(InputError, match="primaries"):
        display_codes(np.zeros((4, 4, 3), np.float32), colour_space="camera")
    with pytest.raises(InputError, match="uint8"):
        display_codes(np.zeros((4, 4, 3), np.float32), colour_space="linear-srgb",
                      out=np.zeros((4, 4, 3), np.uint16))


def test_write_codes_refuses_mismatched_codes(tmp_path):
    from rendspace_photo.io.images import write_codes

    with pytest.raises(InputError, match="uint8"):
        write_codes(tmp_path / "a.png", np.zeros((4, 4, 3), np.uint16))
    with pytest.raises(InputError, match="uint16"):
        write_codes(tmp_path / "a.tif", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(InputError):
        write_codes(tmp_path / "a.exr", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(InputError, match="unknown display"):
        write_codes(tmp_path / "a.png", np.zeros((4, 4, 3), np.uint8), display="hdr")
    assert not list(tmp_path.iterdir())
