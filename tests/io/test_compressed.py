"""The compressed space file (io/compressed.py): format, reading, relight within the bound,
refusals."""
from __future__ import annotations

import numpy as np
import pytest

from rendspace_photo import RenderingSpace, load_space, relight, save_space
from rendspace_photo.budget import memory_limit
from rendspace_photo.errors import InputError, OutputExistsError, WeightError
from rendspace_photo.io.compressed import check_weights, compressed_report
from rendspace_photo.io.compressor import compress_space
from rendspace_photo.relight.stream import streamed_sum

N, H, W = 10, 80, 40


def _space(C=3, k=3, noise=2e-3, seed=0):
    rng = np.random.default_rng(seed)
    comp = rng.random((k, H, W, C))
    mix = rng.random((N, k))
    B = np.tensordot(mix, comp, 1) + noise * rng.standard_normal((N, H, W, C))
    return RenderingSpace(B.astype(np.float32), [f"l{i}" for i in range(N)],
                          colour_space=None if C == 3 else "spectral")


@pytest.fixture
def files(tmp_path):
    full = tmp_path / "full.exr"
    save_space(_space(), full, storage="float")
    small = tmp_path / "small.exr"
    report = compress_space(load_space(full), small, error=0.02, tile_min_pixels=1000)
    return full, small, report


def _rel(a, b):
    return float(np.linalg.norm(a.astype(np.float64) - b) / np.linalg.norm(b))


def test_file_layout_and_report(files):
    full, small, report = files
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(small))       # part 0: ordinary layers any EXR tool opens
    names = list(inp.spec().channelnames)
    assert {c.split(".")[0] for c in names} == {"c000", "c001", "c002"}
    assert inp.seek_subimage(1, 0) and inp.spec().getattribute("oiio:subimagename") == "factors"
    inp.close()
    assert report["tiles"] == 3 and report["tile_rows"] == 32 and report["ranks"] == [3, 3, 3]
    space = load_space(full)
    rec = load_space(small).compressed.read_all()
    B = space.images.astype(np.float64)
    for (y0, y1), e in zip([(0, 32), (32, 64), (64, 80)], report["tile_errors"]):
        assert np.isclose(e, _rel(rec[:, y0:y1], B[:, y0:y1]), rtol=1e-4)
        assert e <= 0.02
    assert np.isclose(report["overall_error"], _rel(rec, B), rtol=1e-4)
    assert report["value_ratio"] < 0.35            # 3 components of 10 lights, plus V
    assert compressed_report(load_space(small).compressed)["ranks"] == report["ranks"]


@pytest.mark.parametrize("weights", [{}, {"l1": 2.0, "l4": -0.5}, {"l2": [1.0, 0.5, 0.2]},
                                     {"l3": {"matrix": [[1, 0.2, 0], [0, 1, 0], [0.1, 0, 0.8]]},
                                      "l7": {"kelvin": 3200}}])
def test_relight_equals_full_within_the_bound(files, weights):
    full, small, _ = files
    ref = relight(load_space(full), weights).astype(np.float64)
    c = load_space(small)
    Wm = np.asarray(__import__("rendspace_photo").relight.resolve_for(c, weights))
    bound = check_weights(c.compressed, Wm)
    out = relight(c, weights)
    assert out.dtype == np.float32 and out.shape == ref.shape
    assert np.linalg.norm(out - ref) <= bound["error_bound"] * (1 + 1e-5) + 1e-5
    assert _rel(out, ref) <= bound["relative_error_bound"] + 1e-6 <= 0.02 + 1e-6
    # the reconstruction relit by the kernel: the same image to float32 rounding
    rec = RenderingSpace(c.compressed.read_all(), c.names)
    assert np.allclose(out, relight(rec, weights), rtol=1e-5, atol=1e-6)
    assert np.array_equal(streamed_sum(c.basis, Wm), out)    # the streamed path is this one


def test_half_and_float_components(files, tmp_path):
    """Half components: half the file, the rounding inside the stored residuals and bound."""
    full, small, _ = files
    fl = tmp_path / "float.exr"
    rep = compress_space(load_space(full), fl, error=0.02, storage="float", tile_min_pixels=1000)
    assert rep["storage"] == "float" and load_space(small).compressed.storage == "half"
    assert small.stat().st_size < 0.75 * fl.stat().st_size
    B = load_space(full).images.astype(np.float64)
    for f in (small, fl):
        cb = load_space(f).compressed
        E = cb.read_all().astype(np.float64) - B
        for t, (y0, y1) in enumerate(cb.tiles):
            r = np.sqrt((E[:, y0:y1] ** 2).sum(axis=(1, 2)))             # (N, C)
            assert np.allclose(cb.residual[t], r, rtol=1e-5)
            assert np.linalg.norm(E[:, y0:y1].reshape(N, -1).T, 2) <= cb.bound[t] * (1 + 1e-6)


def test_spectral_mxn_weights(tmp_path):
    full, small = tmp_path / "f.exr", tmp_path / "c.exr"
    save_space(_space(C=5), full, storage="float")
    compress_space(load_space(full), small, rank=3, storage="float", tile_min_pixels=1000)
    M = np.random.default_rng(3).random((3, 5))
    ref = relight(load_space(full), {"l2": 2.0}, output_matrix=M)
    out = relight(load_space(small), {"l2": 2.0}, output_matrix=M)   # every light, l2 twice
    assert out.shape == (H, W, 3)
    assert _rel(out, ref) <= load_space(small).compressed.tolerance * 1.5


def test_refuses_a_weight_outside_the_kept_rank(files, tmp_path):
    full, small, _ = files
    c = load_space(small)
    # the direction of the smallest discarded singular vector of the first tile
    B = load_space(full).images[:, :32].astype(np.float64).reshape(N, -1).T
    w = np.linalg.svd(B, full_matrices=False)[2][-1]
    weights = {f"l{i}": float(x) for i, x in enumerate(w)}
    with pytest.raises(WeightError, match="cannot represent"):
        relight(c, weights)


def test_bad_inputs(files, tmp_path):
    full, small, _ = files
    space = load_space(full)
    for kw in ({"rank": 0}, {"rank": N + 1}, {"error": 0.0}, {"error": -1}, {}):
        with pytest.raises(InputError):
            compress_space(space, tmp_path / "x.exr", **kw)
    with pytest.raises(InputError, match="already compressed"):
        compress_space(load_space(small), tmp_path / "x.exr", rank=2)
    with pytest.raises(OutputExistsError):
        compress_space(space, small, rank=2)
    with pytest.raises(InputError, match=".exr"):
        compress_space(space, tmp_path / "x.png", rank=2)
    with pytest.raises(InputError):
        compress_space(space, full, rank=2, force=True, source=full)
    with pytest.raises(InputError, match="storage"):
        compress_space(space, tmp_path / "x.exr", rank=2, storage="int8")
    bright = RenderingSpace(np.full((N, 40, 40, 3), 30000, np.float32), space.names)
    with pytest.raises(InputError, match="half-float maximum"):   # the first component: √N·3e4
        compress_space(bright, tmp_path / "x.exr", rank=1)
    with memory_limit("1M"), pytest.raises(InputError, match="memory budget"):
        compress_space(_big_lazy(tmp_path), tmp_path / "x.exr", rank=2)
    assert not (tmp_path / "x.exr").exists()


def _big_lazy(tmp_path):
    rng = np.random.default_rng(0)
    p = tmp_path / "big.exr"
    save_space(RenderingSpace(rng.random((40, 64, 512, 3), np.float32),
                              [f"l{i}" for i in range(40)]), p)
    return load_space(p)


def test_fit_uses_the_factors_gram(files):
    from rendspace_photo.inverse.fit import fit

    full, small, _ = files
    c = load_space(small)
    truth = np.linspace(0.5, 1.5, N)
    target = relight(c, {f"l{i}": float(x) for i, x in enumerate(truth)}, )
    res = fit(c, target, mode="scalar")
    G = c.derived["gram"]["scalar"][0]
    rec = c.compressed.read_all().astype(np.float64).reshape(N, -1)
    assert np.allclose(G, rec @ rec.T, rtol=1e-5, atol=1e-7 * np.abs(G).max())
    fitted = relight(c, res.weights if isinstance(res.weights, dict) else
                     {n: float(x) for n, x in zip(c.names, np.ravel(res.weights))})
    assert _rel(fitted, target.astype(np.float64)) < 1e-4


def test_info_of_a_compressed_space(files):
    from rendspace_photo.analysis import space_report

    _, small, report = files
    rep = space_report(load_space(small))
    # the reconstruction's rank: at most the tiles' ranks together (each tile has its own V)
    assert rep["n_lights"] == N and 3 <= rep["rank"] <= sum(report["ranks"])
    assert rep["compressed"]["ranks"] == report["ranks"]
    assert rep["compressed"]["overall_error"] == report["overall_error"]
    assert rep["compressed"]["stated_error"] == 0.02


def test_day_frames_from_the_factors(files):
    from rendspace_photo.daylight.animate import day_frames

    full, small, _ = files
    rng = np.random.default_rng(4)
    omega = rng.random((5, N)) + 0.5                 # positive, sky-like weights
    c = load_space(small)
    frames = list(day_frames(c, omega, budget_bytes=2 * H * W * 3 * 4))   # groups of 2
    ref = list(day_frames(load_space(full), omega))
    for f, r, w in zip(frames, ref, omega):
        b = check_weights(c.compressed, w[:, None, None] * np.eye(3)[None])
        assert np.linalg.norm(f - r.astype(np.float64)) <= b["error_bound"] * (1 + 1e-5) + 1e-5
        assert np.allclose(f, relight(c, {n: float(x) for n, x in zip(c.names, w)}),
                           rtol=1e-5, atol=1e-6)
    bad = np.zeros((1, N))
    B = load_space(full).images[:, :32].astype(np.float64).reshape(N, -1).T
    bad[0] = np.linalg.svd(B, full_matrices=False)[2][-1]
    with pytest.raises(WeightError):
        next(day_frames(c, np.vstack([omega[:1], bad])))


def test_mixer_opens_a_compressed_space(files, tmp_path):
    """The mixer works on the factors: its level-0 mix is the relight of the compressed space."""
    from rendspace_photo.mix.session import MixSession
    from rendspace_photo.relight.look import Look

    _, small, _ = files
    c = load_space(small)
    s = MixSession(c, path=small, folder=tmp_path)
    img = s.mix(Look(weights={"l1": 2.0}), level=0)
    assert np.allclose(img, relight(c, {"l1": 2.0}), rtol=2e-3, atol=1e-4)   # half pyramid


def test_rank_target_states_the_worst_single_light(files, tmp_path):
    full, _, _ = files
    p = tmp_path / "r.exr"
    compress_space(load_space(full), p, rank=3, tile_min_pixels=1000)
    cb = load_space(p).compressed
    errs = cb.light_errors()
    for n in range(N):                      # the vectorised bound is check_weights' one
        Wn = np.zeros((N, 3, 3))
        Wn[n] = np.eye(3)
        assert np.isclose(check_weights(cb, Wn, tolerance=np.inf)["relative_error_bound"],
                          errs[n], rtol=1e-9)
        relight(load_space(p), {f"l{n}": 1.0}, only=[f"l{n}"])   # every light alone passes
    relight(load_space(p), {})                                   # and the scene as shot
    assert cb.tolerance >= errs.max()


def test_memory_is_bounded_by_a_tile(tmp_path):
    """compress holds one tile of every light (float64, twice) and relight one tile of
    components beside its output; neither holds the basis (tracemalloc: numpy buffers)."""
    import tracemalloc

    rng = np.random.default_rng(0)
    n, h, w = 12, 512, 256
    B = np.tensordot(rng.random((n, 3)), rng.random((3, h, w, 3)), 1).astype(np.float32)
    save_space(RenderingSpace(B, [f"l{i}" for i in range(n)]), tmp_path / "f.exr",
               storage="float")
    del B
    space = load_space(tmp_path / "f.exr")
    tile = n * 32 * w * 3 * 8                      # one 32-row tile of every light, float64
    tracemalloc.start()
    try:
        compress_space(space, tmp_path / "c.exr", rank=3, tile_min_pixels=32 * w)
        peak_c = tracemalloc.get_traced_memory()[1]
        tracemalloc.reset_peak()
        c = load_space(tmp_path / "c.exr")
        out = relight(c, {})
        peak_r = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak_c <= 4 * tile < space.nbytes()
    assert peak_r <= out.nbytes + 8 * 3 * 32 * w * 3 * 4      # output + a few component tiles


@pytest.mark.parametrize("mode", ["scalar", "rgb", "matrix"])
def test_fit_right_hand_sides_from_the_factors(files, mode):
    """rhs_pass of a compressed basis (V·(Uᵀ·Wt)) equals the pass over its reconstruction."""
    from rendspace_photo.inverse.normal import rhs_pass

    _, small, _ = files
    cb = load_space(small).compressed
    rng = np.random.default_rng(6)
    target = rng.random((H, W, 3)).astype(np.float32)
    w = rng.random(H * W)
    rec = cb.read_all()
    for weights in (None, w):
        b1, t1 = rhs_pass(mode, cb, target, weights)
        b2, t2 = rhs_pass(mode, rec, target, weights)
        for x, y in zip(b1 + t1, b2 + t2):
            assert np.allclose(x, y, rtol=1e-5, atol=1e-9 * np.abs(y).max())


@pytest.mark.slow
def test_compress_within_a_budget_several_times_smaller_than_the_space(tmp_path):
    """A lazy space 3.6× the budget: compress reads each tile in chunks of rows (the Gram
    accumulated; the SVD route by a chunked QR) and stays within the budget — the traced numpy
    peak plus the decoder's stated overhead (which tracemalloc cannot see) — and writes the
    factors of the unbounded path: the same ranks and routes, reconstructions equal to the
    float32 rounding of the stored components (k·2⁻²⁴ of the largest value; the factors
    themselves differ by the Gram's summation order, ~rows·ε₆₄, far below it), the same errors
    to the float32 storage of the side part."""
    from rendspace_photo.blocks import read_overhead
    from rendspace_photo.budget import parse_memory
    from rendspace_photo.io.compressed import load_compressed
    from tests.helpers import traced_peak

    rng = np.random.default_rng(3)
    n, h, w = 24, 2048, 256
    B = np.tensordot(rng.random((n, 3)), rng.random((3, h, w, 3)), 1)
    B += 1e-3 * rng.standard_normal(B.shape)
    save_space(RenderingSpace(B.astype(np.float32), [f"l{i}" for i in range(n)]),
               tmp_path / "f.exr")                                    # half, as ingest stores
    del B
    space = load_space(tmp_path / "f.exr")
    budget = parse_memory("10M")
    assert space.nbytes() >= 3.6 * budget
    for kw in ({"error": 0.01}, {"rank": 3, "route": "svd"}):
        compress_space(space, tmp_path / "a.exr", tile_min_pixels=32 * w, force=True,
                       storage="float", **kw)
        with memory_limit(budget):
            _, peak = traced_peak(lambda: compress_space(
                space, tmp_path / "b.exr", tile_min_pixels=32 * w, force=True,
                storage="float", **kw))
        assert peak + read_overhead(space.basis) <= budget, kw
        a, b = load_compressed(tmp_path / "a.exr"), load_compressed(tmp_path / "b.exr")
        assert list(a.ranks) == list(b.ranks) and a.routes == b.routes, kw
        assert set(b.routes) == ({"svd"} if kw.get("route") == "svd" else {"gram"})
        ra, rb = a.read_all(), b.read_all()
        assert np.abs(ra - rb).max() <= 4 * a.kmax * 2.0 ** -24 * np.abs(ra).max(), kw
        assert np.allclose(a.tile_errors(), b.tile_errors(), rtol=1e-4), kw
        assert np.allclose(a.sigma, b.sigma, rtol=1e-6, atol=1e-6 * a.sigma.max()), kw


def test_compress_refuses_a_budget_below_one_row(tmp_path):
    """One row of every light (as stored and in float64) beside the decoder's chunk is the
    least compress can stream: below it, an error before anything is written."""
    rng = np.random.default_rng(0)
    save_space(RenderingSpace(rng.random((24, 64, 2048, 3)).astype(np.float32),
                              [f"l{i}" for i in range(24)]), tmp_path / "f.exr")
    with memory_limit("4M"), pytest.raises(InputError, match="memory"):
        compress_space(load_space(tmp_path / "f.exr"), tmp_path / "c.exr", rank=2)
    assert not (tmp_path / "c.exr").exists()
