"""relight/compressed.py: the numpy and the kernel paths give one image; cost with the rank."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo import RenderingSpace, load_space, relight, save_space
from rendspace_photo.io.compressor import compress_space
from rendspace_photo.relight import compressed as rc


@pytest.fixture(scope="module")
def small(tmp_path_factory):
    d = tmp_path_factory.mktemp("c")
    rng = np.random.default_rng(5)
    B = np.tensordot(rng.random((12, 3)), rng.random((3, 96, 64, 3)), 1)
    B += 1e-3 * rng.standard_normal(B.shape)
    space = RenderingSpace(B.astype(np.float32), [f"l{i}" for i in range(12)])
    save_space(space, d / "f.exr")
    compress_space(load_space(d / "f.exr"), d / "c.exr", rank=3, tile_min_pixels=1000)
    return load_space(d / "c.exr")


@pytest.mark.parametrize("weights", [{"l0": 2.0}, {"l1": [1.0, 0.3, 0.2]},
                                     {"l2": {"matrix": [[1, .2, 0], [0, 1, .1], [.3, 0, 1]]}}])
def test_kernel_path_equals_numpy_path(small, weights, monkeypatch):
    ref = relight(small, weights)                       # numpy: a small basis
    monkeypatch.setattr(rc, "SMALL_VALUES", 0)          # the compiled kernel, half as stored
    out = relight(small, weights)
    # both sum k·C = 9 float32 terms per value, in other orders: ≤ 9·2⁻²⁴ of the magnitude
    assert np.allclose(out, ref, rtol=0, atol=9 * 2.0 ** -24 * float(np.abs(ref).max()) * 4)


def test_reads_only_the_components(small, monkeypatch):
    """The relight never reconstructs the N lights: only k components per tile are read."""
    cb = small.compressed
    seen = []
    real = type(cb).read_components

    def spy(self, y0, y1, k, **kw):
        seen.append(k)
        return real(self, y0, y1, k, **kw)

    monkeypatch.setattr(type(cb), "read_components", spy)
    monkeypatch.setattr(type(cb), "read_rows", lambda *a, **k: pytest.fail("reconstructed"))
    relight(small, {})
    assert seen == [int(k) for k in cb.ranks] and max(seen) == 3
