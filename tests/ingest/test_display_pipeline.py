"""8-bit captures through the ingest pipeline: response recovery from a bracket, sRGB decoding."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.errors import RendspaceWarning
from rendspace_photo.ingest import ingest, plan_from_args
from rendspace_photo._fixtures.jpeg import display_bracket, write_bracket

#: Issue 3: JPEG sets through a known curve are linearised within 3% after response recovery.
RTOL_LINEARISE = 0.03
TIMES = 0.01 * 2.0 ** np.arange(-2, 3)


@pytest.fixture(scope="module")
def radiance():
    from rendspace_photo._fixtures import render_room

    room = render_room(width=160, height=120)
    key = room.images[room.names.index("key")] + room.images[room.names.index("ambient")]
    return key / float(np.percentile(key, 99))


def _scaled_error(got, truth, ok):
    s = np.median(truth[ok] / got[ok])
    return float(np.median(np.abs(s * got[ok] / truth[ok] - 1))), float(s)


def test_jpeg_bracket_is_linearised_by_the_recovered_response(tmp_path, radiance):
    br = display_bracket(radiance, TIMES, gain=1.0 / TIMES[2], noise=0.005, seed=3)
    paths = write_bracket(tmp_path, br, ext=".jpg", quality=95)
    space, rep = ingest(plan_from_args([f"key={p}" for p in paths], align="off"))
    assert rep["response"].startswith("recovered from the bracket of 'key'")
    truth = radiance.astype(np.float64)
    ok = (truth.min(axis=2) > 0.02) & np.isfinite(truth).all(axis=2)
    err, _ = _scaled_error(space.images[0].astype(np.float64), truth, ok)
    assert err < RTOL_LINEARISE, err
    assert rep["lights"][0]["merge"]["unrecovered_fraction"] < 0.01


def test_saved_response_is_reused_for_single_frames(tmp_path, radiance, cli):
    from rendspace_photo.ingest.response import recover_response, save_response

    br = display_bracket(radiance, TIMES, gain=1.0 / TIMES[2], noise=0.005, seed=4)
    paths = write_bracket(tmp_path, br, ext=".png")
    curve = recover_response(br.codes, br.exposure_times)
    save_response(tmp_path / "curve.json", curve)
    out = tmp_path / "s.exr"
    res = cli("ingest", f"a={paths[1]}", f"b={paths[3]}", "--response", tmp_path / "curve.json",
              "-o", out, "--float", "--json")
    assert res.code == 0, res.err
    rep = json.loads(res.out)
    assert rep["response"].startswith("file ")
    from rendspace_photo.io.store import load_space

    sp = load_space(out)
    # Two exposures two stops apart normalise to the same radiance.
    a, b = sp.images[0].astype(float), sp.images[1].astype(float)
    ok = (br.codes[1].min(axis=2) > 20) & (br.codes[3].max(axis=2) < 235)
    assert ok.mean() > 0.1
    assert abs(float(np.median(a[ok] / b[ok])) - 1) < RTOL_LINEARISE


def test_single_srgb_frames_are_decoded_with_the_srgb_eotf(tmp_path, rng):
    import colour
    import OpenImageIO as oiio

    codes = rng.integers(0, 256, (24, 32, 3), dtype=np.uint8)
    p = tmp_path / "paint.png"
    out = oiio.ImageOutput.create(str(p))
    assert out.open(str(p), oiio.ImageSpec(32, 24, 3, oiio.UINT8))
    assert out.write_image(codes)
    out.close()
    with pytest.warns(RendspaceWarning, match="'paint': .* of pixels are clipped"):
        space, rep = ingest(plan_from_args([str(p)]))   # codes of 255 are clipped values
    ref = colour.cctf_decoding(codes / 255.0, function="sRGB")
    np.testing.assert_allclose(space.images[0], ref, rtol=1e-5, atol=1e-7)
    assert rep["lights"][0]["files"][0]["decoded"] == "sRGB EOTF"


@pytest.mark.slow
def test_jpeg_target_goes_through_the_space_response_curve(tmp_path, radiance):
    """A JPEG from the camera whose bracket made the space is linearised like its frames."""
    from rendspace_photo.ingest.target import load_target
    from rendspace_photo.inverse import fit

    br = display_bracket(radiance, TIMES, gain=1.0 / TIMES[2], noise=0.0, seed=5)
    paths = write_bracket(tmp_path, br, ext=".jpg", quality=95)
    space, _ = ingest(plan_from_args([f"key={p}" for p in paths], align="off"))
    assert space.provenance["response_curve"]["method"] == "debevec"
    res = fit(space, load_target(paths[2], colour_space=space.colour_space,
                                 provenance=space.provenance))
    assert res.target_info["decoded"] == "camera response of the space"
    from rendspace_photo.ingest.response import srgb_decode

    srgb = fit(space, srgb_decode(br.codes[2]))
    # The space's unit is the first (shortest) exposure; the middle frame got 4× the light, so
    # through the curve it is the basis × 4 (small residual); the sRGB EOTF's tone curve is not
    # this camera's, and leaves a larger residual.
    assert res.weights["key"] == pytest.approx(TIMES[2] / TIMES[0], rel=0.03)
    assert res.relative_residual < 0.5 * srgb.relative_residual
