"""The right-hand-side kernel equals the float64 chunked pass for every mode, band count, dtype."""
import numpy as np
import pytest

from rendspace_photo.inverse.normal import gram_pass, rhs_pass


@pytest.mark.parametrize("C", [1, 3, 5, 7])
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
@pytest.mark.parametrize("weighted", [False, True])
@pytest.mark.slow
def test_rhs_kernel_matches_reference(rng, C, dtype, weighted):
    B = rng.uniform(-1, 2, (4, 37, 29, C)).astype(dtype)
    T = rng.uniform(-1, 2, (37, 29, C)).astype(np.float32)
    w = rng.random((37, 29)) if weighted else None
    modes = ["scalar", "rgb"] + (["matrix"] if C == 3 else [])
    for mode in modes:
        ref = gram_pass(mode, B, T, w)
        b, tt = rhs_pass(mode, B, T, w)
        for p, bb, t in zip(ref, b, tt):
            np.testing.assert_allclose(bb, p.b, rtol=1e-12, atol=1e-12 * np.abs(p.b).max())
            np.testing.assert_allclose(t, p.tt, rtol=1e-12)
