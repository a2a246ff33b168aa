"""The dome: an outdoor scene rendered once per sky patch, ground truth for daylight.

A few boxes, a sphere and an arch stand on a ground plane under the open sky (scene frame of
the daylight code: metres, x east, y north, z up — used directly as pyrender's world frame).
For every patch of a sky subdivision (:mod:`rendspace_photo.daylight.patches`; Tregenza's 145
by default) the scene is rendered with the linear renderer under one *shadowed* directional
light from the patch centre, of irradiance ``Ω_i`` (the patch's solid angle): image ``B_i`` is
the scene lit by patch ``i`` glowing at unit radiance (the patch's light taken as coming from
its centre). Rendering is linear, so the image under any sky is exactly

.. math::  I(\\text{sky}, s) = \\sum_i \\bar L_i(s)\\, B_i,

``L̄_i`` the sky's mean radiance over patch ``i``
(:func:`rendspace_photo.daylight.coefficients.sky_patch_weights`): a matrix–vector product,
computed in float64 by :meth:`Dome.under`. That is the ground truth against which steering from
a few sun captures is measured — :func:`sun_capture_space` makes the captures from the same
dome — and which daylight coefficients (:func:`patch_space` +
:func:`~rendspace_photo.daylight.coefficients.relight_sky`) must reproduce to float rounding.

Materials are pyrender's metallic–roughness dielectrics (``metallic 0``, ``roughness 1``); the
renderer has no interreflection (direct light only), the ground and the objects cast shadows
on each other; the background (the sky itself, seen by the camera) is black. Renders are
cached on disk (:mod:`rendspace_photo._fixtures.cache`) keyed by the scene version, size,
subdivision, shadow-map size and pyrender version.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from . import cache as _cache
from .linear_renderer import OrderedScene, SharedScene, _positive_int, pyrender
from .room import look_at

__all__ = ["DOME_SCENE_VERSION", "DOME_SHADOW_MAP_SIZE", "Dome", "render_dome", "dome_params",
           "patch_space", "sun_capture_space"]

#: Bump whenever geometry, materials, camera or render settings change (part of the cache key).
DOME_SCENE_VERSION = "dome-v1"
#: Side, in texels, of the shadow map of the patch light. pyrender's depth bias is fixed (0.001 of
#: the shadow camera's depth range, 10× the scene's diagonal) and its PCF filter reaches ±2
#: texels: at 2048 the ground showed shadow acne (self-shadowing speckle) for patches up to 18°
#: altitude — 50–80% of the lit pixels partially shadowed — and at 4096 still in the 6° row;
#: at 8192 only the true shadow edges remain (measured here, 96×72).
DOME_SHADOW_MAP_SIZE = 8192

# (name, extents (x, y, z) [m], centre, rotation about z [°], linear RGB albedo)
_BOXES = (
    ("ground", (7.0, 7.0, 0.1), (0.0, 0.0, -0.05), 0.0, (0.55, 0.55, 0.52)),
    ("tower", (0.7, 0.7, 1.8), (-1.1, 0.5, 0.9), 15.0, (0.8, 0.75, 0.65)),
    ("bench", (1.5, 0.5, 0.45), (1.0, 1.0, 0.225), -20.0, (0.35, 0.5, 0.75)),
    ("cube", (0.5, 0.5, 0.5), (0.9, -0.8, 0.25), 35.0, (0.8, 0.25, 0.2)),
    ("post_w", (0.25, 0.2, 1.3), (-0.75, 2.1, 0.65), 0.0, (0.7, 0.7, 0.7)),
    ("post_e", (0.25, 0.2, 1.3), (0.55, 2.1, 0.65), 0.0, (0.7, 0.7, 0.7)),
    ("lintel", (1.55, 0.2, 0.25), (-0.1, 2.1, 1.425), 0.0, (0.7, 0.7, 0.7)),
)
_SPHERE = ("sphere", 0.45, (-0.3, -1.0, 0.45), (0.3, 0.7, 0.35))
_CAMERA_POSE = look_at((4.2, -5.4, 4.6), (0.0, 0.3, 0.3), up=(0.0, 0.0, 1.0))
_CAMERA_YFOV = math.radians(42.0)


def _material(rgb):
    return pyrender.MetallicRoughnessMaterial(
        baseColorFactor=[float(c) for c in rgb] + [1.0], metallicFactor=0.0,
        roughnessFactor=1.0, emissiveFactor=[0.0, 0.0, 0.0], alphaMode="OPAQUE")


def _build_scene() -> OrderedScene:
    import trimesh

    scene = OrderedScene(bg_color=[0.0, 0.0, 0.0, 0.0], ambient_light=[0.0, 0.0, 0.0])
    for name, extents, centre, rot, rgb in _BOXES:
        tm = trimesh.creation.box(extents=extents)
        pose = trimesh.transformations.rotation_matrix(math.radians(rot), [0, 0, 1])
        pose[:3, 3] = centre
        scene.add(pyrender.Mesh.from_trimesh(tm, material=_material(rgb), smooth=False),
                  name=name, pose=np.round(pose, 12))
    name, radius, centre, rgb = _SPHERE
    tm = trimesh.creation.icosphere(subdivisions=4, radius=radius)
    pose = np.eye(4)
    pose[:3, 3] = centre
    scene.add(pyrender.Mesh.from_trimesh(tm, material=_material(rgb), smooth=True),
              name=name, pose=pose)
    camera = pyrender.PerspectiveCamera(yfov=_CAMERA_YFOV, znear=0.1, zfar=40.0)
    scene.add(camera, name="camera", pose=_CAMERA_POSE)
    return scene


_SHARED = SharedScene(lambda: _build_scene(), width=96, height=72,
                      shadow_map_size=DOME_SHADOW_MAP_SIZE)
_renderer_and_scene = _SHARED.get
_state_lock = _SHARED.lock


def _render_patches(directions, solid_angles, width, height) -> np.ndarray:
    renderer, scene = _renderer_and_scene()
    out = np.empty((len(directions), height, width, 3), np.float32)
    with _state_lock:
        renderer.width, renderer.height = width, height
        # one light moved from patch to patch (its shadow map is allocated once); it shines
        # along its -z axis, from the patch towards the scene: along -u
        light = pyrender.DirectionalLight(color=[1.0, 1.0, 1.0], intensity=1.0)
        node = pyrender.Node(name="patch", light=light, matrix=np.eye(4))
        scene.add_node(node)
        try:
            for i, (u, omega) in enumerate(zip(directions, solid_angles)):
                scene.set_pose(node, look_at(np.asarray(u), (0.0, 0.0, 0.0)))
                light.intensity = float(omega)
                out[i], _ = renderer.render(scene, shadows=True)
        finally:
            scene.remove_node(node)
    return out


@dataclass(frozen=True, eq=False)
class Dome:
    """One linear render per sky patch of the outdoor scene.

    Attributes
    ----------
    images : (P, H, W, 3) ndarray of float32
        ``images[i]``: the scene lit by patch ``i`` at unit radiance (linear RGB, pyrender's
        units: a Lambertian albedo ρ under irradiance E gives about ρE/π). Read-only.
    directions : (P, 3) ndarray of float64
        Patch centres (unit, towards the sky; x east, y north, z up).
    solid_angles : (P,) ndarray of float64
        [sr], summing to 2π.
    names : tuple of str
        ``patch000`` …
    subdivision : str
    params : dict
        The cache key.
    """

    images: np.ndarray
    directions: np.ndarray
    solid_angles: np.ndarray
    names: tuple
    subdivision: str
    params: dict = field(repr=False)

    def sky_weights(self, sky, sun_direction, **kw) -> np.ndarray:
        """``L̄_i`` (P,) or (T, P) of a sky.

        See :func:`rendspace_photo.daylight.coefficients.sky_patch_weights`.
        """
        from rendspace_photo.daylight.coefficients import sky_patch_weights

        return sky_patch_weights(sky, sun_direction, subdivision=self.subdivision, **kw)

    def under(self, sky, sun_direction, **kw) -> np.ndarray:
        """The exact image under a sky: ``Σ_i L̄_i B_i`` in float64.

        Parameters
        ----------
        sky : str or sky model
        sun_direction : (3,) or (T, 3) array_like
        **kw
            ``nodes``, ``sun_irradiance`` of ``sky_patch_weights``.

        Returns
        -------
        (H, W, 3) or (T, H, W, 3) ndarray of float64
        """
        w = self.sky_weights(sky, sun_direction, **kw)
        flat = self.images.reshape(len(self.images), -1).astype(np.float64)
        return (np.atleast_2d(w) @ flat).reshape((-1,) + self.images.shape[1:])[
            0 if w.ndim == 1 else slice(None)]


def dome_params(*, width: int = 96, height: int = 72, subdivision="tregenza") -> dict:
    """The cache key of a dome (``_fixtures.cache.cache_path`` says if it is cached)."""
    from rendspace_photo.daylight.patches import get_subdivision

    return {"scene_version": DOME_SCENE_VERSION, "pyrender_version": pyrender.__version__,
            "width": _positive_int(width, "width"), "height": _positive_int(height, "height"),
            "subdivision": get_subdivision(subdivision).name,
            "shadow_map_size": DOME_SHADOW_MAP_SIZE}


def render_dome(*, width: int = 96, height: int = 72, subdivision="tregenza",
                cache: bool = True) -> Dome:
    """Render (or load from the cache) the dome of the outdoor scene.

    Parameters
    ----------
    width, height : int, optional
        Image size [px].
    subdivision : str, optional
        ``tregenza`` (145 patches) or ``reinhart:N`` (``144 N² + 1``).
    cache : bool, optional
        Load from / store to the on-disk cache.

    Returns
    -------
    Dome
    """
    from rendspace_photo.daylight.patches import get_subdivision

    sub = get_subdivision(subdivision)
    params = dome_params(width=width, height=height, subdivision=sub.name)
    arrays = _cache.load(params) if cache else None
    if arrays is None:
        arrays = {"images": _render_patches(sub.directions, sub.solid_angles, width, height)}
        if cache:
            _cache.store(params, arrays)
    images = np.ascontiguousarray(arrays["images"], dtype=np.float32)
    images.flags.writeable = False
    return Dome(images=images, directions=sub.directions, solid_angles=sub.solid_angles,
                names=sub.patch_names(), subdivision=sub.name, params=params)


def patch_space(dome: Dome):
    """The dome as a rendering space of daylight coefficients (one ``light`` per patch)."""
    from rendspace_photo.daylight.coefficients import patch_lights
    from rendspace_photo.space import RenderingSpace

    names, lights = patch_lights(dome.subdivision)
    return RenderingSpace(dome.images, names, lights=lights, colour_space="linear-srgb",
                          provenance={"fixture": "rendspace_photo._fixtures.dome", **dome.params})


def sun_capture_space(dome: Dome, directions, *, sky="clear", **kw):
    """Sun captures made from the dome: the exact image under ``sky`` for each sun direction.

    Parameters
    ----------
    dome : Dome
    directions : (n, 3) array_like
        Capture sun directions (towards the sun, scene frame), above the horizon.
    sky : str or sky model, optional
    **kw
        ``nodes``, ``sun_irradiance`` of ``sky_patch_weights``.

    Returns
    -------
    RenderingSpace
        Lights ``sun00`` … of ``kind='sun'`` with their directions, float32 — what
        :func:`rendspace_photo.daylight.daylight_weights` steers.
    """
    from rendspace_photo.space import LightInfo, RenderingSpace

    d = np.atleast_2d(np.asarray(directions, dtype=np.float64))
    d = d / np.linalg.norm(d, axis=1, keepdims=True)
    imgs = dome.under(sky, d, **kw).reshape((len(d),) + dome.images.shape[1:])
    width = max(2, len(str(len(d) - 1)))
    sky_name = sky if isinstance(sky, str) else getattr(sky, "name", "custom")
    return RenderingSpace(imgs.astype(np.float32), [f"sun{i:0{width}d}" for i in range(len(d))],
                          lights=[LightInfo(kind="sun", direction=tuple(s)) for s in d],
                          colour_space="linear-srgb",
                          provenance={"fixture": "rendspace_photo._fixtures.dome", "sky": sky_name,
                                      **dome.params})
