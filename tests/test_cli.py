"""The ``rendspace`` command line: happy paths, pixel values against numpy, and the error contract.

Error contract (every bad input below): exit status 2, exactly one ``error: …`` line on stderr, no
traceback (unless ``--debug``), no output file and no leftover ``.partial`` temporary, never an
overwrite without ``--force``, and every input byte-for-byte unchanged.
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.helpers import (HALF_REL, RTOL_FLOAT32_SUM, assert_clean_error, assert_untouched,
                            read_pixels, sha, snapshot, write_exr)

H, W = 12, 16
NAMES = ("key", "fill", "amb")
#: float32 accumulation of ≤ 4 lights on top of a float64 reference.
ACC = 4 * 2.0 ** -24
SCRIPT = Path(sys.executable).parent / "rendspace"


# --- helpers ---------------------------------------------------------------------------------
def reference(imgs: dict, mats: dict, exposure: float = 0.0) -> np.ndarray:
    """float64 ``2**E · Σ_n W_n B_n`` with per-light 3×3 matrices (missing lights: identity)."""
    out = np.zeros((H, W, 3))
    for n, img in imgs.items():
        M = np.asarray(mats.get(n, np.eye(3)), np.float64)
        out += np.einsum("mc,hwc->hwm", M, img.astype(np.float64))
    return out * 2.0 ** exposure


def weight_of(value: str) -> np.ndarray:
    from rendspace_photo.relight.weights import parse_value, weight_matrix

    return weight_matrix(parse_value(value), n_bands=3, colour_space="linear-srgb")


# --- fixtures --------------------------------------------------------------------------------
@pytest.fixture
def frames(tmp_path, rng):
    """Three linear float EXR frames in tmp_path/in, values in the normal half range."""
    d = tmp_path / "in"
    d.mkdir()
    imgs = {n: rng.uniform(0.05, 2.0, (H, W, 3)).astype(np.float32) for n in NAMES}
    paths = {n: write_exr(d / f"{n}.exr", imgs[n]) for n in NAMES}
    return imgs, paths


def _ingest(cli, paths, out, *extra):
    res = cli("ingest", *[paths[n] for n in NAMES], "--ambient", "amb", "-o", out, "--json",
              *extra)
    assert res.code == 0, res.err
    return json.loads(res.out)


@pytest.fixture
def space(tmp_path, cli, frames):
    """A half-stored rendering space of the three frames (amb is ambient)."""
    out = tmp_path / "space.exr"
    _ingest(cli, frames[1], out)
    return out


@pytest.fixture
def fspace(tmp_path, cli, frames):
    """The same space stored as float32 (``ingest --float``)."""
    out = tmp_path / "fspace.exr"
    _ingest(cli, frames[1], out, "--float")
    return out


# --- ingest and info: happy paths ------------------------------------------------------------
INGEST_KEYS = {"output", "lights", "kinds", "width", "height", "bands", "colour_space",
               "nonfinite_replaced", "seconds", "storage", "bytes"}


def test_ingest_json_report(tmp_path, cli, frames):
    out = tmp_path / "space.exr"
    rep = _ingest(cli, frames[1], out)
    assert INGEST_KEYS | {"half"} <= set(rep)
    assert rep["output"] == str(out)
    assert rep["lights"] == list(NAMES)
    assert rep["kinds"] == ["light", "light", "ambient"]
    assert (rep["width"], rep["height"]) == (W, H)
    assert rep["bands"] == ["R", "G", "B"]
    assert rep["colour_space"] == "linear-srgb"
    assert rep["nonfinite_replaced"] == 0
    assert rep["storage"] == "half"
    assert 0 < rep["half"]["max_relative_error"] <= HALF_REL
    assert rep["bytes"] == out.stat().st_size
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


def test_ingest_text_output_and_float(tmp_path, cli, frames):
    out = tmp_path / "f.exr"
    res = cli("ingest", *frames[1].values(), "-o", out, "--float")
    assert res.code == 0, res.err
    assert res.out.startswith(f"wrote {out}: 3 lights (key, fill, amb)")
    assert "float" in res.out
    assert res.err == ""  # no progress lines when stderr is not a terminal
    from rendspace_photo import load_space

    sp = load_space(out)
    assert sp.storage == "float" and sp.images.dtype == np.float32
    for n, img in frames[0].items():
        np.testing.assert_array_equal(sp.images[sp.index(n)], img)


def test_ingest_named_files(tmp_path, cli, frames):
    imgs, paths = frames
    out = tmp_path / "named.exr"
    res = cli("ingest", f"zeta={paths['key']}", f"alpha={paths['fill']}", "-o", out, "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["lights"] == ["zeta", "alpha"]


def test_info_text_and_json(tmp_path, cli, space):
    res = cli("info", space)
    assert res.code == 0, res.err
    for n in NAMES:
        assert n in res.out
    assert "ambient" in res.out
    assert "rank 3 of 3" in res.out
    assert "DEAD" not in res.out and "near-duplicate" not in res.out

    res = cli("info", space, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert {"path", "n_lights", "width", "height", "bands", "colour_space", "linear", "storage",
            "lights", "dead", "near_duplicates", "rank", "condition", "provenance"} <= set(rep)
    assert rep["path"] == str(space)
    assert rep["n_lights"] == 3 and (rep["width"], rep["height"]) == (W, H)
    assert [li["name"] for li in rep["lights"]] == list(NAMES)
    assert [li["kind"] for li in rep["lights"]] == ["light", "light", "ambient"]
    assert rep["rank"] == 3 and np.isfinite(rep["condition"]) and rep["condition"] >= 1
    assert rep["dead"] == [] and rep["near_duplicates"] == []
    assert rep["storage"] == "half"
    assert sum(li["energy_share"] for li in rep["lights"]) == pytest.approx(1.0)


def test_info_dead_and_near_duplicate(tmp_path, cli, rng):
    key = rng.uniform(0.05, 1.0, (H, W, 3)).astype(np.float32)
    frames = {"key": key, "fill": rng.uniform(0.05, 1.0, (H, W, 3)).astype(np.float32),
              "dead": np.zeros((H, W, 3), np.float32), "twice": 2 * key}
    paths = [write_exr(tmp_path / f"{n}.exr", img) for n, img in frames.items()]
    out = tmp_path / "s.exr"
    assert cli("ingest", *paths, "-o", out, "--float").code == 0

    rep = json.loads(cli("info", out, "--json").out)
    assert rep["dead"] == ["dead"]
    assert [li["dead"] for li in rep["lights"]] == [False, False, True, False]
    assert len(rep["near_duplicates"]) == 1
    d = rep["near_duplicates"][0]
    assert (d["a"], d["b"]) == ("key", "twice") and d["cosine"] == pytest.approx(1.0)
    assert rep["rank"] == 2  # of the three live lights
    # an exact duplicate: the smallest eigenvalue is 0 (condition inf, JSON null) or rounding
    assert rep["condition"] is None or rep["condition"] > 1e6

    text = cli("info", out).out
    assert "DEAD" in text
    assert "dead (all ~0): dead" in text
    assert "near-duplicate: key ~ twice" in text


# --- relight: happy paths, pixel values ------------------------------------------------------
def test_relight_float_space_matches_numpy(tmp_path, cli, frames, fspace):
    imgs, _ = frames
    out = tmp_path / "r.exr"
    res = cli("relight", fspace, "-o", out, "--set", "key=0.5", "--set", "fill=0.2,0.4,0.8",
              "--set", "amb=+1ev", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert {"path", "format", "width", "height", "linear", "pixel_type", "space",
            "relight_seconds", "exposure", "weights", "only", "colour_space"} <= set(rep)
    assert rep["format"] == "exr" and rep["pixel_type"] == "float" and rep["linear"] is True
    assert rep["weights"] == {"key": 0.5, "fill": {"rgb": [0.2, 0.4, 0.8]}, "amb": {"ev": 1.0}}
    assert rep["exposure"] == 0.0 and rep["only"] is None
    assert rep["colour_space"] == "linear-srgb" and rep["space"] == str(fspace)

    got, info = read_pixels(out)
    assert info["format"] == "float" and info["channels"] == ["R", "G", "B"]
    assert info["attrs"].get("rendspace/source") == str(fspace)
    ref = reference(imgs, {"key": 0.5 * np.eye(3), "fill": np.diag([0.2, 0.4, 0.8]),
                           "amb": 2.0 * np.eye(3)})
    np.testing.assert_allclose(got, ref, rtol=RTOL_FLOAT32_SUM, atol=0)


def test_relight_as_shot_half_space_within_half_bound(tmp_path, cli, frames, space):
    imgs, _ = frames
    out = tmp_path / "r.exr"
    assert cli("relight", space, "-o", out).code == 0
    got, info = read_pixels(out)
    assert info["format"] == "float"  # float32 output by default, even from half storage
    rel = np.abs(got - reference(imgs, {})) / reference(imgs, {})
    assert rel.max() <= HALF_REL + ACC


def test_relight_half_output(tmp_path, cli, frames, fspace):
    imgs, _ = frames
    out = tmp_path / "r.exr"
    res = cli("relight", fspace, "-o", out, "--half", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["pixel_type"] == "half"
    got, info = read_pixels(out)
    assert info["format"] == "half" and got.dtype == np.float16
    ref = reference(imgs, {})
    assert (np.abs(got.astype(np.float64) - ref) / ref).max() <= HALF_REL + ACC


def test_relight_kelvin_triple_and_ev(tmp_path, cli, frames, fspace):
    import colour

    imgs, _ = frames
    out = tmp_path / "r.exr"
    res = cli("relight", fspace, "-o", out, "--set", "key=3200K", "--set", "fill=0.5,0.4,0.3",
              "--set", "amb=-1ev")
    assert res.code == 0, res.err
    W32 = weight_of("3200K")
    # Independent check of the 3200 K weight: a Planckian radiator, unit luminance, warm.
    xy = colour.XYZ_to_xy(colour.sd_to_XYZ(colour.sd_blackbody(3200)))
    rgb = colour.RGB_COLOURSPACES["sRGB"].matrix_XYZ_to_RGB @ colour.xy_to_XYZ(xy)
    np.testing.assert_allclose(np.diag(W32), rgb, rtol=2e-3)
    assert np.allclose(W32, np.diag(np.diag(W32)))
    assert np.diag(W32)[0] > np.diag(W32)[1] > np.diag(W32)[2]
    ref = reference(imgs, {"key": W32, "fill": np.diag([0.5, 0.4, 0.3]), "amb": 0.5 * np.eye(3)})
    np.testing.assert_allclose(read_pixels(out)[0], ref, rtol=RTOL_FLOAT32_SUM, atol=0)


def test_relight_look_file_with_exposure(tmp_path, cli, frames, fspace):
    imgs, _ = frames
    mat = [[0.9, 0.1, 0.0], [0.0, 1.0, 0.0], [0.05, 0.0, 0.8]]
    look = tmp_path / "look.json"
    look.write_text(json.dumps({"weights": {"key": {"kelvin": 3200, "intensity": 2.0},
                                            "fill": [0.5, 0.4, 0.3], "amb": {"matrix": mat}},
                                "exposure": -1, "note": "metadata is ignored"}))
    before = sha(look)
    out = tmp_path / "r.exr"
    res = cli("relight", fspace, "-o", out, "--look", look, "--exposure=-1", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["exposure"] == -2.0
    ref = reference(imgs, {"key": 2 * weight_of("3200K"), "fill": np.diag([0.5, 0.4, 0.3]),
                           "amb": np.array(mat)}, exposure=-2.0)
    np.testing.assert_allclose(read_pixels(out)[0], ref, rtol=RTOL_FLOAT32_SUM, atol=1e-7)
    assert sha(look) == before


def test_relight_set_overrides_look(tmp_path, cli, frames, fspace):
    imgs, _ = frames
    look = tmp_path / "look.json"
    look.write_text(json.dumps({"weights": {"key": 3.0, "fill": 0.5}}))
    out = tmp_path / "r.exr"
    assert cli("relight", fspace, "-o", out, "--look", look, "--set", "key=0.25").code == 0
    ref = reference(imgs, {"key": 0.25 * np.eye(3), "fill": 0.5 * np.eye(3)})
    np.testing.assert_allclose(read_pixels(out)[0], ref, rtol=RTOL_FLOAT32_SUM)


def test_relight_only(tmp_path, cli, frames, fspace):
    imgs, _ = frames
    out = tmp_path / "r.exr"
    res = cli("relight", fspace, "-o", out, "--only", "key,fill", "--set", "fill=2", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["only"] == ["key", "fill"]
    ref = reference({"key": imgs["key"], "fill": imgs["fill"]}, {"fill": 2 * np.eye(3)})
    np.testing.assert_allclose(read_pixels(out)[0], ref, rtol=RTOL_FLOAT32_SUM)


def test_relight_negative_exposure_equals_form(tmp_path, cli, frames, fspace):
    imgs, _ = frames
    out = tmp_path / "r.exr"
    res = cli("relight", fspace, "-o", out, "--exposure=-1", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["exposure"] == -1.0
    np.testing.assert_allclose(read_pixels(out)[0], reference(imgs, {}, exposure=-1.0),
                               rtol=RTOL_FLOAT32_SUM)


def _display_ref(imgs, exposure, top):
    import colour

    lin = np.clip(reference(imgs, {}, exposure), 0.0, 1.0)
    return np.round(np.asarray(colour.cctf_encoding(lin, function="sRGB")) * top)


@pytest.mark.parametrize("ext,dtype,top,bits,tol", [
    (".png", np.uint8, 255, 8, 1),
    (".tif", np.uint16, 65535, 16, 2),
    (".jpg", np.uint8, 255, 8, None),  # lossy: compared on average per channel
])
def test_relight_display_formats(tmp_path, cli, frames, fspace, ext, dtype, top, bits, tol):
    imgs, _ = frames
    out = tmp_path / f"r{ext}"
    res = cli("relight", fspace, "-o", out, "--exposure=-3", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["format"] == ext[1:] and rep["linear"] is False
    assert rep["bits"] == bits and rep["display"] == "srgb"
    clip = rep["clipped"]
    assert set(clip) == {"pixels", "over", "under", "over_fraction", "under_fraction"}
    assert clip["pixels"] == H * W and clip["under"] == 0
    ref_lin = reference(imgs, {}, -3.0)
    assert clip["over"] == int(np.count_nonzero(np.any(ref_lin > 1.0, axis=2)))
    got, info = read_pixels(out)
    assert got.dtype == dtype and got.shape == (H, W, 3)
    ref = _display_ref(imgs, -3.0, top)
    if tol is None:
        # random pixels are JPEG's worst case; the block averages survive compression
        np.testing.assert_allclose(got.mean(axis=(0, 1)), ref.mean(axis=(0, 1)), atol=3)
    else:
        assert np.abs(got.astype(float) - ref).max() <= tol


def test_relight_display_p3_png(tmp_path, cli, fspace):
    out = tmp_path / "p3.png"
    res = cli("relight", fspace, "-o", out, "--display", "display-p3", "--exposure=-3", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["display"] == "display-p3"
    assert read_pixels(out)[0].dtype == np.uint8


def test_relight_text_output(tmp_path, cli, fspace):
    out = tmp_path / "r.png"
    res = cli("relight", fspace, "-o", out)
    assert res.code == 0, res.err
    assert res.out.startswith(f"wrote {out} (png, {W}×{H}, srgb; clipped:")
    assert res.err == ""


def test_force_replaces_existing_output(tmp_path, cli, frames, fspace):
    imgs, _ = frames
    out = tmp_path / "r.exr"
    assert cli("relight", fspace, "-o", out, "--set", "key=0").code == 0
    first = sha(out)
    before = snapshot(tmp_path)
    assert_clean_error(cli("relight", fspace, "-o", out, "--set", "key=2"), contains="exists")
    assert_untouched(tmp_path, before)
    res = cli("relight", fspace, "-o", out, "--set", "key=2", "--force")
    assert res.code == 0, res.err
    assert sha(out) != first
    np.testing.assert_allclose(read_pixels(out)[0], reference(imgs, {"key": 2 * np.eye(3)}),
                               rtol=RTOL_FLOAT32_SUM)
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


def test_ingest_force_replaces_existing_output(tmp_path, cli, frames):
    out = tmp_path / "space.exr"
    out.write_bytes(b"old")
    before = snapshot(tmp_path)
    assert_clean_error(cli("ingest", *frames[1].values(), "-o", out), contains="exists")
    assert_untouched(tmp_path, before)
    res = cli("ingest", *frames[1].values(), "-o", out, "--force")
    assert res.code == 0, res.err
    assert out.read_bytes() != b"old"
    from rendspace_photo import load_space

    assert load_space(out).names == NAMES


def test_allow_nonfinite_reports_count(tmp_path, cli, frames):
    imgs, paths = frames
    bad = imgs["fill"].copy()
    bad[0, 0, 0], bad[1, 2, 1], bad[3, 3, 2] = np.nan, np.inf, -np.inf
    nanfile = write_exr(tmp_path / "in" / "fill.exr", bad)
    out = tmp_path / "s.exr"
    res = cli("ingest", paths["key"], nanfile, "-o", out, "--allow-nonfinite", "--float",
              "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["nonfinite_replaced"] == 3
    from rendspace_photo import load_space

    sp = load_space(out)
    fill = sp.images[sp.index("fill")]
    assert np.all(np.isfinite(fill))
    assert fill[0, 0, 0] == fill[1, 2, 1] == fill[3, 3, 2] == 0
    text = cli("ingest", paths["key"], nanfile, "-o", tmp_path / "t.exr", "--allow-nonfinite")
    assert text.code == 0 and "3 NaN/Inf values replaced by 0" in text.out


# --- the error contract: ingest --------------------------------------------------------------
def _truncated_exr(d, rng):
    p = write_exr(d / "trunc.exr", rng.uniform(0.1, 1.0, (H, W, 3)))
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    return p


def _case_ingest(kind, tmp_path, paths, rng):
    """(argv after 'ingest', expected fragment of the message, output path) for one bad input."""
    d = tmp_path / "in"
    out = tmp_path / "out.exr"
    k, f = str(paths["key"]), str(paths["fill"])
    if kind == "missing":
        return [k, str(d / "nosuch.exr"), "-o", out], "does not exist", out
    if kind == "truncated":
        return [k, _truncated_exr(d, rng), "-o", out], "trunc.exr", out
    if kind == "text_as_exr":
        (d / "notes.exr").write_text("this is not an image\n")
        return [k, d / "notes.exr", "-o", out], "notes.exr", out
    if kind == "directory_input":
        (d / "sub.exr").mkdir()
        return [k, d / "sub.exr", "-o", out], "directory", out
    if kind == "exposure_missing_beside_exif":
        # An 8-bit frame with EXIF exposure beside a linear frame with none: no common scale.
        import OpenImageIO as oiio

        spec = oiio.ImageSpec(W, H, 3, oiio.UINT8)
        spec.attribute("ExposureTime", 0.01)
        spec.attribute("FNumber", 8.0)
        spec.attribute("Exif:PhotographicSensitivity", 100)
        buf = oiio.ImageBuf(spec)
        assert buf.write(str(d / "photo.jpg"))
        return ([k, d / "photo.jpg", "-o", out],
                "ExposureTime is known for 1 of 2 frames (photo.jpg) but missing for 1 (key.exr)",
                out)
    if kind == "sizes_differ":
        small = write_exr(d / "small.exr", rng.uniform(0.1, 1, (H // 2, W, 3)))
        return [k, small, "-o", out], "different size", out
    if kind == "nonfinite":
        img = rng.uniform(0.1, 1, (H, W, 3)).astype(np.float32)
        img[2, 3, 1] = np.nan
        img[4, 5, 0] = np.inf
        nan = write_exr(d / "hot.exr", img)
        return [k, nan, "-o", out], "hot: 2", out
    if kind == "duplicate_stems":
        (tmp_path / "other").mkdir()
        twin = write_exr(tmp_path / "other" / "key.exr", rng.uniform(0.1, 1, (H, W, 3)))
        return [k, twin, "-o", out], "duplicate light name(s) key", out
    if kind == "duplicate_names":
        # The same NAME= twice is a bracket, and linear frames without exposures cannot merge.
        return [f"a={k}", f"a={f}", "-o", out], "no ExposureTime", out
    if kind == "bad_name":
        return [f"key.light={k}", "-o", out], "key.light", out
    if kind == "unknown_ambient":
        return [k, f, "--ambient", "zzz", "-o", out], "zzz", out
    if kind == "unknown_colour_space":
        return [k, f, "--colour-space", "adobe", "-o", out], "adobe", out
    if kind == "half_overflow":
        hot = write_exr(d / "sun.exr", np.full((H, W, 3), 1e5, np.float32))
        return [k, hot, "-o", out], "--float", out
    if kind == "output_dir_missing":
        out = tmp_path / "nodir" / "out.exr"
        return [k, f, "-o", out], "does not exist", out
    if kind == "output_exists":
        out.write_bytes(b"keep me")
        return [k, f, "-o", out], "exists", out
    if kind == "output_is_input":
        return [k, f, "-o", paths["key"], "--force"], "also an input", paths["key"]
    if kind == "output_is_input_other_spelling":
        return [k, f, "-o", d / ".." / "in" / "fill.exr", "--force"], "also an input", f
    if kind == "output_not_exr":
        out = tmp_path / "out.png"
        return [k, f, "-o", out], ".exr", out
    if kind == "output_is_directory":
        out = tmp_path / "adir.exr"
        out.mkdir()
        return [k, f, "-o", out, "--force"], "directory", out
    if kind == "no_files":
        return ["-o", out], "--manifest", out
    if kind == "unknown_option":
        return [k, "-o", out, "--frobnicate"], "frobnicate", out
    raise AssertionError(kind)


INGEST_CASES = ["missing", "truncated", "text_as_exr", "directory_input",
                "exposure_missing_beside_exif",
                "sizes_differ", "nonfinite", "duplicate_stems", "duplicate_names", "bad_name",
                "unknown_ambient", "unknown_colour_space", "half_overflow", "output_dir_missing",
                "output_exists", "output_is_input", "output_is_input_other_spelling",
                "output_not_exr", "output_is_directory", "no_files", "unknown_option"]


@pytest.mark.parametrize("kind", INGEST_CASES)
def test_ingest_bad_input(kind, tmp_path, cli, frames, rng):
    argv, fragment, out = _case_ingest(kind, tmp_path, frames[1], rng)
    existed = Path(out).exists()
    before = snapshot(tmp_path)
    res = cli("ingest", *argv)
    assert_clean_error(res, contains=fragment)
    assert res.out == ""
    assert_untouched(tmp_path, before)  # inputs unchanged, no output, no .partial
    assert Path(out).exists() == existed


def test_ingest_half_overflow_works_with_float(tmp_path, cli, frames):
    hot = write_exr(tmp_path / "in" / "sun.exr", np.full((H, W, 3), 1e5, np.float32))
    res = cli("ingest", frames[1]["key"], hot, "-o", tmp_path / "s.exr", "--float")
    assert res.code == 0, res.err


# --- the error contract: relight -------------------------------------------------------------
def _case_relight(kind, tmp_path, space, rng):
    """(argv after 'relight', expected message fragment, output path)."""
    out = tmp_path / "out.exr"

    def look(text, name="look.json"):
        p = tmp_path / name
        p.write_text(text)
        return ["--look", p]

    base = [space, "-o", out]
    if kind == "missing_space":
        return [tmp_path / "nosuch.exr", "-o", out], "does not exist", out
    if kind == "truncated_space":
        t = tmp_path / "trunc.exr"
        data = Path(space).read_bytes()
        t.write_bytes(data[: len(data) // 2])
        return [t, "-o", out], "trunc.exr", out
    if kind == "text_as_exr":
        (tmp_path / "notes.exr").write_text("not an exr")
        return [tmp_path / "notes.exr", "-o", out], "notes.exr", out
    if kind == "plain_rgb_exr":
        plain = write_exr(tmp_path / "plain.exr", rng.uniform(0, 1, (H, W, 3)))
        return [plain, "-o", out], "not a rendering space", out
    if kind == "space_duplicate_names":
        import OpenImageIO as oiio

        from rendspace_photo.io.store import FORMAT_VERSION, HEADER_KEY

        p = tmp_path / "dups.exr"
        spec = oiio.ImageSpec(W, H, 3, oiio.FLOAT)
        spec.channelnames = ("a.R", "a.G", "a.B")
        spec.attribute(HEADER_KEY, json.dumps({
            "format": "rendspace-space", "version": FORMAT_VERSION, "names": ["a", "a"],
            "bands": ["R", "G", "B"], "lights": [{}, {}], "colour_space": "linear-srgb",
            "storage": "float"}))
        o = oiio.ImageOutput.create(str(p))
        assert o.open(str(p), spec) and o.write_image(np.ones((H, W, 3), np.float32))
        o.close()
        return [p, "-o", out], "duplicate light name", out
    if kind == "unknown_light":
        return base + ["--set", "zzz=1"], "'zzz'", out
    if kind == "misspelt_light":
        return base + ["--set", "kye=1"], "did you mean 'key'", out
    if kind in ("value_abc", "value_pair", "value_kk", "value_empty", "value_inf",
                "value_two_colours"):
        value = {"value_abc": "abc", "value_pair": "1,2", "value_kk": "3200KK", "value_empty": "",
                 "value_inf": "1e999", "value_two_colours": "3200K*D65"}[kind]
        frag = {"value_abc": "abc", "value_pair": "2 values", "value_kk": "3200KK",
                "value_empty": "empty", "value_inf": "finite",
                "value_two_colours": "3200K*D65"}[kind]
        return base + ["--set", f"key={value}"], frag, out
    if kind == "set_without_equals":
        return base + ["--set", "key"], "NAME=VALUE", out
    if kind == "set_twice":
        return base + ["--set", "key=1", "--set", "key=2"], "twice", out
    if kind == "only_unknown":
        return base + ["--only", "key,zzz"], "zzz", out
    if kind == "exposure_not_number":
        return base + ["--exposure", "abc"], "abc", out
    if kind == "exposure_too_large":
        return base + ["--exposure=100"], "64", out
    if kind == "unknown_display":
        return [space, "-o", tmp_path / "o.png", "--display", "cmyk"], "cmyk", tmp_path / "o.png"
    if kind == "look_invalid_json":
        return base + look("{weights: "), "not valid JSON", out
    if kind == "look_not_object":
        return base + look("[1, 2, 3]"), "JSON object", out
    if kind == "look_no_weights":
        return base + look('{"exposure": 1}'), "'weights'", out
    if kind == "look_weights_not_object":
        return base + look('{"weights": [1, 2, 3]}'), "'weights' must be an object", out
    if kind == "look_weight_string":
        return base + look('{"weights": {"key": "bright"}}'), "'key'", out
    if kind == "look_weight_bool":
        return base + look('{"weights": {"key": true}}'), "'key'", out
    if kind == "look_weight_wrong_length":
        return base + look('{"weights": {"key": [1, 2]}}'), "2 values", out
    if kind == "look_weight_unknown_key":
        return base + look('{"weights": {"key": {"brightness": 2}}}'), "brightness", out
    if kind == "look_exposure_string":
        return base + look('{"weights": {}, "exposure": "1"}'), "exposure", out
    if kind == "look_unknown_light":
        return base + look('{"weights": {"zzz": 1}}'), "'zzz'", out
    if kind == "look_duplicate_light":
        return base + look('{"weights": {"key": 1, "key": 2}}'), "duplicate key 'key'", out
    if kind == "look_duplicate_nested":
        return base + look('{"weights": {"key": {"ev": 1, "ev": 2}}}'), "duplicate key 'ev'", out
    if kind == "look_missing":
        return base + ["--look", tmp_path / "nolook.json"], "does not exist", out
    if kind == "look_binary":
        (tmp_path / "bin.json").write_bytes(b"\xff\xfe\x00garbage")
        return base + ["--look", tmp_path / "bin.json"], "bin.json", out
    if kind == "output_dir_missing":
        o = tmp_path / "nodir" / "r.exr"
        return [space, "-o", o], "does not exist", o
    if kind == "output_exists":
        out.write_bytes(b"keep me")
        return base, "exists", out
    if kind == "output_is_space":
        return [space, "-o", space], "exists", space
    if kind == "output_is_space_force":
        return [space, "-o", space, "--force"], "also an input", space
    if kind == "output_is_look_force":
        args = look('{"weights": {}}')
        return [space, "-o", args[1], "--force"] + args, "also an input", args[1]
    if kind == "output_unknown_extension":
        o = tmp_path / "out.bmp"
        return [space, "-o", o], "unknown output format", o
    if kind == "output_no_extension":
        o = tmp_path / "out"
        return [space, "-o", o], "unknown output format", o
    if kind == "half_overflow":
        return base + ["--half", "--set", "key=1e5"], "half-float maximum", out
    raise AssertionError(kind)


RELIGHT_CASES = [
    "missing_space", "truncated_space", "text_as_exr", "plain_rgb_exr", "space_duplicate_names",
    "unknown_light",
    "misspelt_light", "value_abc", "value_pair", "value_kk", "value_empty", "value_inf",
    "value_two_colours", "set_without_equals", "set_twice", "only_unknown",
    "exposure_not_number", "exposure_too_large", "unknown_display", "look_invalid_json",
    "look_not_object", "look_no_weights", "look_weights_not_object", "look_weight_string",
    "look_weight_bool", "look_weight_wrong_length", "look_weight_unknown_key",
    "look_exposure_string", "look_unknown_light", "look_duplicate_light",
    "look_duplicate_nested", "look_missing", "look_binary", "output_dir_missing",
    "output_exists", "output_is_space", "output_is_space_force", "output_is_look_force",
    "output_unknown_extension", "output_no_extension", "half_overflow",
]


@pytest.mark.parametrize("kind", RELIGHT_CASES)
def test_relight_bad_input(kind, tmp_path, cli, space, rng):
    argv, fragment, out = _case_relight(kind, tmp_path, space, rng)
    existed = Path(out).exists()
    before = snapshot(tmp_path)
    res = cli("relight", *argv)
    assert_clean_error(res, contains=fragment)
    assert res.out == ""
    assert_untouched(tmp_path, before)
    assert Path(out).exists() == existed


def test_relight_unknown_light_is_named_in_message(tmp_path, cli, space):
    res = cli("relight", space, "-o", tmp_path / "o.exr", "--set", "window=2")
    assert_clean_error(res, contains="unknown light 'window'")
    assert "key, fill, amb" in res.err  # and the lights there are


def test_relight_camera_space_refused_for_png(tmp_path, cli, frames):
    sp = tmp_path / "cam.exr"
    assert cli("ingest", *frames[1].values(), "-o", sp, "--colour-space", "camera").code == 0
    before = snapshot(tmp_path)
    res = cli("relight", sp, "-o", tmp_path / "cam.png")
    assert_clean_error(res, contains="primaries")
    assert_untouched(tmp_path, before)
    # EXR output of a camera-RGB space is fine.
    res = cli("relight", sp, "-o", tmp_path / "cam.exr.out.exr", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["colour_space"] == "camera"


def test_usage_errors_are_one_line(cli):
    assert_clean_error(cli("bogus"), contains="invalid choice")
    assert_clean_error(cli("relight"), contains="required")
    assert_clean_error(cli("info"), contains="required")


def test_info_bad_inputs(tmp_path, cli, rng):
    plain = write_exr(tmp_path / "plain.exr", rng.uniform(0, 1, (H, W, 3)))
    assert_clean_error(cli("info", plain), contains="not a rendering space")
    assert_clean_error(cli("info", tmp_path / "nosuch.exr"), contains="does not exist")


# --- --debug and the real console script -----------------------------------------------------
def test_debug_raises_in_process(tmp_path, space):
    from rendspace_photo.cli import main
    from rendspace_photo.errors import InputError, WeightError

    with pytest.raises(WeightError, match="zzz"):
        main(["relight", str(space), "-o", str(tmp_path / "o.exr"), "--set", "zzz=1", "--debug"])
    with pytest.raises(InputError):
        main(["--debug", "relight", str(tmp_path / "nosuch.exr"), "-o", str(tmp_path / "o.exr")])
    assert not (tmp_path / "o.exr").exists()


def _script(*args, cwd):
    if not SCRIPT.exists():  # pragma: no cover - the package is installed in the venv
        pytest.skip(f"console script {SCRIPT} not installed")
    env = dict(os.environ)
    env.pop("PYTHONWARNINGS", None)
    return subprocess.run([str(SCRIPT), *map(str, args)], cwd=cwd, capture_output=True,
                          text=True, timeout=120, env=env)


def test_console_script_bad_input_is_one_line(tmp_path, rng):
    plain = write_exr(tmp_path / "plain.exr", rng.uniform(0, 1, (H, W, 3)))
    before = snapshot(tmp_path)
    proc = _script("relight", plain, "-o", tmp_path / "o.exr", "--set", "key=2", cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    lines = [ln for ln in proc.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and lines[0].startswith("error: "), proc.stderr
    assert "not a rendering space" in lines[0]
    assert "Traceback" not in proc.stderr
    assert proc.stdout == ""
    assert_untouched(tmp_path, before)


def test_console_script_debug_shows_traceback(tmp_path, rng):
    plain = write_exr(tmp_path / "plain.exr", rng.uniform(0, 1, (H, W, 3)))
    proc = _script("relight", plain, "-o", tmp_path / "o.exr", "--debug", cwd=tmp_path)
    assert proc.returncode != 0
    assert "Traceback" in proc.stderr
    assert "FormatError" in proc.stderr
    assert not (tmp_path / "o.exr").exists()


# --- option placement, output-kind checks, labels ------------------------------------------------
def test_json_and_debug_before_the_command(cli, space):
    res = cli("--json", "info", space)
    assert res.code == 0
    assert json.loads(res.out)["n_lights"] == 3


@pytest.mark.parametrize("argv,needle", [
    (["--half"], "--half applies to EXR"),
    (["--display", "srgb"], None),
])
def test_output_options_must_fit_the_format(tmp_path, cli, space, argv, needle):
    png = tmp_path / "o.png"
    exr = tmp_path / "o.exr"
    if needle:
        before = snapshot(tmp_path)
        assert_clean_error(cli("relight", space, "-o", png, *argv), contains=needle)
        assert_untouched(tmp_path, before)
    else:
        before = snapshot(tmp_path)
        assert_clean_error(cli("relight", space, "-o", exr, *argv), contains="EXR stays linear")
        assert_untouched(tmp_path, before)
        assert cli("relight", space, "-o", png, *argv).code == 0


def test_ingest_rejects_a_non_exr_output_before_reading(tmp_path, cli):
    res = cli("ingest", tmp_path / "missing.exr", "-o", tmp_path / "space.tif")
    assert_clean_error(res, contains=".exr")


def test_display_p3_png_is_labelled_p3(tmp_path, cli, space):
    import OpenImageIO as oiio

    out = tmp_path / "p3.png"
    assert cli("relight", space, "-o", out, "--display", "display-p3").code == 0
    inp = oiio.ImageInput.open(str(out))
    assert "p3" in inp.spec().getattribute("oiio:ColorSpace").lower()
    inp.close()


def test_band_changing_look_needs_an_output_colour_space_for_display(tmp_path, cli, space):
    look = tmp_path / "mono.json"
    look.write_text(json.dumps({"weights": {}, "output_matrix": [[0.2, 0.7, 0.1]]}))
    before = snapshot(tmp_path)
    assert_clean_error(cli("relight", space, "--look", look, "-o", tmp_path / "m.png"),
                       contains="output_colour_space")
    assert_untouched(tmp_path, before)
    assert cli("relight", space, "--look", look, "-o", tmp_path / "m.exr").code == 0
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(tmp_path / "m.exr"))
    assert inp.spec().nchannels == 1
    assert inp.spec().getattribute("rendspace/colour_space") == "unspecified"
    inp.close()


def test_version(cli, capsys):
    with pytest.raises(SystemExit) as exc:
        cli("--version")
    assert exc.value.code == 0


def test_progress_line_is_per_run_and_ends_before_other_messages():
    """The progress line belongs to one run (no module state): drawn only on a terminal, ended
    by :meth:`ProgressLine.end` so an error line starts on its own line, and closed by the last
    step itself."""
    import io

    from rendspace_photo.cli.common import ProgressLine

    class Tty(io.StringIO):
        def isatty(self):
            return True

    assert ProgressLine(io.StringIO()).reporter(False) is None      # a pipe or a log: none
    a, b = ProgressLine(Tty()), ProgressLine(Tty())
    assert a.reporter(True) is None                                 # --json: none
    step = a.reporter(False)
    step(1, 3, "key")
    assert a.open and not b.open                                    # one run's state only
    a.end()
    assert not a.open and a.stream.getvalue().endswith("\n")
    step(3, 3, "fill")                                              # the last step ends it
    assert not a.open and a.stream.getvalue().endswith("\n")
    a.end()
    assert a.stream.getvalue().count("\n") == 2                     # no empty line added


@pytest.mark.parametrize("json_out, tty, shown", [(False, False, True), (False, True, True),
                                                   (True, True, True), (True, False, False)])
def test_long_commands_say_what_they_do_unless_json_on_a_pipe(json_out, tty, shown):
    """bench/demo/warmup messages: always in text mode; with --json only on a terminal (a
    45-minute `bench --json` used to run in silence), never into a pipe's or a log's stderr."""
    import argparse
    import io

    from rendspace_photo.cli.common import message_lines

    class Stream(io.StringIO):
        def isatty(self):
            return tty

    stream = Stream()
    say = message_lines(argparse.Namespace(json=json_out), stream)
    assert (say is not None) == shown
    if say is not None:
        say("  relight: read bound …")
        assert stream.getvalue() == "  relight: read bound …\n"
