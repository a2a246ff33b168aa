"""The mixer on a compressed space (mix/compressed.py): the pyramid of the components, the
per-tile projection, refusals, memory."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo import RenderingSpace, load_space, save_space
from rendspace_photo.errors import WeightError
from rendspace_photo.io.compressor import compress_space
from tests.helpers import HALF_REL, request, traced_peak

N = 8


def _scene(H, W, *, k=3, noise=1e-3, seed=0):
    rng = np.random.default_rng(seed)
    comp = rng.random((k, H, W, 3))
    mix = rng.random((N, k))
    B = np.tensordot(mix, comp, 1) + noise * rng.standard_normal((N, H, W, 3))
    return RenderingSpace(B.astype(np.float32), [f"l{i}" for i in range(N)])


@pytest.fixture(scope="module")
def wide(tmp_path_factory):
    """97 × 4200 px in 32-row tiles: eight levels, the coarsest two with 2×2 blocks that straddle
    a tile boundary (rows 32 and 64 fall inside a block from level 6 on), an odd height."""
    d = tmp_path_factory.mktemp("cmix")
    save_space(_scene(97, 4200), d / "full.exr", storage="float")
    compress_space(load_space(d / "full.exr"), d / "small.exr", error=0.01, tile_min_pixels=1)
    return d / "full.exr", d / "small.exr"


def _session(path, tmp_path):
    from rendspace_photo.mix.session import MixSession

    return MixSession(load_space(path), path=path, folder=tmp_path)


def _exact_levels(img, n):
    """Levels 0 … n − 1 of an (H, W, C) float64 image by the reference box filter, float64."""
    out = [np.asarray(img, np.float64)]
    for _ in range(1, n):
        a = out[-1]
        a = np.concatenate([a, a[-1:]], 0) if a.shape[0] % 2 else a
        a = np.concatenate([a, a[:, -1:]], 1) if a.shape[1] % 2 else a
        out.append(0.25 * (a[0::2, 0::2] + a[0::2, 1::2] + a[1::2, 0::2] + a[1::2, 1::2]))
    return out


def test_every_level_is_the_reduction_of_the_components_mix(wide, tmp_path):
    """Level k of a mix equals D^k of the full-resolution mix of the stored components (float64
    reference), within the half rounding of each reduced component times |W'| summed over the
    components, plus float32 sums; the pieces of adjacent tiles meet exactly where they
    overlap (levels 6 and 7)."""
    _, small = wide
    s = _session(small, tmp_path)
    p, cb = s.pyramid, s.compressed
    assert p.n_levels == 8 and cb.tile_rows == 32
    rows = [(a, a + P.shape[1]) for a, P in p.pieces[6]]
    assert any(r[1] > q[0] for r, q in zip(rows, rows[1:]))    # pieces overlap at level 6
    W = np.random.default_rng(1).uniform(-0.5, 1.5, (N, 3, 3))
    Wp = p.projected(W)
    full = np.zeros((97, 4200, 3))
    bound_src = np.zeros((97, 4200, 3))
    for t, (y0, y1) in enumerate(cb.tiles):
        U = cb.read_components(y0, y1, int(cb.ranks[t])).astype(np.float64)
        full[y0:y1] = np.einsum("jpxc,jmc->pxm", U, Wp[t])
        bound_src[y0:y1] = np.einsum("jpxc,jmc->pxm", np.abs(U), np.abs(Wp[t]))
    refs, bounds = _exact_levels(full, 8), _exact_levels(bound_src, 8)
    for k in range(8):
        got = p.mix(k, None, W)
        tol = HALF_REL * bounds[k] * (k > 0) + 1e-5 * bounds[k]   # half (levels ≥ 1), float32
        assert got.shape == refs[k].shape
        assert np.all(np.abs(got - refs[k]) <= tol), k


def test_mix_region_equals_the_whole_levels_cut(wide, tmp_path):
    _, small = wide
    s = _session(small, tmp_path)
    W = np.random.default_rng(2).random((N, 3, 3))
    for k, region in ((0, [100, 10, 300, 50]), (3, [7, 1, 60, 11]), (6, [3, 0, 20, 2])):
        whole = s.pyramid.mix(k, None, W)
        x, y, w, h = region
        assert np.allclose(s.pyramid.mix(k, region, W), whole[y:y + h, x:x + w], rtol=1e-6,
                           atol=1e-6)


def test_the_session_mix_is_the_relight_of_the_factors(wide, tmp_path):
    """Level 0 through the session equals ``relight`` of the compressed space (the same factors,
    float32 sums), and the full space within the stated error."""
    from rendspace_photo import relight
    from rendspace_photo.relight.look import Look

    full, small = wide
    s = _session(small, tmp_path)
    look = Look(weights={"l1": 2.0, "l3": 0.5})
    img = s.mix(look, level=0)
    c = load_space(small)
    ref = relight(c, look.weights)
    assert np.allclose(img, ref, rtol=1e-5, atol=1e-6)
    exact = relight(load_space(full), look.weights).astype(np.float64)
    assert np.linalg.norm(img - exact) / np.linalg.norm(exact) <= c.compressed.tolerance


def test_thumbnails_means_and_webgl_basis_are_the_reconstructions(wide, tmp_path):
    from rendspace_photo.mix.pyramid import Pyramid

    _, small = wide
    s = _session(small, tmp_path)
    rec = Pyramid(s.compressed.read_all())              # the old way: the reconstruction's levels
    k = s.thumb_shape()["level"]
    assert np.allclose(s.pyramid.light_images(k), rec.light_images(k), rtol=4 * HALF_REL,
                       atol=1e-4)
    lv = next(i for i, (h, w) in enumerate(rec.shapes) if h * w <= 1 << 18)
    assert np.allclose(s.means, rec.light_means(lv), rtol=4 * HALF_REL)
    data, info = s.basis(2, [5, 3, 40, 9])              # the WebGL path's factors
    want = rec.region(2, [5, 3, 40, 9])[0]
    for n in range(N):                                   # light n alone: its reconstruction
        one = np.zeros((N, 3, 3))
        one[n] = np.eye(3)
        assert np.allclose(_shade(data, info, one), want[n], rtol=4 * HALF_REL, atol=1e-4)
    rec_max = np.abs(s.compressed.read_all()).reshape(N, -1).max(axis=1)
    assert np.all(s.light_max >= rec_max * (1 - 1e-6))         # an upper bound (overflow check)


def test_the_pyramid_holds_the_components_not_the_lights(wide, tmp_path):
    """Levels ≥ 1 hold k_max images (plus a row per tile where pieces overlap), not N; the
    session's build never holds the reconstruction (traced peak: a few tiles of components,
    16 tiles here)."""
    _, small = wide
    s = _session(small, tmp_path)
    lights_bytes = N * sum(h * w for h, w in s.pyramid.shapes[1:]) * 3 * 2
    assert s.compressed.kmax < N
    assert s.pyramid.nbytes <= 1.05 * lights_bytes * s.compressed.kmax / N
    H, W = 512, 256
    save_space(_scene(H, W), tmp_path / "tall.exr", storage="float")
    compress_space(load_space(tmp_path / "tall.exr"), tmp_path / "t.exr", rank=3,
                   tile_min_pixels=1)
    _session(tmp_path / "t.exr", tmp_path)             # numba's kernels loaded before tracing
    s, peak = traced_peak(lambda: _session(tmp_path / "t.exr", tmp_path))
    tile = 3 * 32 * W * 3 * 4                          # a tile of float32 components
    assert len(s.compressed.tiles) == 16
    assert peak <= s.pyramid.nbytes + 4 * tile < N * H * W * 3 * 4 / 4


def test_a_weight_outside_the_kept_rank_is_refused(tmp_path, serve):
    """Rank 1 of a rank-3 scene: one light alone is within the stated error by construction,
    a difference of two lights is not — the session and the server refuse it (400), and the
    server keeps serving."""
    save_space(_scene(64, 96), tmp_path / "f.exr", storage="float")
    compress_space(load_space(tmp_path / "f.exr"), tmp_path / "r1.exr", rank=1,
                   tile_min_pixels=1)
    s = _session(tmp_path / "r1.exr", tmp_path)
    ok, info = s.frame({"weights": {"l0": 1.0}, "level": 0})
    assert json.loads(json.dumps(info))["error_bound"] <= s.compressed.tolerance
    bad = {"weights": {f"l{i}": (1.0 if i == 0 else -1.0 if i == 1 else 0.0) for i in range(N)}}
    with pytest.raises(WeightError, match="cannot represent"):
        s.frame(dict(bad, level=0))
    with pytest.raises(WeightError, match="cannot represent"):
        s.resolve(bad)                                 # the WebGL path's matrices too
    s.frame(dict(bad, level=0, view="as-shot"))        # the scene as shot is representable
    srv = serve(tmp_path / "r1.exr")
    st, _, body = request(srv.url, "POST", "/api/frame", dict(bad, level=1))
    assert st == 400 and b"cannot represent" in body
    st, _, _ = request(srv.url, "POST", "/api/frame", {"weights": {"l0": 1.0}, "level": 1})
    assert st == 200 and len(srv.logs) == 1


def _shade(data: bytes, info: dict, W: np.ndarray) -> np.ndarray:
    """What the page's compressed WebGL shader computes from a factor payload, in numpy:
    ``Σ_slots Σ_j (V_tᵀ W)_j · layer(s·k + j)`` with ``t`` the slot's tile of each row."""
    x, y, w, h = info["region"]
    k, slots, T = info["k"], info["slots"], info["tiles"]
    stack = np.frombuffer(data, info["dtype"], slots * k * h * w * 3).reshape(slots * k, h, w, 3)
    V = np.frombuffer(data, np.float32, offset=stack.nbytes + (-stack.nbytes % 4)).reshape(
        T, -1, k)
    Wp = np.einsum("tnj,nmc->tjmc", V.astype(np.float64), W)          # (T, k, 3, 3)
    rows = np.full((slots, h), -1)
    for t, s, r0, n in info["pieces"]:
        assert (rows[s, r0:r0 + n] == -1).all()                          # one piece a row a slot
        rows[s, r0:r0 + n] = t
    out = np.zeros((h, w, 3))
    for s in range(slots):
        for r in range(h):
            if rows[s, r] >= 0:
                L = stack[s * k:(s + 1) * k, r].astype(np.float64)       # (k, w, 3)
                out[r] += np.einsum("jmc,jxc->xm", Wp[rows[s, r]], L)
    return out


def test_the_webgl_factors_give_the_servers_mix_at_every_level(wide, tmp_path):
    """The WebGL path's payload of a compressed space (components + V_t, not N lights): its
    shader's sum equals the server's mix of the same level region, at every level (several
    tiles share a row from level 6 on: more slots there) and for a part of a level."""
    _, small = wide
    s = _session(small, tmp_path)
    rng = np.random.default_rng(5)
    W = rng.uniform(-0.2, 1.0, (N, 3, 3))
    for level in range(s.pyramid.n_levels):
        h, w = s.pyramid.shapes[level]
        for region in ([0, 0, w, h], [w // 3, h // 4, max(1, w // 2), max(1, h // 2)]):
            data, info = s.basis(level, region)
            assert info["compressed"] and info["k"] <= s.compressed.kmax
            # the page's upload gate counts the level's slots: never fewer than a region needs
            slots = s.describe()["compressed"]["slots"][level]
            assert info["slots"] <= slots and (info["slots"] == slots or region != [0, 0, w, h])
            # as held: float16 pieces from level 1 on, the file's storage at level 0
            assert info["dtype"] == ("float16" if level or s.compressed.storage == "half"
                                     else "float32")
            size = np.dtype(info["dtype"]).itemsize * (info["slots"] * info["k"] * region[2]
                                                       * region[3] * 3)
            assert len(data) == size + (-size % 4) + 4 * info["tiles"] * N * info["k"]
            ref = s.pyramid.mix(level, region, W).astype(np.float64)
            got = _shade(data, info, W)
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-5 * np.abs(ref).max())
    h, w = s.pyramid.shapes[-1]
    assert s.basis(s.pyramid.n_levels - 1, [0, 0, w, h])[1]["slots"] > 1   # merged tiles
    assert s.describe()["compressed"] == {
        "max_rank": s.compressed.kmax,
        "slots": [s.basis(lv, [0, 0, w, h])[1]["slots"]
                  for lv, (h, w) in enumerate(s.pyramid.shapes)]}
