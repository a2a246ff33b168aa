"""Daylight coefficients end to end: a light-group EXR of sky patches → ingest → daylight."""
from __future__ import annotations

import json

import numpy as np
import pytest

from tests.helpers import assert_clean_error, write_exr

#: float32 storage and the float32 kernel against the float64 dome truth.
RTOL_FLOAT32 = 1e-5


@pytest.fixture(scope="module")
def dome():
    from rendspace_photo._fixtures.dome import render_dome

    return render_dome()


@pytest.fixture
def patch_exr(tmp_path, dome):
    """The dome as one multi-layer EXR, a layer per Tregenza patch (as a renderer writes it)."""
    P, H, W, _ = dome.images.shape
    chans = [f"p{i:03d}.{b}" for i in range(P) for b in "RGB"]
    data = np.ascontiguousarray(dome.images.transpose(1, 2, 0, 3).reshape(H, W, 3 * P))
    return write_exr(tmp_path / "patches.exr", data, channels=chans)


@pytest.mark.slow
def test_patch_space_relights_any_sky_exactly(tmp_path, dome, patch_exr, cli):
    sp = tmp_path / "sky.exr"
    res = cli("ingest", patch_exr, "--sky-patches", "tregenza", "--float", "-o", sp)
    assert res.code == 0, res.err
    s = np.array([0.35, -0.5, 0.79])
    s /= np.linalg.norm(s)
    for sky in ("clear", "overcast", "cie:7"):
        out = tmp_path / f"{sky.replace(':', '')}.exr"
        res = cli("daylight", sp, f"--direction={','.join(map(str, s))}", "--sky", sky, "-o",
                  out, "--json")
        assert res.code == 0, res.err
        rep = json.loads(res.out)
        assert rep["method"] == "daylight coefficients" and rep["patches"] == 145
        from tests.helpers import read_pixels

        img, _ = read_pixels(out)
        truth = dome.under(sky, s)
        np.testing.assert_allclose(img, truth, rtol=RTOL_FLOAT32,
                                   atol=RTOL_FLOAT32 * float(truth.max()))
    # cloudiness: the sky radiances blend linearly
    out = tmp_path / "half.exr"
    assert cli("daylight", sp, f"--direction={','.join(map(str, s))}", "--cloudiness", "0.5",
               "-o", out).code == 0
    img, _ = read_pixels(out)
    truth = 0.5 * dome.under("clear", s) + 0.5 * dome.under("overcast", s)
    np.testing.assert_allclose(img, truth, rtol=RTOL_FLOAT32, atol=RTOL_FLOAT32 * truth.max())


def test_patch_count_must_match_the_subdivision(tmp_path, cli, rng):
    imgs = [write_exr(tmp_path / f"p{i}.exr", rng.uniform(0, 1, (8, 8, 3))) for i in range(3)]
    res = cli("ingest", *imgs, "--sky-patches", "tregenza", "-o", tmp_path / "s.exr")
    assert_clean_error(res, contains="145 patch images are needed, got 3")
    res = cli("ingest", *imgs, "--sky-patches", "dodecahedron", "-o", tmp_path / "s.exr")
    assert_clean_error(res, contains="dodecahedron")


@pytest.mark.parametrize("c", [0.0, 0.5, 1.0])
def test_steered_cloudiness_matches_the_blended_sky_on_the_dome(dome, c):
    """Both daylight paths mean the same by cloudiness: (1 − c)·L_clear + c·L_overcast."""
    from rendspace_photo._fixtures.dome import sun_capture_space

    from rendspace_photo.daylight.animate import steering_matrix
    from rendspace_photo.daylight.patches import fibonacci_hemisphere

    space = sun_capture_space(dome, fibonacci_hemisphere(25), sky="clear")
    s = np.array([0.3, -0.4, 0.866])
    s /= np.linalg.norm(s)
    W, _ = steering_matrix(space, [s], sky="clear", order=3, cloudiness=c)
    steered = (W @ space.images.reshape(25, -1).astype(np.float64)).reshape(dome.images.shape[1:])
    truth = (1 - c) * dome.under("clear", s) + c * dome.under("overcast", s)
    rel = np.sqrt(np.mean((steered - truth) ** 2) / np.mean(truth ** 2))
    assert rel < 0.02        # order-3 steering error (measured 0.5–0.8 %)
