"""Reading linear frames and writing relit images through OpenImageIO."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo.io import oiio_files

from rendspace_photo import InputError
from rendspace_photo.errors import FormatError, OutputExistsError
from rendspace_photo.io import images as images_mod
from rendspace_photo.io.images import read_linear, write_image
from tests.helpers import HALF_REL, write_exr

H, W = 8, 12


def no_partials(d):
    return not [p for p in d.iterdir() if ".partial" in p.name]


def _oiio_write(path, arr, fmt, channels=None):
    import OpenImageIO as oiio

    arr = np.ascontiguousarray(arr)
    spec = oiio.ImageSpec(arr.shape[1], arr.shape[0], arr.shape[2], fmt)
    if channels is not None:
        spec.channelnames = tuple(channels)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec), oiio.geterror()
    assert out.write_image(arr)
    out.close()
    return path


def _read(path):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    assert inp is not None, oiio.geterror()
    spec = inp.spec()
    data = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, spec.format))
    inp.close()
    return data.reshape(spec.height, spec.width, spec.nchannels), spec


# --- read_linear -----------------------------------------------------------------------------
def test_read_float_exr(tmp_path, rng):
    img = rng.normal(0, 10, (H, W, 3)).astype(np.float32)
    got, info = read_linear(write_exr(tmp_path / "a.exr", img))
    assert got.dtype == np.float32 and got.shape == (H, W, 3) and got.flags.c_contiguous
    np.testing.assert_array_equal(got, img)
    assert info["format"] == "openexr" and info["pixel_type"] == "float"
    assert info["channels"] == ["R", "G", "B"] and info["path"] == str(tmp_path / "a.exr")


def test_read_half_exr(tmp_path, rng):
    img = rng.uniform(0.01, 100, (H, W, 3)).astype(np.float32)
    got, info = read_linear(write_exr(tmp_path / "h.exr", img, pixel="half"))
    assert info["pixel_type"] == "half" and got.dtype == np.float32
    np.testing.assert_array_equal(got, img.astype(np.float16).astype(np.float32))
    assert (np.abs(got - img) / img).max() <= HALF_REL


def test_read_rgba_ignores_alpha_and_reorders(tmp_path, rng):
    img = rng.uniform(0, 1, (H, W, 4)).astype(np.float32)
    p = write_exr(tmp_path / "bgra.exr", img, channels=["B", "G", "R", "A"])
    got, info = read_linear(p)
    assert info["channels"] == ["R", "G", "B"]
    # EXR stores channels sorted by name; read_linear picks R, G, B by name
    np.testing.assert_array_equal(got, img[:, :, [2, 1, 0]])


def test_read_single_channel(tmp_path, rng):
    img = rng.uniform(0, 1, (H, W, 1)).astype(np.float32)
    got, info = read_linear(write_exr(tmp_path / "y.exr", img, channels=["Y"]))
    assert got.shape == (H, W, 1) and info["channels"] == ["Y"]
    np.testing.assert_array_equal(got, img)


def test_read_float_tiff(tmp_path, rng):
    import OpenImageIO as oiio

    img = rng.uniform(0, 4, (H, W, 3)).astype(np.float32)
    got, info = read_linear(_oiio_write(tmp_path / "f.tif", img, oiio.FLOAT))
    assert info["format"] == "tiff"
    np.testing.assert_array_equal(got, img)


@pytest.mark.parametrize("ext,fmt", [(".png", "UINT8"), (".tif", "UINT16"), (".tif", "UINT8")])
def test_read_refuses_integer_files(tmp_path, ext, fmt):
    import OpenImageIO as oiio

    dtype = np.uint8 if fmt == "UINT8" else np.uint16
    p = _oiio_write(tmp_path / f"i{ext}", np.ones((H, W, 3), dtype), getattr(oiio, fmt))
    with pytest.raises(FormatError, match="integer"):
        read_linear(p)


def test_read_refuses_multilayer(tmp_path, rng):
    p = write_exr(tmp_path / "ml.exr", rng.uniform(0, 1, (H, W, 6)),
                  channels=["key.R", "key.G", "key.B", "fill.R", "fill.G", "fill.B"])
    with pytest.raises(FormatError, match="multi-layer"):
        read_linear(p)


@pytest.mark.parametrize("kind,match", [("missing", "does not exist"),
                                        ("directory", "is a directory"),
                                        ("text", "cannot read"),
                                        ("empty", "cannot read"),
                                        ("truncated", "trunc")])
def test_read_bad_files(tmp_path, rng, kind, match):
    p = tmp_path / "trunc.exr"
    if kind == "directory":
        p.mkdir()
    elif kind == "text":
        p.write_text("this is not an image\n")
    elif kind == "empty":
        p.write_bytes(b"")
    elif kind == "truncated":
        write_exr(p, rng.uniform(0, 1, (24, 32, 3)))
        data = p.read_bytes()
        p.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError, match=match):
        read_linear(p)


def test_read_does_not_modify_input(tmp_path, rng):
    from tests.helpers import sha

    p = write_exr(tmp_path / "a.exr", rng.uniform(0, 1, (H, W, 3)))
    before = sha(p)
    read_linear(p)
    assert sha(p) == before


# --- write_image: EXR ------------------------------------------------------------------------
def test_write_float_exr(tmp_path, rng):
    img = rng.normal(0, 100, (H, W, 3)).astype(np.float32)
    p = tmp_path / "o.exr"
    rep = write_image(p, img, colour_space="linear-srgb", metadata={"rendspace/source": "x"})
    assert rep == {"path": str(p), "format": "exr", "width": W, "height": H, "linear": True,
                   "pixel_type": "float"}
    data, spec = _read(p)
    assert str(spec.format) == "float" and list(spec.channelnames) == ["R", "G", "B"]
    np.testing.assert_array_equal(data, img)
    assert spec.getattribute("rendspace/source") == "x"
    assert spec.getattribute("rendspace/colour_space") == "linear-srgb"
    assert spec.getattribute("rendspace/linear") == "true"
    assert spec.getattribute("chromaticities") is not None
    assert no_partials(tmp_path)


def test_write_half_exr(tmp_path, rng):
    img = rng.uniform(0.01, 1000, (H, W, 3)).astype(np.float32)
    p = tmp_path / "o.exr"
    assert write_image(p, img, colour_space="linear-srgb", half=True)["pixel_type"] == "half"
    data, spec = _read(p)
    assert str(spec.format) == "half"
    assert (np.abs(data.astype(np.float64) - img) / img).max() <= HALF_REL


def test_write_half_overflow(tmp_path):
    img = np.full((H, W, 3), 7e4, np.float32)
    with pytest.raises(InputError, match="half-float maximum"):
        write_image(tmp_path / "o.exr", img, colour_space="linear-srgb", half=True)
    assert list(tmp_path.iterdir()) == []


def test_write_spectral_exr_band_names(tmp_path, rng):
    img = rng.uniform(0, 1, (H, W, 5)).astype(np.float32)
    p = tmp_path / "s.exr"
    write_image(p, img, colour_space="spectral", bands=["w1", "w2", "w3", "w4", "w5"])
    data, spec = _read(p)
    assert sorted(spec.channelnames) == ["w1", "w2", "w3", "w4", "w5"]
    assert spec.getattribute("chromaticities") is None
    p2 = tmp_path / "s2.exr"
    write_image(p2, img, colour_space="spectral")
    assert sorted(_read(p2)[1].channelnames) == ["b0", "b1", "b2", "b3", "b4"]


def test_write_2d_image(tmp_path, rng):
    img = rng.uniform(0, 1, (H, W)).astype(np.float32)
    write_image(tmp_path / "g.exr", img, colour_space="spectral")
    data, spec = _read(tmp_path / "g.exr")
    assert spec.nchannels == 1
    np.testing.assert_array_equal(data[:, :, 0], img)


# --- write_image: display files --------------------------------------------------------------
@pytest.mark.parametrize("ext,dtype,bits", [(".png", np.uint8, 8), (".tif", np.uint16, 16),
                                            (".tiff", np.uint16, 16), (".jpg", np.uint8, 8),
                                            (".jpeg", np.uint8, 8)])
def test_write_display_formats(tmp_path, ext, dtype, bits):
    import colour

    ramp = np.linspace(0, 1, H * W * 3, dtype=np.float32).reshape(H, W, 3)
    p = tmp_path / f"o{ext}"
    rep = write_image(p, ramp, colour_space="linear-srgb")
    assert rep["linear"] is False and rep["bits"] == bits and rep["display"] == "srgb"
    assert rep["clipped"]["over"] == 0 and rep["clipped"]["under"] == 0
    data, spec = _read(p)
    assert data.dtype == dtype and spec.nchannels == 3
    top = np.iinfo(dtype).max
    ref = np.round(np.asarray(colour.cctf_encoding(ramp, function="sRGB")) * top)
    diff = np.abs(data.astype(np.float64) - ref)
    if ext in (".jpg", ".jpeg"):
        assert diff.mean() < 3
    else:
        assert diff.max() <= 1


def test_write_display_clip_report(tmp_path):
    img = np.full((H, W, 3), 0.5, np.float32)
    img[0, :3] = [2.0, 0.5, 0.5]     # 3 pixels over
    img[1, :2] = [0.5, -0.1, 0.5]    # 2 pixels under
    img[2, 0] = [2.0, -1.0, 0.5]     # 1 pixel both
    rep = write_image(tmp_path / "o.png", img, colour_space="linear-srgb")
    c = rep["clipped"]
    assert (c["pixels"], c["over"], c["under"]) == (H * W, 4, 3)
    assert c["over_fraction"] == pytest.approx(4 / (H * W))
    data, _ = _read(tmp_path / "o.png")
    assert tuple(data[0, 0]) == (255, 188, 188) and data[1, 0, 1] == 0


@pytest.mark.parametrize("cs", ["spectral", "camera"])
def test_write_display_refused_without_primaries(tmp_path, cs):
    with pytest.raises(InputError, match="primaries"):
        write_image(tmp_path / "o.png", np.ones((H, W, 3), np.float32), colour_space=cs)
    assert list(tmp_path.iterdir()) == []


def test_write_display_needs_three_bands(tmp_path):
    with pytest.raises(InputError, match="3 bands"):
        write_image(tmp_path / "o.png", np.ones((H, W, 5), np.float32), colour_space="spectral")
    assert list(tmp_path.iterdir()) == []


# --- write_image: contract -------------------------------------------------------------------
@pytest.mark.parametrize("name", ["o.bmp", "o", "o.exr.txt", "o.hdr"])
def test_write_unknown_extension(tmp_path, name):
    with pytest.raises(InputError, match="unknown output format"):
        write_image(tmp_path / name, np.ones((H, W, 3), np.float32), colour_space="linear-srgb")
    assert list(tmp_path.iterdir()) == []


def test_write_existing_needs_force(tmp_path):
    p = tmp_path / "o.exr"
    p.write_bytes(b"keep")
    img = np.ones((H, W, 3), np.float32)
    with pytest.raises(OutputExistsError):
        write_image(p, img, colour_space="linear-srgb")
    assert p.read_bytes() == b"keep"
    write_image(p, img, colour_space="linear-srgb", force=True)
    np.testing.assert_array_equal(_read(p)[0], img)
    assert no_partials(tmp_path)


def test_write_missing_directory(tmp_path):
    with pytest.raises(InputError, match="does not exist"):
        write_image(tmp_path / "no" / "o.exr", np.ones((H, W, 3), np.float32),
                    colour_space="linear-srgb")


def test_failed_write_leaves_nothing(tmp_path, monkeypatch):
    import types

    import OpenImageIO as oiio

    class Failing:
        def __init__(self, real):
            self.real = real

        def open(self, *a):
            return self.real.open(*a)

        def write_image(self, data):
            return False

        def geterror(self):
            return "simulated"

        def close(self):
            return self.real.close()

    fake = types.SimpleNamespace(
        HALF=oiio.HALF, FLOAT=oiio.FLOAT, UINT8=oiio.UINT8, UINT16=oiio.UINT16,
        ImageSpec=oiio.ImageSpec, geterror=oiio.geterror,
        ImageOutput=types.SimpleNamespace(create=lambda p: Failing(oiio.ImageOutput.create(p))))
    monkeypatch.setattr(images_mod, "_oiio", lambda: fake)
    monkeypatch.setattr(oiio_files, "_oiio", lambda: fake)  # the writer
    for name in ("o.exr", "o.png"):
        with pytest.raises(OSError, match="simulated"):
            write_image(tmp_path / name, np.ones((H, W, 3), np.float32),
                        colour_space="linear-srgb")
    assert list(tmp_path.iterdir()) == []
