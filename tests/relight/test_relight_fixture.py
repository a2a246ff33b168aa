"""Relighting the synthetic room against single-pass renders: the paper's linearity, end to end."""
import numpy as np
import pytest

from tests.helpers import RTOL_FLOAT32_SUM, RTOL_RENDER
from rendspace_photo import RenderingSpace, relight
from rendspace_photo.relight import resolve_for


def rel_err(a, ref):
    return float(np.max(np.abs(np.asarray(a, np.float64) - ref)) / np.max(np.abs(ref)))


def test_weighted_sum_of_singles_equals_all_on(room, room_space):
    out = relight(room_space)
    assert out.dtype == np.float32
    assert rel_err(out, room.all_on.astype(np.float64)) < RTOL_RENDER


def test_scaled_and_coloured_lights_match_a_single_pass_render():
    """Weights applied to the basis = the lights re-coloured inside the renderer."""
    from rendspace_photo._fixtures import render_room

    scales = {"key": [1.5, 0.8, 0.3], "fill": 0.25, "rim": -0.5, "lamp": [0.0, 2.0, 4.0]}
    r = render_room(width=64, height=48, scales=scales)
    space = RenderingSpace(r.images, r.names, kinds=r.kinds)
    out = relight(space, scales)
    assert rel_err(out, r.combination.astype(np.float64)) < RTOL_RENDER


def test_negative_weight_removes_a_light(room):
    """Paper §5.2: a space holding the all-on frame and the key frame spans the scene without
    key."""
    from rendspace_photo._fixtures import render_room

    without_key = render_room(width=64, height=48,
                              lights=[n for n in room.names if n != "key"]).all_on
    k = room.names.index("key")
    space = RenderingSpace(np.stack([room.all_on, room.images[k]]), ["all_on", "key"])
    out = relight(space, {"key": -1.0})
    assert rel_err(out, without_key.astype(np.float64)) < 10 * RTOL_RENDER


@pytest.mark.parametrize("weights", [
    {"key": 2.0, "fill": -0.5},
    {"key": [0.2, 0.5, 1.0], "rim": [1.0, -1.0, 0.5]},
    {"key": {"matrix": [[0.9, 0.1, 0.0], [0.0, 1.0, 0.0], [0.3, -0.2, 0.8]]}},
    {"lamp": {"kelvin": 2700, "intensity": 3.0}, "key": {"illuminant": "A", "ev": -1}},
    {"fill": {"rgb": [0.5, 0.4, 0.3], "ev": 1.5}},
])
@pytest.mark.parametrize("dtype", [np.float32, np.float16])
def test_every_weight_kind_matches_float64_reference(room, weights, dtype):
    space = RenderingSpace(room.images.astype(dtype), room.names, kinds=room.kinds)
    W = resolve_for(space, weights, exposure=0.5)
    ref = np.einsum("nhwc,nmc->hwm", space.images.astype(np.float64), W)
    assert rel_err(relight(space, weights, exposure=0.5), ref) < RTOL_FLOAT32_SUM


def test_spectral_basis_to_rgb_with_output_matrix(rng):
    """An N-band basis rendered for a 3-band display: M×N weights and a shared output matrix."""
    B = rng.random((3, 10, 12, 8)).astype(np.float32)
    space = RenderingSpace(B, ["a", "b", "c"])
    assert space.colour_space == "spectral" and space.bands[0] == "b0"
    om = rng.random((3, 8))
    w = {"a": 2.0, "b": list(rng.random(8)), "c": {"matrix": rng.random((8, 8)).tolist()}}
    W = resolve_for(space, w, output_matrix=om)
    ref = np.einsum("nhwc,nmc->hwm", B.astype(np.float64), W)
    out = relight(space, w, output_matrix=om)
    assert out.shape == (10, 12, 3)
    assert rel_err(out, ref) < RTOL_FLOAT32_SUM


def test_only_and_tile_skipping():
    """--only keeps the named lights; the lamp image is mostly exact zeros and is skipped there."""
    from rendspace_photo._fixtures import render_room

    from rendspace_photo.relight import space_activity

    room = render_room(width=160, height=120)
    space = RenderingSpace(room.images, room.names, kinds=room.kinds)
    act = space_activity(space)
    assert act.shape[1] > 4
    assert not act[space.index("lamp")].all() and act[space.index("fill")].all()
    out = relight(space, only=["lamp"])
    ref = room.images[room.names.index("lamp")].astype(np.float64)
    assert rel_err(out, ref) < RTOL_FLOAT32_SUM
    np.testing.assert_allclose(relight(space, skip_empty_tiles=False), relight(space),
                               rtol=0, atol=RTOL_FLOAT32_SUM * float(room.all_on.max()))
