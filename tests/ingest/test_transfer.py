"""``--response srgb|linear|rec709|gamma:G|FILE.json`` for 8- and 16-bit frames (issue 11)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.errors import InputError
from rendspace_photo.ingest.transfer import Transfer, decode_codes, parse_response
from tests.helpers import assert_clean_error, assert_untouched, snapshot

H, W = 16, 24


def _truth(v, name, gamma=None):
    """The published decoding formulas, written out independently of the module."""
    v = np.asarray(v, np.float64)
    if name == "linear":
        return v
    if name == "gamma":
        return v ** gamma
    if name == "rec709":   # ITU-R BT.709-6, the OETF inverted
        return np.where(v < 4.5 * 0.018, v / 4.5, ((v + 0.099) / 1.099) ** (1 / 0.45))
    if name == "srgb":     # IEC 61966-2-1
        return np.where(v <= 0.04045, v / 12.92, ((v + 0.055) / 1.055) ** 2.4)
    raise AssertionError(name)


def _codes(bits, seed=0):
    """A ramp through every code range plus noise, (H, W, 3) of uint8 or uint16."""
    top = 255 if bits == 8 else 65535
    rng = np.random.default_rng(seed)
    c = rng.integers(0, top + 1, size=(H, W, 3))
    c[0, :3] = [[0, 0, 0], [top, top, top], [1, 2, 3]]
    return c.astype(np.uint8 if bits == 8 else np.uint16), top


def _write_png(path, codes):
    import cv2

    assert cv2.imwrite(str(path), np.ascontiguousarray(codes[..., ::-1]))   # cv2 writes BGR


SPECS = [("srgb", "srgb", None), ("linear", "linear", None), ("rec709", "rec709", None),
         ("gamma:2.2", "gamma", 2.2), ("gamma:1.8", "gamma", 1.8)]


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("spec,name,gamma", SPECS)
def test_each_response_decodes_8_and_16_bit_codes_by_its_formula(spec, name, gamma, bits):
    codes, top = _codes(bits)
    img, label = decode_codes(codes, top, parse_response(spec))
    assert img.dtype == np.float32
    # float32 rounding of the table entries: 2^-24 relative, a few ulps
    np.testing.assert_allclose(img, _truth(codes / top, name, gamma), rtol=4e-7, atol=1e-9)
    assert label == parse_response(spec).label


@pytest.mark.parametrize("bits", [8, 16])
@pytest.mark.parametrize("spec,name,gamma", SPECS)
def test_cli_ingest_honours_the_response_and_reports_it(tmp_path, cli, spec, name, gamma, bits):
    codes, top = _codes(bits, seed=bits)
    p = tmp_path / "a.png"
    _write_png(p, codes)
    out = tmp_path / "s.exr"
    res = cli("ingest", p, "--response", spec, "--float", "-o", out, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    label = Transfer(name, gamma).label
    assert rep["response"] == f"given: {label}"
    assert rep["light_reports"][0]["files"][0]["decoded"] == label
    from rendspace_photo.io.store import load_space

    sp = load_space(out)
    assert sp.provenance["response_transfer"] == {"name": name, "gamma": gamma}
    np.testing.assert_allclose(sp.images[0], _truth(codes / top, name, gamma), rtol=4e-7,
                               atol=1e-9)


def test_16_bit_png_without_response_says_srgb_and_a_curve_is_interpolated(tmp_path, cli):
    from rendspace_photo.ingest.response import ResponseCurve, save_response

    # A 256-entry table of the power law (z/128)^2.2: for 16-bit codes it is read at code/257
    # and interpolated linearly; the interpolation error of a smooth curve with a step of one
    # 8-bit code is h²/8·|f''| ≈ 2.2·1.2/(8 z²) relative, < 1e-4 above code 64.
    z = np.arange(256, dtype=np.float64)
    table = np.repeat(((z / 128) ** 2.2)[:, None], 3, axis=1)
    save_response(tmp_path / "curve.json", ResponseCurve(table, "power"))
    codes, _ = _codes(16, seed=5)
    p = tmp_path / "a.png"
    _write_png(p, codes)
    res = cli("ingest", p, "-o", tmp_path / "srgb.exr", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["light_reports"][0]["files"][0]["decoded"] == "sRGB EOTF"
    res = cli("ingest", p, "--response", tmp_path / "curve.json", "--float",
              "-o", tmp_path / "curve.exr", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["light_reports"][0]["files"][0]["decoded"] == \
        "response curve (power), interpolated for 16-bit codes"
    from rendspace_photo.io.store import load_space

    got = load_space(tmp_path / "curve.exr").images[0].astype(np.float64)
    truth = (codes / 257 / 128) ** 2.2
    ok = codes / 257 > 64
    np.testing.assert_allclose(got[ok], truth[ok], rtol=1e-4)


def test_manifest_response_names_a_transfer_or_a_file(tmp_path):
    from rendspace_photo.ingest import load_manifest

    codes, _ = _codes(8)
    _write_png(tmp_path / "a.png", codes)
    m = tmp_path / "m.toml"
    m.write_text('[space]\nresponse = "gamma:2.4"\n[[light]]\nname = "a"\nfiles = ["a.png"]\n')
    assert load_manifest(m).response == Transfer("gamma", 2.4)
    m.write_text('[space]\nresponse = "LINEAR"\n[[light]]\nname = "a"\nfiles = ["a.png"]\n')
    assert load_manifest(m).response == Transfer("linear")


@pytest.mark.parametrize("spec,fragment", [
    ("gamma:x", "needs a number"), ("gamma:0", "0.1 ≤ G ≤ 10"), ("gamma:nan", "0.1 ≤ G ≤ 10"),
    ("gamma:inf", "0.1 ≤ G ≤ 10"), ("nope.json", "does not exist"), ("sRGB2", "does not exist"),
])
def test_bad_response_is_one_error_line_and_writes_nothing(tmp_path, cli, spec, fragment):
    codes, _ = _codes(8)
    _write_png(tmp_path / "a.png", codes)
    before = snapshot(tmp_path)
    res = cli("ingest", tmp_path / "a.png", "--response", spec, "-o", tmp_path / "s.exr")
    assert_clean_error(res)
    assert fragment in res.err
    assert_untouched(tmp_path, before)


def test_transfer_refuses_inconsistent_fields():
    with pytest.raises(InputError):
        Transfer("linear", 2.0)
    with pytest.raises(InputError):
        Transfer("log")
