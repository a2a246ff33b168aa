"""The rendering-space file: round trips (float exact, half bounded), metadata, layout, failures."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.io import writer

from rendspace_photo import InputError, LightInfo, RenderingSpace, load_space, save_space
from rendspace_photo.errors import FormatError, OutputExistsError, RendspaceWarning
from rendspace_photo.io.store import FORMAT_VERSION, HEADER_KEY, read_header
from tests.helpers import HALF_REL, sha, write_exr

H, W = 8, 12
NAMES = ["zeta", "alpha", "mid"]  # not alphabetical: EXR sorts channels, the header keeps order


def no_partials(d):
    return not [p for p in d.iterdir() if ".partial" in p.name]


@pytest.fixture
def rich_space(rng):
    imgs = rng.normal(0.0, 3.0, (3, H, W, 3)).astype(np.float32)
    imgs[0, 0, 0] = [1e-40, -0.0, 3.4e38]  # subnormal, negative zero, near float32 max
    lights = [LightInfo(kind="sun", direction=(0.3, -0.4, 0.8), time="2024-06-21T14:30:00+02:00",
                        extra={"ev": -2, "file": "sun.exr"}),
              LightInfo(kind="light", extra={"power_w": 60}),
              LightInfo(kind="ambient")]
    return RenderingSpace(imgs, NAMES, lights=lights, colour_space="acescg",
                          bands=["red", "green", "blue"],
                          provenance={"ingest": "test", "camera": {"model": "X", "iso": 100}})


def test_float_round_trip_bit_exact_with_metadata(tmp_path, rich_space):
    p = tmp_path / "s.exr"
    rep = save_space(rich_space, p, storage="float")
    assert rep["path"] == str(p) and rep["storage"] == "float" and "half" not in rep
    assert rep["bytes"] == p.stat().st_size > 0
    back = load_space(p)
    assert back.names == tuple(NAMES)
    assert back.images.dtype == np.float32 and back.storage == "float"
    np.testing.assert_array_equal(back.images.view(np.uint32), rich_space.images.view(np.uint32))
    assert back.lights == rich_space.lights
    assert back.kinds == ("sun", "light", "ambient")
    assert back.lights[0].direction == rich_space.lights[0].direction
    assert back.lights[0].time == "2024-06-21T14:30:00+02:00"
    assert back.lights[0].extra == {"ev": -2, "file": "sun.exr"}
    assert back.provenance == rich_space.provenance
    assert back.colour_space == "acescg"
    assert back.bands == ("red", "green", "blue")
    assert no_partials(tmp_path)


def test_method_save_equals_function(tmp_path, rich_space):
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    save_space(rich_space, a, storage="float")
    save_space(rich_space, b, storage="float")
    np.testing.assert_array_equal(load_space(a).images, load_space(b).images)


def test_header(tmp_path, rich_space):
    p = tmp_path / "s.exr"
    save_space(rich_space, p, storage="float")
    meta = read_header(p)
    assert meta["format"] == "rendspace-space" and meta["version"] == FORMAT_VERSION
    assert meta["names"] == NAMES and meta["storage"] == "float" and meta["linear"] is True
    assert meta["channels"] == [f"{n}.{b}" for n in NAMES for b in ("red", "green", "blue")]


def test_half_round_trip_within_bound(tmp_path, rng):
    imgs = rng.uniform(2.0 ** -10, 1000.0, (3, H, W, 3)).astype(np.float32)
    imgs[1] *= -1  # negative values round the same way
    sp = RenderingSpace(imgs, NAMES)
    p = tmp_path / "h.exr"
    rep = save_space(sp, p)  # half is the default
    assert rep["storage"] == "half"
    h = rep["half"]
    assert h["relative_error_bound"] == HALF_REL
    assert 0 < h["max_relative_error"] <= HALF_REL
    assert h["values_flushed_to_zero"] == 0
    back = load_space(p)
    assert back.images.dtype == np.float16 and back.storage == "half"
    assert back.names == tuple(NAMES)
    rel = np.abs(back.images.astype(np.float64) - imgs) / np.abs(imgs)
    assert rel.max() <= HALF_REL
    assert rel.max() == pytest.approx(h["max_relative_error"], rel=1e-6)
    # the stored values are exactly numpy's round-to-nearest float16
    np.testing.assert_array_equal(back.images, imgs.astype(np.float16))


def test_half_small_values_reported(tmp_path):
    imgs = np.full((1, H, W, 3), 2.0 ** -20, np.float32)
    imgs[0, 0, 0, 0] = 1e-30  # flushes to zero in half
    rep = save_space(RenderingSpace(imgs, ["a"]), tmp_path / "s.exr")
    h = rep["half"]
    assert h["values_flushed_to_zero"] == 1
    assert 0 < h["max_abs_error_below_2^-14"] <= 2.0 ** -25


def test_half_space_saved_again_is_lossless(tmp_path, rng):
    imgs = rng.uniform(0.01, 10, (2, H, W, 3)).astype(np.float16)
    save_space(RenderingSpace(imgs, ["a", "b"]), tmp_path / "h.exr")
    np.testing.assert_array_equal(load_space(tmp_path / "h.exr").images, imgs)


def test_half_overflow_raises_with_float_hint(tmp_path, rng):
    imgs = rng.uniform(0, 1, (2, H, W, 3)).astype(np.float32)
    imgs[1, 3, 4, 2] = 1e5
    sp = RenderingSpace(imgs, ["a", "b"])
    p = tmp_path / "s.exr"
    with pytest.raises(InputError, match="float") as ei:
        save_space(sp, p)
    assert "65504" in str(ei.value)
    assert not p.exists() and no_partials(tmp_path)
    save_space(sp, p, storage="float")  # the hint works
    assert load_space(p).images.max() == pytest.approx(1e5)


def test_spectral_round_trip(tmp_path, rng):
    imgs = rng.uniform(0, 5, (2, H, W, 5)).astype(np.float32)
    bands = ["w450", "w500", "w550", "w600", "w650"]
    sp = RenderingSpace(imgs, ["sky", "lamp"], bands=bands)
    assert sp.colour_space == "spectral"
    p = tmp_path / "spec.exr"
    save_space(sp, p, storage="float")
    back = load_space(p)
    assert back.bands == tuple(bands) and back.colour_space == "spectral" and back.n_bands == 5
    np.testing.assert_array_equal(back.images, imgs)
    save_space(sp, tmp_path / "spech.exr")
    backh = load_space(tmp_path / "spech.exr")
    assert (np.abs(backh.images.astype(np.float64) - imgs) / imgs).max() <= HALF_REL


def test_single_band_round_trip(tmp_path, rng):
    imgs = rng.uniform(0.1, 2, (2, H, W, 1)).astype(np.float32)
    sp = RenderingSpace(imgs, ["a", "b"], bands=["Y"], colour_space="spectral")
    save_space(sp, tmp_path / "y.exr", storage="float")
    np.testing.assert_array_equal(load_space(tmp_path / "y.exr").images, imgs)


def test_readable_as_plain_layers(tmp_path, rich_space):
    import OpenImageIO as oiio

    sp = RenderingSpace(np.ascontiguousarray(rich_space.images), NAMES)  # R, G, B bands
    p = tmp_path / "s.exr"
    save_space(sp, p, storage="float")
    inp = oiio.ImageInput.open(str(p))
    assert inp is not None
    spec = inp.spec()
    assert inp.format_name() == "openexr"
    chans = list(spec.channelnames)
    assert sorted(chans) == sorted(f"{n}.{b}" for n in NAMES for b in "RGB")
    data = np.asarray(inp.read_image(0, 0, 0, spec.nchannels, "float")).reshape(H, W, -1)
    inp.close()
    for i, n in enumerate(NAMES):
        for c, b in enumerate("RGB"):
            np.testing.assert_array_equal(data[:, :, chans.index(f"{n}.{b}")],
                                          sp.images[i, :, :, c])
    # standard chromaticities for an RGB space with known primaries
    assert spec.getattribute("chromaticities") is not None
    buf = oiio.ImageBuf(str(p))
    assert buf.nchannels == 9 and not buf.has_error


def test_plain_exr_is_not_a_space(tmp_path, rng):
    p = write_exr(tmp_path / "plain.exr", rng.uniform(0, 1, (H, W, 3)))
    with pytest.raises(FormatError, match="not a rendering space"):
        load_space(p)
    with pytest.raises(FormatError, match="not a rendering space"):
        read_header(p)


def _exr_with_header(path, header_value, channels=("a.R", "a.G", "a.B")):
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(W, H, len(channels), oiio.FLOAT)
    spec.channelnames = tuple(channels)
    spec.attribute(HEADER_KEY, header_value)
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec)
    assert out.write_image(np.ones((H, W, len(channels)), np.float32))
    out.close()
    return path


def _good_header(**over):
    meta = {"format": "rendspace-space", "version": FORMAT_VERSION, "names": ["a"],
            "bands": ["R", "G", "B"], "lights": [{"kind": "light"}],
            "colour_space": "linear-srgb", "storage": "float"}
    meta.update(over)
    return {k: v for k, v in meta.items() if v is not None}


@pytest.mark.parametrize("value,match", [
    ("{not json", "corrupt"),
    (json.dumps([1, 2]), "not a rendspace space"),
    (json.dumps(_good_header(format="other")), "not a rendspace space"),
    (json.dumps(_good_header(version=99)), "version 99"),
    (json.dumps(_good_header(names=None)), "lacks 'names'"),
    (json.dumps(_good_header(names=["a", "b"], lights=[{}, {}])), "b.R"),
])
def test_bad_headers(tmp_path, value, match):
    p = _exr_with_header(tmp_path / "h.exr", value)
    with pytest.raises(FormatError, match=match):
        load_space(p)


def test_good_handmade_header_loads(tmp_path):
    p = _exr_with_header(tmp_path / "h.exr", json.dumps(_good_header()))
    sp = load_space(p)
    assert sp.names == ("a",) and np.all(sp.images == 1)


def test_nonfinite_in_file(tmp_path, rng):
    imgs = rng.uniform(0, 1, (2, H, W, 3)).astype(np.float32)
    imgs[1, 0, 0, 0] = np.nan
    src = RenderingSpace(imgs, ["a", "b"], allow_nonfinite=True)
    assert src.nonfinite_count == 1
    # write a file that does hold a NaN, bypassing validation of the space
    import OpenImageIO as oiio

    p = tmp_path / "nan.exr"
    save_space(src, p, storage="float")
    buf = oiio.ImageBuf(str(p))
    buf.setpixel(0, 0, [float("nan")] * 6)
    buf.write(str(tmp_path / "nan2.exr"))
    with pytest.raises(InputError, match="NaN"):
        load_space(tmp_path / "nan2.exr", lazy=False)
    assert load_space(tmp_path / "nan2.exr", allow_nonfinite=True,
                      lazy=False).nonfinite_count == 6
    # opened lazily: the header is fine, the NaN is found when the rows holding it are read
    lazy = load_space(tmp_path / "nan2.exr")
    with pytest.raises(InputError, match="NaN"):
        lazy.basis.read_rows(0, 1)
    with pytest.raises(InputError, match="NaN"):
        lazy.images
    assert np.isfinite(lazy.basis.read_rows(1, H)).all()     # rows without one read fine
    kept = load_space(tmp_path / "nan2.exr", allow_nonfinite=True)
    assert kept.basis.read_rows(0, 1)[:, 0, 0].tolist() == [[0.0] * 3] * 2


@pytest.mark.parametrize("kind", ["missing", "directory", "text", "truncated"])
def test_unreadable_files(tmp_path, rng, kind):
    p = tmp_path / "x.exr"
    if kind == "directory":
        p.mkdir()
    elif kind == "text":
        p.write_text("hello")
    elif kind == "truncated":
        save_space(RenderingSpace(rng.uniform(0, 1, (2, 32, 24, 3)).astype(np.float32),
                                  ["a", "b"]), p, storage="float")
        data = p.read_bytes()
        p.write_bytes(data[: len(data) // 2])
    with pytest.raises(FormatError):
        load_space(p)


def test_save_refuses_existing_without_force(tmp_path, rich_space):
    p = tmp_path / "s.exr"
    p.write_bytes(b"precious")
    with pytest.raises(OutputExistsError, match="exists"):
        save_space(rich_space, p, storage="float")
    assert p.read_bytes() == b"precious"
    save_space(rich_space, p, storage="float", force=True)
    assert load_space(p).names == tuple(NAMES)
    assert no_partials(tmp_path)


def test_save_validates_arguments(tmp_path, rich_space):
    with pytest.raises(InputError, match="storage"):
        save_space(rich_space, tmp_path / "s.exr", storage="double")
    with pytest.raises(InputError, match=r"\.exr"):
        save_space(rich_space, tmp_path / "s.tif")
    with pytest.raises(InputError, match="does not exist"):
        save_space(rich_space, tmp_path / "nodir" / "s.exr", storage="float")
    assert list(tmp_path.iterdir()) == []


class _FailingOutput:
    """Wraps a real ImageOutput: the file is opened (so a partial exists), then writing fails."""

    def __init__(self, real, mode):
        self.real, self.mode = real, mode

    def open(self, *a):
        return self.real.open(*a)

    def write_scanlines(self, y0, y1, z, data):
        self.real.write_scanlines(y0, y0 + 1, z, np.ascontiguousarray(data[:1]))  # some bytes
        if self.mode == "raise":
            raise RuntimeError("disk on fire")
        return False

    def geterror(self):
        return "simulated failure"

    def close(self):
        return self.real.close()


@pytest.mark.parametrize("mode", ["raise", "false"])
def test_failed_save_leaves_no_partial_file(tmp_path, rich_space, monkeypatch, mode):
    import types

    import OpenImageIO as oiio

    seen = []

    def create(path):
        seen.append(path)
        return _FailingOutput(oiio.ImageOutput.create(path), mode)

    fake = types.SimpleNamespace(HALF=oiio.HALF, FLOAT=oiio.FLOAT, UINT=oiio.UINT,
                                 ImageSpec=oiio.ImageSpec, geterror=oiio.geterror,
                                 attribute=oiio.attribute,
                                 ImageOutput=types.SimpleNamespace(create=create))
    monkeypatch.setattr(writer, "_oiio", lambda: fake)
    p = tmp_path / "s.exr"
    with pytest.raises(RuntimeError if mode == "raise" else OSError):
        save_space(rich_space, p, storage="float")
    assert seen and ".partial" in seen[0]  # it did write to a temporary first
    assert list(tmp_path.iterdir()) == []


def test_failed_save_keeps_existing_file(tmp_path, rich_space, monkeypatch):
    import types

    import OpenImageIO as oiio

    p = tmp_path / "s.exr"
    save_space(rich_space, p, storage="float")
    before = sha(p)
    fake = types.SimpleNamespace(
        HALF=oiio.HALF, FLOAT=oiio.FLOAT, UINT=oiio.UINT, ImageSpec=oiio.ImageSpec,
        geterror=oiio.geterror, attribute=oiio.attribute,
        ImageOutput=types.SimpleNamespace(
            create=lambda path: _FailingOutput(oiio.ImageOutput.create(path), "false")))
    monkeypatch.setattr(writer, "_oiio", lambda: fake)
    with pytest.raises(OSError):
        save_space(rich_space, p, storage="float", force=True)
    assert sha(p) == before
    assert [x.name for x in tmp_path.iterdir()] == ["s.exr"]


# --- the fit's Gram matrix, stored with the space --------------------------------------------
def _gram_part(path):
    """The file's Gram part as (k, k) float64, or None (tests read it with OIIO directly)."""
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    try:
        if not inp.seek_subimage(1, 0):
            return None
        assert inp.spec().getattribute("name") == writer.GRAM_PART
        k = inp.spec().height
        return np.asarray(inp.read_image(1, 0, 0, 1, oiio.UINT)).reshape(k, 2 * k).view("<f8")
    finally:
        inp.close()


@pytest.mark.parametrize("storage", ["half", "float"])
@pytest.mark.parametrize("n", [3, 70])          # 70 lights: N·C = 210, beyond the old limit
def test_gram_is_stored_and_matches_the_stored_values(tmp_path, rng, storage, n):
    from rendspace_photo.inverse.cache import cross_gram, grams_from_cross

    B = rng.random((n, 10, 12, 3)).astype(np.float32)
    p = tmp_path / "g.exr"
    save_space(RenderingSpace(B, [f"l{i}" for i in range(n)]), p, storage=storage)
    assert "gram" not in read_header(p)              # a part of its own, written after the basis
    assert _gram_part(p).shape == (3 * n, 3 * n)
    from rendspace_photo.inverse.cache import stored_gram

    for lazy in (False, True):       # checked on loading, or on first use of a lazy space
        sp = load_space(p, lazy=lazy)
        assert ("gram" in sp.derived) is not lazy
        fresh = grams_from_cross(cross_gram(sp.basis), 3)
        for mode in ("scalar", "rgb", "matrix"):
            for g, f in zip(stored_gram(sp)[mode], fresh[mode]):
                np.testing.assert_allclose(g, f, rtol=1e-12)   # float64 sums, other chunks
        assert sp.is_lazy is lazy


def _rewrite(src, dst, edit=None, *, parts=2, json_gram=False):
    """Copy a space file part by part (as another tool would), editing the basis pixels and
    optionally moving the Gram into the JSON header (the layout before the Gram part)."""
    import OpenImageIO as oiio

    from rendspace_photo.gram import cross_gram, encode_gram

    inp = oiio.ImageInput.open(str(src))
    specs, pixels = [], []
    for i in range(parts):
        assert inp.seek_subimage(i, 0)
        spec = oiio.ImageSpec(inp.spec())
        pixels.append(inp.read_image(i, 0, 0, spec.nchannels, spec.format))
        specs.append(spec)
    inp.close()
    if edit is not None:
        edit(pixels[0])
    if json_gram:
        meta = json.loads(specs[0].getattribute(HEADER_KEY))
        N, C = len(meta["names"]), len(meta["bands"])
        H, W = pixels[0].shape[:2]
        basis = np.asarray(pixels[0], np.float32).reshape(H, W, N, C).transpose(2, 0, 1, 3)
        meta["gram"] = encode_gram(cross_gram(basis))
        specs[0].attribute(HEADER_KEY, json.dumps(meta))
    out = oiio.ImageOutput.create(str(dst))
    assert out.open(str(dst), tuple(specs))
    for i, (spec, px) in enumerate(zip(specs, pixels)):
        if i:
            assert out.open(str(dst), spec, "AppendSubimage")
        assert out.write_image(px)
    out.close()


def test_a_file_with_the_gram_in_its_header_still_loads(tmp_path, rng):
    """Files written before the Gram part kept it in the JSON header: it is used, and checked."""
    B = rng.random((2, 8, 8, 3)).astype(np.float32)
    p, old = tmp_path / "g.exr", tmp_path / "old.exr"
    save_space(RenderingSpace(B, ["a", "b"]), p, storage="float")
    _rewrite(p, old, parts=1, json_gram=True)
    assert _gram_part(old) is None and "gram" in read_header(old)
    sp = load_space(old, lazy=False)
    np.testing.assert_allclose(sp.derived["gram"]["matrix"][0], _gram_part(p), rtol=1e-12)
    np.testing.assert_array_equal(sp.images, B)


def test_edited_pixels_invalidate_the_stored_gram(tmp_path, rng):
    from rendspace_photo.inverse.cache import stored_gram

    B = rng.random((2, 8, 8, 3)).astype(np.float32)
    p = tmp_path / "g.exr"
    save_space(RenderingSpace(B, ["a", "b"]), p, storage="float")

    def edit(px):
        px[0, 0, 0] += 5.0                   # another tool edits a pixel, keeps the Gram

    _rewrite(p, tmp_path / "old.exr", parts=1, json_gram=True)
    for q, src, parts in ((tmp_path / "e2.exr", p, 2),              # the Gram part kept
                          (tmp_path / "e1.exr", tmp_path / "old.exr", 1)):  # old: JSON Gram
        _rewrite(src, q, edit, parts=parts)
        with pytest.warns(RendspaceWarning, match="Gram"):
            sp = load_space(q, lazy=False)
        assert "gram" not in sp.derived
        sp = load_space(q)                   # lazy: the same check on the Gram's first use
        with pytest.warns(RendspaceWarning, match="Gram"):
            assert stored_gram(sp) is None
        assert "gram" not in sp.derived
    # a tool that keeps only the first part drops the Gram: nothing stale, fits recompute it
    _rewrite(p, tmp_path / "one.exr", edit, parts=1)
    assert "gram_stored" not in load_space(tmp_path / "one.exr").derived
