"""RenderingSpace and LightInfo: validation at construction, conversions, read-only data, repr."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo import InputError, LightInfo, RenderingSpace
from rendspace_photo.errors import NonFiniteError, ShapeError

N, H, W, C = 3, 8, 12, 3
NAMES = ("key", "fill", "rim")


@pytest.fixture
def images(rng):
    return rng.uniform(0.0, 1.0, (N, H, W, C)).astype(np.float32)


# --- shapes and dtypes -----------------------------------------------------------------------
@pytest.mark.parametrize("shape", [(H, W, C), (N, H, W), (1, N, H, W, C), ()])
def test_wrong_ndim(shape):
    with pytest.raises(ShapeError, match=r"\(N, H, W, C\)"):
        RenderingSpace(np.zeros(shape, np.float32), NAMES[: shape[0] if shape else 0])


@pytest.mark.parametrize("dtype", [np.uint8, np.uint16, np.int32, np.int64, bool])
def test_integer_dtype_refused(dtype):
    with pytest.raises(ShapeError, match="floating point"):
        RenderingSpace(np.ones((N, H, W, C), dtype), NAMES)


def test_complex_dtype_refused():
    with pytest.raises(ShapeError):
        RenderingSpace(np.ones((N, H, W, C), np.complex64), NAMES)


@pytest.mark.parametrize("shape", [(0, H, W, C), (N, 0, W, C), (N, H, 0, C), (N, H, W, 0)])
def test_empty_dimension(shape):
    with pytest.raises(ShapeError):
        RenderingSpace(np.zeros(shape, np.float32), NAMES[: shape[0]])


@pytest.mark.parametrize("names", [NAMES[:2], NAMES + ("extra",), ()])
def test_name_count_must_match(images, names):
    with pytest.raises(ShapeError, match="one name per basis image") as ei:
        RenderingSpace(images, names)
    assert ei.value.expected == N and ei.value.actual == len(names)


def test_float64_converted_to_float32(images):
    sp = RenderingSpace(images.astype(np.float64), NAMES)
    assert sp.images.dtype == np.float32
    np.testing.assert_array_equal(sp.images, images)
    assert sp.storage == "float"


def test_float64_overflow_refused():
    arr = np.ones((1, H, W, C))
    arr[0, 0, 0, 0] = 1e300
    with pytest.raises(InputError, match="overflow"):
        RenderingSpace(arr, ["a"])


def test_float16_kept_as_half(images):
    sp = RenderingSpace(images.astype(np.float16), NAMES)
    assert sp.images.dtype == np.float16 and sp.storage == "half"


def test_images_read_only_and_not_copied(images):
    sp = RenderingSpace(images, NAMES)
    assert not sp.images.flags.writeable
    with pytest.raises(ValueError):
        sp.images[0, 0, 0, 0] = 5.0
    assert np.shares_memory(sp.images, images)  # documented: used without a copy
    assert images.flags.writeable  # the caller's array keeps its own flags
    assert sp.images.flags.c_contiguous


def test_non_contiguous_input_is_copied(images):
    big = np.concatenate([images, images], axis=2)  # (N, H, 2W, C)
    view = big[:, :, ::2]
    sp = RenderingSpace(view, NAMES)
    assert sp.images.flags.c_contiguous and not sp.images.flags.writeable
    np.testing.assert_array_equal(sp.images, view)
    assert big.flags.writeable  # the caller's array is not frozen when a copy was made


def test_properties(images):
    sp = RenderingSpace(images, NAMES, kinds=["light", "ambient", "light"])
    assert sp.names == NAMES and sp.n_lights == N
    assert sp.shape == (H, W) and sp.n_bands == C
    assert sp.kinds == ("light", "ambient", "light")
    assert sp.bands == ("R", "G", "B") and sp.colour_space == "linear-srgb"
    assert sp.index("rim") == 2
    assert sp.nbytes() == images.nbytes
    assert sp.nonfinite_count == 0
    with pytest.raises(InputError, match="unknown light 'nope'"):
        sp.index("nope")


def test_defaults_for_non_rgb_bands(rng):
    sp = RenderingSpace(rng.uniform(0, 1, (2, H, W, 5)).astype(np.float32), ["a", "b"])
    assert sp.bands == ("b0", "b1", "b2", "b3", "b4") and sp.colour_space == "spectral"


def test_single_string_name(rng):
    sp = RenderingSpace(rng.uniform(0, 1, (1, H, W, C)).astype(np.float32), "key")
    assert sp.names == ("key",)


# --- names -----------------------------------------------------------------------------------
@pytest.mark.parametrize("bad", ["", "key.R", ".hidden", " key", "key ", "\tkey", "a\nb",
                                 "a\x00b", "."])
def test_invalid_light_names(images, bad):
    with pytest.raises(InputError, match="invalid light name"):
        RenderingSpace(images, ["ok1", bad, "ok2"])


@pytest.mark.parametrize("bad", [None, 3, b"key"])
def test_non_string_names(images, bad):
    with pytest.raises(InputError, match="must be a string"):
        RenderingSpace(images, ["ok1", bad, "ok2"])


def test_duplicate_names(images):
    with pytest.raises(InputError, match="duplicate light name.*key"):
        RenderingSpace(images, ["key", "fill", "key"])


def test_names_with_inner_space_and_unicode_are_fine(images):
    sp = RenderingSpace(images, ["desk lamp", "Fenster-Süd", "日光"])
    assert sp.names[1] == "Fenster-Süd"


def test_band_names_validated(images):
    with pytest.raises(ShapeError, match="band name"):
        RenderingSpace(images, NAMES, bands=["R", "G"])
    with pytest.raises(InputError, match="duplicate band name"):
        RenderingSpace(images, NAMES, bands=["R", "R", "B"])
    with pytest.raises(InputError, match="invalid band name"):
        RenderingSpace(images, NAMES, bands=["R", "G.x", "B"])


# --- metadata --------------------------------------------------------------------------------
def test_unknown_kind(images):
    with pytest.raises(InputError, match="unknown light kind 'lamp'"):
        RenderingSpace(images, NAMES, kinds=["light", "lamp", "light"])
    with pytest.raises(InputError, match="unknown light kind"):
        LightInfo(kind="spot")


def test_direction_only_on_sun():
    with pytest.raises(InputError, match="only 'sun'"):
        LightInfo(kind="light", direction=(0, 0, 1))
    with pytest.raises(InputError, match="only 'sun'"):
        LightInfo(kind="ambient", time="2024-06-21T12:00:00+02:00")


@pytest.mark.parametrize("d", [(0, 0, 0), (1, 0), (1, 2, 3, 4), (np.nan, 0, 1), (np.inf, 0, 0)])
def test_bad_sun_direction(d):
    with pytest.raises(InputError, match="sun direction"):
        LightInfo(kind="sun", direction=d)


def test_sun_direction_normalised():
    li = LightInfo(kind="sun", direction=(0, 3, 4), time="2024-06-21T12:00:00+02:00")
    assert li.direction == pytest.approx((0.0, 0.6, 0.8))
    assert all(isinstance(x, float) for x in li.direction)
    assert LightInfo.from_json(li.to_json()) == li


def test_sun_direction_normalisation_is_idempotent(rng):
    for d in rng.normal(size=(50, 3)):
        li = LightInfo(kind="sun", direction=tuple(d))
        assert np.linalg.norm(li.direction) == pytest.approx(1.0, abs=1e-15)
        again = LightInfo(kind="sun", direction=li.direction)
        assert again.direction == li.direction  # bit-exact: metadata survives save/load
        assert LightInfo.from_json(json.loads(json.dumps(li.to_json()))) == li


def test_lightinfo_from_json_validation():
    assert LightInfo.from_json({}) == LightInfo()
    with pytest.raises(InputError, match="unknown light metadata key"):
        LightInfo.from_json({"kind": "light", "colour": "red"})
    with pytest.raises(InputError, match="must be an object"):
        LightInfo.from_json(["light"])


def test_lights_and_kinds_exclusive(images):
    with pytest.raises(InputError, match="not both"):
        RenderingSpace(images, NAMES, kinds=["light"] * 3, lights=[LightInfo()] * 3)
    with pytest.raises(ShapeError, match="metadata entry"):
        RenderingSpace(images, NAMES, lights=[LightInfo()] * 2)


def test_lights_accept_mappings(images):
    sp = RenderingSpace(images, NAMES, lights=[{"kind": "sun", "direction": [0, 0, 2]},
                                               {"kind": "ambient"}, LightInfo()])
    assert sp.kinds == ("sun", "ambient", "light")
    assert sp.lights[0].direction == (0.0, 0.0, 1.0)


def test_colour_space_validated(images, rng):
    with pytest.raises(InputError, match="unknown colour space 'sRGB'"):
        RenderingSpace(images, NAMES, colour_space="sRGB")
    five = rng.uniform(0, 1, (1, H, W, 5)).astype(np.float32)
    for cs in ("linear-srgb", "acescg", "camera"):
        with pytest.raises(InputError, match="needs 3 bands"):
            RenderingSpace(five, ["a"], colour_space=cs)
    assert RenderingSpace(images, NAMES, colour_space="acescg").colour_space == "acescg"


def test_metadata_is_json_and_provenance_is_copied(images):
    prov = {"camera": "X100", "files": ["a.exr"]}
    sp = RenderingSpace(images, NAMES, provenance=prov,
                        lights=[LightInfo(kind="sun", direction=(1, 0, 0), extra={"ev": 1}),
                                LightInfo(), LightInfo(kind="ambient")])
    meta = json.loads(json.dumps(sp.metadata()))
    assert meta["names"] == list(NAMES)
    assert meta["lights"][0] == {"kind": "sun", "direction": [1.0, 0.0, 0.0], "extra": {"ev": 1}}
    assert meta["linear"] is True and meta["bands"] == ["R", "G", "B"]
    assert meta["provenance"] == prov
    sp.provenance["camera"] = "changed"
    assert sp.provenance["camera"] == "X100"


# --- non-finite values -----------------------------------------------------------------------
def test_nonfinite_refused_naming_light_and_count(images):
    bad = images.copy()
    bad[1, 0, 0, 0] = np.nan
    bad[1, 2, 3, 1] = np.inf
    bad[2, 4, 4, 2] = -np.inf
    with pytest.raises(NonFiniteError) as ei:
        RenderingSpace(bad, NAMES)
    msg = str(ei.value)
    assert msg.startswith("3 NaN/Inf")
    assert "fill: 2" in msg and "rim: 1" in msg and "key" not in msg
    assert "allow_nonfinite" in msg


def test_allow_nonfinite_replaces_by_zero_and_counts(images):
    bad = images.copy()
    bad[0, 1, 1, 0] = np.nan
    bad[2, 5, 7, 2] = np.inf
    original = bad.copy()
    sp = RenderingSpace(bad, NAMES, allow_nonfinite=True)
    assert sp.nonfinite_count == 2
    assert np.all(np.isfinite(sp.images))
    assert sp.images[0, 1, 1, 0] == 0 and sp.images[2, 5, 7, 2] == 0
    finite = np.isfinite(original)
    np.testing.assert_array_equal(sp.images[finite], original[finite])
    # the caller's array is left as it was
    np.testing.assert_array_equal(bad, original)
    assert bad.flags.writeable


def test_nonfinite_half(images):
    bad = images.astype(np.float16)
    bad[0, 0, 0, 0] = np.inf
    with pytest.raises(NonFiniteError, match="key: 1"):
        RenderingSpace(bad, NAMES)
    sp = RenderingSpace(bad, NAMES, allow_nonfinite=True)
    assert sp.images.dtype == np.float16 and sp.nonfinite_count == 1


def test_errors_are_input_errors():
    for cls in (ShapeError, NonFiniteError):
        assert issubclass(cls, InputError) and issubclass(cls, ValueError)


# --- repr ------------------------------------------------------------------------------------
def test_repr(images):
    r = repr(RenderingSpace(images, NAMES))
    assert r.startswith("RenderingSpace(3 lights")
    assert "['key', 'fill', 'rim']" in r
    assert f"{W}×{H} px" in r
    assert "linear-srgb" in r and "float" in r
    assert "half" in repr(RenderingSpace(images.astype(np.float16), NAMES))
