"""``rendspace compress`` and the commands that read its output (the error contract too)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo import RenderingSpace, load_space, relight, save_space
from tests.helpers import assert_clean_error, assert_untouched, snapshot

N = 8


@pytest.fixture
def space_file(tmp_path):
    rng = np.random.default_rng(7)
    B = np.tensordot(rng.random((N, 2)), rng.random((2, 64, 48, 3)), 1)
    B += 1e-3 * rng.standard_normal(B.shape)
    p = tmp_path / "space.exr"
    save_space(RenderingSpace(B.astype(np.float32), [f"l{i}" for i in range(N)]), p)
    return p


def test_compress_info_relight(cli, space_file, tmp_path):
    out = tmp_path / "small.exr"
    res = cli("compress", space_file, "-o", out, "--error", "0.01", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["path"] == str(out) and rep["max_rank"] == 2 and rep["stated_error"] == 0.01
    assert rep["overall_error"] <= 0.01 and rep["source_file_bytes"] == space_file.stat().st_size
    res = cli("info", out)
    assert res.code == 0 and "compressed: rank ≤ 2" in res.out
    assert json.loads(cli("info", out, "--json").out)["compressed"]["ranks"] == rep["ranks"]
    res = cli("relight", out, "--set", "l1=2", "-o", tmp_path / "r.exr")
    assert res.code == 0, res.err
    from rendspace_photo.io.images import read_linear

    img = read_linear(tmp_path / "r.exr")
    img = img[0] if isinstance(img, tuple) else img
    ref = relight(load_space(space_file), {"l1": 2.0})
    assert np.linalg.norm(img - ref) / np.linalg.norm(ref) <= 0.01 + 2.0 ** -11   # + half EXR


def test_relight_refuses_what_the_rank_cannot_represent(cli, space_file, tmp_path):
    out = tmp_path / "small.exr"
    assert cli("compress", space_file, "-o", out, "--rank", "1").code == 0
    # the second singular direction of the basis: discarded at rank 1
    B = load_space(space_file).images.astype(np.float64).reshape(N, -1).T
    v = np.linalg.svd(B, full_matrices=False)[2][1]
    sets = [a for i, x in enumerate(v) for a in ("--set", f"l{i}={x:.6f}")]
    before = snapshot(tmp_path)
    res = cli("relight", out, *sets, "-o", tmp_path / "r.exr")
    assert_clean_error(res, contains="cannot represent these weights")
    assert_untouched(tmp_path, before)


@pytest.mark.parametrize("argv,msg", [
    (["--rank", "0"], "rank"), ([f"--rank={N + 1}"], "rank"), (["--error", "0"], "error"),
    (["--error=-0.5"], "error"), (["--error", "1"], "error"),
    (["--rank", "2", "--error", "0.1"], "not allowed with"), ([], "required")])
def test_bad_targets(cli, space_file, tmp_path, argv, msg):
    before = snapshot(tmp_path)
    res = cli("compress", space_file, "-o", tmp_path / "x.exr", *argv)
    assert_clean_error(res, contains=msg)
    assert_untouched(tmp_path, before)


def test_bad_inputs_and_outputs(cli, space_file, tmp_path):
    small = tmp_path / "small.exr"
    assert cli("compress", space_file, "-o", small, "--rank", "2").code == 0
    before = snapshot(tmp_path)
    assert_clean_error(cli("compress", small, "-o", tmp_path / "x.exr", "--rank", "1"),
                       contains="already compressed")
    assert_clean_error(cli("compress", space_file, "-o", small, "--rank", "1"),
                       contains="--force")
    assert_clean_error(cli("compress", space_file, "-o", space_file, "--rank", "1", "--force"))
    assert_clean_error(cli("compress", space_file, "-o", tmp_path / "x.png", "--rank", "1"),
                       contains=".exr")
    assert_clean_error(cli("compress", tmp_path / "none.exr", "-o", tmp_path / "x.exr",
                           "--rank", "1"), contains="does not exist")
    assert_untouched(tmp_path, before)
    res = cli("compress", space_file, "-o", small, "--rank", "1", "--force", "--float")
    assert res.code == 0 and load_space(small).compressed.storage == "float"
