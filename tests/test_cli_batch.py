"""Batch work (issue 11): ``relight --look A --look B -o DIR/`` (one load, all or none),
``rendspace sheet`` (lights and looks, labelled) and ``fit --exclude`` (leave-one-out)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo import LightInfo, RenderingSpace
from rendspace_photo.io.store import save_space
from tests.helpers import RTOL_FLOAT32_SUM, assert_clean_error, assert_untouched, snapshot

H, W = 48, 64
NAMES = ("key", "fill", "rim")


@pytest.fixture
def work(tmp_path, rng):
    """A float32 space of three smooth lights and three look files."""
    yy, xx = np.mgrid[0:H, 0:W] / max(H, W)
    imgs = np.stack([np.stack([0.2 + xx, 0.3 + 0 * xx, 0.1 + yy], axis=2),
                     np.stack([0.1 + yy, 0.2 + xx * yy, 0.4 + 0 * xx], axis=2),
                     rng.uniform(0.05, 0.5, (H, W, 3))]).astype(np.float32)
    sp = tmp_path / "space.exr"
    save_space(RenderingSpace(imgs, NAMES, lights=[LightInfo() for _ in NAMES]), sp,
               storage="float")
    looks = {"warm": {"weights": {"key": [1.5, 1.0, 0.6], "rim": 0.0}},
             "dim": {"weights": {"fill": 0.25}, "exposure": -1.0},
             "solo": {"weights": {}, "only": ["rim"]}}
    paths = {}
    for n, lk in looks.items():
        paths[n] = tmp_path / f"{n}.json"
        paths[n].write_text(json.dumps(lk))
    return sp, imgs.astype(np.float64), paths


def _expected(imgs, look):
    out = np.zeros((H, W, 3))
    for i, n in enumerate(NAMES):
        if look.get("only") is not None and n not in look["only"]:
            continue
        out += np.asarray(look["weights"].get(n, 1.0)) * imgs[i]
    return out * 2.0 ** look.get("exposure", 0.0)


# --- relight, many looks ---------------------------------------------------------------------
def test_many_looks_one_load_each_file_right(work, cli, tmp_path, monkeypatch):
    sp, imgs, looks = work
    import rendspace_photo.io.store as store

    loads = []
    real = store.load_space
    monkeypatch.setattr(store, "load_space", lambda *a, **k: loads.append(a) or real(*a, **k))
    out = tmp_path / "out"
    res = cli("relight", sp, *[x for p in looks.values() for x in ("--look", p)], "-o",
              f"{out}/", "--json")
    assert res.code == 0, res.err
    assert len(loads) == 1
    rep = json.loads(res.out)
    assert [o["path"] for o in rep["outputs"]] == [str(out / f"{n}.exr") for n in looks]
    from tests.helpers import read_pixels

    for n, p in looks.items():
        got = read_pixels(out / f"{n}.exr")[0]
        want = _expected(imgs, json.loads(p.read_text()))
        np.testing.assert_allclose(got, want, rtol=RTOL_FLOAT32_SUM, atol=1e-7)


def test_many_looks_into_an_existing_folder_as_png(work, cli, tmp_path):
    sp, _, looks = work
    out = tmp_path / "pngs"
    out.mkdir()
    res = cli("relight", sp, "--look", looks["warm"], "--look", looks["dim"], "-o", out,
              "--format", "png")
    assert res.code == 0, res.err
    assert sorted(p.name for p in out.iterdir()) == ["dim.png", "warm.png"]
    assert res.out.count("wrote ") == 2


def test_a_bad_look_leaves_no_output_and_no_folder(work, cli, tmp_path):
    sp, _, looks = work
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"weights": {"nosuch": 2.0}}))
    before = snapshot(tmp_path)
    res = cli("relight", sp, "--look", looks["warm"], "--look", bad, "-o", f"{tmp_path}/out/")
    assert_clean_error(res, contains="nosuch")
    assert_untouched(tmp_path, before)
    assert not (tmp_path / "out").exists()


def test_a_failure_while_writing_leaves_none_of_the_looks(work, cli, tmp_path, monkeypatch):
    sp, _, looks = work
    import importlib

    # (the package's relight() function shadows the subpackage's attribute name)
    output = importlib.import_module("rendspace_photo.relight.output")

    real, calls = output.relight_to_file, []

    def flaky(*a, **k):
        calls.append(1)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return real(*a, **k)
    monkeypatch.setattr(output, "relight_to_file", flaky)
    (tmp_path / "out").mkdir()
    before = snapshot(tmp_path)
    res = cli("relight", sp, "--look", looks["warm"], "--look", looks["dim"], "-o",
              tmp_path / "out")
    assert res.code == 1 and "No space left" in res.err
    assert_untouched(tmp_path, before)


@pytest.mark.parametrize("argv,fragment", [
    (["--look", "{warm}", "--look", "{dim}", "-o", "{tmp}/x.exr"], "-o is a directory"),
    (["-o", "{tmp}/out/"], "give at least one --look"),
    (["--look", "{warm}", "--look", "{warm}", "-o", "{tmp}/out/"], "same name"),
    (["--look", "{warm}", "-o", "{tmp}/none/out/"], "does not exist"),
    (["--look", "{warm}", "--format", "png", "-o", "{tmp}/a.exr"], "--format goes with"),
    (["--look", "{warm}", "--look", "{dim}", "--half", "--format", "png", "-o", "{tmp}/o/"],
     "--half applies to EXR"),
    (["--look", "{warm}", "--look", "{dim}", "-o", "{tmp}/taken/"], "exists"),
])
def test_batch_refusals(work, cli, tmp_path, argv, fragment):
    sp, _, looks = work
    (tmp_path / "x.exr").write_bytes(b"x")
    (tmp_path / "taken").mkdir()
    (tmp_path / "taken" / "dim.exr").write_bytes(b"keep")
    argv = [a.format(tmp=tmp_path, warm=looks["warm"], dim=looks["dim"]) for a in argv]
    before = snapshot(tmp_path)
    res = cli("relight", sp, *argv)
    assert_clean_error(res, contains=fragment)
    assert_untouched(tmp_path, before)


# --- sheet -----------------------------------------------------------------------------------
def test_sheet_has_a_tile_per_light_and_look_at_one_exposure(work, cli, tmp_path):
    sp, imgs, looks = work
    out = tmp_path / "sheet.png"
    res = cli("sheet", sp, "--look", looks["warm"], "--look", looks["dim"], "-o", out,
              "--tile-width", "32", "--columns", "5", "--exposure", "-1", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["tiles"] == ["key (light)", "fill (light)", "rim (light)", "look: warm",
                            "look: dim"]
    assert rep["tile_size"] == [32, 24] and rep["exposure"] == -1.0
    assert "display-encoded preview of linear data" in rep["note"]
    import cv2

    png = cv2.imread(str(out), cv2.IMREAD_UNCHANGED)
    gap = 4
    assert png.shape == (24 + 2 * gap, 5 * 32 + 6 * gap, 3)
    # Below the label band (14 px) a tile is the light at −1 EV, area-averaged 2×, sRGB-encoded.
    from rendspace_photo.colourspaces import srgb_eotf

    lab = 14
    for i in range(3):
        x = gap + i * (32 + gap)
        tile = png[gap:gap + 24, x:x + 32, ::-1]
        want = imgs[i].reshape(24, 2, 32, 2, 3).mean(axis=(1, 3)) * 0.5
        got = srgb_eotf(tile[lab:] / 255.0)
        assert got.shape == (10, 32, 3)
        # 8-bit rounding: half a code of the sRGB curve's steepest slope (12.92/255 at 0)
        np.testing.assert_allclose(got, np.clip(want[lab:], 0, 1), atol=0.5 * 12.92 / 255)


def test_sheet_auto_exposure_is_reported_and_labels_are_drawn(work, cli, tmp_path):
    sp, _, _ = work
    res = cli("sheet", sp, "-o", tmp_path / "s.png", "--tile-width", "64", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["exposure_source"] == "auto" and np.isfinite(rep["exposure"])
    import cv2

    png = cv2.imread(str(tmp_path / "s.png"))
    band = png[4:4 + 14, 4:4 + 64]
    assert band.max() > 200        # white label text on the darkened band


@pytest.mark.parametrize("argv,fragment", [
    (["-o", "{tmp}/s.exr"], "display image"),
    (["-o", "{tmp}/s.png", "--tile-width", "2"], "tile width"),
    (["-o", "{tmp}/s.png", "--columns", "0"], "columns"),
    (["-o", "{tmp}/s.png", "--look", "{tmp}/bad.json"], "nosuch"),
    (["-o", "{tmp}/s.png", "--exposure", "nan"], "finite"),
])
def test_sheet_refusals(work, cli, tmp_path, argv, fragment):
    sp, _, _ = work
    (tmp_path / "bad.json").write_text(json.dumps({"weights": {"nosuch": 1}}))
    before = snapshot(tmp_path)
    res = cli("sheet", sp, *[a.format(tmp=tmp_path) for a in argv])
    assert_clean_error(res, contains=fragment)
    assert_untouched(tmp_path, before)


def test_sheet_refuses_a_space_without_display_primaries(tmp_path, cli):
    sp = tmp_path / "cam.exr"
    save_space(RenderingSpace(np.ones((1, 8, 8, 3), np.float32), ["a"], colour_space="camera"),
               sp)
    before = snapshot(tmp_path)
    assert_clean_error(cli("sheet", sp, "-o", tmp_path / "s.png"), contains="'camera' space")
    assert_untouched(tmp_path, before)


# --- fit --exclude ---------------------------------------------------------------------------
def test_fit_exclude_leaves_the_light_out_and_gives_it_weight_0(work, cli, tmp_path):
    sp, imgs, _ = work
    from tests.helpers import write_exr

    target = 0.7 * imgs[0] + 0.3 * imgs[1] + 0.5 * imgs[2]
    write_exr(tmp_path / "t.exr", target)
    res = cli("fit", sp, tmp_path / "t.exr", "--exclude", "rim", "-o", tmp_path / "f.json",
              "--json")
    assert res.code == 0, res.err
    fit = json.loads((tmp_path / "f.json").read_text())
    assert fit["excluded"] == ["rim"] and fit["weights"]["rim"] == 0.0
    assert fit["contribution"]["rim"] == 0.0
    # the weights are the least-squares fit of the two others (numpy on float64)
    A = imgs[:2].reshape(2, -1).T
    x = np.linalg.lstsq(A, target.ravel(), rcond=None)[0]
    np.testing.assert_allclose([fit["weights"]["key"], fit["weights"]["fill"]], x, rtol=1e-4)
    resid = np.linalg.norm(A @ x - target.ravel()) / np.linalg.norm(target)
    assert fit["relative_residual"] == pytest.approx(resid, rel=1e-3)
    # and the look relights without it
    res = cli("relight", sp, "--look", tmp_path / "f.json", "-o", tmp_path / "r.exr")
    assert res.code == 0, res.err
    from tests.helpers import read_pixels

    np.testing.assert_allclose(read_pixels(tmp_path / "r.exr")[0], (A @ x).reshape(H, W, 3),
                               rtol=1e-4, atol=1e-6)
    # the full fit recovers the truth: the excluded light was needed
    res = cli("fit", sp, tmp_path / "t.exr", "-o", tmp_path / "g.json", "--json")
    assert json.loads(res.out)["relative_residual"] < 1e-5 < resid


@pytest.mark.parametrize("argv,fragment", [
    (["--exclude", "nosuch"], "unknown light(s) nosuch"),
    (["--exclude", "key", "--exclude", "fill", "--exclude", "rim"], "every light is left out"),
    (["--exclude", "key", "--sun"], "one or the other"),
])
def test_fit_exclude_refusals(work, cli, tmp_path, argv, fragment):
    sp, imgs, _ = work
    from tests.helpers import write_exr

    write_exr(tmp_path / "t.exr", imgs[0])
    before = snapshot(tmp_path)
    res = cli("fit", sp, tmp_path / "t.exr", *argv, "-o", tmp_path / "f.json")
    assert_clean_error(res, contains=fragment)
    assert_untouched(tmp_path, before)
