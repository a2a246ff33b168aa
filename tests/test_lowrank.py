"""The per-tile truncated factorisation (rendspace_photo.lowrank): routes, rank choice, bounds."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo import lowrank
from rendspace_photo.errors import InputError


def _tile(N=20, k=4, rows=32, W=24, C=3, noise=1e-3, seed=0):
    rng = np.random.default_rng(seed)
    comp = rng.random((k, rows, W, C))
    mix = rng.random((N, k))
    return (np.tensordot(mix, comp, 1) + noise * rng.standard_normal((N, rows, W, C)))


def _as_matrix(block):
    return block.reshape(block.shape[0], -1).T        # (P·C, N)


def test_routes_agree_and_rank_meets_the_error():
    block = _tile()
    g = lowrank.factor_tile(block, error=0.01, route="gram")
    s = lowrank.factor_tile(block, error=0.01, route="svd")
    assert g["route"] == "gram" and s["route"] == "svd"
    # singular values from the squared matrix agree to √(N·ε)·σ₁ (the Gram's rounding)
    assert np.allclose(g["sigma"], s["sigma"], atol=1e-6 * s["sigma"][0])
    assert g["rank"] == s["rank"] == 4
    P = np.eye(20)
    for f in (g, s):   # the kept subspaces are one (projectors equal)
        P = f["V"] @ f["V"].T
        assert np.allclose(P, s["V"] @ s["V"].T, atol=1e-8)
    B = _as_matrix(block)
    rel = lambda k: np.sqrt((s["sigma"][k:] ** 2).sum() / (s["sigma"] ** 2).sum())   # noqa: E731
    assert rel(4) <= 0.01 < rel(3)     # the smallest rank meeting the error
    E = B - B @ s["V"] @ s["V"].T
    assert np.isclose(np.linalg.norm(E) / np.linalg.norm(B), rel(4), rtol=1e-9)


def test_gram_route_falls_back_to_the_svd_near_rounding():
    block = _tile(noise=1e-9)     # discarded energy ~1e-18 of the total: below the Gram's noise
    f = lowrank.factor_tile(block, rank=4, route="gram")
    assert f["route"] == "svd"
    assert lowrank.factor_tile(block, rank=4, route="auto")["route"] == "svd"
    assert lowrank.factor_tile(_tile(), rank=4, route="auto")["route"] == "gram"


def test_black_tile_has_rank_zero():
    f = lowrank.factor_tile(np.zeros((5, 32, 8, 3)), error=0.1)
    assert f["rank"] == 0 and f["V"].shape == (5, 0)
    assert lowrank.choose_rank(np.zeros(5), rank=3) == 0


@pytest.mark.parametrize("kw", [{"rank": 0}, {"rank": 21}, {"rank": 2.5}, {"error": 0},
                                {"error": -0.1}, {"error": 1.0}, {"error": float("nan")},
                                {}, {"rank": 2, "error": 0.1}])
def test_bad_targets(kw):
    with pytest.raises(InputError):
        lowrank.check_target(20, **kw)


def _weights(kind, N, C, rng):
    if kind == "scalar":
        return np.einsum("n,mc->nmc", rng.standard_normal(N), np.eye(C))
    if kind == "rgb":
        return np.einsum("nc,mc->nmc", rng.standard_normal((N, C)), np.eye(C))
    return rng.standard_normal((N, 3 if kind == "3x3" else 2, C))   # 3×3, or M×N spectral


@pytest.mark.parametrize("kind,C", [("scalar", 3), ("rgb", 3), ("3x3", 3), ("mxn", 5)])
def test_weight_error_bounds_the_actual_error(kind, C):
    rng = np.random.default_rng(1)
    N, k = 16, 3
    block = _tile(N=N, k=k, C=C, noise=1e-2)
    f = lowrank.factor_tile(block, rank=k)
    V = f["V"]
    U = np.tensordot(V.T, block, 1).astype(np.float32)
    resid, rfro, _ = lowrank.residual_norms(block, U, V)
    bound = lowrank.spectral_bound(f["sigma"], k, f["route"], rfro)
    assert f["sigma"][k] <= bound <= rfro
    for _ in range(20):
        W = _weights(kind, N, C, rng)
        full = np.einsum("nmc,nrwc->rwm", W, block)
        approx = lowrank.tile_sum(U, lowrank.project_weights(V, W)).astype(np.float64)
        actual = np.sqrt(((full - approx) ** 2).sum(axis=(0, 1)))
        assert np.all(actual <= lowrank.weight_error(W, bound, resid) * (1 + 1e-6))
        # the approximate output's norm from the components' Gram, no pixels
        norm2 = lowrank.output_norm2(lowrank.project_weights(V, W), lowrank.tile_gram(U))
        assert np.allclose(norm2, (approx ** 2).sum(axis=(0, 1)), rtol=1e-5)


def test_one_light_bound_is_its_residual():
    """A one-hot weight's error is exactly bounded by that light's residual column."""
    block = _tile(N=8, k=2, noise=1e-2)
    f = lowrank.factor_tile(block, rank=2)
    U = np.tensordot(f["V"].T, block, 1).astype(np.float32)
    resid, rfro, _ = lowrank.residual_norms(block, U, f["V"])
    W = np.zeros((8, 3, 3))
    W[5] = np.eye(3)
    bound = lowrank.weight_error(W, lowrank.spectral_bound(f["sigma"], 2, f["route"], rfro),
                                 resid)
    assert np.allclose(bound, resid[5], rtol=1e-12)


def test_compressed_cross_gram_is_the_reconstructions():
    rng = np.random.default_rng(2)
    Vs, Gs, recs = [], [], []
    for t in range(3):
        block = _tile(N=6, k=2, rows=32, W=8, seed=t)
        f = lowrank.factor_tile(block, rank=1 + t % 2)
        U = np.tensordot(f["V"].T, block, 1).astype(np.float32)
        Vs.append(f["V"])
        Gs.append(lowrank.tile_gram(U))
        recs.append(lowrank.reconstruct(U, f["V"]).astype(np.float64))
    rec = np.concatenate(recs, axis=1)                           # (N, rows, W, C)
    A = rec.reshape(6, -1, 3).transpose(1, 0, 2).reshape(-1, 18)  # column n·C + c
    F = lowrank.compressed_cross_gram(Vs, Gs, 3)
    assert np.allclose(F, A.T @ A, rtol=1e-5, atol=1e-6 * np.abs(F).max())
    assert rng is not None


def test_tile_rows_are_whole_chunks():
    assert lowrank.tile_rows(1000, 3000) == 32
    assert lowrank.tile_rows(1000, 320) == 128
    assert lowrank.tile_rows(50, 64) == 50       # the whole image when it is smaller


@pytest.mark.parametrize("route,noise", [("gram", 1e-3), ("svd", 1e-3), ("auto", 1e-9)])
def test_chunked_factorisation_equals_the_whole_tile(route, noise):
    """factor_rows in chunks of 5 rows (a chunked Gram, or the SVD of a chunked QR's R; the
    ``auto`` case falls back to it) against the whole tile: eigenvalues of the two Grams differ
    by at most ‖E‖₂ ≤ P·C·ε₆₄·‖B‖²_F (the summation order, Weyl), the QR route's singular values
    by its backward error, a few (P·C + N)·N·ε₆₄·‖B‖_F; the kept subspaces by ‖E‖ / gap
    (Davis–Kahan on the Gram, Wedin on the SVD)."""
    block = _tile(noise=noise)
    B = _as_matrix(block)
    PC, N = B.shape
    whole = lowrank.factor_tile(block, rank=4, route=route)
    parts = lowrank.factor_rows(lambda a, b: block[:, a:b], 0, block.shape[1], 5, rank=4,
                                route=route)
    assert whole["route"] == parts["route"] == ("gram" if route == "gram" else "svd")
    eps = np.finfo(np.float64).eps
    fro2 = float((B ** 2).sum())
    s1, s2 = whole["sigma"], parts["sigma"]
    P1, P2 = whole["V"] @ whole["V"].T, parts["V"] @ parts["V"].T
    if whole["route"] == "gram":
        dlam = PC * eps * fro2
        assert np.all(np.abs(s1 ** 2 - s2 ** 2) <= dlam)
        assert np.linalg.norm(P1 - P2, 2) <= 2 * dlam / (s1[3] ** 2 - s1[4] ** 2)
    else:                              # Wedin: sin θ ≤ ‖ΔB‖ / (σ_k − σ_{k+1})
        ds = 10 * (PC + N) * N * eps * np.sqrt(fro2)
        assert np.all(np.abs(s1 - s2) <= ds)
        assert np.linalg.norm(P1 - P2, 2) <= 2 * ds / (s1[3] - s1[4])
    assert whole["rank"] == parts["rank"] == 4


def test_chunked_components_equal_the_whole_tile():
    block = _tile()
    V = lowrank.factor_tile(block, rank=4)["V"]
    store = np.float32
    U1, r1, f1, b1 = lowrank.tile_components(lambda a, b: block[:, a:b], 0, 32, None, V,
                                             lambda x: x.astype(store))
    U2, r2, f2, b2 = lowrank.tile_components(lambda a, b: block[:, a:b], 0, 32, 3, V,
                                             lambda x: x.astype(store))
    assert np.allclose(U1, U2, rtol=2 ** -23, atol=0)      # a float32 rounding at most
    assert np.allclose(r1, r2, rtol=1e-12) and np.isclose(f1, f2, rtol=1e-12)
    assert np.isclose(b1, b2, rtol=1e-12)
    ref = lowrank.residual_norms(block, U1, V)
    assert np.allclose(r1, ref[0], rtol=1e-12) and np.isclose(b1, ref[2], rtol=1e-12)
