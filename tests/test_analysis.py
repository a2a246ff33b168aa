"""Basis analysis: Gram matrix, rank and conditioning, dead lights, near-duplicates."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo import RenderingSpace
from rendspace_photo.analysis import DEAD_TOLERANCE, DUPLICATE_COSINE, gram_matrix, space_report

H, W, C = 8, 12, 3


def space(images, names=None, **kw):
    images = np.asarray(images)
    if images.dtype != np.float16:
        images = images.astype(np.float32)
    names = names or [f"l{i}" for i in range(len(images))]
    return RenderingSpace(images, names, **kw)


def with_cosine(a, c, rng):
    """An image whose cosine similarity with ``a`` is ``c`` (same norm)."""
    a = a.astype(np.float64).ravel()
    u = rng.normal(size=a.size)
    u -= (u @ a) / (a @ a) * a
    u *= np.linalg.norm(a) / np.linalg.norm(u)
    return (c * a + np.sqrt(1 - c * c) * u).reshape(H, W, C)


def cosine(x, y):
    x, y = np.asarray(x, np.float64).ravel(), np.asarray(y, np.float64).ravel()
    return x @ y / np.linalg.norm(x) / np.linalg.norm(y)


# --- Gram matrix -----------------------------------------------------------------------------
@pytest.mark.parametrize("chunk", [1 << 18, 100, 7])
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_gram_matrix_equals_float64_numpy(rng, chunk, dtype):
    imgs = rng.normal(0, 2, (5, H, W, C)).astype(dtype)
    X = imgs.reshape(5, -1).astype(np.float64)
    G = gram_matrix(imgs, chunk_values=chunk)
    assert G.dtype == np.float64 and G.shape == (5, 5)
    np.testing.assert_allclose(G, X @ X.T, rtol=1e-12, atol=1e-9)
    np.testing.assert_array_equal(G, G.T)


def test_gram_matrix_of_large_values_does_not_overflow():
    imgs = np.full((2, H, W, C), 6e4, np.float16)  # float16 products would overflow
    G = gram_matrix(imgs)
    assert np.all(np.isfinite(G))
    assert G[0, 0] == pytest.approx(H * W * C * float(np.float16(6e4)) ** 2)


# --- rank and condition ----------------------------------------------------------------------
def test_orthogonal_lights_condition_one(rng):
    imgs = np.zeros((4, H, W, C), np.float32)
    for i in range(4):  # disjoint supports: exactly orthogonal, different energies
        imgs[i, 2 * i:2 * i + 2] = rng.uniform(0.1, 10.0 ** i, (2, W, C))
    rep = space_report(space(imgs))
    assert rep["rank"] == 4
    assert rep["condition"] == pytest.approx(1.0, abs=1e-9)  # column-scaled: energy does not matter
    assert rep["near_duplicates"] == [] and rep["dead"] == []


def test_condition_matches_numpy(rng):
    imgs = rng.uniform(0, 1, (4, H, W, C)).astype(np.float32)
    X = imgs.reshape(4, -1).astype(np.float64).T
    X /= np.linalg.norm(X, axis=0)
    rep = space_report(space(imgs))
    assert rep["rank"] == 4
    assert rep["condition"] == pytest.approx(np.linalg.cond(X), rel=1e-6)


def test_exact_duplicate_is_rank_deficient_and_reported(rng):
    a = rng.uniform(0.1, 1, (H, W, C)).astype(np.float32)
    b = rng.uniform(0.1, 1, (H, W, C)).astype(np.float32)
    rep = space_report(space([a, b, 2 * a], ["a", "b", "twice_a"]))
    assert rep["rank"] == 2
    assert rep["condition"] > 1e6  # inf or numerically huge
    assert [(d["a"], d["b"]) for d in rep["near_duplicates"]] == [("a", "twice_a")]
    assert rep["near_duplicates"][0]["cosine"] == pytest.approx(1.0, abs=1e-12)


def test_near_duplicate_threshold(rng):
    a = rng.uniform(0.1, 1, (H, W, C))
    near = with_cosine(a, 0.9995, rng)
    far = with_cosine(a, 0.998, rng)
    assert cosine(near, a) == pytest.approx(0.9995, abs=1e-9)
    rep = space_report(space([a, near, far], ["a", "near", "far"]))
    pairs = {(d["a"], d["b"]): d["cosine"] for d in rep["near_duplicates"]}
    assert ("a", "near") in pairs and ("a", "far") not in pairs
    assert pairs[("a", "near")] == pytest.approx(0.9995, abs=1e-6)
    assert DUPLICATE_COSINE == 0.999
    assert rep["rank"] == 3 and np.isfinite(rep["condition"])
    # the threshold is a parameter
    loose = space_report(space([a, near, far], ["a", "near", "far"]), duplicate_cosine=0.99)
    assert len(loose["near_duplicates"]) == 3


# --- dead lights -----------------------------------------------------------------------------
def test_dead_lights(rng):
    a = rng.uniform(0.1, 1, (H, W, C)).astype(np.float32)
    b = rng.uniform(0.1, 1, (H, W, C)).astype(np.float32)
    zero = np.zeros((H, W, C), np.float32)
    faint = np.full((H, W, C), 1e-9, np.float32)   # 1e-9 of the max: below DEAD_TOLERANCE
    dim = np.full((H, W, C), 1e-5, np.float32)     # dim, but alive
    assert DEAD_TOLERANCE == 1e-7
    rep = space_report(space([a, zero, b, faint, dim], ["a", "zero", "b", "faint", "dim"]))
    assert rep["dead"] == ["zero", "faint"]
    assert [li["dead"] for li in rep["lights"]] == [False, True, False, True, False]
    assert rep["rank"] == 3  # of the live lights a, b, dim
    assert np.isfinite(rep["condition"])
    assert all(d["a"] not in ("zero", "faint") for d in rep["near_duplicates"])


def test_all_dead():
    rep = space_report(space(np.zeros((2, H, W, C))))
    assert rep["dead"] == ["l0", "l1"]
    assert rep["rank"] == 0 and rep["condition"] == float("inf")
    assert rep["near_duplicates"] == []


# --- per-light facts and the report ----------------------------------------------------------
def test_per_light_statistics(rng):
    imgs = rng.uniform(0, 1, (3, H, W, C)).astype(np.float32)
    imgs[1] *= 3
    sp = space(imgs, ["key", "fill", "amb"], kinds=["light", "light", "ambient"])
    rep = space_report(sp)
    assert rep["n_lights"] == 3 and (rep["width"], rep["height"]) == (W, H)
    assert rep["bands"] == ["R", "G", "B"] and rep["linear"] is True
    assert rep["storage"] == "float" and rep["colour_space"] == "linear-srgb"
    sums = imgs.reshape(3, -1, C).astype(np.float64).mean(axis=1).sum(axis=1)
    for n, li in enumerate(rep["lights"]):
        assert li["name"] == sp.names[n] and li["kind"] == sp.kinds[n]
        np.testing.assert_allclose(li["mean"], imgs[n].reshape(-1, C).mean(axis=0), rtol=1e-6)
        assert li["max"] == pytest.approx(float(imgs[n].max()))
        assert li["energy_share"] == pytest.approx(sums[n] / sums.sum(), rel=1e-9)
    assert sum(li["energy_share"] for li in rep["lights"]) == pytest.approx(1.0)
    json.dumps(rep)  # serialisable


def test_report_on_half_space(rng):
    imgs = rng.uniform(0.1, 1, (3, H, W, C)).astype(np.float16)
    rep = space_report(space(imgs))
    assert rep["storage"] == "half" and rep["rank"] == 3


@pytest.mark.parametrize("chunk", [1 << 14, 100, 7])
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_cross_gram_and_band_energy_equal_float64_numpy(rng, chunk, dtype):
    """The numpy passes of rendspace_photo.gram (no compiled kernel) against one float64 product."""
    from rendspace_photo.gram import band_energy, cross_gram

    imgs = rng.normal(0, 2, (4, H, W, C)).astype(dtype)
    A = imgs.astype(np.float64).transpose(1, 2, 0, 3).reshape(H * W, 4 * C)   # column n·C + c
    F = cross_gram(imgs, chunk_pixels=chunk)
    np.testing.assert_allclose(F, A.T @ A, rtol=1e-12, atol=1e-9)
    np.testing.assert_allclose(band_energy(imgs, chunk_pixels=chunk).ravel(), np.diag(A.T @ A),
                               rtol=1e-12)
