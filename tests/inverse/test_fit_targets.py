"""Fit targets beyond linear files: RAW photographs (decoded like the space) and video frames.

Ground truth: a space ingested from synthetic DNGs of the room's lights, and targets made of
known weights — a DNG of ``Σ w_n ρ_n`` shot at another exposure, or a video of relit frames.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo import RenderingSpace, load_space, save_space
from rendspace_photo.ingest import ingest, plan_from_args
from rendspace_photo.ingest.target import load_target
from rendspace_photo.errors import RendspaceWarning
from rendspace_photo.inverse import fit
from rendspace_photo._fixtures.dng import CameraModel, exposure_value, write_dng
from tests.helpers import write_video

#: The space's white balance: not the camera's daylight one, so a target decoded with its own
#: daylight multipliers would come out ≈ 13 % too red and 8 % too blue against the basis.
SPACE_WB = (2.2, 1.0, 1.5)
#: Exposure of the reference light (key): 1/60 s, f/8, ISO 100.
REF = (1 / 60, 8.0, 100)
#: Basis frames: (time, f-number, ISO) per light of the room.
SETTINGS = [REF, (1 / 30, 8.0, 100), (1 / 30, 5.6, 100), (1 / 60, 5.6, 200), (1 / 8, 8.0, 100)]
#: Weight errors: ``Z_NOISE`` standard errors of the fit (σ̂ √diag(G⁻¹), white-noise formula)
#: times ``NOISE_CORRELATION`` (demosaicing spreads each photosite's noise over its neighbours,
#: so the white-noise standard error is optimistic), plus ``RTOL_DEMOSAIC`` of each weight: the
#: difference between the demosaicing of a sum and the sum of demosaicings (noise-free target
#: against a noise-free basis: ≤ 0.4 % measured).
Z_NOISE = 4.0
NOISE_CORRELATION = 2.0
RTOL_DEMOSAIC = 0.01
#: Per-band (``--mode rgb``) weights, on top of the noise bound: the demosaicing difference above,
#: amplified by the poorer conditioning of one band's basis (≤ 2.6 % measured); a wrong white
#: balance would be 8–13 %.
RTOL_BAND = 0.04
#: 8-bit quantisation of a lossless video (FFV1), as a fraction of the largest weight (0.05 %
#: measured; the PNG target test has the same source of error).
RTOL_8BIT = 5e-3
#: A lossy MPEG-4 part 2 video (OpenCV's 'mp4v', default bit rate) of 128×96 frames: block
#: artefacts move the weights by up to 6.3 % of the largest weight (measured); this bound says
#: "tracks", no more. (At 64×48 the same clip is off by up to 13 %.)
RTOL_LOSSY = 0.12


def _decoded(space, path):
    """A target file decoded as ``rendspace fit`` does: in the space's units (ingest layer)."""
    return load_target(path, colour_space=space.colour_space, provenance=space.provenance)


@pytest.fixture(scope="module")
def scene():
    """The room at 128×96, blurred (soft light: demosaicing is near-exact), brightest light at
    half of full scale at the reference exposure."""
    from scipy.ndimage import gaussian_filter

    from rendspace_photo._fixtures import render_room

    room = render_room(width=128, height=96)
    imgs = gaussian_filter(room.images.astype(np.float64), sigma=(0, 2, 2, 0))
    return imgs * (0.5 / imgs.max()), list(room.names)


@pytest.fixture(scope="module")
def raw_space(tmp_path_factory, scene):
    """A half-stored space ingested from noisy DNGs (one exposure per light, SPACE_WB)."""
    imgs, names = scene
    d = tmp_path_factory.mktemp("raw_space")
    rng = np.random.default_rng(7)
    args = []
    for n, im, (t, f, iso) in zip(names, imgs, SETTINGS):
        write_dng(d / f"{n}.dng", im, time=t, f_number=f, iso=iso, rng=rng)
        args.append(f"{n}={d / f'{n}.dng'}")
    with pytest.warns(RendspaceWarning, match="'rim': .* of pixels are clipped"):
        space, _ = ingest(plan_from_args(args, white_balance=SPACE_WB))
    save_space(space, d / "space.exr")
    return d / "space.exr", load_space(d / "space.exr")


def _tolerance(space, res):
    """Bound on |fitted − true| (see Z_NOISE): (N,) for a scalar fit, (N, C) per band for rgb."""
    if res.mode == "scalar":
        B = space.images.astype(np.float64).reshape(space.n_lights, -1)
        se = res.residual_rms * np.sqrt(np.diag(np.linalg.inv(B @ B.T)))
    else:
        r = res.residual.astype(np.float64)
        se = np.empty((space.n_lights, space.n_bands))
        for c in range(space.n_bands):
            B = space.images[..., c].astype(np.float64).reshape(space.n_lights, -1)
            rms = np.sqrt(np.mean(r[..., c] ** 2))
            se[:, c] = rms * np.sqrt(np.diag(np.linalg.inv(B @ B.T)))
    return Z_NOISE * NOISE_CORRELATION * se


def _vector(weights, names):
    return np.array([np.mean(weights[n]) if isinstance(weights[n], list) else weights[n]
                     for n in names])


# --- RAW targets -------------------------------------------------------------------------------
@pytest.mark.parametrize("weights, shot", [
    ((0.6, 1.3, 0.8, 0.4, 1.1), (1 / 50, 8.0, 100)),    # known weights, 1.2× the exposure
    ((1.0, 1.0, 1.0, 1.0, 1.0), (1 / 125, 5.6, 100)),   # every light on, as captured: weights 1
])
def test_raw_target_recovers_the_weights_in_the_space_units(tmp_path, cli, scene, raw_space,
                                                            rng, weights, shot):
    imgs, names = scene
    sp_path, space = raw_space
    w = np.array(weights)
    t, f, iso = shot
    write_dng(tmp_path / "target.dng", np.tensordot(w, imgs, 1), time=t, f_number=f, iso=iso,
              rng=rng)
    res = cli("fit", sp_path, tmp_path / "target.dng", "-o", tmp_path / "FIT.json", "--json")
    assert res.code == 0, res.err
    assert res.err == ""
    obj = json.loads(res.out)
    read = obj["target_read"]
    assert read["kind"] == "raw" and read["clipped_pixels"] == 0 and read["normalised"]
    np.testing.assert_allclose(read["white_balance"]["multipliers"], SPACE_WB)
    assert read["white_balance"]["source"] == "space"
    assert read["scale"] == pytest.approx(exposure_value(*REF) / exposure_value(t, f, iso),
                                          rel=1e-6)
    py = fit(space, _decoded(space, tmp_path / "target.dng"))
    tol = _tolerance(space, py) + RTOL_DEMOSAIC * w
    got = _vector(obj["weights"], names)
    assert np.all(np.abs(got - w) <= tol), (got, w, tol)
    assert _vector(py.weights, names) == pytest.approx(got, rel=1e-9)
    # every band's weight is the light's weight: the target is decoded with the space's white
    # balance (its own daylight multipliers would tint the bands by 8–13 %)
    rgb = fit(space, _decoded(space, tmp_path / "target.dng"), mode="rgb")
    bands = np.array([rgb.weights[n] for n in names])
    tol = _tolerance(space, rgb) + RTOL_BAND * w[:, None]
    assert np.all(np.abs(bands - w[:, None]) <= tol), (bands, w, tol)


def test_raw_target_keeps_the_bright_parts_out_when_clipped(tmp_path, scene, raw_space, rng):
    imgs, names = scene
    _, space = raw_space
    w = np.array([0.6, 1.3, 0.8, 0.4, 1.1])
    rad = np.tensordot(w, imgs, 1)
    rad[10:30, 20:60] = 4.0  # a window blown out in the target only
    write_dng(tmp_path / "hot.dng", rad, time=1 / 60, rng=rng)
    res = fit(space, _decoded(space, tmp_path / "hot.dng"))
    n = res.target_info["clipped_pixels"]
    assert n >= 20 * 40
    assert res.warnings == [f"{n} clipped target pixel(s) left out of the fit"]
    assert res.pixels_used == space.shape[0] * space.shape[1] - n
    tol = _tolerance(space, res) + RTOL_DEMOSAIC * w
    assert np.all(np.abs(_vector(res.weights, names) - w) <= tol)


def test_raw_target_without_exposure_keeps_its_own_scale(tmp_path, cli, scene, raw_space, rng):
    imgs, names = scene
    sp_path, space = raw_space
    w = np.array([0.6, 1.3, 0.8, 0.4, 1.1])
    shot = (1 / 50, 8.0, 100)
    write_dng(tmp_path / "noiso.dng", np.tensordot(w, imgs, 1), time=shot[0], f_number=shot[1],
              iso=shot[2], rng=rng, iso_tag=False)
    res = cli("fit", sp_path, tmp_path / "noiso.dng", "-o", tmp_path / "FIT.json", "--json")
    assert res.code == 0, res.err
    assert res.err.startswith("warning: noiso.dng: no ISO in the target's metadata: fitted in "
                              "the target's own scale")
    obj = json.loads(res.out)
    assert obj["target_read"]["scale"] == 1.0 and not obj["target_read"]["normalised"]
    ratio = exposure_value(*shot) / exposure_value(*REF)
    fitted = fit(space, _decoded(space, tmp_path / "noiso.dng"))
    tol = ratio * (_tolerance(space, fitted) + RTOL_DEMOSAIC * w)
    assert np.all(np.abs(_vector(obj["weights"], names) - ratio * w) <= tol)


def test_raw_target_for_a_space_without_raw_provenance(tmp_path, scene):
    """A space of linear frames: the target's daylight multipliers and its own scale, warned."""
    imgs, names = scene
    space = RenderingSpace(imgs.astype(np.float32), names)
    w = np.array([0.6, 1.3, 0.8, 0.4, 1.1])
    write_dng(tmp_path / "t.dng", np.tensordot(w, imgs, 1), time=1 / 50, noise=False)
    res = fit(space, _decoded(space, tmp_path / "t.dng"), mode="rgb")
    assert len(res.warnings) == 2
    assert res.warnings[0].startswith("the space records no RAW white balance: the target is "
                                      "decoded with its own daylight multipliers")
    assert res.warnings[1].startswith("the space records no reference exposure")
    wb = res.target_info["white_balance"]
    assert wb["source"] == "target daylight"
    np.testing.assert_allclose(wb["multipliers"], CameraModel().white_balance_raw(), rtol=1e-3)
    # the decode is radiance × E/E0 (synthetic camera), here 1/50 s against 1/60 s: weights 1.2 w
    got = np.array([res.weights[n] for n in names])
    np.testing.assert_allclose(got, 1.2 * w[:, None] * np.ones(3), rtol=RTOL_BAND)


def test_raw_target_of_a_half_size_space(tmp_path, scene, rng):
    imgs, names = scene
    args = []
    for n, im in zip(names, imgs):
        write_dng(tmp_path / f"{n}.dng", im, time=1 / 60, rng=rng)
        args.append(f"{n}={tmp_path / f'{n}.dng'}")
    space, _ = ingest(plan_from_args(args, half_size=True))
    w = np.array([0.6, 1.3, 0.8, 0.4, 1.1])
    write_dng(tmp_path / "t.dng", np.tensordot(w, imgs, 1), time=1 / 50, rng=rng)
    res = fit(space, _decoded(space, tmp_path / "t.dng"))
    assert res.target_info["half_size"] and res.warnings == []
    tol = _tolerance(space, res) + RTOL_DEMOSAIC * w
    assert np.all(np.abs(_vector(res.weights, names) - w) <= tol)


# --- video targets ------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def room128():
    from rendspace_photo._fixtures import render_room

    return render_room(width=128, height=96)


@pytest.fixture
def clip(tmp_path, room128):
    """A space of the room at 128×96 (float) and 8-bit BT.709 video frames (encoded for the
    BT.1886 display, ``V = L^(1/2.4)``) relit with known per-frame weights."""
    room = room128
    space = RenderingSpace(room.images, room.names, kinds=room.kinds)
    save_space(space, tmp_path / "space.exr", storage="float")
    t = np.linspace(0, 1, 8)
    W = np.stack([1.2 - 0.9 * t, 0.5 + 0 * t, 0.3 + 0.6 * t, 0.2 + 1.5 * t ** 2,
                  0.8 + 0.2 * np.sin(6 * t)], axis=1)
    lin = np.einsum("fn,nhwc->fhwc", W, room.images.astype(np.float64))
    s = 0.9 / lin.max()  # one display exposure for the clip: the weights come back × s
    codes = np.round((lin * s) ** (1 / 2.4) * 255)
    return tmp_path, tmp_path / "space.exr", space, W * s, codes.astype(np.uint8)


def _frame_weights(odir, frames, names):
    out = []
    for i in frames:
        obj = json.loads((odir / f"frame_{i:06d}.fit.json").read_text())
        assert obj["frame"] == i and obj["target_read"]["kind"] == "video"
        out.append(_vector(obj["weights"], names))
    return np.array(out)


def test_lossless_video_frames_fit_each_frame(cli, clip):
    import cv2

    d, sp_path, space, truth, codes = clip
    video = write_video(d / "clip.avi", codes, fourcc="FFV1")
    if video is None:
        pytest.skip("this OpenCV build cannot write FFV1")
    (d / "fits").mkdir()
    res = cli("fit", sp_path, video, "-o", d / "fits", "--json", "--mode", "rgb")
    assert res.code == 0, res.err
    assert res.err == ""
    summary = json.loads(res.out)["fits"]
    assert [s["frame"] for s in summary] == list(range(8))
    assert [s["time"] for s in summary] == pytest.approx(np.arange(8) / 10.0)
    assert sorted(p.name for p in (d / "fits").iterdir()) == [f"frame_{i:06d}.fit.json"
                                                             for i in range(8)]
    got = _frame_weights(d / "fits", range(8), space.names)
    assert np.max(np.abs(got - truth)) <= RTOL_8BIT * truth.max()
    # the same as fitting the frames decoded here (OpenCV gives BGR; the BT.1886 EOTF)
    cap = cv2.VideoCapture(str(video))
    for i in range(8):
        ok, bgr = cap.read()
        assert ok
        lin = ((bgr[:, :, ::-1] / 255.0) ** 2.4).astype(np.float32)
        ref = fit(space, lin, mode="rgb")
        np.testing.assert_allclose(got[i], _vector(ref.weights, space.names), rtol=0, atol=1e-5)
    cap.release()


def test_lossy_mp4_frames_track_the_weights(cli, clip):
    d, sp_path, space, truth, codes = clip
    video = write_video(d / "clip.mp4", codes, fourcc="mp4v")
    if video is None:
        pytest.skip("this OpenCV build cannot write MPEG-4 (mp4v)")
    (d / "fits").mkdir()
    res = cli("fit", sp_path, video, "-o", d / "fits")
    assert res.code == 0, res.err
    assert res.out.count("wrote ") == 8
    got = _frame_weights(d / "fits", range(8), space.names)
    assert np.max(np.abs(got - truth)) <= RTOL_LOSSY * truth.max()


def test_frame_step_and_max_frames(cli, clip):
    d, sp_path, space, truth, codes = clip
    video = write_video(d / "clip.mp4", codes, fourcc="mp4v", fps=25.0)
    if video is None:
        pytest.skip("this OpenCV build cannot write MPEG-4 (mp4v)")
    (d / "fits").mkdir()
    res = cli("fit", sp_path, video, "-o", d / "fits", "--frame-step", "3", "--max-frames", "2",
              "--json")
    assert res.code == 0, res.err
    summary = json.loads(res.out)["fits"]
    assert [(s["frame"], s["time"]) for s in summary] == [(0, 0.0), (3, pytest.approx(0.12))]
    assert sorted(p.name for p in (d / "fits").iterdir()) == ["frame_000000.fit.json",
                                                             "frame_000003.fit.json"]
    res = cli("fit", sp_path, video, "-o", d / "fits", "--frame-step", "5", "--force")
    assert res.code == 0, res.err
    assert res.out.count("wrote ") == 2  # frames 0 and 5 of 8


def test_truncated_video_warns_and_fits_what_it_holds(cli, clip):
    d, sp_path, space, truth, codes = clip
    video = write_video(d / "clip.avi", codes, fourcc="MJPG")
    if video is None:
        pytest.skip("this OpenCV build cannot write MJPG")
    data = video.read_bytes()
    video.write_bytes(data[: len(data) // 2])
    (d / "fits").mkdir()
    res = cli("fit", sp_path, video, "-o", d / "fits", "--json")
    assert res.code == 0, res.err
    n = len(json.loads(res.out)["fits"])
    assert 0 < n < 8
    assert res.err == (f"warning: {str(video)!r}: the video ends at frame {n} of the 8 its "
                       "header announces (truncated or damaged?)\n")


def test_response_decodes_an_srgb_clip(cli, clip, room128):
    """``--response srgb``: frames encoded with the sRGB curve (this package's own MP4s) come
    back to the 8-bit quantisation, and FIT.json says how they were decoded."""
    from rendspace_photo.colourspaces import srgb_eotf_inverse

    d, sp_path, space, truth, _ = clip
    lin = np.einsum("fn,nhwc->fhwc", truth, room128.images.astype(np.float64))
    codes = np.round(np.asarray(srgb_eotf_inverse(lin)) * 255).astype(np.uint8)
    video = write_video(d / "srgb.avi", codes, fourcc="FFV1")
    if video is None:
        pytest.skip("this OpenCV build cannot write FFV1")
    (d / "fits").mkdir()
    res = cli("fit", sp_path, video, "-o", d / "fits", "--mode", "rgb", "--response", "srgb")
    assert res.code == 0, res.err
    got = _frame_weights(d / "fits", range(8), space.names)
    assert np.max(np.abs(got - truth)) <= RTOL_8BIT * truth.max()
    obj = json.loads((d / "fits" / "frame_000000.fit.json").read_text())
    assert obj["target_read"]["decoded"] == "sRGB EOTF"
