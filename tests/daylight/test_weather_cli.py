"""`rendspace daylight SPACE --weather FILE --hour-of-year N`: one hour of a weather file."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.daylight.annual import weather_weights
from rendspace_photo.daylight.weather import read_weather
from rendspace_photo.io.store import load_space, save_space
from tests.helpers import assert_clean_error, june_day, read_pixels, sensor_space, sha, write_epw


@pytest.fixture
def epw(tmp_path):
    return write_epw(tmp_path / "site.epw", june_day())


@pytest.fixture
def patch_space(tmp_path):
    space, _, _ = sensor_space(lamp=True)
    p = tmp_path / "patches.exr"
    save_space(space, p, storage="float")
    return p


def test_weather_hour_on_a_patch_space_is_exact(tmp_path, cli, epw, patch_space):
    out = tmp_path / "noon.exr"
    res = cli("daylight", patch_space, "--weather", epw, "--hour-of-year", 13, "--units",
              "radiance", "-o", out, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["method"] == "daylight coefficients" and rep["hour_of_year"] == 13
    assert rep["time"] == "2026-06-21T12:30:00-07:00" and rep["sky"]["model"] == "perez"
    assert "lamp" not in rep["weights"]
    img, _ = read_pixels(out)
    space = load_space(patch_space)
    ww = weather_weights(space, read_weather(epw), [12], units="radiance")
    want = np.tensordot(ww.W[0], space.images.astype(np.float64), axes=1)
    # the float32 kernel over 145 positive terms: relative 145 · 2⁻²⁴
    np.testing.assert_allclose(img, want, rtol=145 * 2.0 ** -24)
    # the lamp is mixed in by --set
    lit = tmp_path / "lamp.exr"
    res = cli("daylight", patch_space, "--weather", epw, "--hour-of-year", 13, "--units",
              "radiance", "--set", "lamp=2", "-o", lit)
    assert res.code == 0, res.err
    np.testing.assert_allclose(read_pixels(lit)[0], want + 2.0, rtol=145 * 2.0 ** -24)


def test_weather_hour_on_sun_captures_is_steered(tmp_path, cli, epw, sun_space):  # noqa: F811
    space, _ = sun_space
    out = tmp_path / "h.exr"
    res = cli("daylight", space, "--weather", epw, "--hour-of-year", 10, "--capture-zenith",
              "4000", "-o", out, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["method"] == "sky" and rep["steering"]["degree"] == 8
    assert rep["sky"]["units"] == "luminance" and rep["capture_zenith"] == 4000
    assert set(rep["weights"]) == {f"s{i}" for i in range(12)}
    sp = load_space(space)
    ww = weather_weights(sp, read_weather(epw), [9], capture_zenith=4000.0)
    want = np.tensordot(ww.W[0], sp.images.astype(np.float64), axes=1)
    img, _ = read_pixels(out)
    scale = np.tensordot(np.abs(ww.W[0]), sp.images.astype(np.float64), axes=1).max()
    np.testing.assert_allclose(img, want, rtol=0, atol=13 * 2.0 ** -24 * scale)


@pytest.mark.parametrize("argv,needle", [
    (["--hour-of-year", "13"], "go together"),
    (["--weather", "{epw}"], "go together"),
    (["--weather", "{epw}", "--hour-of-year", "0"], "outside 1 … 24"),
    (["--weather", "{epw}", "--hour-of-year", "2"], "no daylight"),
    (["--weather", "{tmp}/none.epw", "--hour-of-year", "2"], "no such weather file"),
    (["--weather", "{epw}", "--hour-of-year", "13", "--direction=0,0,1"], "--direction"),
    (["--weather", "{epw}", "--hour-of-year", "13", "--cloudiness", "0.5"], "--cloudiness"),
    (["--weather", "{epw}", "--hour-of-year", "13", "--method", "paper"], "--method sky"),
    (["--weather", "{epw}", "--hour-of-year", "13", "--capture-zenith", "-1"],
     "--capture-zenith"),
    (["--weather", "{epw}", "--hour-of-year", "13", "--frames", "a", "b", "1h"], "--frames"),
    (["--weather", "{epw}", "--hour-of-year", "13", "--set", "s0=1"], "--set"),
    (["--weather", "{epw}", "--hour-of-year", "13", "--noise", "x"], "--noise"),
])
def test_weather_bad_input(tmp_path, cli, epw, sun_space, argv, needle):  # noqa: F811
    space, _ = sun_space
    before = sha(space), sha(epw)
    out = tmp_path / "bad.exr"
    argv = [a.format(epw=epw, tmp=tmp_path) for a in argv]
    assert_clean_error(cli("daylight", space, *argv, "-o", out), contains=needle)
    assert not out.exists() and (sha(space), sha(epw)) == before


def test_weather_patch_space_refuses_capture_options(tmp_path, cli, epw, patch_space):
    for extra, needle in ((["--sun-irradiance", "5"], "weather file"),
                          (["--noise", "0.01"], "daylight coefficients are exact")):
        assert_clean_error(cli("daylight", patch_space, "--weather", epw, "--hour-of-year",
                               "13", *extra, "-o", tmp_path / "x.exr"), contains=needle)


def test_weather_output_rules(tmp_path, cli, epw, patch_space):
    out = tmp_path / "o.exr"
    assert cli("daylight", patch_space, "--weather", epw, "--hour-of-year", 13, "-o",
               out).code == 0
    first = sha(out)
    assert_clean_error(cli("daylight", patch_space, "--weather", epw, "--hour-of-year", 14,
                           "-o", out), contains="exists")
    assert sha(out) == first
    assert cli("daylight", patch_space, "--weather", epw, "--hour-of-year", 14, "-o", out,
               "--force").code == 0 and sha(out) != first
    assert_clean_error(cli("daylight", patch_space, "--weather", epw, "--hour-of-year", 13,
                           "-o", epw, "--force"), contains="input")


@pytest.mark.slow
def test_weather_tmy3_through_the_cli(tmp_path, cli, patch_space):
    """A real TMY3 file (pvlib's Greensboro sample): 21 June, 12:00–13:00 local standard time."""
    from tests.daylight.test_weather import _tmy3_path

    out = tmp_path / "g.exr"
    row = 171 * 24 + 13
    res = cli("daylight", patch_space, "--weather", _tmy3_path(), "--hour-of-year", row, "-o",
              out, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["weather"]["format"] == "tmy3" and rep["weather"]["hours"] == 8760
    assert rep["time"].endswith("12:30:00-05:00") and rep["sun"]["zenith"] < 20


def test_weather_overflow_writes_nothing(tmp_path, cli, epw):
    """Patch images near float32's maximum times a sky of thousands of cd/m² overflow: refused."""
    space, _, _ = sensor_space()
    big = np.full(space.images.shape, 1e36, np.float32)
    from rendspace_photo.space import RenderingSpace

    p = tmp_path / "big.exr"
    save_space(RenderingSpace(big, space.names, lights=space.lights), p, storage="float")
    out = tmp_path / "inf.exr"
    res = cli("daylight", p, "--weather", epw, "--hour-of-year", 13, "-o", out)
    assert_clean_error(res, contains="non-finite")
    assert not out.exists()
