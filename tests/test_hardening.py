"""Issue 12 (hardening): one test per defect a hostile-input audit found.

Every bad input is answered by the error contract of :mod:`tests.test_cli` (exit 2, one
``error: …`` line, no traceback, nothing written, inputs unchanged); every accepted input gives a
finite result.
"""
from __future__ import annotations

import errno
import json
import os
import stat

import numpy as np
import pytest

from tests.helpers import assert_clean_error, assert_untouched, read_pixels, snapshot, write_exr

H, W = 12, 16
NAMES = ("key", "fill", "amb")
SITE = ["--lat", "48", "--lon", "2"]
NOON = ["--time", "2026-06-21T12:00:00Z"]


@pytest.fixture
def space(tmp_path, cli, rng):
    """A float rendering space of three lights (values up to 2) in tmp_path/in."""
    d = tmp_path / "in"
    d.mkdir()
    paths = [write_exr(d / f"{n}.exr", rng.uniform(0.05, 2.0, (H, W, 3)).astype(np.float32))
             for n in NAMES]
    out = d / "space.exr"
    res = cli("ingest", *paths, "--ambient", "amb", "--float", "-o", out)
    assert res.code == 0, res.err
    return out


def _refused(cli, root, argv, needle=None):
    """Run ``argv``; assert the error contract and that nothing under ``root`` changed."""
    before = snapshot(root)
    res = cli(*argv)
    assert_clean_error(res, contains=needle)
    assert_untouched(root, before)
    return res


# --- 1. overflowing weights: an error, never NaN/Inf written with exit 0 ---------------------
@pytest.mark.parametrize("extra, out, needle", [
    (["--set", "key=1e39"], "o.exr", "float32"),
    (["--set", "key=1e30", "--exposure=64"], "o.exr", "float32"),
    (["--set", "key=1e308"], "o.tif", "float32"),
    (["--set", "key=3e38"], "o.exr", "NaN/Inf"),        # each weight fits, the sum does not
    (["--set", "key=3e38", "--set", "fill=3e38"], "o.png", "NaN/Inf"),
])
def test_overflowing_weights_are_refused(tmp_path, cli, space, extra, out, needle):
    _refused(cli, tmp_path, ["relight", space, "-o", tmp_path / out, *extra], needle)


def test_overflowing_look_weight_to_png_is_refused(tmp_path, cli, space):
    look = tmp_path / "big.json"
    look.write_text(json.dumps({"weights": {"key": 1e308}}))
    _refused(cli, tmp_path, ["relight", space, "--look", look, "-o", tmp_path / "o.png"],
             "float32")


def test_write_image_refuses_nonfinite_and_writes_nothing(tmp_path):
    from rendspace_photo.errors import NonFiniteError
    from rendspace_photo.io.images import write_image

    img = np.ones((4, 5, 3), np.float32)
    img[1, 2, 0] = np.inf
    img[0, 0, 1] = np.nan
    for name in ("a.exr", "a.png"):
        with pytest.raises(NonFiniteError, match="2 NaN/Inf"):
            write_image(tmp_path / name, img, colour_space="linear-srgb")
    assert list(tmp_path.iterdir()) == []
    write_image(tmp_path / "b.exr", img, colour_space="linear-srgb", allow_nonfinite=True)
    assert np.isnan(read_pixels(tmp_path / "b.exr")[0][0, 0, 1])


def test_daylight_overflowing_artificial_light_is_refused(tmp_path, cli, sun_space):  # noqa: F811
    sp, _ = sun_space
    _refused(cli, tmp_path, ["daylight", sp, "-o", tmp_path / "d.exr",
                             "--direction=0.2,-0.3,0.9", "--set", "lamp=1e39"], "float32")


# --- 2 and 4. sun and site values outside physics --------------------------------------------
@pytest.mark.parametrize("extra, needle", [
    (["--elevation=-1e9"], "elevation"),
    (["--elevation", "1e9"], "elevation"),
    (["--delta-t", "inf"], "delta-t"),
    (["--delta-t", "nan"], "delta-t"),
    (["--temperature=-1e6"], "temperature"),
    (["--temperature", "1e6"], "temperature"),
    (["--temperature=-300"], "temperature"),
])
def test_sun_refuses_impossible_site_values(tmp_path, cli, extra, needle):
    _refused(cli, tmp_path, ["sun", *SITE, *NOON, *extra], needle)


def test_sun_plausible_extremes_are_finite(cli):
    res = cli("sun", *SITE, *NOON, "--elevation", "8849", "--temperature=-60", "--json")
    assert res.code == 0, res.err
    pos = json.loads(res.out)
    assert np.all(np.isfinite([pos["zenith"], pos["azimuth"], *pos["direction"]]))
    assert 0 <= pos["zenith"] <= 180


def test_plan_elevation_is_an_input_error_not_internal(tmp_path, cli):
    res = _refused(cli, tmp_path, ["plan", *SITE, "--date", "2026-06-21", "--utc-offset",
                                   "+02:00", "--elevation", "1e9"], "elevation")
    assert "internal" not in res.err


# --- 3. silently reinterpreted or ignored options ---------------------------------------------
@pytest.mark.parametrize("angles", [["--zenith", "200", "--azimuth", "10"],
                                    ["--zenith=-10", "--azimuth", "10"],
                                    ["--zenith", "nan", "--azimuth", "10"]])
def test_daylight_zenith_outside_0_180_is_refused(tmp_path, cli, sun_space, angles):  # noqa: F811
    sp, _ = sun_space
    _refused(cli, tmp_path, ["daylight", sp, "-o", tmp_path / "d.exr", *angles], "zenith")


def test_sun_irradiance_on_a_steered_space_is_refused(tmp_path, cli, sun_space):  # noqa: F811
    sp, _ = sun_space
    # the paper's steering has no sun disc (the default sky method takes one)
    _refused(cli, tmp_path, ["daylight", sp, "-o", tmp_path / "d.exr", "--direction=0,0,1",
                             "--method", "paper", "--sun-irradiance", "3"], "sky-patch")
    _refused(cli, tmp_path, ["daylight", sp, "-o", tmp_path / "d.exr", "--direction=0,0,1",
                             "--sun-irradiance=-1"], "sun-irradiance")


def test_fit_output_must_be_json(tmp_path, cli, space):
    t = write_exr(tmp_path / "t.exr", np.ones((H, W, 3), np.float32))
    _refused(cli, tmp_path, ["fit", space, t, "-o", tmp_path / "x.exr"], ".json")


@pytest.mark.parametrize("only, needle", [("", "empty"), (",,", "empty"), ("key,", "empty")])
def test_relight_empty_only_is_refused(tmp_path, cli, space, only, needle):
    _refused(cli, tmp_path, ["relight", space, "-o", tmp_path / "o.exr", "--only", only], needle)


# --- 5. the same file twice in a bracket --------------------------------------------------------
def test_same_raw_twice_in_a_bracket_is_refused(tmp_path, cli, rng):
    from rendspace_photo._fixtures.dng import write_dng

    a = tmp_path / "a.dng"
    write_dng(a, rng.uniform(0, 0.5, (H, W, 3)), time=1 / 60, noise=False)
    _refused(cli, tmp_path, ["ingest", f"key={a}", f"key={a}", "-o", tmp_path / "s.exr"],
             "twice")
    m = tmp_path / "m.toml"
    m.write_text(f'[[light]]\nname = "key"\nfiles = ["{a.name}", "./{a.name}"]\n')
    _refused(cli, tmp_path, ["ingest", "--manifest", m, "-o", tmp_path / "s.exr"], "twice")


# --- 6. bench sizes -------------------------------------------------------------------------
@pytest.mark.parametrize("extra", [["--megapixels", "nan"], ["--megapixels", "inf"],
                                   ["--megapixels=-1"], ["--lights", "0"], ["--repeats", "0"],
                                   ["--megapixels", "1e9"]])
def test_bench_refuses_bad_sizes(tmp_path, cli, extra):
    _refused(cli, tmp_path, ["bench", "--quick", *extra], extra[0].split("=")[0])


# --- 7. recover_sun with a fitted cloudiness the target cannot explain -----------------------
def test_recover_sun_cloudiness_fit_on_an_unexplained_target(sun_space):  # noqa: F811
    from rendspace_photo.inverse.sun import recover_sun
    from rendspace_photo.io.store import load_space

    sp = load_space(sun_space[0])
    lamp = np.asarray(sp.images[sp.index("lamp")], np.float32)
    fit = recover_sun(sp, -lamp, cloudiness="fit")   # no sun weight explains a negative lamp
    assert fit.intensity <= 0 and fit.cloudiness is None
    assert any("undetermined" in w for w in fit.warnings), fit.warnings


# --- 8. daylight --fps validated before any frame is rendered --------------------------------
@pytest.mark.parametrize("fps", ["0", "-5", "nan", "inf"])
def test_day_animation_bad_fps_before_work(tmp_path, cli, sun_space, monkeypatch, fps):  # noqa: F811
    from rendspace_photo.daylight import animate

    def boom(*a, **k):
        raise AssertionError("rendered before validating --fps")
    monkeypatch.setattr(animate, "day_frames", boom)
    sp, _ = sun_space
    _refused(cli, tmp_path, ["daylight", sp, "-o", tmp_path / "day", *SITE, "--frames",
                             "2026-06-21T10:00:00+02:00", "2026-06-21T11:00:00+02:00", "30",
                             f"--fps={fps}"], "--fps")
    assert not (tmp_path / "day").exists()


def test_day_animation_failure_leaves_no_frames(tmp_path, cli, sun_space, monkeypatch):  # noqa: F811
    from rendspace_photo.io import images

    real, calls = images.write_pixels, []

    def fail_third(tmp, spec, data, *, final):
        calls.append(final)
        if len(calls) == 3:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(tmp, spec, data, final=final)
    monkeypatch.setattr(images, "write_pixels", fail_third)
    sp, _ = sun_space
    before = snapshot(tmp_path)
    res = cli("daylight", sp, "-o", tmp_path / "day", *SITE, "--frames",
              "2026-06-21T10:00:00+02:00", "2026-06-21T12:00:00+02:00", "30")
    assert res.code == 1 and res.err.startswith("error: ") and "Traceback" not in res.err
    assert len(calls) >= 3   # frames are written by a thread pool: others may have started
    assert not (tmp_path / "day").exists()
    assert_untouched(tmp_path, before)


# --- 9. other libraries' messages stay out of stderr; absurd directions ---------------------
def test_fit_truncated_raw_is_one_line_on_the_real_stderr(tmp_path, capfd, rng):
    """LibRaw prints on the C stderr (fd 2): capfd sees what capsys would miss."""
    from rendspace_photo._fixtures.dng import write_dng

    from rendspace_photo import RenderingSpace, save_space
    from rendspace_photo.cli import main

    h, w = 96, 128    # big enough for LibRaw to print "Unexpected end of file" on fd 2
    space = tmp_path / "s.exr"
    save_space(RenderingSpace(rng.uniform(0.1, 1, (2, h, w, 3)).astype(np.float32), ["a", "b"]),
               space)

    t = tmp_path / "t.dng"
    write_dng(t, rng.uniform(0, 0.5, (h, w, 3)), time=1 / 60, noise=False)
    t.write_bytes(t.read_bytes()[: t.stat().st_size // 2])
    capfd.readouterr()
    code = main(["fit", str(space), str(t), "-o", str(tmp_path / "f.json")])
    err = capfd.readouterr().err
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2 and len(lines) == 1 and lines[0].startswith("error: "), err
    assert not (tmp_path / "f.json").exists()


def test_daylight_huge_direction_is_normalised_exactly(tmp_path, cli, sun_space):  # noqa: F811
    sp, _ = sun_space
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    ra = cli("daylight", sp, "-o", a, "--direction=1e308,1e308,1e308")
    rb = cli("daylight", sp, "-o", b, "--direction=1,1,1")
    assert ra.code == 0 and rb.code == 0, (ra.err, rb.err)
    assert "warning" not in ra.err
    np.testing.assert_array_equal(read_pixels(a)[0], read_pixels(b)[0])


@pytest.mark.parametrize("d", ["0,0,0", "nan,0,1", "inf,0,1", "1e-320,0,0"])
def test_daylight_degenerate_direction_is_refused(tmp_path, cli, sun_space, d):  # noqa: F811
    sp, _ = sun_space
    res = cli("daylight", sp, "-o", tmp_path / "d.exr", f"--direction={d}")
    if d == "1e-320,0,0":  # subnormal but non-zero: a valid direction (east, on the horizon)
        assert res.code in (0, 2) and "Traceback" not in res.err
        assert "warning: " not in res.err or "horizon" in res.err
        return
    assert_clean_error(res, contains="direction")
    assert not (tmp_path / "d.exr").exists()


# --- 10. a legal 255-byte name works; a longer one is refused before the work -----------------
def test_255_byte_output_name_works(tmp_path, cli, space):
    name = "n" * (255 - len(".exr")) + ".exr"
    res = cli("relight", space, "-o", tmp_path / name)
    assert res.code == 0, res.err
    assert (tmp_path / name).is_file()
    assert not [p for p in tmp_path.iterdir() if ".partial" in p.name]


def test_too_long_output_name_is_refused_before_work(tmp_path, cli, space, monkeypatch):
    from rendspace_photo.io import store

    monkeypatch.setattr(store, "load_space", lambda *a, **k: pytest.fail("worked first"))
    _refused(cli, tmp_path, ["relight", space, "-o", tmp_path / ("n" * 256 + ".exr")], "bytes")


def test_temporary_name_is_short(tmp_path):
    from rendspace_photo.io.atomic import temporary_name

    final = tmp_path / ("x" * 251 + ".exr")
    tmp = temporary_name(final)
    assert tmp.parent == final.parent and tmp.suffix == ".exr" and ".partial" in tmp.name
    assert len(os.fsencode(tmp.name)) <= 24
    assert temporary_name(final) != tmp


# --- 11. several outputs: all or none -------------------------------------------------------
def test_fit_full_disk_on_the_image_leaves_no_fit_json(tmp_path, cli, space, monkeypatch):
    from rendspace_photo.io import images

    def full(*a, **k):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(images, "write_pixels", full)
    t = write_exr(tmp_path / "t.exr", np.ones((H, W, 3), np.float32))
    before = snapshot(tmp_path)
    res = cli("fit", space, t, "-o", tmp_path / "f.json", "--image", tmp_path / "f.exr")
    assert res.code == 1 and "No space left" in res.err and "Traceback" not in res.err
    assert_untouched(tmp_path, before)


def test_output_group_is_all_or_none(tmp_path):
    from rendspace_photo.io.atomic import atomic_output, output_group

    with pytest.raises(RuntimeError):
        with output_group():
            with atomic_output(tmp_path / "a.txt") as tmp:
                tmp.write_text("a")
            assert not (tmp_path / "a.txt").exists()   # waits for the group
            raise RuntimeError("second output failed")
    assert list(tmp_path.iterdir()) == []
    with output_group():
        for n in ("a", "b"):
            with atomic_output(tmp_path / f"{n}.txt") as tmp:
                tmp.write_text(n)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt", "b.txt"]


def test_outputs_are_fsynced_file_then_directory(tmp_path, monkeypatch):
    from rendspace_photo.io import atomic

    real, kinds = os.fsync, []

    def spy(fd):
        kinds.append("dir" if stat.S_ISDIR(os.fstat(fd).st_mode) else "file")
        return real(fd)
    monkeypatch.setattr(atomic.os, "fsync", spy)
    with atomic.atomic_output(tmp_path / "a.txt") as tmp:
        tmp.write_text("a")
    assert kinds == ["file", "dir"]


# --- 12. light names the grammar cannot address ----------------------------------------------
def test_light_names_with_separators_are_refused(tmp_path, cli):
    f = write_exr(tmp_path / "key.exr", np.ones((H, W, 3), np.float32))
    _refused(cli, tmp_path, ["ingest", f"a,b={f}", "-o", tmp_path / "s.exr"], "','")
    m = tmp_path / "m.toml"
    m.write_text('[[light]]\nname = "a=b"\nfiles = ["key.exr"]\n')
    _refused(cli, tmp_path, ["ingest", "--manifest", m, "-o", tmp_path / "s.exr"], "'='")
    m.write_text('[[light]]\nname = " a"\nfiles = ["key.exr"]\n')
    _refused(cli, tmp_path, ["ingest", "--manifest", m, "-o", tmp_path / "s.exr"], "white space")


# --- 13. messages that say what is wrong ------------------------------------------------------
def test_nan_weight_says_finite(tmp_path, cli, space):
    for v in ("nan", "inf", "-Infinity", "2*nan"):
        res = _refused(cli, tmp_path, ["relight", space, "-o", tmp_path / "o.exr", "--set",
                                       f"key={v}"], "finite")
        assert "illuminant" not in res.err


def test_look_directory_and_output_under_a_file(tmp_path, cli, space):
    (tmp_path / "look.json").mkdir()
    _refused(cli, tmp_path, ["relight", space, "--look", tmp_path / "look.json", "-o",
                             tmp_path / "o.exr"], "is a directory")
    (tmp_path / "plain").write_text("x")
    _refused(cli, tmp_path, ["relight", space, "-o", tmp_path / "plain" / "o.exr"],
             "is a file")


def test_zero_fit_target_warns(tmp_path, cli, space):
    t = write_exr(tmp_path / "t.exr", np.zeros((H, W, 3), np.float32))
    res = cli("fit", space, t, "-o", tmp_path / "f.json", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["relative_residual"] is None
    assert "warning: " in res.err and "zero" in res.err


def test_fit_and_info_agree_on_exact_duplicates(tmp_path, cli, rng):
    from rendspace_photo import RenderingSpace, save_space

    a = rng.uniform(0.1, 1, (H, W, 3)).astype(np.float32)
    b = rng.uniform(0.1, 1, (H, W, 3)).astype(np.float32)
    save_space(RenderingSpace(np.stack([a, a, b]), ["a", "a2", "b"]), tmp_path / "s.exr",
               storage="float")
    t = write_exr(tmp_path / "t.exr", a + b)
    info = json.loads(cli("info", tmp_path / "s.exr", "--json").out)
    res = cli("fit", tmp_path / "s.exr", t, "-o", tmp_path / "f.json", "--json")
    assert res.code == 0, res.err
    assert info["condition"] is None and json.loads(res.out)["condition"] is None


# --- found by the fuzz suite ----------------------------------------------------------------
def test_option_value_double_dash_is_a_usage_error(tmp_path, cli):
    """argparse made ``--lat=--`` an empty list: an internal TypeError before."""
    _refused(cli, tmp_path, ["sun", "--lat=--", "--lon=2", *NOON], "--lat")


def test_too_long_output_directory_name_is_exit_2(tmp_path, cli, space):
    """A directory of targets with an over-long -o: ENAMETOOLONG from the check, exit 1 before."""
    _refused(cli, tmp_path, ["fit", space, tmp_path / "in", "-o", tmp_path / ("n" * 300)])
