"""A small synthetic room rendered once per light, as relighting ground truth.

The scene is a box room open towards the camera (floor, back wall, two side
walls) holding a table, a small box on it, a sphere and a cylinder, all plain
diffuse-looking dielectrics (pyrender metallic-roughness material with
``metallicFactor=0``, ``roughnessFactor=1``).  Units are metres, +y is up and
the camera looks down -z into the room.  Geometry and camera are identical in
every render, so images align pixel for pixel.

The light rig :data:`ROOM_LIGHTS` has five named lights:

``key``
    Warm-white spot light, shadowed.
``fill``
    Cool point light, unshadowed (pyrender has no point-light shadows).
``rim``
    Directional light from above and behind the right wall, shadowed.
``lamp``
    Narrow warm spot light, shadowed, lighting a small patch near the sphere;
    most of the image is exactly zero for it.
``ambient``
    The scene's ambient term (``kind="ambient"``): ``albedo * colour * intensity``
    everywhere a surface is visible, never shadowed.

Rendered values are linear radiance in pyrender's units (unbounded above;
the all-on image of the default rig peaks at about 0.64).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, replace

import numpy as np

from . import cache as _cache
from .linear_renderer import OrderedScene, SharedScene, _positive_int, pyrender

__all__ = [
    "LIGHT_KINDS",
    "ROOM_LIGHTS",
    "ROOM_SCENE_VERSION",
    "SHADOW_MAP_SIZE",
    "LightSpec",
    "RoomRender",
    "look_at",
    "render_lights",
    "render_room",
]

#: Bump whenever geometry, materials, camera or render settings change: it is
#: part of the cache key.
ROOM_SCENE_VERSION = "room-v1"

#: Side, in texels, of each shadowed light's shadow map.
SHADOW_MAP_SIZE = 2048

#: Light kinds accepted by :class:`LightSpec`.  Spot and directional lights
#: are always shadowed, point and ambient lights never.
LIGHT_KINDS = ("spot", "point", "directional", "ambient")


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    """Pose whose -z axis points from ``eye`` towards ``target``.

    pyrender cameras look, and spot/directional lights shine, along their
    node's local -z axis.

    Parameters
    ----------
    eye, target : array_like, shape (3,)
        Positions in metres.
    up : array_like, shape (3,), optional
        Approximate up direction; if nearly parallel to the view direction
        ``(0, 0, -1)`` is used instead.

    Returns
    -------
    numpy.ndarray, shape (4, 4), float64
        Rigid transform (camera/light to world), rounded to 12 decimals so
        that it is reproducible across platforms.
    """
    eye = np.asarray(eye, dtype=np.float64)
    z = eye - np.asarray(target, dtype=np.float64)
    z /= np.linalg.norm(z)
    up = np.asarray(up, dtype=np.float64)
    if abs(np.dot(up / np.linalg.norm(up), z)) > 0.99:
        up = np.array([0.0, 0.0, -1.0])
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, 0], pose[:3, 1], pose[:3, 2], pose[:3, 3] = x, y, z, eye
    return np.round(pose, 12) + 0.0  # "+ 0.0" turns -0.0 into 0.0


def _floats(values, n, what):
    out = tuple(float(v) for v in np.asarray(values, dtype=np.float64).reshape(-1))
    if len(out) != n or not all(math.isfinite(v) for v in out):
        raise ValueError(f"{what} must be {n} finite numbers, got {values!r}")
    return out


@dataclass(frozen=True)
class LightSpec:
    """One light of a rig.

    Parameters
    ----------
    name : str
        Unique name within the rig.
    kind : {"spot", "point", "directional", "ambient"}
        Light type.  Spot and directional lights cast shadows; point and
        ambient lights do not.
    color : tuple of 3 float
        Linear RGB colour (any finite values; negative values render
        linearly as negative light).
    intensity : float
        Multiplier of ``color``: candela for spot/point lights (radiance falls
        off as ``1/d**2``), lux for directional lights, plain factor for
        ambient.
    pose : tuple of 4 tuples of 4 float, or None
        Light-to-world transform, metres; the light shines along its local
        -z axis.  ``None`` for ambient lights (required otherwise).
    inner_cone, outer_cone : float or None
        Spot cone half-angles in radians, ``0 <= inner < outer <= pi/2``;
        ``None`` for other kinds.  Falloff between them is pyrender's
        smooth quadratic ramp; outside ``outer_cone`` the light is exactly 0.
    """

    name: str
    kind: str
    color: tuple[float, float, float]
    intensity: float
    pose: tuple[tuple[float, ...], ...] | None = None
    inner_cone: float | None = None
    outer_cone: float | None = None

    def __post_init__(self):
        if not isinstance(self.name, str) or not self.name:
            raise ValueError(f"light name must be a non-empty string, got {self.name!r}")
        if self.kind not in LIGHT_KINDS:
            raise ValueError(
                f"light {self.name!r}: kind must be one of {LIGHT_KINDS}, got {self.kind!r}")
        object.__setattr__(self, "color", _floats(self.color, 3, f"light {self.name!r} color"))
        object.__setattr__(
            self, "intensity", _floats([self.intensity], 1, f"light {self.name!r} intensity")[0]
        )
        if self.kind == "ambient":
            if self.pose is not None:
                raise ValueError(f"ambient light {self.name!r} takes no pose")
        else:
            if self.pose is None:
                raise ValueError(f"{self.kind} light {self.name!r} needs a pose")
            flat = _floats(self.pose, 16, f"light {self.name!r} pose")
            object.__setattr__(self, "pose", tuple(flat[i : i + 4] for i in range(0, 16, 4)))
        if self.kind == "spot":
            if self.inner_cone is None or self.outer_cone is None:
                raise ValueError(f"spot light {self.name!r} needs inner_cone and outer_cone")
            inner = _floats([self.inner_cone], 1, "inner_cone")[0]
            outer = _floats([self.outer_cone], 1, "outer_cone")[0]
            if not 0.0 <= inner < outer <= math.pi / 2:
                raise ValueError(
                    f"spot light {self.name!r}: need 0 <= inner_cone < outer_cone <= pi/2, "
                    f"got {inner}, {outer}"
                )
            object.__setattr__(self, "inner_cone", inner)
            object.__setattr__(self, "outer_cone", outer)
        elif self.inner_cone is not None or self.outer_cone is not None:
            raise ValueError(f"{self.kind} light {self.name!r} takes no cone angles")

    @property
    def radiance(self) -> np.ndarray:
        """numpy.ndarray, shape (3,) : ``color * intensity`` (float64)."""
        return np.asarray(self.color) * self.intensity

    def scaled(self, scale) -> LightSpec:
        """Return a copy whose colour is multiplied by ``scale``.

        Parameters
        ----------
        scale : float or array_like, shape (3,)
            Scalar or per-channel RGB factor.
        """
        s = np.broadcast_to(np.asarray(scale, dtype=np.float64), (3,))
        return replace(self, color=tuple(np.asarray(self.color) * s))

    def to_json(self) -> dict:
        """JSON-compatible dict of all fields (used in cache keys)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "color": list(self.color),
            "intensity": self.intensity,
            "pose": None if self.pose is None else [list(r) for r in self.pose],
            "inner_cone": self.inner_cone,
            "outer_cone": self.outer_cone,
        }

    def to_pyrender(self):
        """Build the pyrender light (``None`` for ambient)."""
        color = list(self.color)
        if self.kind == "spot":
            return pyrender.SpotLight(
                color=color,
                intensity=self.intensity,
                innerConeAngle=self.inner_cone,
                outerConeAngle=self.outer_cone,
                name=self.name,
            )
        if self.kind == "point":
            return pyrender.PointLight(color=color, intensity=self.intensity, name=self.name)
        if self.kind == "directional":
            return pyrender.DirectionalLight(color=color, intensity=self.intensity, name=self.name)
        return None


def _directional_pose(direction):
    d = np.asarray(direction, dtype=np.float64)
    return look_at(-d / np.linalg.norm(d), (0.0, 0.0, 0.0))


def _pose_tuple(pose):
    return tuple(tuple(float(v) for v in row) for row in pose)


#: The default light rig, in rendering order.
ROOM_LIGHTS: tuple[LightSpec, ...] = (
    LightSpec(
        name="key",
        kind="spot",
        color=(1.0, 0.9, 0.78),
        intensity=14.0,
        pose=_pose_tuple(look_at((1.4, 2.4, 1.2), (0.0, 0.4, -1.0))),
        inner_cone=0.4,
        outer_cone=0.62,
    ),
    LightSpec(
        name="fill",
        kind="point",
        color=(0.75, 0.85, 1.0),
        intensity=3.0,
        pose=_pose_tuple(look_at((-0.6, 1.8, 1.8), (0.0, 0.9, -1.0))),
    ),
    LightSpec(
        name="rim",
        kind="directional",
        color=(0.85, 0.92, 1.0),
        intensity=1.0,
        pose=_pose_tuple(_directional_pose((-0.35, -1.0, 0.45))),
    ),
    LightSpec(
        name="lamp",
        kind="spot",
        color=(1.0, 0.72, 0.42),
        intensity=6.0,
        pose=_pose_tuple(look_at((-1.0, 2.3, 0.2), (-1.0, 0.3, -0.9))),
        inner_cone=0.28,
        outer_cone=0.42,
    ),
    LightSpec(name="ambient", kind="ambient", color=(0.55, 0.6, 0.7), intensity=0.12),
)

# (extents (x, y, z) in metres, centre, baseColorFactor RGB) for the boxes;
# walls are 0.1 m thick and overlap at the corners so no visible faces are coplanar.
_BOXES = (
    ("floor", (4.2, 0.1, 4.2), (0.0, -0.05, 0.0), (0.7, 0.7, 0.68)),
    ("back_wall", (4.2, 2.6, 0.1), (0.0, 1.25, -2.05), (0.8, 0.78, 0.72)),
    ("left_wall", (0.1, 2.6, 4.2), (-2.05, 1.25, 0.0), (0.75, 0.35, 0.3)),
    ("right_wall", (0.1, 2.6, 4.2), (2.05, 1.25, 0.0), (0.35, 0.55, 0.75)),
    ("table", (0.9, 0.7, 0.6), (0.75, 0.35, -0.6), (0.65, 0.45, 0.3)),
    ("small_box", (0.25, 0.25, 0.25), (0.9, 0.825, -0.55), (0.8, 0.2, 0.2)),
)
_SPHERE = ("sphere", 0.35, (-0.55, 0.35, -0.4), (0.2, 0.45, 0.8))
_CYLINDER = ("cylinder", 0.2, 0.9, (-1.25, 0.45, -1.25), (0.3, 0.7, 0.3))
_CAMERA_POSE = look_at((0.0, 1.45, 4.4), (0.0, 0.9, -1.0))
_CAMERA_YFOV = math.radians(52.0)


def _material(rgb):
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[float(c) for c in rgb] + [1.0],
        metallicFactor=0.0,
        roughnessFactor=1.0,
        emissiveFactor=[0.0, 0.0, 0.0],
        alphaMode="OPAQUE",
    )


def _translation(xyz):
    pose = np.eye(4)
    pose[:3, 3] = xyz
    return pose


def _build_scene() -> OrderedScene:
    import trimesh

    scene = OrderedScene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0.0, 0.0, 0.0])
    for name, extents, centre, rgb in _BOXES:
        tm = trimesh.creation.box(extents=extents)
        mesh = pyrender.Mesh.from_trimesh(tm, material=_material(rgb), smooth=False)
        scene.add(mesh, name=name, pose=_translation(centre))
    name, radius, centre, rgb = _SPHERE
    tm = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    scene.add(pyrender.Mesh.from_trimesh(tm, material=_material(rgb), smooth=True),
              name=name, pose=_translation(centre))
    name, radius, height, centre, rgb = _CYLINDER
    tm = trimesh.creation.cylinder(radius=radius, height=height, sections=48)
    tm.apply_transform(trimesh.transformations.rotation_matrix(-math.pi / 2, [1, 0, 0]))
    # Flat shading keeps the caps' normals exact; 48 sections look round enough.
    scene.add(pyrender.Mesh.from_trimesh(tm, material=_material(rgb), smooth=False),
              name=name, pose=_translation(centre))
    camera = pyrender.PerspectiveCamera(yfov=_CAMERA_YFOV, znear=0.1, zfar=30.0)
    scene.add(camera, name="camera", pose=_CAMERA_POSE)
    return scene


_SHARED = SharedScene(lambda: _build_scene(), width=160, height=120,
                      shadow_map_size=SHADOW_MAP_SIZE)
_renderer_and_scene = _SHARED.get
_state_lock = _SHARED.lock


def _coerce_spec(spec) -> LightSpec:
    if isinstance(spec, LightSpec):
        return spec
    if isinstance(spec, Mapping):
        return LightSpec(**spec)
    raise TypeError(f"light specs must be LightSpec or mappings, got {type(spec).__name__}")


def render_lights(light_specs, *, width, height) -> np.ndarray:
    """Render the room once with an arbitrary set of lights on together.

    Parameters
    ----------
    light_specs : sequence of LightSpec or mapping
        Lights to switch on for this single pass (mappings are passed to
        :class:`LightSpec`).  Ambient specs add up into the scene's ambient
        term.  Per pass at most 16 point lights and, with Mesa llvmpipe's 32
        texture units, 13 spot and 13 directional lights (``ValueError``
        beyond that; render in several passes and sum).
    width, height : int
        Image size in pixels.

    Returns
    -------
    numpy.ndarray, shape (height, width, 3), float32
        Linear radiance; row 0 is the top of the image; background is 0.
    """
    specs = [_coerce_spec(s) for s in light_specs]
    renderer, scene = _renderer_and_scene()
    with _state_lock:
        nodes = []
        ambient = np.zeros(3)
        try:
            for i, spec in enumerate(specs):
                light = spec.to_pyrender()
                if light is None:
                    ambient = ambient + spec.radiance
                    continue
                node = pyrender.Node(name=f"light{i}:{spec.name}", light=light,
                                     matrix=np.asarray(spec.pose))
                scene.add_node(node)
                nodes.append(node)
            scene.ambient_light = ambient
            renderer.width, renderer.height = width, height
            color, _ = renderer.render(scene, shadows=True)
        finally:
            for node in nodes:
                scene.remove_node(node)
            scene.ambient_light = np.zeros(3)
    return color


@dataclass(frozen=True)
class RoomRender:
    """Per-light renders of the room plus single-pass references.

    Attributes
    ----------
    names : tuple of str
        Light names, in :data:`ROOM_LIGHTS` order.
    kinds : tuple of str
        ``"ambient"`` for the ambient term, ``"light"`` for the others.
    images : numpy.ndarray, shape (N, H, W, 3), float32
        ``images[i]`` has only light ``names[i]`` on.
    all_on : numpy.ndarray, shape (H, W, 3), float32
        All selected lights on at once, rendered in a single pass (ground
        truth for ``images.sum(axis=0)``).
    combination : numpy.ndarray, shape (H, W, 3), float32, or None
        Single pass with each light's colour multiplied by its scale (lights
        absent from ``scales`` at 1): ground truth for
        ``sum_i scale_i * images[i]``.  ``None`` if no scales were given.
    params : dict
        Everything that went into the cache key (JSON-compatible).
    """

    names: tuple[str, ...]
    kinds: tuple[str, ...]
    images: np.ndarray
    all_on: np.ndarray
    combination: np.ndarray | None
    params: dict = field(repr=False)


def _select_lights(lights) -> tuple[LightSpec, ...]:
    by_name = {spec.name: spec for spec in ROOM_LIGHTS}
    if lights is None:
        return ROOM_LIGHTS
    if isinstance(lights, str):
        raise TypeError("lights must be a sequence of light names, not a single string")
    wanted = list(lights)
    unknown = [n for n in wanted if n not in by_name]
    if unknown:
        raise ValueError(f"unknown light names {unknown}; known: {list(by_name)}")
    if len(set(wanted)) != len(wanted):
        raise ValueError(f"duplicate light names in {wanted}")
    if not wanted:
        raise ValueError("lights must name at least one light")
    return tuple(spec for spec in ROOM_LIGHTS if spec.name in wanted)


def _normalise_scales(scales, names) -> dict[str, list[float]] | None:
    if scales is None:
        return None
    if not isinstance(scales, Mapping):
        raise TypeError("scales must be a mapping of light name to float or RGB triple")
    unknown = [n for n in scales if n not in names]
    if unknown:
        raise ValueError(
            f"scales name lights that are not rendered: {unknown}; rendered: {list(names)}")
    out = {}
    for name, value in scales.items():
        arr = np.asarray(value, dtype=np.float64)
        if arr.shape not in ((), (3,)):
            raise ValueError(f"scale for {name!r} must be a float or an RGB triple, got {value!r}")
        out[name] = list(_floats(np.broadcast_to(arr, (3,)), 3, f"scale for {name!r}"))
    return out


def render_room(*, width=160, height=120, lights=None, scales=None, cache=True) -> RoomRender:
    """Render the room once per light, all lights together, and optionally a weighted mix.

    Parameters
    ----------
    width, height : int, optional
        Image size in pixels.
    lights : sequence of str, optional
        Names from :data:`ROOM_LIGHTS` to include (default all).  Output
        order is always that of :data:`ROOM_LIGHTS`.
    scales : mapping of str to float or (3,) float, optional
        Per-light scalar or RGB factor on ``colour * intensity`` for an
        extra single-pass ``combination`` render; lights not listed keep
        scale 1.  Keys must be among the rendered lights.
    cache : bool, optional
        Load from / store to the on-disk cache (:mod:`rendspace_photo._fixtures.cache`).

    Returns
    -------
    RoomRender
        ``images`` (N, H, W, 3), ``all_on`` (H, W, 3) and ``combination``
        (H, W, 3) or ``None``, all float32 linear radiance.
    """
    specs = _select_lights(lights)
    names = tuple(s.name for s in specs)
    kinds = tuple("ambient" if s.kind == "ambient" else "light" for s in specs)
    norm_scales = _normalise_scales(scales, names)
    width = _positive_int(width, "width")
    height = _positive_int(height, "height")
    params = {
        "scene_version": ROOM_SCENE_VERSION,
        "pyrender_version": pyrender.__version__,
        "width": width,
        "height": height,
        "shadow_map_size": SHADOW_MAP_SIZE,
        "lights": [s.to_json() for s in specs],
        "scales": norm_scales,
    }

    arrays = _cache.load(params) if cache else None
    if arrays is None:
        arrays = {
            "images": np.stack([render_lights([s], width=width, height=height) for s in specs]),
            "all_on": render_lights(specs, width=width, height=height),
        }
        if norm_scales is not None:
            scaled = [s.scaled(norm_scales.get(s.name, 1.0)) for s in specs]
            arrays["combination"] = render_lights(scaled, width=width, height=height)
        if cache:
            _cache.store(params, arrays)
    return RoomRender(
        names=names,
        kinds=kinds,
        images=arrays["images"],
        all_on=arrays["all_on"],
        combination=arrays.get("combination"),
        params=params,
    )
