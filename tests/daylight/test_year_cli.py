"""`rendspace daylight SPACE --weather FILE --frames FIRST LAST STEP`: a weather file's hours."""
from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from rendspace_photo.daylight.annual import hourly_statistics, weather_weights
from rendspace_photo.daylight.weather import read_weather
from rendspace_photo.io.store import load_space, save_space
from rendspace_photo.space import RenderingSpace
from tests.helpers import (assert_clean_error, assert_untouched, june_day, sensor_space, snapshot,
                           write_epw, write_png)

H, W = 4, 6


@pytest.fixture
def epw(tmp_path):
    return write_epw(tmp_path / "site.epw", june_day())


@pytest.fixture
def patch_space(tmp_path):
    """Sensor patch images times a gain over 4 × 6 px, and a lamp (0.5 everywhere)."""
    space, _, _ = sensor_space(lamp=True)
    g = 1.0 + np.arange(W)[None, :] / W + 2.0 * np.arange(H)[:, None] / H
    B = space.images[:, 0, 0, :][:, None, None, :] * g[None, :, :, None]
    B[-1] = 0.5
    p = tmp_path / "patches.exr"
    save_space(RenderingSpace(B.astype(np.float32), space.names, lights=space.lights), p,
               storage="float")
    return p


def test_a_day_of_frames_with_statistics_over_a_rectangle(tmp_path, cli, epw, patch_space):
    out, table = tmp_path / "day", tmp_path / "day.csv"
    res = cli("daylight", patch_space, "--weather", epw, "--frames", "06-21", "06-21", "1h",
              "--units", "radiance", "--set", "lamp=0.5", "--rectangle", "1,1,4,2",
              "--statistics", table, "-o", out, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["frames"] == 24 and rep["hours"] == 24 and rep["method"] == "daylight coefficients"
    files = sorted(p.name for p in out.iterdir())
    assert files == sorted([f"hour_{h:04d}.png" for h in range(1, 25)] + ["year.mp4"])
    with open(table) as fh:
        rows = list(csv.DictReader(fh))
    space = load_space(patch_space)
    ww = weather_weights(space, read_weather(epw), units="radiance")
    Wt = ww.W.copy()
    Wt[:, -1] = 0.5
    mask = np.zeros((H, W), bool)
    mask[1:3, 1:5] = True
    st = hourly_statistics(space, Wt, mask=mask)
    got = np.array([float(r["mean"]) for r in rows])
    # float32 frames of 146 positive terms against the float32 block product
    np.testing.assert_allclose(got, st.mean, rtol=2 * 146 * 2.0 ** -24)
    night = [r for r in rows if r["daylight"] == "false"]
    assert night and all(float(r["mean"]) == pytest.approx(0.25, rel=1e-7) for r in night)


def test_night_skip_and_a_mask_file_to_json(tmp_path, cli, epw, patch_space):
    code = np.zeros((H, W), np.uint8)
    code[:2, :3] = 255
    mask = write_png(tmp_path / "m.png", code)
    res = cli("daylight", patch_space, "--weather", epw, "--frames", "1", "24", "3",
              "--night", "skip", "--mask", mask, "--statistics", tmp_path / "s.json",
              "--frame-format", "exr", "-o", tmp_path / "f", "--json")
    assert res.code == 0, res.err
    rep = json.loads((tmp_path / "s.json").read_text())
    hours = [r["hour_of_year"] for r in rep["hours"]]
    assert hours == list(range(1, 25, 3)) and rep["mask_pixels"] == 6
    w = read_weather(epw)
    lit = [h for h in hours if w.sun_up[h - 1]]
    assert sorted(p.name for p in (tmp_path / "f").iterdir()) == sorted(
        [f"hour_{h:04d}.exr" for h in lit] + ["year.mp4"])
    assert json.loads(res.out)["frames"] == len(lit)


@pytest.mark.parametrize("argv,needle", [
    (["--frames", "1", "6", "1"], "no daylight hour"),
    (["--frames", "0", "6", "1"], "outside 1 … 24"),
    (["--frames", "10", "6", "1"], "before"),
    (["--frames", "1", "24", "0"], "STEP"),
    (["--frames", "07-01", "07-02", "1"], "no such date"),
    (["--frames", "1", "24", "1", "--hour-of-year", "13"], "not both"),
    (["--frames", "1", "24", "1", "--rectangle", "0,0,7,1", "--statistics", "{tmp}/s.csv"],
     "outside the 6×4 image"),
    (["--frames", "1", "24", "1", "--rectangle", "0,0,x,1", "--statistics", "{tmp}/s.csv"],
     "--rectangle"),
    (["--frames", "1", "24", "1", "--mask", "{tmp}/big.png", "--statistics", "{tmp}/s.csv"],
     "mask size"),
    (["--frames", "1", "24", "1", "--mask", "{tmp}/big.png", "--rectangle", "0,0,1,1",
      "--statistics", "{tmp}/s.csv"], "--mask or --rectangle"),
    (["--frames", "1", "24", "1", "--rectangle", "0,0,1,1"], "--statistics"),
    (["--frames", "1", "24", "1", "--statistics", "{tmp}/s.txt"], ".csv or .json"),
    (["--frames", "1", "24", "1", "--night", "grey"], "--night"),
    (["--frames", "1", "24", "1", "--cloudiness", "0.5"], "--cloudiness"),
    (["--frames", "1", "24", "1", "--method", "paper"], "--method sky"),
    (["--frames", "1", "24", "1", "--set", "p0=1"], "p0"),
])
def test_year_bad_input_writes_nothing(tmp_path, cli, epw, patch_space, argv, needle):
    write_png(tmp_path / "big.png", np.zeros((H + 1, W), np.uint8))
    before = snapshot(tmp_path)
    argv = [a.format(tmp=tmp_path) for a in argv]
    res = cli("daylight", patch_space, "--weather", epw, *argv, "-o", tmp_path / "out")
    assert_clean_error(res, contains=needle)
    assert_untouched(tmp_path, before)


def test_year_bad_weather_file(tmp_path, cli, patch_space):
    bad = tmp_path / "bad.epw"
    bad.write_text("LOCATION,nowhere\nnot an epw\n")
    assert_clean_error(cli("daylight", patch_space, "--weather", bad, "--frames", "1", "24", "1",
                           "-o", tmp_path / "out"), contains="weather file")
    assert not (tmp_path / "out").exists()


def test_year_outputs_need_force(tmp_path, cli, epw, patch_space):
    args = ["daylight", patch_space, "--weather", epw, "--frames", "12", "14", "1",
            "--statistics", tmp_path / "s.csv", "-o", tmp_path / "f"]
    assert cli(*args).code == 0
    before = snapshot(tmp_path)
    assert_clean_error(cli(*args), contains="exists")
    assert_untouched(tmp_path, before)
    assert cli(*args, "--force").code == 0
    assert_clean_error(cli("daylight", patch_space, "--weather", epw, "--frames", "12", "14", "1",
                           "--statistics", epw, "--force", "-o", tmp_path / "g"),
                       contains="input")


@pytest.mark.slow
def test_a_real_typical_year_excerpt(tmp_path, cli, patch_space):
    """pvlib's TMY3 for Greensboro, NC: June 1st … 7th, every hour, to statistics."""
    from pathlib import Path

    import pvlib

    tmy3 = Path(pvlib.__file__).parent / "data" / "723170TYA.CSV"
    if not tmy3.exists():
        pytest.skip("pvlib's TMY3 sample (723170TYA.CSV) is not installed")
    res = cli("daylight", patch_space, "--weather", tmy3, "--frames", "06-01", "06-07", "1",
              "--statistics", tmp_path / "june.csv", "-o", tmp_path / "f", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["hours"] == 168 and 90 < rep["daylight_hours"] < 110
