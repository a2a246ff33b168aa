"""`rendspace ingest --sun` and `rendspace daylight`: steered images from the command line."""
import json

import numpy as np
import pytest

from tests.helpers import assert_clean_error, failing_ffmpeg, read_pixels, sha, write_exr


def test_daylight_direction_time_and_angles(tmp_path, cli, sun_space):
    space, (u, T, sky) = sun_space
    out = tmp_path / "d.exr"
    s = np.array([0.2, -0.3, 0.9])
    s /= np.linalg.norm(s)
    res = cli("daylight", space, f"--direction={s[0]},{s[1]},{s[2]}", "-o", out, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["method"] == "sky" and rep["steering"]["degree"] == 8 and rep["sky"] == "clear"
    paper = tmp_path / "p.exr"
    res = cli("daylight", space, f"--direction={s[0]},{s[1]},{s[2]}", "--method", "paper",
              "-o", paper, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["method"] == "paper" and rep["steering"]["rank"] == 9
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(out))
    img = inp.read_image("float")[:, :, 0]
    inp.close()
    truth = (T @ sky.radiance(u, s)).reshape(20, 20)
    assert np.sqrt(np.mean((img - truth) ** 2)) / np.sqrt(np.mean(truth ** 2)) < 0.05
    assert cli("daylight", space, "--zenith", "30", "--azimuth", "120", "-o",
               tmp_path / "z.png").code == 0
    res = cli("daylight", space, "--time", "2026-06-21T12:00:00+02:00", "--lat", "48.85",
              "--lon", "2.35", "--set", "lamp=2", "-o", tmp_path / "t.exr", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["weights"]["lamp"] == 2.0


@pytest.mark.parametrize("argv,needle", [
    ([], "one of --direction"),
    (["--direction=0,0,1", "--zenith", "10", "--azimuth", "0"], "one of --direction"),
    (["--direction=0,0"], "X,Y,Z"),
    (["--time", "2026-06-21T12:00:00+02:00"], "--lat"),
    (["--time", "2026-06-21T12:00:00", "--lat", "1", "--lon", "2"], "UTC offset"),
    (["--zenith", "10"], "together"),
    (["--direction=0,0,1", "--sky", "sunny"], "unknown sky"),
    (["--direction=0,0,1", "--order", "3", "--method", "paper"], "at least 16"),
    (["--direction=0,0,1", "--method", "sky", "--degree", "-1"], "degree"),
    (["--direction=0,0,1", "--noise", "-1"], "--noise"),
    (["--direction=0,0,1", "--noise", "lots"], "'estimate'"),
    (["--direction=0,0,1", "--sun-irradiance", "5", "--method", "paper"], "--method paper"),
    (["--direction=0,0,1", "--sky", "sun"], "irradiance"),
    (["--direction=0,0,1", "--set", "s0=2"], "steered"),
])
def test_daylight_bad_input(tmp_path, cli, sun_space, argv, needle):
    space, _ = sun_space
    before = sha(space)
    out = tmp_path / "bad.exr"
    assert_clean_error(cli("daylight", space, *argv, "-o", out), contains=needle)
    assert not out.exists() and sha(space) == before


def test_daylight_needs_sun_captures(tmp_path, cli):
    write_exr(tmp_path / "a.exr", np.ones((4, 4, 3), np.float32))
    assert cli("ingest", tmp_path / "a.exr", "-o", tmp_path / "s.exr").code == 0
    assert_clean_error(cli("daylight", tmp_path / "s.exr", "--direction=0,0,1", "-o",
                           tmp_path / "o.exr"), contains="no sun")


@pytest.mark.parametrize("argv,needle", [
    (["--sun", "a"], "NAME=X,Y,Z"), (["--sun", "zz=0,0,1"], "unknown"),
    (["--sun", "a=0,0"], "X,Y,Z"), (["--sun", "a=0,0,0"], "non-zero"),
    (["--sun", "a=0,0,1", "--ambient", "a"], "not both"),
])
def test_ingest_sun_bad_input(tmp_path, cli, argv, needle):
    write_exr(tmp_path / "a.exr", np.ones((4, 4, 3), np.float32))
    assert_clean_error(cli("ingest", tmp_path / "a.exr", *argv, "-o", tmp_path / "s.exr"),
                       contains=needle)
    assert not (tmp_path / "s.exr").exists()


def test_day_animation(tmp_path, cli, sun_space):
    import cv2

    space, (u, T, sky) = sun_space
    out = tmp_path / "day"
    res = cli("daylight", space, "--frames", "2026-06-21T04:00:00+02:00",
              "2026-06-21T23:00:00+02:00", "1h", "--lat", "48.85", "--lon", "2.35",
              "-o", out, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["frames"] + len(rep["skipped_below_horizon"]) == 20
    pngs = sorted(out.glob("frame_*.png"))
    assert len(pngs) == rep["frames"] > 10
    cap = cv2.VideoCapture(str(out / "day.mp4"))
    n = 0
    while cap.read()[0]:
        n += 1
    cap.release()
    assert n == rep["frames"]
    # the frames are the steered images: compare one EXR frame with a single relight
    res = cli("daylight", space, "--frames", "2026-06-21T12:00:00+02:00",
              "2026-06-21T12:00:00+02:00", "15", "--lat", "48.85", "--lon", "2.35",
              "--frame-format", "exr", "-o", tmp_path / "one")
    assert res.code == 0, res.err
    # the default method is the same (sky steering) for one image and for the frames; the
    # frame and the single relight are float32 sums of the same weights
    for method in ("sky", "paper"):
        single = tmp_path / f"single_{method}.exr"
        extra = () if method == "sky" else ("--method", "paper")
        assert cli("daylight", space, "--time", "2026-06-21T12:00:00+02:00", "--lat", "48.85",
                   "--lon", "2.35", *extra, "-o", single).code == 0
        res = cli("daylight", space, "--frames", "2026-06-21T12:00:00+02:00",
                  "2026-06-21T12:00:00+02:00", "15", "--lat", "48.85", "--lon", "2.35",
                  "--frame-format", "exr", *extra, "-o", tmp_path / method, "--json")
        assert res.code == 0, res.err
        assert json.loads(res.out)["method"] == method
        np.testing.assert_allclose(read_pixels(tmp_path / method / "frame_0000.exr")[0],
                                   read_pixels(single)[0], rtol=1e-5, atol=1e-6)
    np.testing.assert_array_equal(read_pixels(tmp_path / "one" / "frame_0000.exr")[0],
                                  read_pixels(tmp_path / "sky" / "frame_0000.exr")[0])
    assert_clean_error(cli("daylight", space, "--frames", "2026-06-21T12:00:00+02:00",
                           "2026-06-21T12:00:00+02:00", "15", "--lat", "48.85", "--lon", "2.35",
                           "--method", "paper", "--sun-irradiance", "3", "-o",
                           tmp_path / "two"), contains="--method paper")
    # --noise reaches the frames' steering: the paper's rank by noise, the sky method's ridge
    for extra, key, want in ((("--method", "paper", "--noise", "estimate"), "rank_by", "noise"),
                             (("--noise", "0"), "chosen", "likelihood, noise given")):
        res = cli("daylight", space, "--frames", "2026-06-21T12:00:00+02:00",
                  "2026-06-21T12:00:00+02:00", "15", "--lat", "48.85", "--lon", "2.35",
                  "--frame-format", "exr", *extra, "-o", tmp_path / f"n_{key}", "--json")
        assert res.code == 0, res.err
        assert json.loads(res.out)["steering"][key] == want
    # existing frames are not overwritten without --force
    assert_clean_error(cli("daylight", space, "--frames", "2026-06-21T12:00:00+02:00",
                           "2026-06-21T12:00:00+02:00", "15", "--lat", "48.85", "--lon", "2.35",
                           "--frame-format", "exr", "-o", tmp_path / "one"), contains="--force")


def test_day_animation_reports_an_ffmpeg_failure(tmp_path, cli, sun_space, monkeypatch):
    """FFmpeg failing under ``--frames``: one ``error: FFmpeg …`` line, exit 1, no output."""
    space, _ = sun_space
    failing_ffmpeg(monkeypatch)
    res = cli("daylight", space, "--frames", "2026-06-21T10:00:00+02:00",
              "2026-06-21T14:00:00+02:00", "1h", "--lat", "48.85", "--lon", "2.35",
              "-o", tmp_path / "day")
    lines = [ln for ln in res.err.splitlines() if ln.strip()]
    assert res.code == 1 and len(lines) == 1, res.err    # an OSError: exit 1, one line
    assert lines[0].startswith("error: FFmpeg") and "no-such-option" in lines[0], res.err
    day = tmp_path / "day"
    assert not day.exists() or list(day.iterdir()) == []   # neither the video nor the frames


@pytest.mark.parametrize("frames,needle", [
    (["2026-06-21T12:00:00+02:00", "2026-06-21T10:00:00+02:00", "1h"], "before START"),
    (["2026-06-21T12:00:00", "2026-06-21T13:00:00+02:00", "1h"], "UTC offset"),
    (["2026-06-21T12:00:00+02:00", "2026-06-21T13:00:00+02:00", "x"], "STEP"),
    (["2026-06-21T12:00:00+02:00", "2026-06-21T13:00:00+02:00", "-5"], "STEP"),
    (["2026-06-21T23:00:00+02:00", "2026-06-21T23:30:00+02:00", "10"], "below the horizon"),
])
def test_day_animation_bad_input(tmp_path, cli, sun_space, frames, needle):
    space, _ = sun_space
    res = cli("daylight", space, "--frames", *frames, "--lat", "48.85", "--lon", "2.35",
              "-o", tmp_path / "anim")
    assert_clean_error(res, contains=needle)
    assert not (tmp_path / "anim").exists()


def test_daylight_noise_and_sun_options(tmp_path, cli, sun_space):
    space, (u, T, sky) = sun_space
    res = cli("daylight", space, "--direction=0.2,-0.3,0.9", "--method", "paper", "--noise",
              "estimate", "-o", tmp_path / "p.exr", "--json")
    assert res.code == 0, res.err
    steering = json.loads(res.out)["steering"]
    assert steering["rank_by"] == "noise" and steering["rank"] <= 9
    res = cli("daylight", space, "--direction=0.2,-0.3,0.9", "--noise", "0", "-o",
              tmp_path / "s.exr", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["method"] == "sky" and rep["steering"]["chosen"] == "likelihood, noise given"
    res = cli("daylight", space, "--direction=0.2,-0.3,0.9", "--sun-irradiance", "4", "-o",
              tmp_path / "d.exr", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["steering"]["sun_irradiance"] == 4.0
