"""Tests of the linear synthetic room renderer (rendspace_photo._fixtures)."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

import rendspace_photo._fixtures
from rendspace_photo._fixtures import ROOM_LIGHTS, LightSpec, RoomRender, render_lights, render_room
from rendspace_photo._fixtures import cache as fixture_cache
from rendspace_photo._fixtures import room as room_module

W, H = 160, 120
SCALES = {"key": 0.5, "rim": (2.0, 1.0, 0.25), "lamp": -0.75}
# Repeated/independent float32 renders agree to ~1e-7 of the image maximum.
RTOL = 1e-5

SPEC = {s.name: s for s in ROOM_LIGHTS}


@pytest.fixture(scope="module")
def room() -> RoomRender:
    return render_room(width=W, height=H, scales=SCALES, cache=False)


def rel_err(a, b):
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def test_public_api():
    assert set(rendspace_photo._fixtures.__all__) >= {"LinearRenderer", "render_room", "RoomRender",
                                               "ROOM_LIGHTS"}
    names = [s.name for s in ROOM_LIGHTS]
    assert {"key", "fill", "rim", "lamp", "ambient"} <= set(names)
    assert len(set(names)) == len(names)
    kinds = {s.name: s.kind for s in ROOM_LIGHTS}
    assert kinds == {"key": "spot", "fill": "point", "rim": "directional", "lamp": "spot",
                     "ambient": "ambient"}


def test_shapes_dtypes_finite(room):
    n = len(ROOM_LIGHTS)
    assert room.names == tuple(s.name for s in ROOM_LIGHTS)
    assert room.kinds == tuple("ambient" if s.kind == "ambient" else "light" for s in ROOM_LIGHTS)
    assert room.images.shape == (n, H, W, 3)
    assert room.all_on.shape == room.combination.shape == (H, W, 3)
    for a in (room.images, room.all_on, room.combination):
        assert a.dtype == np.float32
        assert np.isfinite(a).all()
    assert (room.images >= 0).all()
    for i, name in enumerate(room.names):
        assert room.images[i].max() > 0, name


def test_not_8bit_quantised(room):
    v = room.all_on[room.all_on > 0].astype(np.float64)
    on_grid = np.abs(v * 255 - np.round(v * 255)) < 1e-4
    assert on_grid.mean() < 0.01


def test_values_above_one_survive():
    bright = replace(SPEC["key"], intensity=SPEC["key"].intensity * 10)
    img = render_lights([bright], width=W, height=H)
    single = render_lights([SPEC["key"]], width=W, height=H)
    assert img.max() > 1.5
    np.testing.assert_allclose(img, 10 * single, rtol=0, atol=RTOL * 10 * single.max())


def test_black_background(room):
    # No lights at all: background and emission are exactly zero.
    assert not render_lights([], width=W, height=H).any()
    # Ambient lights every visible surface (all albedos > 0), so pixels where
    # it is zero are background; they are zero in every render.
    ambient = room.images[room.names.index("ambient")]
    background = (ambient == 0).all(axis=-1)
    assert 0.05 < background.mean() < 0.5
    assert not room.images[:, background].any()
    assert not room.all_on[background].any()


def test_sum_of_singles_equals_all_on(room):
    total = room.images.astype(np.float64).sum(axis=0)
    assert rel_err(total, room.all_on) < RTOL


def test_combination_equals_weighted_sum(room):
    weights = np.ones((len(room.names), 3))
    for name, s in SCALES.items():
        weights[room.names.index(name)] = np.broadcast_to(s, 3)
    weighted = np.einsum("nhwc,nc->hwc", room.images.astype(np.float64), weights)
    assert rel_err(weighted, room.combination) < RTOL


@pytest.mark.parametrize("name", ["key", "fill", "rim", "ambient"])
def test_double_intensity_doubles(room, name):
    doubled = replace(SPEC[name], intensity=2 * SPEC[name].intensity)
    img = render_lights([doubled], width=W, height=H)
    single = room.images[room.names.index(name)]
    np.testing.assert_allclose(img, 2 * single, rtol=0, atol=RTOL * 2 * single.max())


def test_lamp_lights_only_part_of_room(room):
    lamp = room.images[room.names.index("lamp")]
    zero = (lamp == 0).all(axis=-1)
    assert zero.mean() > 0.3
    assert (~zero).mean() > 0.01
    # Exactly zero outside the cone even where other lights reach the surface.
    assert (zero & (room.all_on > 0).all(axis=-1)).mean() > 0.3


def test_renders_are_deterministic_and_aligned(room):
    again = render_lights([SPEC["key"]], width=W, height=H)
    assert np.array_equal(again, room.images[room.names.index("key")])
    sub = render_room(width=W, height=H, lights=["lamp", "key"], cache=False)
    assert sub.names == ("key", "lamp")
    for i, name in enumerate(sub.names):
        assert np.array_equal(sub.images[i], room.images[room.names.index(name)])
    assert rel_err(sub.images.astype(np.float64).sum(axis=0), sub.all_on) < RTOL


def test_cache_round_trip_does_not_rerender(tmp_path, monkeypatch):
    monkeypatch.setenv(fixture_cache.ENV_VAR, str(tmp_path))
    calls = []
    original = room_module.render_lights

    def counting(*args, **kwargs):
        calls.append(1)
        return original(*args, **kwargs)

    monkeypatch.setattr(room_module, "render_lights", counting)
    kwargs = dict(width=32, height=24, lights=["key", "ambient"], scales={"key": 2.0})
    first = render_room(**kwargs)
    assert len(calls) == 4  # two singles, all-on, combination
    assert list(tmp_path.glob("*.npz")) == [fixture_cache.cache_path(first.params)]
    assert not list(tmp_path.glob("*.tmp"))
    second = render_room(**kwargs)
    assert len(calls) == 4
    assert second.names == first.names and second.kinds == first.kinds
    assert second.params == first.params
    for a, b in [(first.images, second.images), (first.all_on, second.all_on),
                 (first.combination, second.combination)]:
        assert a.dtype == b.dtype == np.float32
        assert np.array_equal(a, b)
    # cache=False always renders.
    render_room(**kwargs, cache=False)
    assert len(calls) == 8


def test_cache_key_covers_parameters():
    key = fixture_cache.cache_key
    p = {"width": 1, "height": 2, "lights": [SPEC["key"].to_json()], "scales": None}
    assert key(p) == key(dict(reversed(list(p.items()))))
    assert key(p) != key({**p, "width": 2})
    assert key(p) != key({**p, "scales": {"key": [1.0, 1.0, 1.0]}})
    assert key(p) != key({**p, "lights": [replace(SPEC["key"], intensity=1.0).to_json()]})
    params = render_room(width=8, height=6, lights=["ambient"], cache=False).params
    assert ({"scene_version", "pyrender_version", "width", "height", "lights", "scales"}
            <= set(params))


def test_corrupt_cache_entry_is_ignored(tmp_path, monkeypatch):
    monkeypatch.setenv(fixture_cache.ENV_VAR, str(tmp_path))
    params = {"x": 1}
    fixture_cache.cache_path(params).write_bytes(b"not an npz")
    assert fixture_cache.load(params) is None
    fixture_cache.store(params, {"a": np.arange(3, dtype=np.float32)})
    loaded = fixture_cache.load(params)
    assert np.array_equal(loaded["a"], np.arange(3, dtype=np.float32))
    assert fixture_cache.load({"x": 2}) is None


def test_argument_validation():
    with pytest.raises(ValueError, match="unknown light"):
        render_room(lights=["key", "sun"], cache=False)
    with pytest.raises(ValueError, match="not rendered"):
        render_room(lights=["key"], scales={"fill": 2.0}, cache=False)
    with pytest.raises(TypeError):
        render_room(lights="key", cache=False)
    with pytest.raises(ValueError):
        render_room(scales={"key": (1.0, 2.0)}, cache=False)
    with pytest.raises(ValueError):
        LightSpec(name="bad", kind="spot", color=(1.0, 1.0, 1.0), intensity=1.0,
                  pose=SPEC["key"].pose, inner_cone=0.5, outer_cone=0.4)


def test_too_many_lights_in_one_pass_raises():
    many = [replace(SPEC["fill"], name=f"p{i}") for i in range(17)]
    with pytest.raises(ValueError, match="point lights"):
        render_lights(many, width=W, height=H)


def test_default_cache_dir(monkeypatch):
    from pathlib import Path

    monkeypatch.delenv(fixture_cache.ENV_VAR, raising=False)
    assert (fixture_cache.cache_dir()
            == Path(rendspace_photo._fixtures.__file__).resolve().parent / ".cache")
    monkeypatch.setenv(fixture_cache.ENV_VAR, "/some/where")
    assert fixture_cache.cache_dir() == Path("/some/where")


def test_deleting_a_second_renderer_keeps_the_shared_one_working():
    import gc

    import pyrender
    import trimesh

    from rendspace_photo._fixtures import LinearRenderer, OrderedScene

    before = render_lights([SPEC["rim"]], width=W, height=H)
    other = LinearRenderer(16, 12, shadow_map_size=64)
    scene = OrderedScene(bg_color=[0.0, 0.0, 0.0, 0.0])
    material = pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[0.5, 0.5, 0.5, 1.0], metallicFactor=0.0, roughnessFactor=1.0
    )
    scene.add(pyrender.Mesh.from_trimesh(trimesh.creation.box(), material=material))
    pose = np.eye(4)
    pose[2, 3] = 3.0
    scene.add(pyrender.PerspectiveCamera(yfov=1.0), pose=pose)
    scene.add(pyrender.DirectionalLight(color=[1.0, 1.0, 1.0], intensity=5.0), pose=pose)
    color, depth = other.render(scene)
    assert color.dtype == np.float32 and color.shape == (12, 16, 3) and color.max() > 0
    assert depth.shape == (12, 16)
    other.delete()
    del other
    gc.collect()
    assert np.array_equal(render_lights([SPEC["rim"]], width=W, height=H), before)


def test_shader_patch_is_applied_and_fails_loudly(monkeypatch):
    from rendspace_photo._fixtures import linear_renderer

    frag = (linear_renderer.linear_shader_dir() / "mesh.frag").read_text()
    assert linear_renderer.LINEAR_LINE in frag
    assert linear_renderer.GAMMA_LINE not in frag and "1.0/2.2" not in frag
    monkeypatch.setattr(linear_renderer, "_shader_dir", None)
    monkeypatch.setattr(linear_renderer, "GAMMA_LINE", "no such line;")
    with pytest.raises(RuntimeError, match="gamma-encoding line"):
        linear_renderer.linear_shader_dir()
