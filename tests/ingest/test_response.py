"""Linearising 8-bit frames: sRGB decode, camera response recovery, response files.

Ground truth: the room render encoded through a known camera response
(:mod:`rendspace_photo._fixtures.jpeg`) at a ±2 EV bracket in 1 EV steps, stored as JPEG
(quality 95) and
read back with its EXIF exposure times.

Linearisation metric: each frame is linearised and divided by its exposure time; one global scale
``s`` (the median truth/estimate ratio over all well-exposed samples of all frames) is removed, and
the per-frame median of ``|s · estimate / truth − 1|`` over well-exposed pixels (every channel's
code in [16, 239], non-zero truth) must stay within :data:`RTOL_LINEARISE` in every frame.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.errors import FormatError, InputError, OutputExistsError, ShapeError
from rendspace_photo.ingest.response import (
    REFERENCE_CODE,
    RESPONSE_SCHEMA,
    ResponseCurve,
    load_response,
    recover_response,
    save_response,
    srgb_decode,
)
from rendspace_photo._fixtures.jpeg import DEFAULT_RESPONSE, display_bracket, write_bracket
from tests.helpers import read_pixels

#: Median relative error of linearised, exposure-normalised frames vs truth (one global scale).
RTOL_LINEARISE = 0.03
#: float32 rounding of a float64 evaluation.
RTOL_FLOAT32 = 1e-6
#: Codes counted as well exposed.
WELL_EXPOSED = (16, 239)

TIMES = 10.0 * 2.0 ** np.arange(-2, 3)


@pytest.fixture(scope="module")
def jpeg_bracket(tmp_path_factory):
    from rendspace_photo._fixtures import render_room

    radiance = render_room(width=160, height=120).all_on
    bracket = display_bracket(radiance, TIMES, noise=0.005, seed=3)
    paths = write_bracket(tmp_path_factory.mktemp("jpeg"), bracket, ext=".jpg", quality=95)
    read = [read_pixels(p) for p in paths]
    codes = [px for px, _ in read]
    times = np.array([info["attrs"]["ExposureTime"] for _, info in read], dtype=np.float64)
    return codes, times, radiance.astype(np.float64)


def linearisation_errors(curve, codes, times, radiance):
    lo, hi = WELL_EXPOSED
    pairs = []
    for c, t in zip(codes, times):
        est = curve.linearise(c).astype(np.float64) / t
        well = ((c >= lo) & (c <= hi)).all(axis=-1) & (radiance.min(axis=-1) > 0)
        pairs.append((est[well], radiance[well]))
    scale = np.median(np.concatenate([truth / est for est, truth in pairs]))
    return np.array([np.median(np.abs(scale * est / truth - 1)) for est, truth in pairs])


def test_fixture_writes_exif_exposure_times(jpeg_bracket):
    codes, times, _ = jpeg_bracket
    assert times == pytest.approx(TIMES, rel=RTOL_FLOAT32)
    assert all(c.dtype == np.uint8 and c.shape == (120, 160, 3) for c in codes)


@pytest.mark.parametrize("method", ["debevec", "robertson"])
def test_recovered_response_linearises_jpeg_bracket(jpeg_bracket, method):
    codes, times, radiance = jpeg_bracket
    curve = recover_response(codes, times, method=method)
    errors = linearisation_errors(curve, codes, times, radiance)
    assert errors.max() < RTOL_LINEARISE, errors
    assert curve.method == method
    assert curve.table.shape == (256, 3) and curve.table.dtype == np.float64
    np.testing.assert_array_equal(curve.table[REFERENCE_CODE], 1.0)
    assert (np.diff(curve.table, axis=0) >= 0).all()


def test_truth_curve_meets_the_same_metric(jpeg_bracket):
    """The metric's floor: the known curve itself on the JPEG codes (JPEG artefacts, noise)."""
    codes, times, radiance = jpeg_bracket
    truth = ResponseCurve(table=np.maximum.accumulate(DEFAULT_RESPONSE.table()), method="truth")
    assert linearisation_errors(truth, codes, times, radiance).max() < RTOL_LINEARISE


def test_bgr_input_gives_the_same_rgb_table(jpeg_bracket):
    codes, times, _ = jpeg_bracket
    rgb = recover_response(codes, times, method="debevec")
    bgr = recover_response([c[..., ::-1] for c in codes], times, method="debevec",
                           channel_order="bgr")
    np.testing.assert_array_equal(rgb.table, bgr.table)


def test_linearise_is_a_table_lookup(jpeg_bracket):
    codes, times, _ = jpeg_bracket
    curve = recover_response(codes, times)
    c = codes[2]
    out = curve.linearise(c)
    assert out.dtype == np.float32 and out.shape == c.shape
    for ch in range(3):
        np.testing.assert_array_equal(out[..., ch], curve.table[c[..., ch], ch].astype(np.float32))
    nd = curve.linearise(np.stack(codes[:2]))
    assert nd.shape == (2, *c.shape)


def test_linearise_rejects_bad_codes():
    curve = ResponseCurve(table=np.repeat(np.linspace(0, 2, 256)[:, None], 3, axis=1), method="x")
    with pytest.raises(InputError, match="uint8"):
        curve.linearise(np.zeros((2, 2, 3), np.uint16))
    with pytest.raises(ShapeError, match="3 channels"):
        curve.linearise(np.zeros((2, 2, 4), np.uint8))


def test_save_load_round_trips_exactly(jpeg_bracket, tmp_path):
    codes, times, _ = jpeg_bracket
    curve = recover_response(codes, times, method="robertson")
    path = save_response(tmp_path / "camera.json", curve)
    back = load_response(path)
    np.testing.assert_array_equal(back.table, curve.table)
    assert back.method == curve.method and back.info == curve.info
    assert json.loads(path.read_text())["schema"] == RESPONSE_SCHEMA
    with pytest.raises(OutputExistsError):
        save_response(path, curve)
    save_response(path, curve, force=True)
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


def _valid():
    t = np.repeat(np.linspace(0.0, 2.0, 256)[:, None], 3, axis=1)
    t /= t[REFERENCE_CODE]
    return ResponseCurve(table=t, method="test").to_json()


def _with(**changes):
    d = _valid()
    d.update(changes)
    return json.dumps(d)


def _decreasing():
    d = _valid()
    d["table"][200][1] = 0.5
    return json.dumps(d)


def _nan():
    d = _valid()
    d["table"][10][0] = float("nan")
    return json.dumps(d)


@pytest.mark.parametrize("content, message", [
    ("{not json", "not valid JSON"),
    ("[1, 2]", "JSON object"),
    (_with(schema="other/1"), "schema"),
    (json.dumps({k: v for k, v in _valid().items() if k != "table"}), "no 'table'"),
    (_with(table=[[1.0, 1.0, 1.0]] * 10), "256×3"),
    (_with(table="abc"), "not numeric"),
    (_nan(), "NaN"),
    (_decreasing(), "decreases at code"),
    (_with(channels=["B", "G", "R"]), "channels"),
], ids=["syntax", "array", "schema", "no-table", "shape", "string", "nan", "decreasing",
        "channels"])
def test_bad_response_files_raise_format_error(tmp_path, content, message):
    p = tmp_path / "bad.json"
    p.write_text(content)
    with pytest.raises(FormatError, match=message) as info:
        load_response(p)
    assert "bad.json" in str(info.value)


def test_missing_response_file(tmp_path):
    with pytest.raises(FormatError, match="does not exist"):
        load_response(tmp_path / "nope.json")


def test_unknown_method_lists_valid_ones(jpeg_bracket):
    codes, times, _ = jpeg_bracket
    with pytest.raises(InputError, match="debevec, robertson"):
        recover_response(codes, times, method="mitsunaga")


def test_bad_brackets():
    a = np.zeros((4, 6, 3), np.uint8)
    with pytest.raises(ShapeError, match="differs in shape"):
        recover_response([a, np.zeros((4, 5, 3), np.uint8)], [1, 2])
    with pytest.raises(ShapeError, match=r"\(H, W, 3\)"):
        recover_response([a[..., 0], a[..., 0]], [1, 2])
    with pytest.raises(InputError, match="2 frames but 3"):
        recover_response([a, a], [1, 2, 3])
    with pytest.raises(InputError, match="uint8"):
        recover_response([a.astype(np.float32)] * 2, [1, 2])
    with pytest.raises(InputError, match="> 0"):
        recover_response([a, a], [1, -2])
    with pytest.raises(InputError, match="all equal"):
        recover_response([a, a], [2, 2])
    with pytest.raises(InputError, match="at least 2"):
        recover_response([a], [1])
    with pytest.raises(InputError, match="channel_order"):
        recover_response([a, a], [1, 2], channel_order="grb")


def test_srgb_decode_matches_colour_science():
    import colour

    codes = np.arange(256, dtype=np.uint8).reshape(16, 16)
    out = srgb_decode(codes)
    assert out.dtype == np.float32 and out.shape == codes.shape
    ref = colour.models.eotf_sRGB(codes.astype(np.float64) / 255)
    np.testing.assert_allclose(out, ref, rtol=RTOL_FLOAT32, atol=1e-9)
    assert out[0, 0] == 0.0 and out[-1, -1] == pytest.approx(1.0, rel=RTOL_FLOAT32)
    wide = srgb_decode(np.array([0, 32768, 65535], np.uint16))
    np.testing.assert_allclose(wide, colour.models.eotf_sRGB(np.array([0, 32768, 65535]) / 65535),
                               rtol=RTOL_FLOAT32)
    with pytest.raises(InputError, match="uint8 or uint16"):
        srgb_decode(np.array([1, 2], np.int32))
