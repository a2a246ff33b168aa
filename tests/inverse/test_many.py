"""``fit_many``: many targets against one space, and video frames decoded as BT.709 video.

Ground truth: targets made of known weights on the synthetic room; a video of relit frames
encoded through the inverse of the BT.1886 EOTF (``V = L^(1/2.4)``) into 8-bit codes and stored
losslessly (FFV1), so the only error is the codes' rounding, whose effect on the weights is
bounded exactly below (:func:`quantisation_bound`).
"""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo import load_space, save_space
from rendspace_photo.errors import InputError
from rendspace_photo.ingest.target import TargetImage, video_targets
from rendspace_photo.inverse import fit
from rendspace_photo.inverse import fit_many
from tests.helpers import write_video

#: Float64 sums over a few thousand pixels in another order (cached Gram, threaded right-hand
#: sides): weights agree to a few ulps of the solve's conditioning, well inside 1e-9 relative.
RTOL_REORDER = 1e-9


def _weights(res, names):
    return np.array([res.weights[n] for n in names], dtype=float)


@pytest.fixture
def targets(room_space, rng):
    W = rng.uniform(0.3, 1.5, (3, room_space.n_lights))
    imgs = np.einsum("fn,nhwc->fhwc", W, room_space.images.astype(np.float64))
    return W, imgs.astype(np.float32)


def test_many_targets_equal_single_fits(room_space, targets):
    _, imgs = targets
    batch = fit_many(room_space, [(f"t{i}", im) for i, im in enumerate(imgs)])
    assert [f.label for f in batch.fits] == ["t0", "t1", "t2"] and batch.warnings == []
    for f, im in zip(batch.fits, imgs):
        ref = fit(room_space, im)
        np.testing.assert_allclose(_weights(f.result, room_space.names),
                                   _weights(ref, room_space.names), rtol=RTOL_REORDER)
        assert f.result.relative_residual == pytest.approx(ref.relative_residual, abs=1e-7)


def test_a_mask_shares_one_gram_and_gives_the_single_fits(room_space, targets, monkeypatch):
    from rendspace_photo.inverse import many as module

    _, imgs = targets
    mask = np.ones(room_space.shape)
    mask[:, :20] = 0.25
    passes = []
    real = module.gram_pass
    monkeypatch.setattr(module, "gram_pass", lambda *a, **k: passes.append(1) or real(*a, **k))
    batch = fit_many(room_space, list(imgs), mode="rgb", mask=mask)
    assert len(passes) == 1                       # the masked Gram, once for three targets
    for f, im in zip(batch.fits, imgs):
        ref = fit(room_space, im, mode="rgb", mask=mask)
        np.testing.assert_allclose(f.result.matrices, ref.matrices, rtol=RTOL_REORDER,
                                   atol=1e-12)


def test_each_target_keeps_its_own_warnings(room_space, targets):
    _, imgs = targets
    holes = imgs[1].copy()
    holes[3, 4, :] = np.nan
    batch = fit_many(room_space, [imgs[0], holes, imgs[2]])
    assert [f.label for f in batch.fits] == ["0", "1", "2"]
    assert batch.fits[0].warnings == [] and batch.fits[2].warnings == []
    assert batch.fits[1].warnings == ["1 target pixel(s) with NaN/Inf left out of the fit"]
    ref = fit(room_space, holes)
    np.testing.assert_allclose(_weights(batch.fits[1].result, room_space.names),
                               _weights(ref, room_space.names), rtol=RTOL_REORDER)


def test_options_are_refused_before_a_target_is_read(room_space):
    def never():
        raise AssertionError("a target was read")
        yield

    with pytest.raises(InputError, match="unknown fit mode"):
        fit_many(room_space, never(), mode="diag")
    with pytest.raises(InputError, match="LO ≤ HI"):
        fit_many(room_space, never(), bounds=(2, 1))
    with pytest.raises(InputError, match="unknown light"):
        fit_many(room_space, never(), leave_out=["nosuch"])


def test_targets_are_released_unless_kept(room_space, targets):
    _, imgs = targets
    res = fit_many(room_space, imgs[:1]).fits[0].result
    with pytest.raises(InputError, match="keep_targets"):
        res.residual
    kept = fit_many(room_space, imgs[:1], keep_targets=True).fits[0].result
    np.testing.assert_array_equal(kept.residual, fit(room_space, imgs[0]).residual)


def test_leave_out_and_also(room_space, targets):
    _, imgs = targets
    out = room_space.names[1]
    seen = []
    batch = fit_many(room_space, imgs[:2], leave_out=[out],
                     also=lambda t, r: seen.append(t.image.shape) or {"n": len(seen)})
    assert [f.extra for f in batch.fits] == [{"n": 1}, {"n": 2}]
    assert seen == [imgs[0].shape] * 2
    ref = fit(room_space, imgs[1], leave_out=[out])
    assert batch.fits[1].result.weights[out] == 0.0 and batch.fits[1].result.excluded == [out]
    np.testing.assert_allclose(_weights(batch.fits[1].result, room_space.names),
                               _weights(ref, room_space.names), rtol=RTOL_REORDER)


# --- video targets ------------------------------------------------------------------------------
def bt1886(v):
    return v ** 2.4


def quantisation_bound(space, codes, decode=bt1886):
    """Per light and band, the largest change of the ``rgb`` weights that rounding the codes to
    integers can cause: the fit is linear in the target, ``δx = (AᵀA)⁻¹Aᵀ δt``, and rounding moves
    each code by at most ½, so each linear value by at most ``|L(V ± ½/255) − L(V)|`` (``L``
    monotonic)."""
    top = 255.0
    v = codes.astype(np.float64) / top
    L = decode(v)
    dt = np.maximum(decode(np.clip(v + 0.5 / top, 0, 1)) - L, L - decode(np.clip(v - 0.5 / top,
                                                                                0, 1)))
    X = space.images.astype(np.float64)
    out = np.zeros((space.n_lights, 3))
    for c in range(3):
        A = X[..., c].reshape(space.n_lights, -1).T
        pinv = np.linalg.pinv(A)                      # (N, P)
        out[:, c] = np.abs(pinv) @ dt[..., c].reshape(-1)
    return out


@pytest.fixture
def bt709_clip(tmp_path, room_space):
    """Five frames of the room relit with known weights, encoded for a BT.1886 display."""
    space = room_space
    save_space(space, tmp_path / "space.exr", storage="float")
    t = np.linspace(0, 1, 5)
    W = np.stack([1.2 - 0.9 * t, 0.5 + 0 * t, 0.3 + 0.6 * t, 0.2 + 1.5 * t ** 2,
                  0.8 + 0.2 * np.sin(6 * t)], axis=1)
    lin = np.einsum("fn,nhwc->fhwc", W, space.images.astype(np.float64))
    s = 0.9 / lin.max()
    codes = np.round((lin * s) ** (1 / 2.4) * 255).astype(np.uint8)
    video = write_video(tmp_path / "clip.avi", codes, fourcc="FFV1")
    if video is None:
        pytest.skip("this OpenCV build cannot write FFV1")
    return load_space(tmp_path / "space.exr"), video, W * s, codes


def test_a_bt709_video_recovers_its_weights_to_the_quantisation(bt709_clip):
    space, video, truth, codes = bt709_clip
    frames = video_targets(video, colour_space=space.colour_space)
    batch = fit_many(space, frames, mode="rgb")
    assert [f.info["frame"] for f in batch.fits] == list(range(5))
    assert {f.info["decoded"] for f in batch.fits} == {"BT.1886 EOTF (gamma 2.4, black 0)"}
    assert [f.label for f in batch.fits] == [f"{video}#{i}" for i in range(5)]
    for f, w, c in zip(batch.fits, truth, codes):
        got = np.stack([np.diag(m) for m in f.result.matrices])           # (N, 3)
        bound = quantisation_bound(space, c)
        assert np.all(np.abs(got - w[:, None]) <= bound + 1e-6 * w.max()), (got, w, bound)


def test_the_srgb_curve_would_miss_them(bt709_clip):
    """The decode matters: the sRGB EOTF on BT.1886 codes is off by far more than rounding."""
    space, video, truth, codes = bt709_clip
    frames = video_targets(video, colour_space=space.colour_space, response="srgb")
    batch = fit_many(space, frames, mode="rgb")
    assert batch.fits[0].info["decoded"] == "sRGB EOTF"
    got = np.stack([np.diag(m) for m in batch.fits[0].result.matrices])
    bound = quantisation_bound(space, codes[0])
    assert np.any(np.abs(got - truth[0][:, None]) > 3 * bound)


def test_a_response_decodes_srgb_video(tmp_path, room_space):
    """Frames encoded with the sRGB curve (this package's own MP4s) and ``response='srgb'``."""
    from rendspace_photo.colourspaces import srgb_eotf, srgb_eotf_inverse

    w = np.array([0.7, 0.2, 0.5, 0.3, 0.9])
    lin = np.einsum("n,nhwc->hwc", w, room_space.images.astype(np.float64))
    s = 0.9 / lin.max()
    codes = np.round(np.asarray(srgb_eotf_inverse(lin * s)) * 255).astype(np.uint8)
    video = write_video(tmp_path / "srgb.avi", codes[None].repeat(2, axis=0), fourcc="FFV1")
    if video is None:
        pytest.skip("this OpenCV build cannot write FFV1")
    batch = fit_many(room_space, video_targets(video, colour_space="linear-srgb",
                                               response="srgb"), mode="rgb")
    assert len(batch.fits) == 2
    got = np.stack([np.diag(m) for m in batch.fits[0].result.matrices])
    bound = quantisation_bound(room_space, codes, lambda v: np.asarray(srgb_eotf(v)))
    assert np.all(np.abs(got - (w * s)[:, None]) <= bound + 1e-6 * s)


def test_array_and_targetimage_mix(room_space, targets):
    _, imgs = targets
    batch = fit_many(room_space, [TargetImage(imgs[0], {"kind": "linear", "path": "a.exr"}),
                                  imgs[1]])
    assert [f.label for f in batch.fits] == ["a.exr", "1"]
    assert batch.fits[0].info == {"kind": "linear", "path": "a.exr"} and batch.fits[1].info is None
