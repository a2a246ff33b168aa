"""Daylight on a compressed sky-patch space: sky weights are weights (checked, within the bound)."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo import RenderingSpace, load_space, save_space
from rendspace_photo.daylight.coefficients import patch_lights, relight_sky, sky_patch_weights
from rendspace_photo.errors import WeightError
from rendspace_photo.io.compressed import check_weights
from rendspace_photo.io.compressor import compress_space
from rendspace_photo.relight import resolve_for


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    d = tmp_path_factory.mktemp("sky")
    names, lights = patch_lights("tregenza")
    rng = np.random.default_rng(8)
    B = np.tensordot(rng.random((len(names), 6)), rng.random((6, 40, 32, 3)), 1)
    B += 1e-3 * rng.standard_normal(B.shape)
    # patch 0 alone carries a faint image of its own: ~0.4 % of a tile's energy (discarded at
    # error 0.01) but ~2 % of patch 0's image
    B[0] += 0.12 * rng.random((40, 32, 3))
    save_space(RenderingSpace(B.astype(np.float32), names, lights=lights), d / "f.exr",
               storage="float")
    compress_space(load_space(d / "f.exr"), d / "c.exr", error=0.01)
    return d / "f.exr", d / "c.exr"


def test_relight_sky_within_the_bound(files):
    full, small = files
    sun = np.array([0.3, -0.4, 0.866])
    c = load_space(small)
    assert c.compressed.kmax == 6
    for sky in ("clear", "overcast"):
        ref = relight_sky(load_space(full), sky, sun).astype(np.float64)
        out = relight_sky(c, sky, sun)
        w = sky_patch_weights(sky, sun / np.linalg.norm(sun))
        b = check_weights(c.compressed, resolve_for(c, dict(zip(c.names, map(float, w)))))
        assert np.linalg.norm(out - ref) <= b["error_bound"] * (1 + 1e-5) + 1e-6
        assert np.linalg.norm(out - ref) / np.linalg.norm(ref) <= 0.01


def test_a_patch_alone_outside_the_rank_is_refused(files):
    from rendspace_photo.relight import relight

    _, small = files
    c = load_space(small)
    errs = c.compressed.light_errors()
    assert int(np.argmax(errs)) == 0 and errs[0] > 0.01 > np.delete(errs, 0).max()
    with pytest.raises(WeightError):
        relight(c, {c.names[0]: 1.0}, only=[c.names[0]])
    relight(c, {c.names[1]: 1.0}, only=[c.names[1]])          # another patch alone passes
