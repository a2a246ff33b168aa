"""The fit's solver against numpy/scipy references, and under stress.

References (``fit`` must reach the same optimum):

* unconstrained — ``numpy.linalg.lstsq``; non-negative — ``scipy.optimize.nnls``; box bounds —
  ``scipy.optimize.lsq_linear``; ridge — the closed form ``(G + λ_abs I)⁻¹ b`` with
  ``G = AᵀA``, ``b = Aᵀt`` and ``λ_abs = ridge · mean(diag G)``; mask — ``lstsq`` on the masked
  rows (grey masks: rows scaled by ``√w``);

all on *noisy* captures of the synthetic room with *model mismatch* (noise plus a smooth pattern
that no combination of the lights makes), in the design layouts of
:mod:`rendspace_photo.inverse.normal`: scalar ``A = B.reshape(N, H·W·C).T``, rgb one
``B[..., c].reshape(N, H·W).T`` per band, matrix ``(H·W, N·C)`` with one right-hand side per band.

Stress: condition numbers 1 … 1e12, near-duplicate, dead and tiny/huge lights, NaN target pixels,
half-float bases. There the reference is ``lstsq`` on the *well-posed part*: the column-scaled
design truncated at the fit's rank tolerance ``max(RANK_RTOL, eps(storage))`` (a singular value
below the storage's epsilon is rounding, not a distinct light).
"""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rendspace_photo import RenderingSpace
from rendspace_photo.errors import InputError
from rendspace_photo.inverse import fit
from rendspace_photo.inverse.solve import RANK_RTOL, gram_cut_is_safe
from rendspace_photo.relight import relight
from tests.helpers import RTOL_FLOAT32_SUM

#: Relative difference allowed between the fit's optimum residual and the reference's.
RES_RTOL = 1e-4
#: Weights of well-conditioned problems (κ ≲ 20) against the reference.
X_ATOL = 1e-6
MODES = ("scalar", "rgb", "matrix")
FEW = settings(max_examples=12, deadline=None, database=None, derandomize=True)


# --- the designs of normal.py, built independently -------------------------------------------
def problems(images, target, mode, weights=None):
    """[(A, t)] per least-squares problem of ``mode`` (float64; rows scaled by √weights)."""
    X = np.asarray(images, np.float64)
    T = np.asarray(target, np.float64)
    N, H, W, C = X.shape
    sw = None if weights is None else np.sqrt(np.asarray(weights, np.float64).reshape(-1))
    if mode == "scalar":
        out = [(X.reshape(N, -1).T, T.reshape(-1))]
        sw = None if sw is None else np.repeat(sw, C)
    elif mode == "rgb":
        out = [(X[..., c].reshape(N, -1).T, T[..., c].reshape(-1)) for c in range(C)]
    else:
        A = X.transpose(1, 2, 0, 3).reshape(H * W, N * C)  # column n·C + c
        out = [(A, T[..., m].reshape(-1)) for m in range(C)]
    if sw is not None:
        out = [(A * sw[:, None], t * sw) for A, t in out]
    return out


def fitted(res, mode):
    """The fit's unknowns in the layout of :func:`problems` (one vector per problem)."""
    Wm = res.matrices  # (N, M, C)
    N, M, C = Wm.shape
    if mode == "scalar":
        return [Wm[:, 0, 0].copy()]
    if mode == "rgb":
        return [Wm[:, c, c].copy() for c in range(C)]
    return [Wm[:, m, :].reshape(N * C) for m in range(M)]  # x[n·C + c] = W_n[m, c]


def ss(A, x, t):
    return float(np.sum((A @ x - t) ** 2))


def truncated_lstsq(A, t, rtol):
    """lstsq on the column-scaled design, singular values below rtol·σ_max dropped."""
    d = np.linalg.norm(A, axis=0)
    live = d > 0
    x = np.zeros(A.shape[1])
    y, _, rank, sv = np.linalg.lstsq(A[:, live] / d[live], t, rcond=rtol)
    x[live] = y / d[live]
    return x, int(rank), float(sv[0] / sv[-1]) if sv[-1] > 0 else np.inf


def rank_rtol(space):
    return max(RANK_RTOL, float(np.finfo(space.images.dtype).eps))


def smooth_pattern(H, W, C, amp):
    """A low-frequency, colour-varying pattern: not in the span of the room's lights."""
    y, x = np.mgrid[0:H, 0:W] / np.array([H, W])[:, None, None]
    base = np.sin(2 * np.pi * 1.5 * x) * np.cos(np.pi * 1.3 * y) + 0.5 * x * y
    tint = np.array([1.0, -0.6, 0.8][:C] + [0.5] * max(0, C - 3))
    return amp * base[:, :, None] * tint


# --- noisy captures of the room with model mismatch ------------------------------------------
X_TRUE = np.array([1.3, 0.6, -0.4, 0.9, 1.1])  # rim < 0: nnls and bounds have work to do


@pytest.fixture(scope="module")
def noisy(room):
    """(space, target): room lights + capture noise; target = mix + noise + smooth pattern."""
    r = np.random.default_rng(2024)
    images = room.images.astype(np.float64)
    scale = float(images.mean())
    basis = (images + 0.02 * scale * r.standard_normal(images.shape)).astype(np.float32)
    space = RenderingSpace(basis, room.names, kinds=room.kinds)
    N, H, W, C = basis.shape
    clean = np.einsum("n,nhwc->hwc", X_TRUE, basis.astype(np.float64))
    target = (clean + 0.05 * scale * r.standard_normal((H, W, C))
              + smooth_pattern(H, W, C, 2.0 * scale)).astype(np.float32)
    return space, target


def test_noisy_fixture_has_model_mismatch(noisy):
    space, target = noisy
    for A, t in problems(space.images, target, "matrix"):
        x, *_ = np.linalg.lstsq(A, t, rcond=None)
        assert ss(A, x, t) > 0.02 * float(t @ t)  # ≥ 2 % of the energy is not in the span
        noise = (0.05 * float(np.mean(space.images))) ** 2 * t.size
        assert ss(A, x, t) > 20 * noise  # mostly the pattern, not the noise


@pytest.mark.parametrize("mode", MODES)
def test_unconstrained_equals_lstsq(noisy, mode):
    space, target = noisy
    res = fit(space, target, mode=mode)
    total_fit = total_ref = 0.0
    for (A, t), x in zip(problems(space.images, target, mode), fitted(res, mode)):
        xr, *_ = np.linalg.lstsq(A, t, rcond=None)
        f, r = ss(A, x, t), ss(A, xr, t)
        assert abs(f - r) <= RES_RTOL * r
        np.testing.assert_allclose(x, xr, rtol=0, atol=X_ATOL)
        total_fit += f
        total_ref += r
    assert abs(total_fit - total_ref) <= RES_RTOL * total_ref
    # the reported diagnostics are those of the optimum
    P = target.size
    assert res.residual_rms == pytest.approx(np.sqrt(total_ref / P), rel=RES_RTOL)
    assert res.relative_residual == pytest.approx(
        np.sqrt(total_ref / float(np.sum(target.astype(np.float64) ** 2))), rel=RES_RTOL)
    assert np.sum(res.residual.astype(np.float64) ** 2) == pytest.approx(total_ref, rel=RES_RTOL)
    assert res.path == "gram"
    assert res.rank == (space.n_lights * 3 if mode == "matrix" else space.n_lights)
    assert res.warnings == [] and res.dead == []


@pytest.mark.parametrize("mode", ["scalar", "rgb"])
def test_nonneg_equals_nnls(noisy, mode):
    from scipy.optimize import nnls

    space, target = noisy
    res = fit(space, target, mode=mode, nonneg=True)
    for (A, t), x in zip(problems(space.images, target, mode), fitted(res, mode)):
        xr, _ = nnls(A, t)
        xu, *_ = np.linalg.lstsq(A, t, rcond=None)
        assert xu.min() < 0 and np.count_nonzero(xr == 0) >= 1  # the constraint is active
        assert np.all(x >= 0)
        f, r = ss(A, x, t), ss(A, xr, t)
        assert abs(f - r) <= RES_RTOL * r
        assert f > ss(A, xu, t)  # and costs something
        np.testing.assert_allclose(x, xr, rtol=0, atol=X_ATOL)
    assert res.constraints.nonneg and res.to_json()["constraints"]["nonneg"] is True


@pytest.mark.parametrize("mode", ["scalar", "rgb"])
@pytest.mark.parametrize("bounds", [(0.2, 1.0), (-0.1, 1.2), (-2.0, 0.7)])
def test_bounds_equal_lsq_linear(noisy, mode, bounds):
    from scipy.optimize import lsq_linear

    space, target = noisy
    res = fit(space, target, mode=mode, bounds=bounds)
    lo, hi = bounds
    active = 0
    for (A, t), x in zip(problems(space.images, target, mode), fitted(res, mode)):
        ref = lsq_linear(A, t, bounds=(lo, hi), method="bvls", tol=1e-12)
        assert np.all(x >= lo - 1e-12) and np.all(x <= hi + 1e-12)
        f, r = ss(A, x, t), ss(A, ref.x, t)
        assert abs(f - r) <= RES_RTOL * r
        np.testing.assert_allclose(x, ref.x, rtol=0, atol=X_ATOL)
        active += int(np.count_nonzero(np.isclose(ref.x, lo) | np.isclose(ref.x, hi)))
    assert active >= 1
    assert res.constraints.bounds == bounds


def test_nonneg_and_bounds_combine_as_max_lo_0(noisy):
    from scipy.optimize import lsq_linear

    space, target = noisy
    res = fit(space, target, nonneg=True, bounds=(-1.0, 1.0))
    (A, t), = problems(space.images, target, "scalar")
    ref = lsq_linear(A, t, bounds=(0.0, 1.0), method="bvls", tol=1e-12)
    np.testing.assert_allclose(fitted(res, "scalar")[0], ref.x, rtol=0, atol=X_ATOL)


@pytest.mark.parametrize("mode", ["scalar", "rgb"])
@pytest.mark.parametrize("ridge", [1e-3, 0.1, 10.0])
def test_ridge_equals_closed_form(noisy, mode, ridge):
    space, target = noisy
    res = fit(space, target, mode=mode, ridge=ridge)
    lams = []
    for (A, t), x in zip(problems(space.images, target, mode), fitted(res, mode)):
        G, b = A.T @ A, A.T @ t
        lam = ridge * float(np.mean(np.diag(G)))
        xr = np.linalg.solve(G + lam * np.eye(G.shape[0]), b)
        np.testing.assert_allclose(x, xr, rtol=1e-8, atol=1e-10)
        f, r = ss(A, x, t), ss(A, xr, t)
        assert abs(f - r) <= RES_RTOL * r
        lams.append(lam)
    assert res.ridge_abs == pytest.approx(max(lams), rel=1e-12)
    # shrinkage: the penalised weights are shorter than the unpenalised ones
    free = fit(space, target, mode=mode)
    assert np.linalg.norm(res.matrices) < np.linalg.norm(free.matrices)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("grey", [False, True])
def test_mask_fits_only_the_masked_rows(noisy, mode, grey):
    space, target = noisy
    H, W = space.shape
    r = np.random.default_rng(7)
    mask = (r.random((H, W)) < 0.4).astype(np.float64)
    mask[5:20, 10:40] = 1.0
    if grey:
        mask *= r.uniform(0.1, 1.0, (H, W))
    res = fit(space, target, mode=mode, mask=mask)
    assert res.pixels_used == int(np.count_nonzero(mask))
    keep = mask.reshape(-1) > 0
    for (A, t), (Aw, tw), x in zip(problems(space.images, target, mode),
                                   problems(space.images, target, mode, weights=mask),
                                   fitted(res, mode)):
        if grey:
            xr, *_ = np.linalg.lstsq(Aw, tw, rcond=None)
            f, rr = ss(Aw, x, tw), ss(Aw, xr, tw)
        else:
            rows = np.repeat(keep, 3) if mode == "scalar" else keep
            xr, *_ = np.linalg.lstsq(A[rows], t[rows], rcond=None)
            f, rr = ss(A[rows], x, t[rows]), ss(A[rows], xr, t[rows])
        assert abs(f - rr) <= RES_RTOL * rr
        np.testing.assert_allclose(x, xr, rtol=0, atol=X_ATOL)
    # the unmasked fit is a different optimum (the mask did something)
    assert not np.allclose(fit(space, target, mode=mode).matrices, res.matrices, atol=1e-3)


@pytest.mark.parametrize("mode", ["scalar", "rgb"])
def test_robust_huber_beats_plain_on_outliers(room, mode):
    r = np.random.default_rng(99)
    space = RenderingSpace(room.images, room.names, kinds=room.kinds)
    N, H, W, C = space.images.shape
    clean = np.einsum("n,nhwc->hwc", np.abs(X_TRUE), space.images.astype(np.float64))
    target = clean + 0.01 * clean.mean() * r.standard_normal(clean.shape)
    bad = r.random((H, W)) < 0.03
    target[bad] = 5.0 * clean.max() * r.uniform(0.5, 1.0, (int(bad.sum()), C))
    target = target.astype(np.float32)
    truth = np.tile(np.abs(X_TRUE), (1 if mode == "scalar" else C, 1))

    def err(res):
        return float(np.max(np.abs(np.array(fitted(res, mode)) - truth)))

    plain = fit(space, target, mode=mode)
    rob = fit(space, target, mode=mode, robust="huber")
    assert err(rob) < 0.1 * err(plain)
    assert err(rob) < 0.02
    assert rob.robust["loss"] == "huber" and rob.robust["iterations"] >= 1
    assert rob.robust["downweighted_pixels"] >= int(bad.sum())
    assert plain.robust is None
    json = rob.to_json()["robust"]
    assert set(json) >= {"loss", "k", "iterations", "sigma", "threshold", "converged",
                         "downweighted_pixels"}


def test_robust_on_clean_data_changes_little(noisy):
    space, target = noisy
    plain = fit(space, target)
    rob = fit(space, target, robust="huber")
    assert np.max(np.abs(rob.matrices - plain.matrices)) < 0.05 * np.max(np.abs(X_TRUE))


# --- stress: random small bases with controlled conditioning ---------------------------------
SH, SW, SC, SN = 12, 16, 3, 4
XT = np.array([1.0, 0.5, 0.8, 1.2])


def near_duplicate_space(seed, eps, dtype=np.float32, scale=1.0):
    """4 random lights, light 1 = light 0 + eps·noise, and a noisy, mismatched target."""
    r = np.random.default_rng(seed)
    B = r.uniform(0.1, 1.0, (SN, SH, SW, SC))
    B[1] = B[0] + eps * r.standard_normal((SH, SW, SC))
    space = RenderingSpace((B * scale).astype(dtype), [f"l{i}" for i in range(SN)])
    mix = np.einsum("n,nhwc->hwc", XT, space.images.astype(np.float64))
    target = (mix + scale * (0.01 * r.standard_normal(mix.shape)
                             + smooth_pattern(SH, SW, SC, 0.05))).astype(np.float32)
    return space, target


def check_against_well_posed_lstsq(space, target, mode, res):
    """Finite, rank/condition as the truncated lstsq, residual no worse, honest warnings."""
    rtol = rank_rtol(space)
    assert all(np.all(np.isfinite(x)) for x in fitted(res, mode))
    assert np.all(np.isfinite(res.image)) and np.isfinite(res.residual_rms)
    ranks, conds = [], []
    for (A, t), x in zip(problems(space.images, target, mode), fitted(res, mode)):
        xr, rank, cond = truncated_lstsq(A, t, rtol)
        ranks.append(rank)
        conds.append(cond)
        assert ss(A, x, t) <= ss(A, xr, t) * (1 + 1e-6)
        if rank < A.shape[1]:  # min-norm split, not huge cancelling weights
            assert np.max(np.abs(x)) <= 3 * np.max(np.abs(XT))
    k = space.n_lights * (space.n_bands if mode == "matrix" else 1)
    rank = min(ranks) if mode == "rgb" else ranks[0]
    assert res.rank == rank
    dup = [w for w in res.warnings if "near-duplicate" in w]
    if rank < k:
        assert len(dup) == 1 and f"rank {rank} < {k}" in dup[0], res.warnings
        assert res.condition >= 1 / rtol
    else:
        assert dup == [], res.warnings
        assert res.condition == pytest.approx(max(conds), rel=1e-4)
    # what FIT.json says reproduces what the fit reports (float32 kernel vs float64)
    relit = relight(space, res.weights).astype(np.float64)
    bound = RTOL_FLOAT32_SUM * np.abs(space.images.astype(np.float64)).max() * max(
        1.0, float(np.abs(res.matrices).sum(axis=(0, 2)).max()))
    assert np.max(np.abs(relit - res.image)) <= bound


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
@pytest.mark.parametrize("e", range(0, 13))
@pytest.mark.slow
def test_condition_sweep_1_to_1e12(e, dtype):
    """κ grows like 10^e until the difference of the pair drops below the storage's rounding."""
    space, target = near_duplicate_space(e, 10.0 ** -e, dtype)
    res = fit(space, target)
    check_against_well_posed_lstsq(space, target, "scalar", res)
    # a half basis cuts at 2⁻¹⁰, which the Gram resolves: no QR pass whatever the condition
    assert res.path == ("gram" if res.condition <= 1e5 or gram_cut_is_safe(rank_rtol(space))
                        else "qr")
    if dtype == np.float32 and 1 <= e <= 6:  # a difference well above float32 rounding
        assert res.rank == SN and res.condition == pytest.approx(10.0 ** e, rel=0.8)
    if e >= 11 or (dtype == np.float16 and e >= 4):  # duplicates as stored
        assert res.rank == SN - 1


@pytest.mark.parametrize("mode", MODES)
def test_condition_1e12_from_the_gram_equals_lstsq_on_the_design(mode, monkeypatch):
    """Near-duplicate lights at κ = 10¹² in a half basis: solved from the Gram (eigh, cut at the
    storage's rounding 2⁻¹⁰) with no QR pass over the pixels, equal to the truncated ``lstsq``
    of the full float64 design. The error bound: the kept directions have κ ≤ 1/rtol = 1024,
    so the normal equations lose ≲ κ²·2⁻⁵³ ≈ 10⁻¹⁰ relative; 1e-7 leaves room for the half
    image's values entering both in float64 the same way."""
    import importlib

    fit_mod = importlib.import_module("rendspace_photo.inverse.fit")   # the module, not fit()

    def no_qr(*a, **k):
        raise AssertionError("the QR pass ran")

    monkeypatch.setattr(fit_mod, "qr_pass", no_qr)
    space, target = near_duplicate_space(12, 1e-12, np.float16)
    rtol = rank_rtol(space)
    assert gram_cut_is_safe(rtol)
    res = fit(space, target, mode=mode)
    assert res.path == "gram" and res.condition == np.inf
    k = SN * (SC if mode == "matrix" else 1)
    assert res.rank == k - (SC if mode == "matrix" else 1)
    for (A, t), x in zip(problems(space.images, target, mode), fitted(res, mode)):
        xr, rank, _ = truncated_lstsq(A, t, rtol)
        assert rank == res.rank or mode == "rgb"
        np.testing.assert_allclose(x, xr, rtol=1e-7, atol=1e-7 * np.abs(xr).max())
    check_against_well_posed_lstsq(space, target, mode, res)


def test_float_storage_still_takes_the_qr_pass():
    """A float32 basis cuts at 2⁻²³: its small singular values are below what the Gram resolves
    (√10⁻¹² = 10⁻⁶), so κ > 10⁵ still takes the QR pass."""
    space, target = near_duplicate_space(6, 1e-6, np.float32)
    assert not gram_cut_is_safe(rank_rtol(space))
    res = fit(space, target)
    assert res.path == "qr" and res.condition > 1e5


@FEW
@given(seed=st.integers(0, 2**32 - 1), e=st.integers(0, 12),
       mode=st.sampled_from(MODES), half=st.booleans())
@pytest.mark.slow
def test_condition_property(seed, e, mode, half):
    space, target = near_duplicate_space(seed, 10.0 ** -e, np.float16 if half else np.float32)
    res = fit(space, target, mode=mode)
    check_against_well_posed_lstsq(space, target, mode, res)


@pytest.mark.parametrize("mode", MODES)
@pytest.mark.parametrize("eps", [0.0, 1e-9])
def test_near_duplicate_lights_share_weight(mode, eps):
    """Exact duplicates, or duplicates up to float32 rounding: min-norm split, rank < N, warning."""
    space, target = near_duplicate_space(3, eps)
    res = fit(space, target, mode=mode)
    check_against_well_posed_lstsq(space, target, mode, res)
    k = SN * (SC if mode == "matrix" else 1)
    assert res.rank == k - (SC if mode == "matrix" else 1)
    assert any("near-duplicate" in w and "minimum-norm" in w for w in res.warnings)
    W = res.matrices
    np.testing.assert_allclose(W[0], W[1], atol=1e-6)          # shared equally …
    if mode != "matrix":
        sums = np.diag(W[0] + W[1])
        np.testing.assert_allclose(sums, XT[0] + XT[1], atol=0.05)  # … and adding up
    assert res.dead == []


@pytest.mark.parametrize("mode", MODES)
def test_dead_light_is_reported_with_weight_zero(noisy, mode):
    space, target = noisy
    k = space.index("lamp")
    images = np.array(space.images)
    images[k] = 0.0
    dead_space = RenderingSpace(images, space.names, kinds=space.kinds)
    res = fit(dead_space, target, mode=mode)
    assert res.dead == ["lamp"]
    assert any("dead" in w and "lamp" in w for w in res.warnings)
    assert not any("near-duplicate" in w for w in res.warnings)
    assert np.all(res.matrices[k] == 0)
    if mode == "scalar":
        assert res.weights["lamp"] == 0.0
    elif mode == "rgb":
        assert res.weights["lamp"] == [0.0, 0.0, 0.0]
    else:
        assert res.weights["lamp"] == {"matrix": [[0.0] * 3] * 3}
    assert res.rank == (space.n_lights - 1) * (3 if mode == "matrix" else 1)
    assert res.contribution["lamp"] == 0.0
    assert sum(res.contribution.values()) == pytest.approx(1.0, abs=1e-9)
    # the other lights get the fit of the space without the dead light
    keep = [i for i in range(space.n_lights) if i != k]
    without = RenderingSpace(images[keep], [space.names[i] for i in keep])
    ref = fit(without, target, mode=mode)
    np.testing.assert_allclose(res.matrices[keep], ref.matrices, rtol=1e-9, atol=1e-12)
    assert res.residual_rms == pytest.approx(ref.residual_rms, rel=1e-9)


def test_all_lights_dead():
    space = RenderingSpace(np.zeros((2, 6, 8, 3), np.float32), ["a", "b"])
    res = fit(space, np.ones((6, 8, 3), np.float32))
    assert res.dead == ["a", "b"] and res.rank == 0
    assert res.weights == {"a": 0.0, "b": 0.0}
    assert res.relative_residual == pytest.approx(1.0)
    assert res.condition == np.inf
    assert all(v == 0.0 for v in res.contribution.values())


@pytest.mark.parametrize("mode", MODES)
def test_nan_target_pixels_are_left_out(noisy, mode):
    space, target = noisy
    H, W = space.shape
    t = target.copy()
    r = np.random.default_rng(5)
    idx = r.choice(H * W, 40, replace=False)
    ys, xs = np.unravel_index(idx, (H, W))
    t[ys[:20], xs[:20], 0] = np.nan
    t[ys[20:30], xs[20:30], 1] = np.inf
    t[ys[30:], xs[30:], :] = -np.inf
    res = fit(space, t, mode=mode)
    assert res.nonfinite_target_pixels == 40
    assert res.pixels_used == H * W - 40
    assert any("40 target pixel(s)" in w and "NaN/Inf" in w for w in res.warnings)
    finite = np.all(np.isfinite(t), axis=2)
    # equals lstsq on the finite pixels …
    clean = np.where(np.isfinite(t), t, 0)
    rows = finite.reshape(-1)
    for (A, tt), x in zip(problems(space.images, clean, mode), fitted(res, mode)):
        rr = np.repeat(rows, 3) if mode == "scalar" else rows
        xr, *_ = np.linalg.lstsq(A[rr], tt[rr], rcond=None)
        np.testing.assert_allclose(x, xr, rtol=0, atol=X_ATOL)
        assert abs(ss(A[rr], x, tt[rr]) - ss(A[rr], xr, tt[rr])) <= RES_RTOL * ss(A[rr], xr, tt[rr])
    # … and the fit of the finite target with those pixels masked out
    masked = fit(space, clean, mode=mode, mask=finite.astype(float))
    np.testing.assert_allclose(res.matrices, masked.matrices, rtol=1e-12, atol=1e-14)
    assert res.residual_rms == pytest.approx(masked.residual_rms, rel=1e-12)
    assert np.all(np.isfinite(res.image)) and np.all(np.isfinite(res.residual))
    assert np.all(res.residual[~np.isfinite(t)] == 0)


def test_all_nan_target_is_an_input_error(noisy):
    space, target = noisy
    with pytest.raises(InputError, match="selects no pixel"):
        fit(space, np.full_like(target, np.nan))


@pytest.mark.parametrize("mode", MODES)
def test_half_float_basis(room, mode):
    half = RenderingSpace(room.images.astype(np.float16), room.names, kinds=room.kinds)
    assert half.storage == "half"
    B = half.images.astype(np.float64)
    r = np.random.default_rng(11)
    Wt = np.stack([np.eye(3) * v for v in np.abs(X_TRUE)])
    if mode == "rgb":
        Wt = Wt * r.uniform(0.5, 1.5, (5, 1, 3))
    elif mode == "matrix":
        Wt = Wt + 0.1 * r.standard_normal((5, 3, 3))
    target = np.einsum("nhwc,nmc->hwm", B, Wt)
    res = fit(half, target.astype(np.float32), mode=mode)
    np.testing.assert_allclose(res.matrices, Wt, rtol=0, atol=1e-6)
    assert res.warnings == []
    # noisy, mismatched: the lstsq optimum of the half values (as float64)
    noisy_t = (target + 0.05 * target.mean() * r.standard_normal(target.shape)
               + smooth_pattern(*target.shape, 0.5 * target.mean())).astype(np.float32)
    res = fit(half, noisy_t, mode=mode)
    for (A, t), x in zip(problems(half.images, noisy_t, mode), fitted(res, mode)):
        xr, *_ = np.linalg.lstsq(A, t, rcond=None)
        assert abs(ss(A, x, t) - ss(A, xr, t)) <= RES_RTOL * ss(A, xr, t)
    # the same values held as float32 give the same fit
    f32 = RenderingSpace(half.images.astype(np.float32), room.names, kinds=room.kinds)
    np.testing.assert_allclose(fit(f32, noisy_t, mode=mode).matrices, res.matrices,
                               rtol=1e-9, atol=1e-12)


@FEW
@given(p=st.integers(-8, 8), mode=st.sampled_from(MODES), target_too=st.booleans())
def test_huge_and_tiny_magnitudes(noisy, p, mode, target_too):
    """Basis × 10^p: weights × 10^-p (× 1 if the target is scaled too), all else the same."""
    space, target = noisy
    s = 10.0 ** p
    ref = fit(space, target, mode=mode)
    scaled = RenderingSpace(np.asarray(space.images, np.float64) * s, space.names,
                            kinds=space.kinds)
    t = (target.astype(np.float64) * (s if target_too else 1.0)).astype(np.float32)
    res = fit(scaled, t, mode=mode)
    expect = ref.matrices * (1.0 if target_too else 1.0 / s)
    assert np.all(np.isfinite(res.matrices))
    np.testing.assert_allclose(res.matrices, expect, rtol=1e-5,
                               atol=1e-6 * np.abs(expect).max())
    assert res.rank == ref.rank and res.dead == [] and res.warnings == []
    assert res.condition == pytest.approx(ref.condition, rel=1e-6)
    assert res.relative_residual == pytest.approx(ref.relative_residual, rel=1e-5)
    for (A, tt), x in zip(problems(scaled.images, t, mode), fitted(res, mode)):
        xr, *_ = np.linalg.lstsq(A, tt, rcond=None)
        assert ss(A, x, tt) <= ss(A, xr, tt) * (1 + 1e-6)


@pytest.mark.parametrize("p", [-8, 8])
def test_ridge_is_relative_to_the_gram_scale(noisy, p):
    space, target = noisy
    s = 10.0 ** p
    scaled = RenderingSpace(np.asarray(space.images, np.float64) * s, space.names)
    a = fit(space, target, ridge=0.1)
    b = fit(scaled, target, ridge=0.1)
    np.testing.assert_allclose(b.matrices, a.matrices / s, rtol=1e-6)
    assert b.ridge_abs == pytest.approx(a.ridge_abs * s * s, rel=1e-5)


def test_lights_of_very_different_brightness_are_not_dead(noisy):
    """Column scaling: a light 1e-6 as bright as the others is still fitted (DEAD_RTOL is 1e-7)."""
    space, target = noisy
    images = np.asarray(space.images, np.float64).copy()
    k = space.index("fill")
    images[k] *= 1e-6
    sp = RenderingSpace(images, space.names)
    res = fit(sp, target)
    ref = fit(space, target)
    assert res.dead == [] and res.warnings == []
    assert res.weights["fill"] == pytest.approx(ref.weights["fill"] * 1e6, rel=1e-5)
    assert res.condition == pytest.approx(ref.condition, rel=1e-5)


@pytest.mark.parametrize("bounds, nonneg, value", [((1.0, 1.0), False, 1.0),
                                                   ((-2.0, -1.0), True, 0.0),
                                                   ((-0.5, -0.5), False, -0.5)])
def test_a_box_of_one_point_fixes_the_weights(noisy, bounds, nonneg, value):
    space, target = noisy
    res = fit(space, target, bounds=bounds, nonneg=nonneg)
    assert all(v == value for v in res.weights.values())


@pytest.mark.parametrize("kwargs, match", [
    ({"bounds": (2.0, 1.0)}, "LO ≤ HI"),
    ({"bounds": (np.nan, 1.0)}, "numbers"),
    ({"bounds": (np.inf, np.inf)}, "no finite weight"),
    ({"bounds": (-np.inf, -np.inf)}, "no finite weight"),
    ({"ridge": -1.0}, "ridge"),
    ({"ridge": np.nan}, "ridge"),
    ({"ridge": np.inf}, "ridge"),
    ({"mode": "diag"}, "unknown fit mode"),
    ({"robust": "cauchy"}, "unknown robust loss"),
])
def test_bad_solver_arguments(noisy, kwargs, match):
    space, target = noisy
    with pytest.raises(InputError, match=match):
        fit(space, target, **kwargs)
