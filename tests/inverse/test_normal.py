"""The right-hand-side kernel and its numpy twin equal the float64 chunked pass for every mode,
band count, dtype."""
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
        for engine in ("kernel", "numpy", "auto"):   # auto: numpy at this size
            b, tt = rhs_pass(mode, B, T, w, engine=engine)
            for p, bb, t in zip(ref, b, tt):
                np.testing.assert_allclose(bb, p.b, rtol=1e-12, atol=1e-12 * np.abs(p.b).max())
                np.testing.assert_allclose(t, p.tt, rtol=1e-12)


@pytest.mark.parametrize("storage", ["float", "half"])
def test_rhs_pass_reads_in_place_and_streams_the_same_sums(tmp_path, rng, storage):
    """Several chunks (the kernels read an in-memory basis in place, at each chunk's offset):
    the same sums and residuals, bit for bit, as the lazy basis's chunks read from the file, and
    the float64 reference to rounding."""
    from rendspace_photo import RenderingSpace, load_space, save_space
    from rendspace_photo.inverse.normal import NUMPY_VALUES, rhs_chunk_pixels

    N, H, W, C = 4, 600, 500, 3
    assert H * W > rhs_chunk_pixels(N)          # more than one chunk
    assert N * H * W * C > NUMPY_VALUES         # the compiled kernels
    B = rng.uniform(0, 1, (N, H, W, C)).astype(np.float32)
    save_space(RenderingSpace(B, [f"l{i}" for i in range(N)]), tmp_path / "s.exr",
               storage=storage)
    lazy = load_space(tmp_path / "s.exr")
    assert lazy.is_lazy
    mem = np.asarray(lazy.images)               # the stored values, in memory
    T = rng.uniform(0, 1, (H, W, C)).astype(np.float32)
    w = rng.random((H, W))
    for mode in ("scalar", "rgb", "matrix"):
        for weights in (None, w):
            b_mem, tt_mem = rhs_pass(mode, mem, T, weights)      # the kernel at this size
            b_lazy, tt_lazy = rhs_pass(mode, lazy.basis, T, weights)
            for x, y in zip(b_mem + tt_mem, b_lazy + tt_lazy):
                np.testing.assert_array_equal(x, y)
            ref = gram_pass(mode, mem, T, weights)
            for p, bb in zip(ref, b_mem):
                np.testing.assert_allclose(bb, p.b, rtol=1e-12)
    from rendspace_photo.inverse.normal import residual_pass

    for W in (rng.uniform(0, 1, (N, C, C)), np.eye(C) * rng.uniform(0, 1, (N, 1, 1))):
        for a, b in zip(residual_pass(mem, W, T, w), residual_pass(lazy.basis, W, T, w)):
            np.testing.assert_array_equal(a, b)


def test_unknown_engine_is_refused(rng):
    from rendspace_photo.errors import InputError

    B = rng.uniform(0, 1, (2, 4, 5, 3)).astype(np.float32)
    with pytest.raises(InputError, match="unknown engine 'gpu'"):
        rhs_pass("scalar", B, B[0], engine="gpu")


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_residual_pass_engines_agree_and_match_float64(rng, dtype):
    """The fitted image and per-pixel residual of both engines against a float64 reference."""
    from rendspace_photo.inverse.normal import residual_pass

    B = rng.uniform(0, 1, (5, 37, 29, 3)).astype(dtype)
    T = rng.uniform(0, 2, (37, 29, 3)).astype(np.float32)
    w = rng.random((37, 29))
    full = rng.uniform(-0.5, 1.5, (5, 3, 3))
    diag = full * np.eye(3)                       # scalar and per-band fits: their own kernel
    for W, engine in [(W, e) for W in (full, diag) for e in ("kernel", "numpy")]:
        ref = np.einsum("nhwc,nmc->hwm", B.astype(np.float64), W)
        rr_ref = np.sum((T - ref) ** 2, axis=2)
        img, rr, tnorm = residual_pass(B, W, T, w, engine=engine)
        assert img.dtype == np.float32
        np.testing.assert_allclose(img, ref, rtol=2 ** -24, atol=1e-30)  # rounded once
        np.testing.assert_allclose(rr, rr_ref, rtol=1e-12, atol=1e-14)
        assert tnorm == pytest.approx(float(np.sum(w * np.sum(T.astype(float) ** 2, axis=2))),
                                      rel=1e-13)


@pytest.mark.parametrize("C,M", [(3, 3), (4, 3), (3, 2)])
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_residual_kernels_match_float64(rng, C, M, dtype):
    """The 3×3 RGB residual kernel (two lights a pass, 32-pixel blocks: an odd light count and a
    partial last block here) and the general (M, C) one, against a float64 reference: the
    image rounded once to float32, the squared residual to float64 rounding of the sums."""
    from rendspace_photo.inverse.kernels import residual_kernel

    N, P = 7, 1000 + 13
    B = rng.uniform(0, 1, (N, P * C)).astype(dtype)
    W = rng.uniform(-0.5, 1.5, (N, M, C))
    T = rng.uniform(0, 2, (P, M)).astype(np.float32)
    img, rr = np.empty((P, M), np.float32), np.empty(P)
    off = 5 * C                                    # a chunk that starts inside the rows
    Tc = T[: P - 5]
    residual_kernel(B.view(np.uint16) if dtype == np.float16 else B, off, W, Tc, img[:P - 5],
                    rr[:P - 5], C, 4)
    ref = np.einsum("npc,nmc->pm", B.astype(np.float64)[:, off:].reshape(N, -1, C), W)
    np.testing.assert_allclose(img[:P - 5], ref, rtol=2 ** -24, atol=1e-30)
    np.testing.assert_allclose(rr[:P - 5], np.sum((Tc - ref) ** 2, axis=1), rtol=1e-12,
                               atol=1e-14)
