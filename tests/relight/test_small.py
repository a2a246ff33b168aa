"""The numpy sum of small bases (relight/small.py) equals the compiled kernel to rounding."""
import numpy as np
import pytest

from rendspace_photo import RenderingSpace, relight
from rendspace_photo.relight import resolve_for
from rendspace_photo.relight.kernel import weighted_sum
from rendspace_photo.relight.small import SMALL_VALUES, numpy_weighted_sum

WEIGHTS = {
    "scalar": {"a": 0.5, "b": 2.0, "c": 0.0},
    "per band": {"a": [0.5, 1.0, 2.0], "b": 1.5},
    "kelvin": {"a": {"kelvin": 3200}, "c": -0.25},
    "matrix": {"a": {"matrix": [[1, 0.1, 0], [0, 0.9, 0.1], [0.2, 0, 0.8]]}},
    "to one band": {n: {"matrix": [[0.2, 0.7, 0.1]]} for n in "abc"},
}


@pytest.mark.parametrize("kind", sorted(WEIGHTS))
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_numpy_path_equals_the_kernel(rng, kind, dtype):
    imgs = rng.uniform(0, 1, (3, 20, 30, 3)).astype(dtype)
    imgs[1, :10] = 0                                # empty tiles for the kernel's skipping
    sp = RenderingSpace(imgs, ["a", "b", "c"])
    W = resolve_for(sp, WEIGHTS[kind])
    ref = imgs.astype(np.float64)
    exact = np.einsum("nmc,nhwc->hwm", W, ref)
    got = relight(sp, WEIGHTS[kind])
    assert got.dtype == np.float32 and got.shape == exact.shape
    kern = weighted_sum(imgs, W)
    # float32: each of the N = 3 products and additions rounds once (2⁻²⁴ relative), the
    # weights themselves once more, both paths: 4·N·2⁻²⁴ of the summands' magnitude
    scale = np.einsum("nmc,nhwc->hwm", np.abs(W), ref).max()
    tol = 4 * 3 * 2.0 ** -24 * scale
    np.testing.assert_allclose(got, exact, rtol=0, atol=tol)
    np.testing.assert_allclose(got, kern, rtol=0, atol=tol)


def test_spectral_basis(rng):
    imgs = rng.uniform(0, 1, (2, 8, 8, 5)).astype(np.float16)
    W = rng.normal(0, 1, (2, 5, 5))
    np.testing.assert_allclose(numpy_weighted_sum(imgs, W), weighted_sum(imgs, W),
                               rtol=0, atol=4 * 2 * 2.0 ** -24 * 5 * np.abs(W).sum(axis=0).max())


def test_large_bases_take_the_kernel(rng, monkeypatch):
    """Above SMALL_VALUES relight() runs the compiled kernel (with its tile skipping)."""
    import rendspace_photo.relight as rl

    imgs = rng.uniform(0, 1, (2, 8, 8, 3)).astype(np.float32)
    sp = RenderingSpace(imgs, ["a", "b"])
    monkeypatch.setattr(rl, "SMALL_VALUES", imgs.size - 1)
    relight(sp, {"a": 2.0})
    assert "tile_activity" in sp.derived          # the kernel path keeps the activity map
    monkeypatch.setattr(rl, "SMALL_VALUES", imgs.size)
    sp2 = RenderingSpace(imgs, ["a", "b"])
    relight(sp2, {"a": 2.0})
    assert "tile_activity" not in sp2.derived
    assert SMALL_VALUES > 0
