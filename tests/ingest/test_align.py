"""Frame alignment against synthetic ground truth: the room lit by one light is the reference, the
room lit by another light is moved by a known sub-pixel transform
(rendspace_photo._fixtures.motion).

The room's surfaces are plain colours, too little texture for sub-pixel registration, so both frames
are multiplied by the same known albedo texture before the motion (what a textured scene is).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.errors import AlignmentError, InputError, ShapeError
from rendspace_photo.ingest.align import estimate as align_module
from rendspace_photo.ingest.align import (ALIGNMENT_MODELS, SIGNIFICANCE, SKIP_BELOW_PX,
                                          Alignment, apply_alignment, estimate_alignment,
                                          lighting_robust_image)
from rendspace_photo._fixtures.motion import (affine_matrix, albedo_texture, corner_error_px,
                                       euclidean_matrix, moved_pair, warp_frame)

#: One tolerance per kind of check.
SHIFT_TOL_PX = 0.1          # translation error (and the centre's error under a rotation)
ROTATION_TOL_DEG = 0.05     # rotation error
CORNER_TOL_PX = 0.5         # affine / homography: worst frame corner (extrapolated beyond the
                            # lit area)
WARP_RTOL = 0.03            # aligned frame vs the unmoved frame, relative RMS over valid pixels

WIDTH, HEIGHT, MARGIN = 256, 192, 16
H, W = HEIGHT - 2 * MARGIN, WIDTH - 2 * MARGIN
CENTRE = ((W - 1) / 2, (H - 1) / 2)


@pytest.fixture(scope="module")
def frames():
    """Room renders at 256×192, one per light, by name."""
    from rendspace_photo._fixtures import render_room

    room = render_room(width=WIDTH, height=HEIGHT)
    return dict(zip(room.names, room.images))


@pytest.fixture(scope="module")
def texture():
    return albedo_texture((HEIGHT, WIDTH), seed=0)


def pair(frames, texture, matrix, ref="key", mov="fill", **kw):
    return moved_pair(frames[ref], frames[mov], matrix, margin=MARGIN, texture=texture, **kw)


def centre_error_px(a, b) -> float:
    c = np.array([*CENTRE, 1.0])
    pa, pb = a @ c, b @ c
    return float(np.hypot(*(pa[:2] / pa[2] - pb[:2] / pb[2])))


def rotation_deg(m) -> float:
    return float(np.degrees(np.arctan2(m[1, 0] - m[0, 1], m[0, 0] + m[1, 1])))


def test_renders_have_texture_once_textured(frames, texture):
    """The test scene: the two lights overlap on a textured, well-exposed area."""
    p = pair(frames, texture, np.eye(3))
    _, ok_ref = lighting_robust_image(p.reference)
    _, ok_mov = lighting_robust_image(p.moving)
    assert np.mean(ok_ref & ok_mov) > 0.15


@pytest.mark.parametrize("model", ["translation", "auto"])
@pytest.mark.parametrize("shift", [(0.37, -0.81), (-0.13, 0.26), (6.3, 4.55)])
def test_sub_pixel_shift_is_recovered(frames, texture, model, shift):
    truth = euclidean_matrix(shift=shift)
    p = pair(frames, texture, truth)
    a = estimate_alignment(p.reference, p.moving, model=model)
    assert a.model == ("euclidean" if model == "auto" else model)
    assert a.requested_model == model
    assert corner_error_px(a.matrix, truth, p.reference.shape) < SHIFT_TOL_PX
    assert a.converged and not a.skipped
    assert a.correlation_after > a.correlation_before


@pytest.mark.parametrize("ref, mov", [("fill", "key"), ("key", "ambient")])
def test_other_light_pairs(frames, texture, ref, mov):
    truth = euclidean_matrix(shift=(1.45, -0.62))
    p = pair(frames, texture, truth, ref=ref, mov=mov)
    a = estimate_alignment(p.reference, p.moving, model="translation")
    assert corner_error_px(a.matrix, truth, p.reference.shape) < SHIFT_TOL_PX


@pytest.mark.parametrize("angle, shift",
                         [(0.8, (0.3, 0.2)), (-1.7, (-1.3, 0.6)), (3.0, (2.3, 0.6))])
def test_rotation_is_recovered(frames, texture, angle, shift):
    truth = euclidean_matrix(angle_deg=angle, shift=shift, centre=CENTRE)
    p = pair(frames, texture, truth)
    a = estimate_alignment(p.reference, p.moving)
    assert abs(a.rotation_deg - angle) < ROTATION_TOL_DEG
    assert centre_error_px(a.matrix, truth) < SHIFT_TOL_PX
    assert a.shift_px == pytest.approx(corner_error_px(np.eye(3), truth, p.reference.shape),
                                       abs=SHIFT_TOL_PX)


def test_affine_is_recovered(frames, texture):
    truth = affine_matrix([[1.008, 0.006], [-0.004, 0.994]], shift=(0.6, -0.4), centre=CENTRE)
    p = pair(frames, texture, truth)
    a = estimate_alignment(p.reference, p.moving, model="affine")
    assert a.model == "affine" and a.converged
    assert corner_error_px(a.matrix, truth, p.reference.shape) < CORNER_TOL_PX
    assert centre_error_px(a.matrix, truth) < SHIFT_TOL_PX


def test_homography_is_recovered(frames, texture):
    to_centre = affine_matrix(np.eye(2), shift=CENTRE)
    perspective = np.array([[1.0, 0, 0], [0, 1.0, 0], [1.5e-5, -1.0e-5, 1.0]])
    truth = (to_centre @ perspective @ np.linalg.inv(to_centre)
             @ euclidean_matrix(angle_deg=0.4, shift=(0.5, 0.3)))
    p = pair(frames, texture, truth)
    a = estimate_alignment(p.reference, p.moving, model="homography")
    assert a.model == "homography" and a.converged
    assert corner_error_px(a.matrix, truth, p.reference.shape) < CORNER_TOL_PX
    assert centre_error_px(a.matrix, truth) < SHIFT_TOL_PX


@pytest.mark.parametrize("ref, mov, model", [("key", "fill", "translation"),
                                             ("fill", "ambient", "auto"), ("rim", "fill", "auto")])
def test_static_pair_is_skipped_and_not_resampled(frames, texture, ref, mov, model):
    """Same geometry, different lights: below the default 0.05 px, so not to be resampled.

    (The key light lights only 18 % of the frame, in the middle; a euclidean fit to it
    extrapolates to the corners, where its static estimate reaches ≈ 0.06 px.)
    """
    p = pair(frames, texture, np.eye(3), ref=ref, mov=mov)
    a = estimate_alignment(p.reference, p.moving, model=model)
    assert a.skipped
    out, valid = apply_alignment(p.moving, a)
    assert valid.all()
    np.testing.assert_array_equal(out, p.moving)


def test_skip_threshold_is_the_callers(frames, texture):
    p = pair(frames, texture, euclidean_matrix(shift=(0.3, 0.0)))
    assert not estimate_alignment(p.reference, p.moving, model="translation").skipped
    assert estimate_alignment(p.reference, p.moving, model="translation", skip_below_px=1.0).skipped


def test_apply_puts_the_moving_frame_back(frames, texture):
    truth = euclidean_matrix(angle_deg=0.8, shift=(2.4, -1.3), centre=CENTRE)
    p = pair(frames, texture, truth)
    unmoved = pair(frames, texture, np.eye(3)).moving  # the moving light on the reference grid
    a = estimate_alignment(p.reference, p.moving)
    out, valid = apply_alignment(p.moving, a)
    assert out.dtype == np.float32 and out.shape == p.moving.shape
    assert not valid.all() and valid.mean() > 0.9
    assert np.all(out[~valid] == 0)
    inner = valid.copy()
    inner[:8], inner[-8:], inner[:, :8], inner[:, -8:] = False, False, False, False
    err = (np.sqrt(np.mean((out[inner] - unmoved[inner]) ** 2))
           / np.sqrt(np.mean(unmoved[inner] ** 2)))
    assert err < WARP_RTOL


def test_truth_convention_round_trip(frames, texture):
    """warp_frame makes moving(M·p) = reference(p); apply_alignment with M samples it back."""
    truth = euclidean_matrix(angle_deg=-1.2, shift=(3.25, 1.5), centre=CENTRE)
    img = pair(frames, texture, np.eye(3), mov="key").moving
    moved = warp_frame(img, truth)
    a = Alignment(matrix=truth, model="euclidean", requested_model="euclidean", shift_px=5.0,
                  rotation_deg=-1.2, initial_shift_px=(0.0, 0.0), correlation_before=0.0,
                  correlation_after=1.0, converged=True, skipped=False, valid_fraction=1.0)
    back, valid = apply_alignment(moved, a)
    inner = valid.copy()
    inner[:12], inner[-12:], inner[:, :12], inner[:, -12:] = False, False, False, False
    err = np.sqrt(np.mean((back[inner] - img[inner]) ** 2)) / np.sqrt(np.mean(img[inner] ** 2))
    assert err < WARP_RTOL


def test_apply_keeps_many_channels_and_lanczos_negatives(frames, texture):
    p = pair(frames, texture, euclidean_matrix(shift=(1.5, 0.5)))
    a = estimate_alignment(p.reference, p.moving, model="translation")
    six = np.concatenate([p.moving, 2 * p.moving], axis=2)
    out6, valid6 = apply_alignment(six, a)
    out3, valid3 = apply_alignment(p.moving, a)
    np.testing.assert_array_equal(valid6, valid3)
    np.testing.assert_array_equal(out6[..., 3:], 2 * out3)
    spike = np.zeros((64, 64), np.float32)
    spike[32, 32] = 1.0
    half = Alignment(matrix=euclidean_matrix(shift=(0.5, 0.5)), model="translation",
                     requested_model="translation", shift_px=0.71, rotation_deg=0.0,
                     initial_shift_px=(0.5, 0.5), correlation_before=0.0, correlation_after=1.0,
                     converged=True, skipped=False, valid_fraction=1.0)
    ring, _ = apply_alignment(spike, half)
    assert ring.shape == (64, 64, 1) and ring.min() < 0  # kept, not clamped


def test_to_json(frames, texture):
    p = pair(frames, texture, euclidean_matrix(shift=(0.37, -0.81)))
    a = estimate_alignment(p.reference, p.moving)
    doc = json.loads(json.dumps(a.to_json()))
    np.testing.assert_array_equal(np.array(doc["matrix"]), a.matrix)
    assert doc["model"] == "euclidean" and doc["requested_model"] == "auto"
    assert doc["skipped"] is False and doc["converged"] is True


def test_noise_is_not_resampled(frames, texture, rng):
    """A frame of noise shares no structure with the reference: whatever is estimated is not
    significant, or correlates too little to be trusted; nothing is resampled, nothing fails."""
    p = pair(frames, texture, np.eye(3))
    for junk, model in ((rng.uniform(0.0, 1.0, p.reference.shape).astype(np.float32), "auto"),
                        (np.abs(rng.standard_normal(p.reference.shape)), "translation")):
        a = estimate_alignment(p.reference, junk, model=model)
        assert a.skipped
        assert a.reason == "not significant" or a.reason.startswith("untrustworthy")
        out, _ = apply_alignment(junk, a)
        np.testing.assert_array_equal(out, junk.astype(np.float32))


def test_black_frame_does_not_align(frames, texture):
    p = pair(frames, texture, np.eye(3))
    with pytest.raises(AlignmentError, match="moving frame has too few usable pixels"):
        estimate_alignment(p.reference, np.zeros_like(p.moving))
    with pytest.raises(AlignmentError, match="reference frame has too few usable pixels"):
        estimate_alignment(np.full_like(p.moving, np.nan), p.moving)


def test_alignment_error_is_an_input_error():
    assert issubclass(AlignmentError, InputError)


def test_nan_pixels_are_masked(frames, texture):
    truth = euclidean_matrix(shift=(0.37, -0.81))
    p = pair(frames, texture, truth)
    mov = p.moving.copy()
    mov[40:60, 90:130] = np.nan
    mov[100, 100, 1] = np.inf
    a = estimate_alignment(p.reference, mov, model="translation")
    assert corner_error_px(a.matrix, truth, mov.shape) < SHIFT_TOL_PX
    out, valid = apply_alignment(mov, a)
    assert np.isfinite(out).all()
    assert not valid[45, 100] and valid[120, 30]


def test_caller_mask(frames, texture):
    truth = euclidean_matrix(shift=(0.37, -0.81))
    p = pair(frames, texture, truth)
    mask = np.ones(p.reference.shape[:2], bool)
    mask[:, : W // 3] = False
    a = estimate_alignment(p.reference, p.moving, model="translation", mask=mask)
    assert corner_error_px(a.matrix, truth, p.reference.shape) < SHIFT_TOL_PX
    with pytest.raises(ShapeError):
        estimate_alignment(p.reference, p.moving, mask=mask[:-1])


def test_grey_frames(frames, texture):
    truth = euclidean_matrix(shift=(0.37, -0.81))
    p = pair(frames, texture, truth)
    a = estimate_alignment(p.reference.mean(axis=2), p.moving.mean(axis=2), model="translation")
    assert corner_error_px(a.matrix, truth, p.reference.shape) < SHIFT_TOL_PX


def test_shape_mismatch():
    with pytest.raises(ShapeError, match="differ in shape"):
        estimate_alignment(np.ones((32, 40, 3), np.float32), np.ones((32, 41, 3), np.float32))
    with pytest.raises(ShapeError):
        estimate_alignment(np.ones((32, 40, 3, 1), np.float32), np.ones((32, 40, 3, 1), np.float32))
    with pytest.raises(ShapeError, match="too small"):
        estimate_alignment(np.ones((8, 8), np.float32), np.ones((8, 8), np.float32))


def test_unknown_model_lists_valid_ones():
    img = np.ones((32, 32), np.float32)
    with pytest.raises(InputError, match="unknown alignment model 'similarity'") as info:
        estimate_alignment(img, img, model="similarity")
    for name in ALIGNMENT_MODELS:
        assert name in str(info.value)


def test_bad_options_and_dtypes(frames, texture):
    img = np.ones((32, 32), np.float32)
    with pytest.raises(InputError, match="linear floats"):
        estimate_alignment(np.ones((32, 32), np.uint16), img)
    with pytest.raises(InputError, match="max_iterations"):
        estimate_alignment(img, img, max_iterations=0)
    p = pair(frames, texture, euclidean_matrix(shift=(1.0, 0.0)))
    a = estimate_alignment(p.reference, p.moving, model="translation")
    with pytest.raises(InputError, match="unknown interpolation 'bicubic'; valid: nearest"):
        apply_alignment(p.moving, a, interpolation="bicubic")
    with pytest.raises(InputError, match="Alignment"):
        apply_alignment(p.moving, a.matrix)


#: Ten seeds of a static set: albedo texture, noise draw, noise level and the pair of lights all
#: change with the seed; every pair is lit by two different lights.
STATIC_PAIRS = [("ambient", "key"), ("ambient", "fill"), ("ambient", "rim"), ("fill", "key"),
                ("fill", "rim"), ("key", "fill"), ("rim", "fill"), ("ambient", "lamp"),
                ("key", "ambient"), ("rim", "key")]


@pytest.mark.parametrize("seed", range(10))
def test_static_set_is_never_resampled(frames, seed):
    """The truth is no motion: every frame is reported with its motion and uncertainty, none is
    significant, none is resampled, and nothing raises (ECC failures fall back)."""
    ref, mov = STATIC_PAIRS[seed]
    tex = albedo_texture((HEIGHT, WIDTH), seed=100 + seed)
    p = moved_pair(frames[ref], frames[mov], np.eye(3), margin=MARGIN, texture=tex,
                   noise_sigma=(0.0, 0.005, 0.02)[seed % 3], seed=seed)
    for model in ("auto", "translation"):
        a = estimate_alignment(p.reference, p.moving, model=model)
        assert a.skipped, (model, a.shift_px, a.uncertainty_px)
        assert a.uncertainty_px > 0
        out, valid = apply_alignment(p.moving, a)
        assert valid.all()
        np.testing.assert_array_equal(out, p.moving)


@pytest.mark.parametrize("shift", [(0.37, -0.81), (-0.13, 0.26), (6.3, 4.55)])
def test_real_motion_is_many_uncertainties(frames, texture, shift):
    """Moved frames: the motion is significant, and the uncertainty is not absurdly large (the
    estimate's actual error is below a few uncertainties plus the floor)."""
    truth = euclidean_matrix(shift=shift)
    p = pair(frames, texture, truth, ref="ambient", mov="fill")   # the broadest light: the
    a = estimate_alignment(p.reference, p.moving)                 # pipeline's reference
    assert a.significant and a.significance > SIGNIFICANCE and a.reason == "significant"
    assert 0 < a.uncertainty_px < 0.05   # a textured, noiseless pair: a few hundredths of a px
    assert (corner_error_px(a.matrix, truth, p.reference.shape)
            < SIGNIFICANCE * a.uncertainty_px + SKIP_BELOW_PX)


def _failing_ecc(message):
    import cv2

    def ecc(*args, **kwargs):
        raise cv2.error(f"OpenCV(5.1.0) /io/opencv/modules/video/src/ecc.cpp:589: error: "
                        f"(-7:Iterations do not converge) {message} in function "
                        f"'findTransformECCWithMask'\n")
    return ecc


def test_ecc_nan_falls_back_to_phase_correlation(frames, texture, monkeypatch):
    """ECC's 'NaN encountered': the phase-correlation translation is used, and said; a real
    shift is still found and corrected, to the accuracy of phase correlation on differently lit
    frames (0.32 px here), which its uncertainty covers (the Gauss-Newton step still to go is
    part of it)."""
    import cv2

    truth = euclidean_matrix(shift=(2.35, -1.6))
    p = pair(frames, texture, truth)
    monkeypatch.setattr(cv2, "findTransformECC", _failing_ecc("NaN encountered."))
    a = estimate_alignment(p.reference, p.moving)
    assert a.fallback.startswith("ECC refinement failed: NaN encountered.")
    assert "phase-correlation translation is used" in a.fallback
    assert a.model == "translation" and a.requested_model == "auto" and not a.converged
    assert not a.skipped and a.reason == "significant"
    err = corner_error_px(a.matrix, truth, p.reference.shape)
    assert err < 0.5 and err < 2 * a.uncertainty_px
    assert a.to_json()["fallback"] == a.fallback


def test_ecc_failure_on_a_static_pair_is_no_motion(frames, texture, monkeypatch):
    import cv2

    p = pair(frames, texture, np.eye(3), ref="ambient", mov="fill")
    monkeypatch.setattr(cv2, "findTransformECC", _failing_ecc("NaN encountered."))
    a = estimate_alignment(p.reference, p.moving)
    assert a.fallback is not None and a.skipped


def test_non_convergence_falls_back(frames, texture, monkeypatch):
    """ECC not converged (here: any last step counts as too large): no exception, the fallback
    is said; without ``require_convergence`` ECC's result is returned, flagged, instead."""
    truth = euclidean_matrix(angle_deg=0.5, shift=(1.2, 0.4), centre=CENTRE)
    p = pair(frames, texture, truth)
    monkeypatch.setattr(align_module, "CONVERGED_STEP_PX", 0.0)
    a = estimate_alignment(p.reference, p.moving, max_iterations=7)
    assert a.fallback.startswith("ECC did not converge in 7 iterations")
    assert a.model == "translation" and not a.converged
    b = estimate_alignment(p.reference, p.moving, max_iterations=7, require_convergence=False)
    assert b.fallback is None and not b.converged and b.model == "euclidean"


def test_uncertainty_grows_with_noise(frames, texture):
    truth = euclidean_matrix(shift=(0.8, 0.3))
    clean = estimate_alignment(*_pair_frames(frames, texture, truth, 0.0))
    noisy = estimate_alignment(*_pair_frames(frames, texture, truth, 0.03))
    assert noisy.uncertainty_px > 2 * clean.uncertainty_px


def _pair_frames(frames, texture, truth, noise):
    p = pair(frames, texture, truth, ref="ambient", mov="fill", noise_sigma=noise, seed=3)
    return p.reference, p.moving


def test_json_reports_motion_and_uncertainty(frames, texture):
    p = pair(frames, texture, np.eye(3), ref="ambient", mov="fill")
    doc = json.loads(json.dumps(estimate_alignment(p.reference, p.moving).to_json()))
    assert doc["skipped"] is True and doc["significant"] is False
    assert doc["significance_threshold"] == SIGNIFICANCE
    assert doc["significance"] == pytest.approx(doc["shift_px"] / doc["uncertainty_px"])
    assert doc["fallback"] is None


def test_memory_is_bounded(frames, texture):
    """Peak of the traced (numpy) allocations of one estimate, in (H, W) float32 images: 154
    measured, set by phase correlation's upsampled complex FFTs; the uncertainty (its (n, k)
    float64 Jacobian and per-pixel vectors, 28 images for euclidean) stays below that peak."""
    import tracemalloc

    p = pair(frames, texture, euclidean_matrix(shift=(0.5, 0.3)), ref="ambient", mov="fill")
    image = p.reference.shape[0] * p.reference.shape[1] * 4
    tracemalloc.start()
    try:
        estimate_alignment(p.reference, p.moving)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < 200 * image
