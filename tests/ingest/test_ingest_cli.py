"""`rendspace ingest` with RAW files, manifests, brackets and layers: results and the error
contract."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.ingest import load_manifest
from rendspace_photo.ingest.layers import light_layers
from rendspace_photo._fixtures.dng import write_dng
from tests.helpers import assert_clean_error, assert_untouched, snapshot, write_exr
from rendspace_photo.errors import collect_warnings

H, W = 32, 48


@pytest.fixture
def shots(tmp_path, rng):
    """Three DNGs of a smooth scene at different exposures, and a manifest naming them."""
    d = tmp_path / "card"
    d.mkdir()
    yy, xx = np.mgrid[0:H, 0:W] / max(H, W)
    base = np.stack([0.2 + 0.2 * xx, 0.15 + 0.1 * yy, 0.1 + 0.05 * xx * yy], axis=2)
    for name, t, f, scale in (("key", 1 / 60, 8, 1.0), ("fill", 1 / 30, 8, 0.5),
                              ("amb", 1 / 8, 8, 0.1)):
        write_dng(d / f"{name}.dng", base * scale, time=t, f_number=f, iso=100, rng=rng)
    (d / "m.toml").write_text(
        '[space]\nalign = "off"\n'
        '[[light]]\nname = "key"\nfiles = ["key.dng"]\n'
        '[[light]]\nname = "fill"\nfiles = ["fill.dng"]\n'
        '[[light]]\nname = "amb"\nfiles = ["amb.dng"]\nrole = "ambient"\n')
    return d, base


def test_manifest_ingest_writes_a_space_and_a_json_summary(shots, tmp_path, cli):
    d, base = shots
    out = tmp_path / "space.exr"
    res = cli("ingest", "--manifest", d / "m.toml", "-o", out, "--json", "--float")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["lights"] == ["key", "fill", "amb"] and rep["kinds"] == ["light", "light", "ambient"]
    assert set(rep["stages"]) >= {"decode", "normalise", "merge", "align", "subtract", "write"}
    key = rep["light_reports"][0]
    assert key["files"][0]["exposure"]["time"] == pytest.approx(1 / 60)
    assert "ambient_subtracted" in key and key["clipped_fraction"] == 0.0
    from rendspace_photo.io.store import load_space

    space = load_space(out)
    # fill = 0.5·base shot at twice the exposure normalises to 0.5·base, minus the ambient.
    got = space.images[1].astype(float)
    np.testing.assert_allclose(np.median(got / (0.4 * base)), 1.0, rtol=0.01)
    assert space.provenance["reference"] == "key"


def test_same_name_on_several_files_is_a_bracket(shots, tmp_path, cli, rng):
    d, base = shots
    for i, t in enumerate((1 / 250, 1 / 60, 1 / 15)):
        write_dng(d / f"b{i}.dng", base * 4, time=t, f_number=8, iso=100, rng=rng)
    out = tmp_path / "b.exr"
    res = cli("ingest", *[f"key={d / f'b{i}.dng'}" for i in range(3)], "-o", out, "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["lights"] == ["key"]
    assert len(rep["light_reports"][0]["files"]) == 3 and "merge" in rep["light_reports"][0]


def test_multi_layer_light_group_exr_becomes_one_light_per_layer(tmp_path, cli, rng):
    imgs = rng.uniform(0.1, 1, (3, H, W, 3)).astype(np.float32)
    chans, data = [], []
    for g, im in zip(("Key", "Fill", "Rim"), imgs):
        chans += [f"ViewLayer.Combined_{g}.{b}" for b in "RGB"]
        data.append(im)
    chans += [f"ViewLayer.Combined.{b}" for b in "RGB"] + ["ViewLayer.Depth.Z"]
    data += [imgs.sum(axis=0), np.ones((H, W, 1), np.float32)]
    p = write_exr(tmp_path / "groups.exr", np.concatenate(data, axis=2), channels=chans)
    assert list(light_layers(p)) == ["Fill", "Key", "Rim"]     # EXR sorts channels by name
    out = tmp_path / "s.exr"
    res = cli("ingest", p, "-o", out, "--json", "--float")
    assert res.code == 0, res.err
    from rendspace_photo.io.store import load_space

    space = load_space(out)
    assert space.names == ("Fill", "Key", "Rim")
    np.testing.assert_array_equal(space.images[1], imgs[0])
    # A manifest can pick one layer.
    (tmp_path / "m.toml").write_text('[[light]]\nname = "k"\nfiles = ["groups.exr"]\n'
                                     'layer = "Key"\n')
    assert load_manifest(tmp_path / "m.toml").lights[0].layer.channels == tuple(
        f"ViewLayer.Combined_Key.{b}" for b in "RGB")


def _bad(kind, d, tmp_path, rng):
    out = tmp_path / "out.exr"
    key = d / "key.dng"
    m = tmp_path / "bad.toml"
    if kind == "truncated_raw":
        data = key.read_bytes()
        (d / "cut.dng").write_bytes(data[: len(data) // 3])
        return ["ingest", key, d / "cut.dng", "-o", out], "cut.dng"
    if kind == "not_a_raw":
        (d / "junk.dng").write_bytes(b"II*\x00" + bytes(rng.integers(0, 255, 4000, np.uint8)))
        return ["ingest", key, d / "junk.dng", "-o", out], "junk.dng"
    if kind == "sizes_differ":
        write_dng(d / "small.dng", np.full((H, W - 8, 3), 0.2), time=1 / 60, rng=rng)
        return ["ingest", key, d / "small.dng", "-o", out], "different size"
    if kind == "missing_exposure":
        write_dng(d / "noiso.dng", np.full((H, W, 3), 0.2), time=1 / 60, rng=rng, iso_tag=False)
        return (["ingest", key, d / "noiso.dng", "-o", out],
                "ISO is known for 1 of 2 frames (key.dng) but missing for 1 (noiso.dng)")
    if kind == "unknown_key":
        m.write_text(f'[space]\nalignment = "auto"\n[[light]]\nname = "k"\nfiles = ["{key}"]\n')
        return ["ingest", "--manifest", m, "-o", out], "unknown key(s) alignment in [space]"
    if kind == "unknown_light_key":
        m.write_text(f'[[light]]\nname = "k"\nfiles = ["{key}"]\nexposure_time = 0.1\n')
        return ["ingest", "--manifest", m, "-o", out], "exposure_time"
    if kind == "missing_file":
        m.write_text('[[light]]\nname = "k"\nfiles = ["nosuch.dng"]\n')
        return ["ingest", "--manifest", m, "-o", out], "nosuch.dng"
    if kind == "duplicate_names":
        m.write_text(f'[[light]]\nname = "k"\nfiles = ["{key}"]\n'
                     f'[[light]]\nname = "k"\nfiles = ["{key}"]\n')
        return ["ingest", "--manifest", m, "-o", out], "duplicate light name(s) k"
    if kind == "bad_toml":
        m.write_text("[[light]\nname = 'k'\n")
        return ["ingest", "--manifest", m, "-o", out], "not valid TOML"
    if kind == "bad_role":
        m.write_text(f'[[light]]\nname = "k"\nfiles = ["{key}"]\nrole = "lamp"\n')
        return ["ingest", "--manifest", m, "-o", out], "unknown role 'lamp'"
    if kind == "all_clipped_bracket":
        for i, t in enumerate((1 / 30, 1 / 15)):
            write_dng(d / f"hot{i}.dng", np.full((H, W, 3), 50.0), time=t, rng=rng)
        return ["ingest", f"k={d / 'hot0.dng'}", f"k={d / 'hot1.dng'}", "-o", out], "clipped"
    if kind == "files_and_manifest":
        return ["ingest", key, "--manifest", d / "m.toml", "-o", out], "one of them"
    if kind == "bad_white_balance":
        return ["ingest", key, "--white-balance", "tungsten", "-o", out], "tungsten"
    if kind == "alignment_fails":
        write_dng(d / "blown.dng", np.full((H, W, 3), 50.0), time=1 / 60, rng=rng)
        return ["ingest", key, d / "blown.dng", "--align", "auto", "--reference", "key", "-o",
                out], "light 'blown': alignment to 'key' failed"
    if kind == "camera_space_with_jpeg":
        import OpenImageIO as oiio

        assert oiio.ImageBuf(oiio.ImageSpec(W, H, 3, oiio.UINT8)).write(str(d / "p.png"))
        return ["ingest", d / "p.png", "--colour-space", "camera", "-o", out], "needs RAW"
    raise AssertionError(kind)


BAD = ["truncated_raw", "not_a_raw", "sizes_differ", "missing_exposure", "unknown_key",
       "unknown_light_key", "missing_file", "duplicate_names", "bad_toml", "bad_role",
       "all_clipped_bracket", "files_and_manifest", "bad_white_balance", "camera_space_with_jpeg",
       "alignment_fails"]


@pytest.mark.parametrize("kind", BAD)
def test_bad_input_is_one_error_line_and_writes_nothing(kind, shots, tmp_path, cli, rng):
    d, _ = shots
    argv, fragment = _bad(kind, d, tmp_path, rng)
    before = snapshot(tmp_path)
    res = cli(*argv)
    assert_clean_error(res, contains=fragment)
    assert_untouched(tmp_path, before)


def test_flicker_correction_removes_a_gain_error_within_a_bracket(shots, tmp_path, rng):
    """Aperture flicker: one frame of a bracket got 4% less light than its EXIF says."""
    from rendspace_photo.ingest import ingest, plan_from_args

    d, base = shots
    for i, (t, gain) in enumerate(((1 / 120, 1.0), (1 / 60, 0.96), (1 / 30, 1.0))):
        write_dng(d / f"f{i}.dng", base * 2 * gain, time=t, rng=rng, noise=False)
    args = [f"k={d / f'f{i}.dng'}" for i in range(3)]
    plain, _ = ingest(plan_from_args(args))
    fixed, rep = ingest(plan_from_args(args, flicker=True))
    assert rep["lights"][0]["flicker_gains"] == pytest.approx([1, 1 / 0.96, 1], rel=2e-3)
    truth = base * 2 * (1 / 120) / (1 / 60)   # space unit: full scale at 1/120 s
    err_plain = abs(np.median(plain.images[0] / truth) - 1)
    err_fixed = abs(np.median(fixed.images[0] / truth) - 1)
    assert err_fixed < 2e-3 < err_plain


def test_mixing_raw_and_8bit_frames_warns_that_units_differ(shots, tmp_path):
    import OpenImageIO as oiio

    from rendspace_photo.ingest import ingest, plan_from_args

    d, _ = shots
    spec = oiio.ImageSpec(W, H, 3, oiio.UINT8)
    spec.attribute("ExposureTime", 0.01)
    spec.attribute("FNumber", 8.0)
    spec.attribute("Exif:PhotographicSensitivity", 100)
    buf = oiio.ImageBuf(spec)
    oiio.ImageBufAlgo.fill(buf, (0.5, 0.5, 0.5))
    assert buf.write(str(d / "lamp.jpg"))
    with collect_warnings() as warned:
        space, _ = ingest(plan_from_args([str(d / "key.dng"), str(d / "lamp.jpg")]))
    assert any("do not share one unit" in w for w in warned), warned
    assert isinstance(space.provenance["scale"], list)
    with collect_warnings() as warned:
        ingest(plan_from_args([str(d / "key.dng"), str(d / "fill.dng")]))
    assert warned == []


def test_align_auto_reports_motion_and_uncertainty_per_frame(shots, tmp_path, cli):
    """A static set (a smooth scene, shot noise): `--align auto` succeeds, resamples nothing, and
    says each frame's motion ± uncertainty in the text and the JSON report."""
    d, _ = shots
    files = [d / "key.dng", d / "fill.dng", d / "amb.dng"]
    res = cli("ingest", *files, "--align", "auto", "-o", tmp_path / "a.exr")
    assert res.code == 0, res.err
    assert "aligned 0 of 2 frames to" in res.out and "motion ± uncertainty: " in res.out
    text = res.out.split("motion ± uncertainty: ")[1]
    res = cli("ingest", *files, "--align", "auto", "-o", tmp_path / "b.exr", "--json")
    rep = json.loads(res.out)
    moved = [e for e in rep["light_reports"] if not e["alignment"].get("reference")]
    assert len(moved) == 2
    for e in moved:
        al = e["alignment"]
        assert al["skipped"] and al["reason"] != "significant"
        assert al["shift_px"] >= 0 and (al["uncertainty_px"] is None or al["uncertainty_px"] > 0)
        assert f"{e['name']} {al['shift_px']:.3g} ± " in text
