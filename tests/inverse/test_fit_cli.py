"""``rendspace fit``: FIT.json is a look file that reproduces the target, and the error contract.

Error contract (every bad input below): exit status 2, exactly one ``error: …`` line on stderr, no
traceback, nothing on stdout, no output file (nor a ``.partial`` leftover), and every input
byte-for-byte unchanged.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from rendspace_photo import RenderingSpace, load_space, save_space
from rendspace_photo.inverse import fit
from tests.helpers import (RTOL_FLOAT32_SUM, assert_clean_error, assert_untouched, read_pixels,
                           snapshot, write_exr, write_png, write_video)

H, W = 48, 64
FIT_KEYS = {"weights", "mode", "constraints", "residual_rms", "relative_residual", "rank",
            "condition", "solver", "contribution"}


# --- helpers ---------------------------------------------------------------------------------
def true_weights(mode, names, seed=0):
    """(look-file weights, (N, 3, 3) matrices) of the kind ``mode`` fits."""
    r = np.random.default_rng(seed)
    s = r.uniform(0.3, 2.0, len(names))
    if mode == "scalar":
        mats = s[:, None, None] * np.eye(3)
        return {n: float(v) for n, v in zip(names, s)}, mats
    if mode == "rgb":
        mats = np.stack([np.diag(v * r.uniform(0.6, 1.4, 3)) for v in s])
        return {n: np.diag(m).tolist() for n, m in zip(names, mats)}, mats
    mats = s[:, None, None] * np.eye(3) + 0.15 * r.standard_normal((len(names), 3, 3))
    return {n: {"matrix": m.tolist()} for n, m in zip(names, mats)}, mats


def image_of(space, mats):
    return np.einsum("nhwc,nmc->hwm", space.images.astype(np.float64), mats)


def matrices_of(weights, names):
    out = []
    for n in names:
        v = weights[n]
        out.append(v * np.eye(3) if isinstance(v, float) else
                   np.diag(v) if isinstance(v, list) else np.array(v["matrix"]))
    return np.stack(out)


# --- fixtures --------------------------------------------------------------------------------
@pytest.fixture
def work(tmp_path, room):
    """tmp_path with space.exr (the room, float storage) and its in-memory copy."""
    space = RenderingSpace(room.images, room.names, kinds=room.kinds)
    path = tmp_path / "space.exr"
    save_space(space, path, storage="float")
    return tmp_path, path, load_space(path)


@pytest.fixture
def target(work):
    """A noisy target EXR (a mix of the room's lights) and its pixels."""
    d, _, space = work
    _, mats = true_weights("scalar", space.names, seed=5)
    img = image_of(space, mats)
    img = img + 0.02 * img.mean() * np.random.default_rng(3).standard_normal(img.shape)
    img = img.astype(np.float32)
    return write_exr(d / "target.exr", img), img


# --- happy paths -----------------------------------------------------------------------------
@pytest.mark.parametrize("mode", ["scalar", "rgb", "matrix"])
def test_fit_json_relights_to_the_target(work, cli, mode):
    d, sp_path, space = work
    look, mats = true_weights(mode, space.names, seed=1)
    img = image_of(space, mats)
    t = write_exr(d / "t.exr", img.astype(np.float32))
    res = cli("fit", sp_path, t, "-o", d / "FIT.json", "--mode", mode)
    assert res.code == 0, res.err
    assert res.err == ""
    assert res.out.startswith(f"wrote {d / 'FIT.json'}: {mode} fit, relative residual ")
    obj = json.loads((d / "FIT.json").read_text())
    assert FIT_KEYS <= set(obj)
    assert obj["mode"] == mode and obj["solver"] == "gram"
    assert obj["rank"] == 5 * (3 if mode == "matrix" else 1)
    assert obj["relative_residual"] < 1e-6
    assert obj["constraints"] == {"nonneg": False, "bounds": None, "ridge": 0.0}
    assert sum(obj["contribution"].values()) == pytest.approx(1.0)
    assert list(obj["weights"]) == list(space.names)
    np.testing.assert_allclose(matrices_of(obj["weights"], space.names), mats, atol=1e-6)
    # the look file relights to the target
    r2 = cli("relight", sp_path, "--look", d / "FIT.json", "-o", d / "relit.exr")
    assert r2.code == 0, r2.err
    relit = read_pixels(d / "relit.exr")[0].astype(np.float64)
    assert np.max(np.abs(relit - img)) <= 10 * RTOL_FLOAT32_SUM * np.abs(img).max()


def test_json_prints_what_the_file_holds(work, cli, target):
    d, sp_path, _ = work
    res = cli("fit", sp_path, target[0], "-o", d / "FIT.json", "--json")
    assert res.code == 0, res.err
    printed = json.loads(res.out)
    assert printed == json.loads((d / "FIT.json").read_text())
    assert FIT_KEYS <= set(printed)
    assert printed["target"] == str(target[0]) and printed["space"] == str(sp_path)
    # also as a global option before the command
    res = cli("--json", "fit", sp_path, target[0], "-o", d / "F2.json")
    assert res.code == 0 and FIT_KEYS <= set(json.loads(res.out))


def test_image_and_residual_are_written(work, cli, target):
    d, sp_path, space = work
    tpath, timg = target
    res = cli("fit", sp_path, tpath, "-o", d / "FIT.json", "--image", d / "fit.exr",
              "--residual", d / "res.exr", "--mode", "rgb")
    assert res.code == 0, res.err
    fitted = read_pixels(d / "fit.exr")[0].astype(np.float64)
    resid = read_pixels(d / "res.exr")[0].astype(np.float64)
    np.testing.assert_allclose(resid, timg - fitted, rtol=0, atol=1e-6)
    obj = json.loads((d / "FIT.json").read_text())
    assert np.sqrt(np.mean(resid ** 2)) == pytest.approx(obj["residual_rms"], rel=1e-4)
    # relighting with FIT.json reproduces the fitted image
    assert cli("relight", sp_path, "--look", d / "FIT.json", "-o", d / "relit.exr").code == 0
    relit = read_pixels(d / "relit.exr")[0].astype(np.float64)
    np.testing.assert_allclose(relit, fitted, rtol=0,
                               atol=RTOL_FLOAT32_SUM * np.abs(fitted).max())
    # display-referred residual: |r| as 8-bit
    res = cli("fit", sp_path, tpath, "-o", d / "F2.json", "--residual", d / "res.png",
              "--image", d / "fit.png")
    assert res.code == 0, res.err
    assert read_pixels(d / "res.png")[0].dtype == np.uint8
    assert read_pixels(d / "fit.png")[0].shape == (H, W, 3)


def test_directory_of_targets(work, cli):
    d, sp_path, space = work
    tdir, odir = d / "targets", d / "fits"
    tdir.mkdir()
    odir.mkdir()
    truth = {}
    for stem, seed in (("a", 1), ("b", 2), ("c", 3)):
        look, mats = true_weights("scalar", space.names, seed=seed)
        write_exr(tdir / f"{stem}.exr", image_of(space, mats))
        truth[stem] = mats
    (tdir / "notes.txt").write_text("not a target\n")
    res = cli("fit", sp_path, tdir, "-o", odir, "--json")
    assert res.code == 0, res.err
    assert sorted(p.name for p in odir.iterdir()) == ["a.fit.json", "b.fit.json", "c.fit.json"]
    summary = json.loads(res.out)["fits"]
    assert [s["output"] for s in summary] == [str(odir / f"{s}.fit.json") for s in "abc"]
    for stem, mats in truth.items():
        obj = json.loads((odir / f"{stem}.fit.json").read_text())
        assert FIT_KEYS <= set(obj) and obj["target"] == str(tdir / f"{stem}.exr")
        np.testing.assert_allclose(matrices_of(obj["weights"], space.names), mats, atol=1e-6)
    text = cli("fit", sp_path, tdir, "-o", odir, "--force")
    assert text.code == 0 and text.out.count("wrote ") == 3


def test_display_referred_png_target(work, cli):
    import colour

    d, sp_path, space = work
    _, mats = true_weights("scalar", space.names, seed=7)
    lin = image_of(space, mats)
    lin = 0.9 * lin / lin.max()
    code = np.round(np.asarray(colour.cctf_encoding(lin, function="sRGB")) * 255)
    png = write_png(d / "paint.png", code)
    res = cli("fit", sp_path, png, "-o", d / "FIT.json", "--json")
    assert res.code == 0, res.err
    obj = json.loads(res.out)
    decoded = np.asarray(colour.cctf_decoding(code / 255.0, function="sRGB"), np.float32)
    ref = fit(space, decoded)
    np.testing.assert_allclose(matrices_of(obj["weights"], space.names), ref.matrices,
                               rtol=0, atol=1e-5)  # float32 rounding of the decode
    expect = mats[:, 0, 0] * 0.9 / image_of(space, mats).max()
    np.testing.assert_allclose([obj["weights"][n] for n in space.names], expect, rtol=5e-3)


def test_options_reach_the_fit(work, cli, target):
    d, sp_path, space = work
    tpath, timg = target
    mask = np.full((H, W), 255, np.uint8)
    mask[:, :10] = 0
    mpath = write_png(d / "mask.png", mask)
    argv = ["--nonneg", "--bounds=-1,1.2", "--ridge=0.01", "--robust", "huber", "--mask", mpath]
    res = cli("fit", sp_path, tpath, "-o", d / "FIT.json", "--json", "--mode", "rgb", *argv)
    assert res.code == 0, res.err
    obj = json.loads(res.out)
    assert obj["constraints"] == {"nonneg": True, "bounds": [-1.0, 1.2], "ridge": 0.01}
    assert obj["robust"]["loss"] == "huber"
    assert obj["pixels_used"] <= H * (W - 10)
    ref = fit(space, timg, mode="rgb", nonneg=True, bounds=(-1, 1.2), ridge=0.01,
              robust="huber", mask=mask / 255.0)
    # The same sums in the same order: the residual that drives the Huber weights is a float64
    # pass in fixed chunks (normal.residual_pass), not the relight kernel's float32 image, whose
    # last bit depended on where the blocks of a lazy read fell (a robust fit once ended 2.5e-8
    # apart); what remains is the JSON round trip of the weights (repr: exact) and BLAS.
    np.testing.assert_allclose(matrices_of(obj["weights"], space.names), ref.matrices,
                               rtol=1e-9, atol=1e-12)


def test_nonfinite_target_pixels_warn_and_are_counted(work, cli, target):
    d, sp_path, space = work
    timg = target[1].copy()
    timg[1, 2, 0], timg[3, 4, :], timg[5, 6, 2] = np.nan, np.inf, -np.inf
    t = write_exr(d / "holes.exr", timg)
    res = cli("fit", sp_path, t, "-o", d / "FIT.json")
    assert res.code == 0, res.err
    assert res.err.strip() == ("warning: holes.exr: 3 target pixel(s) with NaN/Inf left out of "
                               "the fit")
    obj = json.loads((d / "FIT.json").read_text())
    assert obj["nonfinite_target_pixels"] == 3 and obj["pixels_used"] == H * W - 3
    assert len(obj["warnings"]) == 1
    finite = np.all(np.isfinite(timg), axis=2)
    ref = fit(space, np.where(np.isfinite(timg), timg, 0), mask=finite.astype(float))
    assert [obj["weights"][n] for n in space.names] == pytest.approx(
        [ref.weights[n] for n in space.names], rel=1e-12)


def test_dead_and_duplicate_lights_are_reported(tmp_path, cli, rng):
    B = rng.uniform(0.1, 1.0, (4, 12, 16, 3)).astype(np.float32)
    B[1] = B[0]
    B[3] = 0.0
    sp = RenderingSpace(B, ["a", "a2", "b", "off"])
    save_space(sp, tmp_path / "s.exr", storage="float")
    t = write_exr(tmp_path / "t.exr", B[0] + 0.5 * B[2])
    res = cli("fit", tmp_path / "s.exr", t, "-o", tmp_path / "FIT.json", "--json")
    assert res.code == 0, res.err
    obj = json.loads(res.out)
    assert obj["dead"] == ["off"] and obj["weights"]["off"] == 0.0
    assert obj["rank"] == 2
    assert obj["weights"]["a"] == pytest.approx(0.5) and obj["weights"]["a2"] == pytest.approx(0.5)
    assert obj["weights"]["b"] == pytest.approx(0.5)
    err = res.err.splitlines()
    assert any("dead" in ln and "off" in ln for ln in err)
    assert any("near-duplicate" in ln for ln in err)
    assert all(ln.startswith("warning: t.exr: ") for ln in err)


def test_infinite_condition_is_null_in_strict_json(tmp_path, cli):
    save_space(RenderingSpace(np.zeros((2, 6, 8, 3), np.float32), ["a", "b"]), tmp_path / "s.exr",
               storage="float")
    t = write_exr(tmp_path / "t.exr", np.ones((6, 8, 3)))
    res = cli("fit", tmp_path / "s.exr", t, "-o", tmp_path / "FIT.json", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["condition"] is None
    text = (tmp_path / "FIT.json").read_text()
    assert "Infinity" not in text and "NaN" not in text


@pytest.mark.slow
def test_space_made_by_ingest(tmp_path, cli, room):
    """A half-stored space from `rendspace ingest`: targets made of its values fit exactly."""
    frames = [write_exr(tmp_path / f"{n}.exr", room.images[i]) for i, n in enumerate(room.names)]
    res = cli("ingest", *frames, "--ambient", "ambient", "-o", tmp_path / "s.exr")
    assert res.code == 0, res.err
    space = load_space(tmp_path / "s.exr")
    assert space.storage == "half"
    _, mats = true_weights("rgb", space.names, seed=4)
    t = write_exr(tmp_path / "t.exr", image_of(space, mats))
    res = cli("fit", tmp_path / "s.exr", t, "-o", tmp_path / "FIT.json", "--mode", "rgb",
              "--json")
    assert res.code == 0, res.err
    np.testing.assert_allclose(matrices_of(json.loads(res.out)["weights"], space.names), mats,
                               atol=1e-6)


def test_force_replaces_an_existing_fit(work, cli, target):
    d, sp_path, _ = work
    out = d / "FIT.json"
    out.write_text("old\n")
    res = cli("fit", sp_path, target[0], "-o", out, "--force")
    assert res.code == 0, res.err
    assert FIT_KEYS <= set(json.loads(out.read_text()))


# --- the error contract ----------------------------------------------------------------------
def _case(kind, d, sp_path, tpath, rng):
    """(argv after 'fit', fragment of the message, output path) for one bad input."""
    out = d / "FIT.json"
    base = [sp_path, tpath, "-o", out]
    if kind == "target_size":
        small = write_exr(d / "small.exr", rng.uniform(0, 1, (H // 2, W // 2, 3)))
        return [sp_path, small, "-o", out], "size differs", out
    if kind == "target_bands":
        grey = write_exr(d / "grey.exr", rng.uniform(0, 1, (H, W, 1)), channels=("Y",))
        return [sp_path, grey, "-o", out], "bands differ", out
    if kind == "target_missing":
        return [sp_path, d / "nosuch.exr", "-o", out], "does not exist", out
    if kind == "target_not_an_image":
        (d / "notes.exr").write_text("not an image\n")
        return [sp_path, d / "notes.exr", "-o", out], "notes.exr", out
    if kind == "target_raw":
        (d / "IMG_1.dng").write_bytes(b"II*\x00")
        return [sp_path, d / "IMG_1.dng", "-o", out], "could not be read as a RAW file", out
    if kind == "target_raw_truncated":
        from rendspace_photo._fixtures.dng import write_dng

        write_dng(d / "IMG_2.dng", rng.uniform(0, 0.5, (H, W, 3)), time=1 / 60, noise=False)
        data = (d / "IMG_2.dng").read_bytes()
        (d / "IMG_2.dng").write_bytes(data[: len(data) // 2])
        return [sp_path, d / "IMG_2.dng", "-o", out], "LibRaw could not read it", out
    if kind == "target_raw_size":
        from rendspace_photo._fixtures.dng import write_dng

        write_dng(d / "IMG_3.dng", rng.uniform(0, 0.5, (H // 2, W, 3)), time=1 / 60, noise=False)
        return [sp_path, d / "IMG_3.dng", "-o", out], "size differs", out
    if kind.startswith("video_"):
        (d / "fits").mkdir()
        frames = np.full((3, H, W, 3), 100, np.uint8)
        clip = d / "clip.mp4"
        if kind == "video_corrupt":
            clip.write_bytes(rng.integers(0, 256, 4000, dtype=np.uint8).tobytes())
        elif kind == "video_empty":
            clip.write_bytes(b"")
        elif kind == "video_size":
            assert write_video(clip, frames[:, : H // 2, : W // 2]) is not None
        else:
            assert write_video(clip, frames) is not None
        odir = d / "fits"
        first = odir / "frame_000000.fit.json"
        argv = [sp_path, clip, "-o", odir]
        if kind in ("video_corrupt", "video_empty"):
            return argv, "could not be opened as a video", first
        if kind == "video_size":
            return argv, "size differs", first
        if kind == "video_output_not_a_directory":
            return [sp_path, clip, "-o", out], "-o must be an existing directory", out
        if kind == "video_missing":
            return [sp_path, d / "nosuch.mp4", "-o", odir], "does not exist", first
        if kind == "video_with_image_option":
            return argv + ["--image", d / "fit.exr"], "single target", first
        if kind == "video_step_zero":
            return argv + ["--frame-step", "0"], "--frame-step must be ≥ 1", first
        if kind == "video_max_frames_zero":
            return argv + ["--max-frames", "0"], "--max-frames must be ≥ 1", first
        if kind == "video_response_unknown":
            return argv + ["--response", "bt2100"], "is not one of srgb", first
        if kind == "video_response_missing_curve":
            return argv + ["--response", str(d / "nocurve.json")], "does not exist", first
        if kind == "video_output_exists":
            (odir / "frame_000002.fit.json").write_text("keep me\n")
            return argv, "exists", first
        raise AssertionError(kind)
    if kind == "frame_step_on_an_image":
        return base + ["--frame-step", "2"], "take a video target", out
    if kind == "response_on_an_image":
        return base + ["--response", "srgb"], "--response takes a video target", out
    if kind == "target_all_nan":
        nan = write_exr(d / "nan.exr", np.full((H, W, 3), np.nan))
        return [sp_path, nan, "-o", out], "selects no pixel", out
    if kind == "space_missing":
        return [d / "nosuch.exr", tpath, "-o", out], "does not exist", out
    if kind == "mask_empty":
        m = write_png(d / "black.png", np.zeros((H, W), np.uint8))
        return base + ["--mask", m], "selects no pixel", out
    if kind == "mask_size":
        m = write_png(d / "m.png", np.full((H, W // 2), 255, np.uint8))
        return base + ["--mask", m], "mask size", out
    if kind == "mask_missing":
        return base + ["--mask", d / "nomask.png"], "does not exist", out
    if kind == "matrix_on_spectral":
        save_space(RenderingSpace(rng.uniform(0, 1, (2, H, W, 5)).astype(np.float32),
                                  ["a", "b"]), d / "spectral.exr", storage="float")
        return [d / "spectral.exr", tpath, "-o", out, "--mode", "matrix"], "3-band", out
    if kind == "sun":
        return base + ["--sun"], "sun captures", out
    if kind == "bounds_reversed":
        return base + ["--bounds=2,1"], "LO ≤ HI", out
    if kind.startswith("bounds_malformed"):
        value = {"bounds_malformed_one": "1", "bounds_malformed_three": "1,2,3",
                 "bounds_malformed_words": "a,b", "bounds_malformed_empty": ""}[kind]
        return base + [f"--bounds={value}"], "LO,HI", out
    if kind == "bounds_nan":
        return base + ["--bounds=nan,1"], "numbers", out
    if kind == "bounds_infinite":
        return base + ["--bounds=inf,inf"], "no finite weight", out
    if kind == "ridge_negative":
        return base + ["--ridge=-1"], "≥ 0", out
    if kind == "ridge_nan":
        return base + ["--ridge=nan"], "ridge", out
    if kind == "ridge_not_a_number":
        return base + ["--ridge", "abc"], "abc", out
    if kind == "mode_unknown":
        return base + ["--mode", "diag"], "diag", out
    if kind == "robust_unknown":
        return base + ["--robust", "cauchy"], "cauchy", out
    if kind == "output_exists":
        out.write_text("keep me\n")
        return base, "exists", out
    if kind == "output_dir_missing":
        o = d / "nodir" / "FIT.json"
        return [sp_path, tpath, "-o", o], "does not exist", o
    if kind == "output_is_target":
        return [sp_path, tpath, "-o", tpath, "--force"], "also an input", tpath
    if kind == "output_is_space":
        return [sp_path, tpath, "-o", sp_path, "--force"], "also an input", sp_path
    if kind == "output_is_mask":
        m = write_png(d / "m.png", np.full((H, W), 255, np.uint8))
        return base[:3] + [m, "--mask", m, "--force"], "also an input", m
    if kind == "image_is_target":
        return base + ["--image", tpath, "--force"], "also an input", out
    if kind == "image_exists":
        (d / "fit.exr").write_bytes(b"keep me")
        return base + ["--image", d / "fit.exr"], "exists", out
    if kind == "image_unknown_format":
        return base + ["--image", d / "fit.bmp"], "unknown output format", out
    if kind == "residual_no_extension":
        return base + ["--residual", d / "res"], "unknown output format", out
    if kind == "image_png_of_spectral":
        save_space(RenderingSpace(rng.uniform(0, 1, (2, H, W, 5)).astype(np.float32),
                                  ["a", "b"]), d / "spectral.exr", storage="float")
        return [d / "spectral.exr", tpath, "-o", out, "--image", d / "fit.png"], "EXR", out
    if kind == "dir_output_not_a_directory":
        (d / "targets").mkdir()
        write_exr(d / "targets" / "a.exr", rng.uniform(0, 1, (H, W, 3)))
        return [sp_path, d / "targets", "-o", out], "-o must be an existing directory", out
    if kind == "dir_without_images":
        (d / "targets").mkdir()
        (d / "targets" / "notes.txt").write_text("no images\n")
        (d / "fits").mkdir()
        return [sp_path, d / "targets", "-o", d / "fits"], "no image files", d / "fits" / "x"
    if kind == "dir_with_image_option":
        (d / "targets").mkdir()
        write_exr(d / "targets" / "a.exr", rng.uniform(0, 1, (H, W, 3)))
        (d / "fits").mkdir()
        return ([sp_path, d / "targets", "-o", d / "fits", "--image", d / "fit.exr"],
                "single target", d / "fits" / "a.fit.json")
    if kind == "dir_duplicate_stems":
        (d / "targets").mkdir()
        img = rng.uniform(0, 1, (H, W, 3))
        write_exr(d / "targets" / "a.exr", img)
        write_png(d / "targets" / "a.png", np.round(img * 255))
        (d / "fits").mkdir()
        return [sp_path, d / "targets", "-o", d / "fits"], "a appear", d / "fits" / "a.fit.json"
    if kind == "dir_one_bad_target":
        (d / "targets").mkdir()
        write_exr(d / "targets" / "a.exr", rng.uniform(0, 1, (H, W, 3)))
        write_exr(d / "targets" / "b.exr", rng.uniform(0, 1, (H // 2, W, 3)))
        (d / "fits").mkdir()
        return [sp_path, d / "targets", "-o", d / "fits"], "size differs", d / "fits" / "a.fit.json"
    if kind == "dir_output_exists":
        (d / "targets").mkdir()
        write_exr(d / "targets" / "a.exr", rng.uniform(0, 1, (H, W, 3)))
        write_exr(d / "targets" / "b.exr", rng.uniform(0, 1, (H, W, 3)))
        (d / "fits").mkdir()
        (d / "fits" / "b.fit.json").write_text("keep me\n")
        return [sp_path, d / "targets", "-o", d / "fits"], "exists", d / "fits" / "a.fit.json"
    raise AssertionError(kind)


CASES = ["target_size", "target_bands", "target_missing", "target_not_an_image", "target_raw",
         "target_all_nan", "space_missing", "mask_empty", "mask_size", "mask_missing",
         "matrix_on_spectral", "sun", "bounds_reversed", "bounds_malformed_one",
         "bounds_malformed_three", "bounds_malformed_words", "bounds_malformed_empty",
         "bounds_nan", "bounds_infinite", "ridge_negative", "ridge_nan", "ridge_not_a_number",
         "mode_unknown", "robust_unknown", "output_exists", "output_dir_missing",
         "output_is_target", "output_is_space", "output_is_mask", "image_is_target",
         "image_exists", "image_unknown_format", "residual_no_extension",
         "image_png_of_spectral", "dir_output_not_a_directory", "dir_without_images",
         "dir_with_image_option", "dir_duplicate_stems", "dir_one_bad_target",
         "dir_output_exists", "target_raw_truncated", "target_raw_size", "video_corrupt",
         "video_empty", "video_size", "video_output_not_a_directory", "video_missing",
         "video_with_image_option", "video_step_zero", "video_max_frames_zero",
         "video_output_exists", "frame_step_on_an_image", "video_response_unknown",
         "video_response_missing_curve", "response_on_an_image"]


@pytest.mark.parametrize("kind", CASES)
def test_fit_bad_input(kind, work, cli, target, rng):
    d, sp_path, _ = work
    argv, fragment, out = _case(kind, d, sp_path, target[0], rng)
    existed = Path(out).exists()
    before = snapshot(d)
    res = cli("fit", *argv)
    assert_clean_error(res, contains=fragment)
    assert res.out == ""
    assert_untouched(d, before)
    assert Path(out).exists() == existed
