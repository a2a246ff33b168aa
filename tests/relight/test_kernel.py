"""The weighted-sum kernel against a float64 numpy reference, for every path and edge."""
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from rendspace_photo.errors import ShapeError
from rendspace_photo.relight.kernel import tile_activity, tile_layout, weighted_sum

RTOL = 1e-5


def reference(B, W):
    return np.einsum("nhwc,nmc->hwm", B.astype(np.float64), np.asarray(W, np.float64))


def rel_err(a, ref):
    return float(np.max(np.abs(a - ref)) / max(np.max(np.abs(ref)), 1e-300))


def diag(w):
    return np.stack([np.diag(x) for x in np.atleast_2d(w)])


@pytest.mark.parametrize("scalar", [False, True], ids=["per-band", "scalar"])
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
@pytest.mark.parametrize("shape", [(5, 37, 53, 3), (16, 64, 96, 3), (1, 1, 1, 3), (3, 7, 11, 1),
                                   (4, 9, 13, 7), (7, 50, 70, 3)])
@pytest.mark.slow
def test_per_band_weights_match_float64(rng, dtype, shape, scalar):
    """Scalar, RGB and general per-band kernels, with tails and light counts not a multiple of 4."""
    N, H, W, C = shape
    B = (rng.standard_normal(shape) * 3).astype(dtype)
    w = rng.uniform(-2, 2, (N, 1 if scalar else C)) * np.ones((1, C))
    out = weighted_sum(B, diag(w))
    assert out.dtype == np.float32 and out.shape == (H, W, C)
    assert rel_err(out, reference(B, diag(w))) < RTOL


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
@pytest.mark.parametrize("M", [3, 1, 4])
@pytest.mark.slow
def test_matrix_weights_match_float64(rng, dtype, M):
    N, H, W, C = 6, 33, 41, 3
    B = rng.random((N, H, W, C)).astype(dtype)
    Wt = rng.uniform(-1, 1, (N, M, C))
    out = weighted_sum(B, Wt)
    assert out.shape == (H, W, M)
    assert rel_err(out, reference(B, Wt)) < RTOL


def test_spectral_to_rgb(rng):
    """N-band basis to M-band output with M×N matrices (paper §5.3)."""
    B = rng.random((4, 20, 30, 31)).astype(np.float32)
    Wt = rng.random((4, 3, 31))
    assert rel_err(weighted_sum(B, Wt), reference(B, Wt)) < RTOL


def test_tile_skipping_changes_nothing_but_rounding(rng):
    N, H, W, C = 5, 70, 90, 3
    B = rng.random((N, H, W, C)).astype(np.float32)
    B[1, :40] = 0.0          # a light that is dark over most tiles
    B[2] = 0.0               # a dead light
    B[3, :, :, :] *= -0.0    # signed zeros count as zero
    act = tile_activity(B)
    assert not act[2].any() and not act[3].any() and act[1].any() and not act[1].all()
    w = rng.uniform(-1, 1, (N, C))
    for Wt in (diag(w), diag(w[:, :1] * np.ones((1, C))), rng.uniform(-1, 1, (N, 3, C))):
        a = weighted_sum(B, Wt, activity=act)
        b = weighted_sum(B, Wt)
        ref = reference(B, Wt)
        assert rel_err(a, ref) < RTOL and rel_err(b, ref) < RTOL
        np.testing.assert_allclose(a, b, rtol=0, atol=RTOL * np.abs(ref).max())


def test_zero_weights_and_all_zero_output(rng):
    B = rng.random((3, 10, 10, 3)).astype(np.float32)
    out = weighted_sum(B, np.zeros((3, 3, 3)))
    assert np.all(out == 0)


def test_negative_weight_removes_a_light(rng):
    B = rng.random((2, 16, 16, 3)).astype(np.float32)
    both = B[0] + B[1]
    space = np.stack([both, B[1]])
    out = weighted_sum(space, diag([[1, 1, 1], [-1, -1, -1]]))
    np.testing.assert_allclose(out, B[0], rtol=0, atol=1e-6)


def test_half_conversion_covers_subnormals_and_large_values():
    vals = np.array([0.0, -0.0, 6e-8, 2.0 ** -24, 2.0 ** -14, 1.0, -3.5, 65504.0, -65504.0],
                    np.float16)
    B = np.broadcast_to(vals[None, None, :, None], (1, 1, vals.size, 3)).astype(np.float16)
    out = weighted_sum(np.ascontiguousarray(B), diag([[1, 1, 1]]))
    np.testing.assert_array_equal(out[0, :, 0], vals.astype(np.float32))


def test_output_buffer_and_bad_shapes(rng):
    B = rng.random((2, 5, 6, 3)).astype(np.float32)
    out = np.empty((5, 6, 3), np.float32)
    res = weighted_sum(B, diag(np.ones((2, 3))), out=out)
    assert res is out
    with pytest.raises(ShapeError):
        weighted_sum(B, np.ones((3, 3, 3)))
    with pytest.raises(ShapeError):
        weighted_sum(B, np.full((2, 3, 3), np.nan))
    with pytest.raises(ShapeError):
        weighted_sum(B.astype(np.float64), diag(np.ones((2, 3))))
    with pytest.raises(ShapeError):
        weighted_sum(B, diag(np.ones((2, 3))), out=np.empty((5, 6, 3), np.float64))
    with pytest.raises(ShapeError):
        weighted_sum(B, diag(np.ones((2, 3))), activity=np.ones((2, 99), bool))


def test_tile_layout_is_consistent():
    for C in (1, 3, 4, 7, 31):
        tile, n = tile_layout(C, 10_000_000)
        assert tile % C == 0 and tile % 96 == 0 and tile >= 2048 * C
        assert n * tile >= 10_000_000 > (n - 1) * tile


def test_magnitudes_1e_minus8_to_1e8(rng):
    B = rng.random((3, 12, 12, 3)).astype(np.float32)
    B[0] *= 1e-8
    B[1] *= 1e8
    Wt = diag(rng.uniform(0.5, 2, (3, 3)))
    out = weighted_sum(B, Wt)
    assert np.all(np.isfinite(out))
    assert rel_err(out, reference(B, Wt)) < RTOL


@settings(max_examples=25, deadline=None)
@given(n=st.integers(1, 9), h=st.integers(1, 40), w=st.integers(1, 40),
       c=st.sampled_from([1, 3, 5]),
       kind=st.sampled_from(["scalar", "per-band", "matrix"]), half=st.booleans(),
       seed=st.integers(0, 2**31 - 1))
def test_random_shapes_property(n, h, w, c, kind, half, seed):
    r = np.random.default_rng(seed)
    B = r.uniform(-4, 4, (n, h, w, c)).astype(np.float16 if half else np.float32)
    if kind == "matrix":
        Wt = r.uniform(-2, 2, (n, c, c))
    else:
        Wt = diag(r.uniform(-2, 2, (n, 1 if kind == "scalar" else c)) * np.ones((1, c)))
    act = tile_activity(B) if r.random() < 0.5 else None
    ref = reference(B, Wt)
    scale = np.abs(B.astype(np.float64)).max() * np.abs(Wt).sum(axis=(0, 2)).max()
    assert np.max(np.abs(weighted_sum(B, Wt, activity=act) - ref)) <= RTOL * max(scale, 1e-30)


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_tile_activity_against_a_full_scan(rng, dtype):
    """Tiles dark at both ends but lit inside, lit only at one end, signed zeros, a short tail."""
    N, H, W, C = 4, 101, 77, 3
    B = np.zeros((N, H, W, C), dtype)
    flat = B.reshape(N, -1)
    tile, n_tiles = tile_layout(C, flat.shape[1])
    assert n_tiles == 4 and flat.shape[1] % tile      # the last tile is short
    flat[0] = rng.random(flat.shape[1])                  # lit everywhere
    flat[1, tile + tile // 2] = 1.0                      # one value inside tile 1
    flat[1, 3 * tile - 1] = 2.0                          # the last value of tile 2
    flat[2, ::7] = -0.0                                  # signed zeros only
    flat[3, -1] = 0.5                                    # the last value of the short tail tile
    full = np.array([[np.any(flat[n, t * tile:(t + 1) * tile] != 0) for t in range(n_tiles)]
                     for n in range(N)])
    act = tile_activity(B)
    np.testing.assert_array_equal(act, full)
    assert act[1].sum() == 2 and not act[2].any() and act[3, -1] and act[3].sum() == 1


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
@pytest.mark.parametrize("kind", ["scalar", "rgb", "diag4", "matrix3"])
def test_many_lights_in_groups_equal_one_sweep(rng, dtype, kind):
    """More lights than a group (37 = 4 groups of 8 and 5), some dark in some tiles: the
    grouped sweep gives the sums of one sweep of every light, bit for bit, and the float64
    reference within N · 2⁻²⁴ of the output's magnitude."""
    from rendspace_photo.relight import kernel as K

    N, H, W = 37, 50, 70
    C = 4 if kind == "diag4" else 3
    B = rng.uniform(0.1, 2.0, (N, H, W, C)).astype(dtype)
    B[5, :30] = 0.0           # dark over the first tile
    B[20, 25:] = 0.0          # dark over the last
    act = tile_activity(B)
    assert act.shape[1] > 1 and not act.all()
    flat = K._as_kernel_input(B)
    tile, _ = tile_layout(C, flat.shape[1])
    w = rng.uniform(-0.5, 1.5, (N, 9 if kind == "matrix3" else C)).astype(np.float32)
    if kind == "scalar":
        Wt = np.stack([np.eye(C) * x for x in w[:, 0]])
        run = lambda g, o: K._scalar_kernel(flat, np.ascontiguousarray(w[:, 0]), act, tile, g, o)  # noqa: E731,E501
    elif kind == "rgb":
        Wt = diag(w)
        wd = K.diagonal_weights(w)
        run = lambda g, o: K._rgb3_kernel(flat, wd, 1, act, tile, g, o, 0)  # noqa: E731
    elif kind == "diag4":
        Wt = diag(w)
        wrep = np.ascontiguousarray(np.tile(w, (1, -(-(K._BLOCK + C) // C))))
        run = lambda g, o: K._diag_kernel(flat, wrep, act, C, tile, g, o)  # noqa: E731
    else:
        Wt = w.reshape(N, 3, 3).astype(np.float64)
        wrot = K.rotated_weights(w)
        run = lambda g, o: K._rgb3_kernel(flat, wrot, 3, act, tile, g, o, 1)  # noqa: E731
    grouped = np.full(flat.shape[1], np.nan, np.float32)
    one = np.full(flat.shape[1], np.nan, np.float32)
    run(K._GROUP, grouped)
    run(N, one)
    np.testing.assert_array_equal(grouped, one)
    ref = reference(B, Wt)
    assert rel_err(weighted_sum(B, Wt, activity=act), ref) < N * 2.0 ** -24
    np.testing.assert_array_equal(weighted_sum(B, Wt, activity=act).reshape(-1), grouped)


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
@pytest.mark.parametrize("N", [1, 5, 8, 19])
def test_rotated_3x3_routes_every_band_pair(rng, dtype, N):
    """The 3×3 kernel's rotated accumulators (relight/_rot3.py): each of the nine (out, in)
    band pairs alone lands where it should, at every pixel of a run of 8 and of the per-value
    tail; a tile where every light is dark is written as zeros; groups smaller and larger than
    the light count give the same sums bit for bit; a general matrix matches float64 within
    the float32 bound of its 3N products, and diagonal weights (one rotation) within N's."""
    from rendspace_photo.relight import kernel as K

    H, W = 37, 61                    # 2257 px: two tiles, the second ending in a 1-pixel tail
    B = rng.uniform(0.1, 2.0, (N, H, W, 3)).astype(dtype)
    flat = K._as_kernel_input(B)
    tile, n_tiles = tile_layout(3, flat.shape[1])
    assert n_tiles == 2 and (flat.shape[1] - tile) % 24 == 3
    every = np.ones((N, n_tiles), np.bool_)
    for r in range(3):
        for c in range(3):
            Wt = np.zeros((N, 3, 3))
            Wt[:, r, c] = rng.uniform(0.5, 1.5, N).astype(np.float32)   # held as float32
            want = np.zeros((H, W, 3))
            want[..., r] = np.einsum("n,nhw->hw", Wt[:, r, c], B[..., c].astype(np.float64))
            o = np.full(flat.shape[1], np.nan, np.float32)   # the 3×3 loop, diagonal or not
            K._rgb3_kernel(flat, K.rotated_weights(Wt.reshape(N, 9)), 3, every, tile, K._GROUP, o,
                           int(r == c))   # streamed stores on the diagonal pairs, cached off it
            for out in (o.reshape(H, W, 3), weighted_sum(B, Wt)):
                assert rel_err(out, want) < N * 2.0 ** -24, (r, c)
    act = np.ones((N, n_tiles), np.bool_)
    act[:, 0] = False                                    # every light dark over tile 0
    Wt = rng.uniform(-1, 1, (N, 3, 3)).astype(np.float32).astype(np.float64)
    d = rng.uniform(-1, 1, (N, 3)).astype(np.float32)
    for nrot, w, Wref in ((3, K.rotated_weights(Wt.reshape(N, 9)), Wt),
                          (1, K.diagonal_weights(d), diag(d.astype(np.float64)))):
        assert w.ctypes.data % 64 == 0
        runs = []
        for group in (1, 3, K._GROUP, N):
            for stream in (0, 1):
                o = np.full(flat.shape[1], np.nan, np.float32)
                K._rgb3_kernel(flat, w, nrot, act, tile, group, o, stream)
                runs.append(o)
        for o in runs[1:]:
            np.testing.assert_array_equal(o, runs[0])
        assert not runs[0][:tile].any()
        ref = reference(B, Wref).reshape(-1)[tile:]
        # a float32 sum of nrot · N products: within that many 2⁻²⁴ of their magnitudes' sum
        mag = reference(np.abs(B), np.abs(Wref)).reshape(-1)[tile:]
        assert np.all(np.abs(runs[0][tile:] - ref) <= nrot * N * 2.0 ** -24 * mag)
    some = np.ones((N, n_tiles), np.bool_)
    some[K._GROUP:, 0] = False           # tile 0: ≤ 8 lights (one group), tile 1: all of them
    B.reshape(N, -1)[K._GROUP:, :tile] = 0                  # and those lights dark over tile 0
    Wt = rng.uniform(-1, 1, (N, 3, 3)).astype(np.float32)
    mag = reference(np.abs(B), np.abs(Wt))
    assert np.all(np.abs(weighted_sum(B, Wt, activity=some) - reference(B, Wt))
                  <= 3 * N * 2.0 ** -24 * mag)


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
@pytest.mark.parametrize("shape", [(3, 1, 1), (2, 1, 7), (9, 2, 5)])
def test_rgb_run_loop_on_images_shorter_than_a_run(rng, dtype, shape):
    """Images of fewer than 8 pixels (or not a whole number of runs) go through the tail only:
    3×3 and RGB weights against float64."""
    N, H, W = shape
    B = rng.uniform(0.1, 2.0, (N, H, W, 3)).astype(dtype)
    for Wt in (rng.uniform(-1, 1, (N, 3, 3)).astype(np.float32),
               diag(rng.uniform(-1, 1, (N, 3)).astype(np.float32))):
        mag = reference(np.abs(B), np.abs(Wt))
        assert np.all(np.abs(weighted_sum(B, Wt) - reference(B, Wt)) <= 3 * N * 2.0 ** -24 * mag)


def test_rgb_run_loop_refuses_what_its_pointers_cannot_trust(rng):
    """The run loop reads and writes through raw pointers: a short weight row, a short output,
    a tile that is not a whole number of runs or an activity map of another shape is refused
    before any of it is touched."""
    from rendspace_photo.relight import kernel as K

    N, L = 4, 3 * 3000
    flat = K._as_kernel_input(rng.uniform(0, 1, (N, 1, 3000, 3)).astype(np.float32))
    tile, n_tiles = tile_layout(3, L)
    act = np.ones((N, n_tiles), np.bool_)
    wrot = K.rotated_weights(rng.uniform(-1, 1, (N, 9)))
    out = np.zeros(L, np.float32)
    K._rgb3_kernel(flat, wrot, 3, act, tile, K._GROUP, out, 1)       # consistent: runs
    for args in ((flat, wrot[:-1], 3, act, tile, K._GROUP, out),
                 (flat, wrot, 3, act, tile, K._GROUP, out[:-3]),
                 (flat, wrot, 3, act, tile + 12, K._GROUP, out),
                 (flat, wrot, 3, act[:, :-1], tile, K._GROUP, out),
                 (flat, wrot, 3, act[:-1], tile, K._GROUP, out),
                 (flat, wrot, 2, act, tile, K._GROUP, out),
                 (flat, wrot, 3, act, tile, 0, out)):
        with pytest.raises(ValueError, match="inconsistent"):
            K._rgb3_kernel(*args, 1)


def _at(n: int, offset: int) -> np.ndarray:
    """``n`` float32 of NaN starting ``offset`` values past a 64-byte boundary."""
    buf = np.full(n + 32, np.nan, np.float32)
    start = (-(buf.ctypes.data // 4)) % 16 + offset
    return buf[start:start + n]


@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_streamed_stores_write_what_cached_ones_do(rng, dtype):
    """Outputs larger than the caches are written with non-temporal stores (relight/_rot3.py):
    the same values, bit for bit, as ordinary stores, for 3×3 and RGB weights, on outputs 16-
    and 32-byte aligned (streamed) and 4-byte aligned (ordinary stores: the streamed ones would
    fault); ``weighted_sum`` streams an output of :data:`STREAM_VALUES` values; on x86-64 the
    run loop holds ``vmovntps`` and ``sfence``."""
    import platform

    import numba as nb

    from rendspace_photo.relight import _rot3
    from rendspace_photo.relight import kernel as K

    N, H, W = 3, 350, 2000          # 2.1 M values: just above STREAM_VALUES
    B = rng.uniform(0.1, 2.0, (N, H, W, 3)).astype(dtype)
    flat = K._as_kernel_input(B)
    assert flat.shape[1] >= _rot3.STREAM_VALUES
    tile, n_tiles = tile_layout(3, flat.shape[1])
    act = np.ones((N, n_tiles), np.bool_)
    Wt = rng.uniform(-1, 1, (N, 3, 3)).astype(np.float32)
    d = rng.uniform(-1, 1, (N, 3)).astype(np.float32)
    for nrot, w, Wref in ((3, K.rotated_weights(Wt.reshape(N, 9)), Wt),
                          (1, K.diagonal_weights(d), diag(d))):
        cached = _at(flat.shape[1], 0)
        K._rgb3_kernel(flat, w, nrot, act, tile, K._GROUP, cached, 0)
        for offset in (0, 4, 1):
            o = _at(flat.shape[1], offset)
            K._rgb3_kernel(flat, w, nrot, act, tile, K._GROUP, o, 1)
            np.testing.assert_array_equal(o, cached)
        np.testing.assert_array_equal(weighted_sum(B, Wref).reshape(-1), cached)
        mag = reference(np.abs(B), np.abs(Wref)).reshape(-1)
        err = np.abs(cached - reference(B, Wref).reshape(-1))
        assert np.all(err <= nrot * N * 2.0 ** -24 * mag)
    if platform.machine().lower() not in ("x86_64", "amd64"):
        return

    @nb.njit(cache=False)
    def loop(B1, L, idx, w, U, out):
        _rot3.rot3_chunks(B1, L, idx, 0, idx.size, 0, 1, w, U, 1, 1, 1, out)

    loop(flat.reshape(-1), flat.shape[1], np.arange(N), K.rotated_weights(Wt.reshape(N, 9)),
         np.empty(0, np.float32), _at(24, 0))
    asm = "".join(loop.inspect_asm().values())
    assert "movntps" in asm and "sfence" in asm


def test_weight_form_is_what_the_numpy_checks_say(rng):
    """The one-pass weight classification (finite, lit lights, diagonal and scalar in float32)
    agrees with its numpy definition on matrices built to sit on each boundary: off-diagonal
    entries that round to zero in float32 (diagonal) or not, diagonals equal only in float32,
    dark lights, a NaN or an infinity anywhere, M ≠ C."""
    from rendspace_photo.relight import kernel as K

    def numpy_form(Wt):
        if not np.isfinite(Wt).all():
            return -1, None
        N, M, C = Wt.shape
        live = Wt.reshape(N, -1).any(axis=1)
        W32 = Wt.astype(np.float32)
        diagonal = scalar = False
        if M == C:
            d = W32.reshape(N, C * C)[:, ::C + 1]
            diagonal = np.count_nonzero(W32) == np.count_nonzero(d)
            scalar = diagonal and bool((d == d[:, :1]).all())
        return (K._DIAGONAL * diagonal + K._SCALAR * scalar + K._ALL_LIT * bool(live.all()),
                live)

    cases = []
    for N, M, C in ((5, 3, 3), (4, 4, 4), (3, 3, 31), (2, 1, 1)):
        base = rng.uniform(0.5, 2, (N, M, C))
        diag = np.zeros((N, M, C))
        for i in range(min(M, C)):
            diag[:, i, i] = base[:, i, i]
        scalar = np.zeros((N, M, C))
        for i in range(min(M, C)):
            scalar[:, i, i] = base[:, 0, 0]
        cases += [base, diag, scalar]
        if N and M == C and M > 1:
            tiny = scalar.copy()
            tiny[0, 0, 1] = 1e-50                 # zero in float32: still diagonal
            near = scalar.copy()
            near[-1, 1, 1] = near[-1, 0, 0] * (1 + 1e-12)   # equal in float32: still scalar
            off = scalar.copy()
            off[-1, 1, 0] = 1e-3
            dark = scalar.copy()
            dark[0] = 0.0
            cases += [tiny, near, off, dark]
        if N:
            for bad in (np.nan, np.inf, -np.inf):
                b = base.copy()
                b[-1, -1, -1] = bad
                cases.append(b)
    for Wt in cases:
        live = np.ones(Wt.shape[0], np.bool_)
        form = K._weight_form(np.ascontiguousarray(Wt), live)
        want, want_live = numpy_form(Wt)
        assert form == want, Wt.shape
        if want >= 0:
            np.testing.assert_array_equal(live, want_live)
