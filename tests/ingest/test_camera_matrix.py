"""RAW frames of a camera LibRaw has no colour matrix for (issue 11: a Kodak DC50): camera space,
a warning otherwise, or the user's camera RGB → XYZ matrix."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.errors import RendspaceWarning
from rendspace_photo.ingest import ingest, plan_from_args
from rendspace_photo._fixtures.dng import CameraModel, write_dng
from tests.helpers import assert_clean_error, assert_untouched, snapshot

#: Noise-free decode against the truth: LibRaw's 16-bit output and demosaicing of flat patches
#: (as tests/ingest/test_raw_pipeline.py).
RTOL_DECODE = 2e-3


def _patches():
    """Four flat colour patches of 24×24 px and their interiors (exact after demosaicing)."""
    colours = np.array([[0.30, 0.20, 0.10], [0.05, 0.25, 0.40], [0.6, 0.6, 0.6],
                        [0.10, 0.05, 0.15]])
    rad = np.zeros((48, 48, 3))
    inner = np.zeros((48, 48), bool)
    for i, c in enumerate(colours):
        y, x = divmod(i, 2)
        rad[24 * y:24 * y + 24, 24 * x:24 * x + 24] = c
        inner[24 * y + 4:24 * y + 20, 24 * x + 4:24 * x + 20] = True
    return rad, inner


def _camera_to_xyz() -> np.ndarray:
    """The simulated camera's true camera RGB → XYZ (D65): the inverse of its sRGB → camera."""
    from rendspace_photo.colourspaces import rgb_to_xyz

    return rgb_to_xyz("linear-srgb") @ np.linalg.inv(CameraModel().camera_from_srgb())


@pytest.fixture
def bare(tmp_path):
    rad, inner = _patches()
    p = tmp_path / "dc50.dng"
    write_dng(p, rad, time=1 / 60, noise=False, color_matrix=False)
    return p, rad, inner


def test_camera_space_needs_no_matrix(bare, cli, tmp_path):
    p, rad, inner = bare
    res = cli("ingest", p, "--colour-space", "camera", "--float", "-o", tmp_path / "s.exr",
              "--json")
    assert res.code == 0, res.err
    assert "warning" not in res.err
    rep = json.loads(res.out)
    assert rep["colour_space"] == "camera"
    from rendspace_photo._fixtures.dng import camera_signal
    from rendspace_photo.io.store import load_space

    # No daylight multipliers without a matrix: the as-shot ones (the DNG's AsShotNeutral).
    wb = np.asarray(rep["white_balance"]["multipliers"])
    np.testing.assert_allclose(wb, CameraModel().white_balance_raw(), rtol=1e-4)
    truth = camera_signal(rad, time=1 / 60, f_number=8, iso=100) * wb
    got = load_space(tmp_path / "s.exr").images[0]
    np.testing.assert_allclose(got[inner], truth[inner], rtol=RTOL_DECODE, atol=2e-5)


def test_without_a_matrix_a_working_space_falls_back_to_camera_with_a_warning(bare, cli,
                                                                              tmp_path):
    p, _, _ = bare
    with pytest.warns(RendspaceWarning, match="no usable camera colour matrix.*decoded in "
                      "camera space"):
        space, _ = ingest(plan_from_args([str(p)], colour_space="acescg"))
    assert space.colour_space == "camera"
    res = cli("ingest", p, "-o", tmp_path / "s.exr", "--json")
    assert res.code == 0, res.err
    assert "warning: dc50.dng: no usable camera colour matrix" in res.err
    assert json.loads(res.out)["colour_space"] == "camera"


@pytest.mark.parametrize("how", ["cli", "manifest"])
def test_a_given_camera_matrix_decodes_to_the_radiance(bare, cli, tmp_path, how):
    p, rad, inner = bare
    m = _camera_to_xyz()
    out = tmp_path / "s.exr"
    if how == "cli":
        res = cli("ingest", p, "--camera-matrix", ",".join(repr(float(v)) for v in m.ravel()),
                  "--float", "-o", out, "--json")
    else:
        rows = ", ".join("[" + ", ".join(repr(float(v)) for v in r) + "]" for r in m)
        (tmp_path / "m.toml").write_text(f'[space]\ncamera_matrix = [{rows}]\n'
                                         f'[[light]]\nname = "a"\nfiles = ["{p.name}"]\n')
        res = cli("ingest", "--manifest", tmp_path / "m.toml", "--float", "-o", out, "--json")
    assert res.code == 0, res.err
    assert "warning" not in res.err
    rep = json.loads(res.out)
    assert rep["colour_space"] == "linear-srgb"
    assert rep["white_balance"]["source"] == "daylight of the given camera matrix"
    # the matrix's daylight multipliers are the ones LibRaw derives from a ColorMatrix1
    np.testing.assert_allclose(rep["white_balance"]["multipliers"],
                               CameraModel().white_balance_raw(), rtol=1e-6)
    from rendspace_photo.io.store import load_space

    sp = load_space(out)
    np.testing.assert_allclose(sp.provenance["camera_matrix"], m, rtol=1e-12)
    np.testing.assert_allclose(sp.images[0][inner], rad[inner], rtol=RTOL_DECODE, atol=2e-5)


def test_the_matrix_result_does_not_depend_on_the_white_balance(bare, tmp_path):
    p, rad, inner = bare
    m = _camera_to_xyz()
    a, _ = ingest(plan_from_args([str(p)], camera_matrix=m))
    b, _ = ingest(plan_from_args([str(p)], camera_matrix=m, white_balance=(1.5, 1.0, 1.2)))
    np.testing.assert_allclose(b.images[0][inner], a.images[0][inner], rtol=RTOL_DECODE)


@pytest.mark.parametrize("argv,fragment", [
    (["--camera-matrix", "1,0,0,0,1,0,0,0"], "3×3"),
    (["--camera-matrix", "1,0,0,0,1,0,0,0,x"], "9 numbers"),
    (["--camera-matrix", "1,0,0,1,0,0,0,0,1"], "singular"),
    (["--camera-matrix", "1,0,0,0,1,0,0,0,nan"], "NaN"),
    (["--camera-matrix", "1,0,0,0,1,0,0,0,1", "--colour-space", "camera"], "no use"),
])
def test_bad_camera_matrix_is_one_error_line_and_writes_nothing(bare, cli, tmp_path, argv,
                                                                fragment):
    p, _, _ = bare
    before = snapshot(tmp_path)
    res = cli("ingest", p, *argv, "-o", tmp_path / "s.exr")
    assert_clean_error(res, contains=fragment)
    assert_untouched(tmp_path, before)
