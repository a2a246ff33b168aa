"""``fit`` on the synthetic room: weights that made a target come back, in every mode.

The room (pyrender linear renders, lights key/fill/rim/lamp/ambient) at 64×48. Targets are made
from known weights in float64 and handed over as float32 (what ``fit`` reads), so "noiseless"
means float32 rounding of the target only: weights come back to 1e-6. With noise of standard
deviation σ the least-squares weights scatter with covariance ``σ² (AᵀA)⁻¹`` per problem; they
must land within 5 of those standard deviations.
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo import RenderingSpace
from rendspace_photo.errors import InputError, ShapeError
from rendspace_photo.ingest.target import load_target, read_target
from rendspace_photo.inverse import FitResult, fit, read_mask
from rendspace_photo.relight import relight
from tests.helpers import RTOL_FLOAT32_SUM, write_exr

MODES = ("scalar", "rgb", "matrix")
FIT_KEYS = {"weights", "mode", "constraints", "residual_rms", "relative_residual", "rank",
            "condition", "solver", "contribution"}


def true_matrices(mode, N, seed=0):
    """(N, 3, 3) weight matrices of the kind ``mode`` fits."""
    r = np.random.default_rng(seed)
    s = r.uniform(0.3, 2.0, N)
    if mode == "scalar":
        return s[:, None, None] * np.eye(3)
    if mode == "rgb":
        return np.stack([np.diag(s[n] * r.uniform(0.6, 1.4, 3)) for n in range(N)])
    return s[:, None, None] * np.eye(3) + 0.15 * r.standard_normal((N, 3, 3))


def make_target(space, Wt):
    return np.einsum("nhwc,nmc->hwm", space.images.astype(np.float64), Wt)


def look_matrices(weights, names):
    """The look-file weights of a FIT back to (N, 3, 3) matrices (the schema relight reads)."""
    out = []
    for n in names:
        v = weights[n]
        if isinstance(v, float):
            out.append(v * np.eye(3))
        elif isinstance(v, list):
            out.append(np.diag(v))
        else:
            out.append(np.array(v["matrix"]))
    return np.stack(out)


def designs(space, mode):
    """Design matrices per problem (see test_solve.problems)."""
    X = space.images.astype(np.float64)
    N, H, W, C = X.shape
    if mode == "scalar":
        return [X.reshape(N, -1).T]
    if mode == "rgb":
        return [X[..., c].reshape(N, -1).T for c in range(C)]
    return [X.transpose(1, 2, 0, 3).reshape(H * W, N * C)] * C


def unknowns(Wm, mode):
    N, M, C = Wm.shape
    if mode == "scalar":
        return [Wm[:, 0, 0]]
    if mode == "rgb":
        return [Wm[:, c, c] for c in range(C)]
    return [Wm[:, m, :].reshape(N * C) for m in range(M)]


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.slow
def test_noiseless_weights_are_recovered(room_space, mode):
    Wt = true_matrices(mode, room_space.n_lights)
    target = make_target(room_space, Wt)
    res = fit(room_space, target.astype(np.float32), mode=mode)
    assert isinstance(res, FitResult) and res.mode == mode
    np.testing.assert_allclose(res.matrices, Wt, rtol=0, atol=1e-6)
    np.testing.assert_allclose(look_matrices(res.weights, room_space.names), Wt, rtol=0,
                               atol=1e-6)
    assert list(res.weights) == list(room_space.names)
    assert res.relative_residual < 1e-6
    assert res.rank == room_space.n_lights * (3 if mode == "matrix" else 1)
    assert res.path == "gram" and 1 <= res.condition < 1e3
    assert res.warnings == [] and res.dead == [] and res.nonfinite_target_pixels == 0
    assert res.pixels_used == 64 * 48
    # relighting with the fitted weights reproduces the target
    relit = relight(room_space, res.weights).astype(np.float64)
    assert np.max(np.abs(relit - target)) <= 10 * RTOL_FLOAT32_SUM * np.abs(target).max()


@pytest.mark.parametrize("mode", MODES)
def test_noisy_weights_within_the_noise_implied_error(room_space, mode):
    Wt = true_matrices(mode, room_space.n_lights, seed=1)
    clean = make_target(room_space, Wt)
    sigma = 0.02 * float(clean.mean())
    r = np.random.default_rng(42)
    target = (clean + sigma * r.standard_normal(clean.shape)).astype(np.float32)
    res = fit(room_space, target, mode=mode)
    z_all = []
    for A, x, xt in zip(designs(room_space, mode), unknowns(res.matrices, mode),
                        unknowns(Wt, mode)):
        se = sigma * np.sqrt(np.diag(np.linalg.inv(A.T @ A)))
        z_all.append((x - xt) / se)
    z = np.concatenate(z_all)
    assert np.max(np.abs(z)) < 5.0, z
    assert 0.2 < np.sqrt(np.mean(z ** 2)) < 2.0  # scattered like the noise: not 0, not more
    # the residual is the noise: RMS ≈ σ (P ≫ unknowns)
    assert res.residual_rms == pytest.approx(sigma, rel=0.03)
    # what the fit reports is what relighting with its weights makes
    relit = relight(room_space, res.weights)
    np.testing.assert_allclose(relit, res.image, rtol=0,
                               atol=RTOL_FLOAT32_SUM * float(np.abs(res.image).max()))
    np.testing.assert_allclose(res.residual, target - res.image, rtol=0, atol=1e-7)


def test_diagnostics_are_consistent(room_space):
    Wt = true_matrices("scalar", room_space.n_lights, seed=3)
    clean = make_target(room_space, Wt)
    r = np.random.default_rng(8)
    target = (clean + 0.05 * clean.mean() * r.standard_normal(clean.shape)).astype(np.float32)
    res = fit(room_space, target)
    img = res.image.astype(np.float64)
    rr = np.sum((target.astype(np.float64) - img) ** 2)
    assert res.residual_rms == pytest.approx(np.sqrt(rr / target.size), rel=1e-5)
    assert res.relative_residual == pytest.approx(
        np.sqrt(rr / np.sum(target.astype(np.float64) ** 2)), rel=1e-5)
    # contribution: ⟨W_n B_n, fit⟩ / ‖fit‖², summing to 1
    parts = [res.weights[n] * room_space.images[i].astype(np.float64)
             for i, n in enumerate(room_space.names)]
    fitted = sum(parts)
    share = {n: float(np.sum(p * fitted) / np.sum(fitted * fitted))
             for n, p in zip(room_space.names, parts)}
    for n in room_space.names:
        assert res.contribution[n] == pytest.approx(share[n], rel=1e-6, abs=1e-9)
    assert sum(res.contribution.values()) == pytest.approx(1.0, abs=1e-12)
    obj = res.to_json()
    assert FIT_KEYS <= set(obj)
    assert obj["solver"] == res.path and obj["mode"] == "scalar"
    assert obj["constraints"] == {"nonneg": False, "bounds": None, "ridge": 0.0}
    json.dumps(obj, allow_nan=False)  # plain JSON, no numpy scalars


def test_gram_cache_does_not_leak_between_modes_or_masks(room):
    """The cached Gram of a space serves every later unmasked fit, whatever came before."""
    fresh = [RenderingSpace(room.images, room.names) for _ in range(3)]
    Wt = true_matrices("matrix", 5, seed=4)
    target = make_target(fresh[0], Wt).astype(np.float32)
    mask = np.zeros(fresh[0].shape)
    mask[::2] = 1.0
    a = fit(fresh[0], target, mode="scalar")
    assert "scalar" in fresh[0].derived["gram"]      # the first fit's pass left its Gram
    fit(fresh[0], target, mode="rgb", mask=mask)
    fit(fresh[0], target, mode="matrix")
    b = fit(fresh[0], target, mode="scalar")
    assert set(fresh[0].derived["gram"]) == {"scalar", "matrix"}   # never the masked one
    # the same Gram; the first fit summed b = Aᵀt in its Gram pass (BLAS, one pass), the second
    # in the right-hand-side pass: float64 rounding apart (a few ulps, amplified by κ ≈ 5)
    np.testing.assert_allclose(a.matrices, b.matrices, rtol=1e-12, atol=0)
    b2 = fit(fresh[0], target, mode="scalar")
    np.testing.assert_array_equal(b.matrices, b2.matrices)
    c = fit(fresh[1], target, mode="rgb", mask=mask)
    d = fit(fresh[0], target, mode="rgb", mask=mask)
    np.testing.assert_array_equal(c.matrices, d.matrices)
    e = fit(fresh[2], target, mode="matrix")
    np.testing.assert_allclose(e.matrices, Wt, atol=1e-6)


@pytest.mark.slow
def test_spectral_space_scalar_and_rgb(room):
    """Any number of bands in scalar and per-band mode (a 5-band 'spectral' space)."""
    r = np.random.default_rng(6)
    B = np.concatenate([room.images, room.images[..., :2] * r.uniform(0.5, 1.5, (5, 1, 1, 2))],
                       axis=3).astype(np.float32)
    space = RenderingSpace(B, room.names)
    assert space.colour_space == "spectral" and space.n_bands == 5
    x = r.uniform(0.3, 2.0, 5)
    per_band = x[:, None] * r.uniform(0.7, 1.3, (5, 5))
    res = fit(space, np.einsum("n,nhwc->hwc", x, B.astype(np.float64)).astype(np.float32))
    np.testing.assert_allclose([res.weights[n] for n in room.names], x, atol=1e-6)
    res = fit(space, np.einsum("nc,nhwc->hwc", per_band, B.astype(np.float64))
              .astype(np.float32), mode="rgb")
    np.testing.assert_allclose([res.weights[n] for n in room.names], per_band, atol=1e-6)
    with pytest.raises(InputError, match="3-band"):
        fit(space, np.zeros((48, 64, 5), np.float32), mode="matrix")


@pytest.mark.slow
def test_single_band_space_takes_a_2d_target(room):
    space = RenderingSpace(room.images[..., 1:2], room.names)
    x = np.linspace(0.5, 1.5, 5)
    res = fit(space, np.einsum("n,nhw->hw", x, room.images[..., 1].astype(np.float64)))
    np.testing.assert_allclose(list(res.weights.values()), x, atol=1e-6)


# --- targets and masks from files --------------------------------------------------------------
def test_target_and_mask_paths(tmp_path, room_space):
    import OpenImageIO as oiio

    Wt = true_matrices("rgb", 5, seed=9)
    target = make_target(room_space, Wt).astype(np.float32)
    tpath = write_exr(tmp_path / "t.exr", target)
    H, W = room_space.shape
    code = np.zeros((H, W), np.uint8)
    code[:, : W // 2] = 255
    code[: H // 2, W // 2:] = 128
    buf = oiio.ImageBuf(oiio.ImageSpec(W, H, 1, oiio.UINT8))
    buf.set_pixels(oiio.ROI(0, W, 0, H), code[:, :, None])
    assert buf.write(str(tmp_path / "m.png"))
    m = read_mask(tmp_path / "m.png")
    np.testing.assert_allclose(m, code / 255.0, atol=1e-7)  # code values, no transfer function
    a = fit(room_space, load_target(tpath, colour_space="linear-srgb"), mode="rgb",
            mask=tmp_path / "m.png")
    b = fit(room_space, target, mode="rgb", mask=code / 255.0)
    np.testing.assert_allclose(a.matrices, b.matrices, rtol=1e-12, atol=1e-14)
    assert a.pixels_used == int(np.count_nonzero(code))
    np.testing.assert_allclose(a.matrices, Wt, atol=1e-6)


def _write_png(path, code):
    import OpenImageIO as oiio

    H, W, C = code.shape
    buf = oiio.ImageBuf(oiio.ImageSpec(W, H, C, oiio.UINT8))
    buf.set_pixels(oiio.ROI(0, W, 0, H), np.ascontiguousarray(code))
    assert buf.write(str(path))
    return path


def test_display_referred_target_is_decoded_with_the_srgb_eotf(tmp_path, room_space):
    import colour

    Wt = true_matrices("scalar", 5, seed=2)
    lin = make_target(room_space, Wt)
    lin = 0.9 * lin / lin.max()
    code = np.round(np.asarray(colour.cctf_encoding(lin, function="sRGB")) * 255).astype(np.uint8)
    png = _write_png(tmp_path / "paint.png", code)
    img, info = read_target(png, colour_space="linear-srgb")
    assert info["decoded"] == "sRGB EOTF"
    ref = np.asarray(colour.cctf_decoding(code / 255.0, function="sRGB"))
    np.testing.assert_allclose(img, ref, rtol=1e-5, atol=1e-7)
    res = fit(room_space, load_target(png, colour_space="linear-srgb"))
    np.testing.assert_allclose(res.matrices, fit(room_space, ref.astype(np.float32)).matrices,
                               rtol=0, atol=1e-5)  # float32 rounding of the decode
    # 8-bit quantisation only: the weights (rescaled by 0.9 / max) come back to 0.5 %
    # (decoding the code values without the EOTF would be ~280 % off)
    expect = Wt[:, 0, 0] * 0.9 / make_target(room_space, Wt).max()
    np.testing.assert_allclose([res.weights[n] for n in room_space.names], expect, rtol=5e-3)


def test_display_referred_target_converted_to_the_space_primaries(tmp_path, room):
    from rendspace_photo.colourspaces import rgb_to_xyz

    code = np.random.default_rng(1).integers(0, 256, (48, 64, 3)).astype(np.uint8)
    png = _write_png(tmp_path / "p.png", code)
    srgb, _ = read_target(png, colour_space="linear-srgb")
    p3, info = read_target(png, colour_space="linear-p3")
    assert info["converted_to"] == "linear-p3"
    M = np.linalg.solve(rgb_to_xyz("linear-p3"), rgb_to_xyz("linear-srgb"))
    np.testing.assert_allclose(p3, srgb @ M.T, rtol=1e-5, atol=1e-6)
    with pytest.raises(InputError, match="display-referred"):
        read_target(png, colour_space="spectral")


# --- bad input through the API -----------------------------------------------------------------
def test_target_shape_errors(room_space):
    with pytest.raises(ShapeError, match="size"):
        fit(room_space, np.zeros((48, 32, 3), np.float32))
    with pytest.raises(ShapeError, match="bands"):
        fit(room_space, np.zeros((48, 64, 1), np.float32))
    with pytest.raises(ShapeError, match="bands"):
        fit(room_space, np.zeros((48, 64), np.float32))


@pytest.mark.parametrize("mask, match", [
    (np.ones((24, 64)), "mask size"),
    (np.zeros((48, 64)), "selects no pixel"),
    (-np.ones((48, 64)), "≥ 0"),
    (np.full((48, 64), np.nan), "finite"),
])
def test_mask_errors(room_space, mask, match):
    target = np.ones((48, 64, 3), np.float32)
    with pytest.raises(InputError, match=match):
        fit(room_space, target, mask=mask)


def test_unreadable_raw_target(tmp_path, room_space):
    """RAW targets are decoded (tests/inverse/test_fit_targets.py); a bad one is a FormatError."""
    from rendspace_photo.errors import FormatError

    with pytest.raises(FormatError, match="no such file"):
        load_target(tmp_path / "IMG_0001.CR3", colour_space="linear-srgb")
    (tmp_path / "IMG_0002.CR3").write_bytes(b"not a raw file")
    with pytest.raises(FormatError, match="could not be read as a RAW file"):
        load_target(tmp_path / "IMG_0002.CR3", colour_space="linear-srgb")


def test_video_path_is_not_one_target(tmp_path, room_space):
    (tmp_path / "clip.mp4").write_bytes(b"")
    with pytest.raises(InputError, match="is a video"):
        load_target(tmp_path / "clip.mp4", colour_space="linear-srgb")


def test_missing_target_file(tmp_path, room_space):
    with pytest.raises(InputError, match="does not exist"):
        load_target(tmp_path / "nosuch.exr", colour_space="linear-srgb")


def test_fit_refuses_a_file_name(tmp_path, room_space):
    """Decoding files is the ingest layer's (the library's fit takes arrays): the error says how."""
    write_exr(tmp_path / "t.exr", np.zeros(room_space.shape + (3,), np.float32))
    for target in (tmp_path / "t.exr", str(tmp_path / "t.exr")):
        with pytest.raises(InputError, match="load_target"):
            fit(room_space, target)
