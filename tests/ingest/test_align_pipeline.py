"""Alignment inside the ingest pipeline: RAW frames of differently lit lights, known motion."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo.errors import AlignmentError, RendspaceWarning
from rendspace_photo.ingest import ingest, plan_from_args
from rendspace_photo._fixtures.dng import write_dng
from rendspace_photo._fixtures.motion import (albedo_texture, corner_error_px, euclidean_matrix,
                                              moved_pair)
from rendspace_photo.errors import collect_warnings

#: Issue 3: known shifts and rotations recovered within 0.1 px (corners) and 0.05°.
TOL_PX = 0.1
TOL_DEG = 0.05


@pytest.fixture(scope="module")
def lit():
    from rendspace_photo._fixtures import render_room

    room = render_room(width=256, height=192)
    frames = dict(zip(room.names, room.images))
    k = 0.5 / max(float(f.max()) for f in frames.values())
    return {n: f * k for n, f in frames.items()}, albedo_texture((192, 256), seed=1)


def _write(tmp_path, name, img, rng, t=1 / 60):
    p = tmp_path / f"{name}.dng"
    write_dng(p, img, time=t, f_number=8, iso=100, rng=rng)
    return f"{name}={p}"


def test_moved_frame_is_registered_and_a_static_one_is_left_alone(tmp_path, lit, rng):
    frames, tex = lit
    truth = euclidean_matrix(angle_deg=0.6, shift=(1.35, -0.8), centre=(112, 80))
    moved = moved_pair(frames["ambient"] * 4, frames["fill"], truth, texture=tex)
    static = moved_pair(frames["ambient"] * 4, frames["key"], np.eye(3), texture=tex)
    args = [_write(tmp_path, "key", static.moving, rng),
            _write(tmp_path, "fill", moved.moving, rng),
            _write(tmp_path, "ambient", moved.reference, rng, t=1 / 15)]
    calls = []
    with pytest.warns(RendspaceWarning, match="'ambient': .* of pixels are clipped"):
        space, rep = ingest(plan_from_args(args, align="auto"),
                            progress=lambda i, n, what: calls.append((i, n, what)))
    # The ambient lights most of the frame: it is the default alignment reference.
    assert rep["alignment_reference"] == "ambient"
    # Progress: every file, then every frame's alignment (before and after it).
    assert calls[-4:] == [(0, 2, "aligning key to ambient"), (1, 2, "aligned key"),
                          (1, 2, "aligning fill to ambient"), (2, 2, "aligned fill")]
    fill = rep["lights"][1]["alignment"]
    assert not fill["skipped"]
    assert corner_error_px(np.asarray(fill["matrix"]), truth, space.shape) < TOL_PX
    assert abs(fill["rotation_deg"] - 0.6) < TOL_DEG
    # The key spot lights a fifth of the frame; with shot noise its static estimate is
    # 0.04–0.095 px over seeds, under the 0.1 px threshold.
    assert rep["lights"][0]["alignment"]["skipped"]
    # The static frame's pixels are the decoded ones, untouched by resampling.
    from rendspace_photo.ingest.raw import decode_raw, raw_white_balance

    raw = decode_raw(tmp_path / "key.dng", white_balance=raw_white_balance(tmp_path / "key.dng"))
    np.testing.assert_array_equal(space.images[0], raw.image)


def test_alignment_failure_names_the_frame(tmp_path, lit, rng):
    """A frame with nothing to align on (blown out: one clipped plateau) is a broken capture."""
    frames, tex = lit
    args = [_write(tmp_path, "fill", frames["fill"] * tex, rng),
            _write(tmp_path, "blown", np.full(frames["fill"].shape, 50.0), rng)]
    with pytest.raises(AlignmentError, match="light 'blown': alignment to 'fill' failed: the "
                                             "moving frame has too few usable pixels"), \
            pytest.warns(RendspaceWarning, match="'blown': 100.0% of pixels are clipped"):
        ingest(plan_from_args(args, align="auto", reference="fill"))


def test_noise_frame_is_left_as_captured_with_a_warning(tmp_path, lit, rng):
    """A frame that shares no structure with the reference: nothing significant, nothing
    resampled, no failure; where ECC failed on the way, a warning says so."""
    frames, tex = lit
    noise = rng.uniform(0.05, 0.3, frames["fill"].shape)
    args = [_write(tmp_path, "fill", frames["fill"] * tex, rng),
            _write(tmp_path, "junk", noise, rng)]
    with collect_warnings() as warned:
        space, rep = ingest(plan_from_args(args, align="auto", reference="fill"))
    junk = rep["lights"][1]["alignment"]
    assert junk["skipped"] and junk["reason"] != "significant"
    assert all(w.startswith("light 'junk': ") for w in warned)
    assert (junk["fallback"] is not None) == bool(warned)


@pytest.mark.slow   # renders the demo room and ingests it twice (6–19 s here)
@pytest.mark.parametrize("size", [(480, 360), (240, 180)])
def test_demo_captures_have_no_significant_motion(tmp_path, size):
    """The demo's own RAW captures (a fixed virtual camera; plain, noisy surfaces on which ECC
    fails) at the demo's size and at half of it: `--align auto` concludes "no significant motion"
    for every frame and the space is exactly the unaligned one."""
    from rendspace_photo.demo import run_demo
    from rendspace_photo.ingest import load_manifest

    run_demo(tmp_path / "d", width=size[0], height=size[1])
    manifest = tmp_path / "d" / "captures" / "manifest.toml"
    plan = load_manifest(manifest)
    plan.align = "auto"
    with collect_warnings() as warned:
        space, rep = ingest(plan)
        plain, _ = ingest(load_manifest(manifest))
    for e in rep["lights"]:
        al = e["alignment"]
        assert al.get("reference") or (al["skipped"] and al["reason"] == "not significant"), al
    np.testing.assert_array_equal(space.images, plain.images)
    assert all(w.startswith("light ") and w.endswith(" instead")
               or "instead (the phase-correlation peak" in w for w in warned)
