"""Headless pyrender renderer that returns linear, unclamped float32 radiance.

Stock pyrender 0.1.45 is unsuitable for ground truth: its mesh fragment shader
gamma-encodes (``pow(c, 1/2.2)``) and clamps to [0, 1], and its offscreen
framebuffers are 8-bit ``GL_RGBA`` read back as ``GL_UNSIGNED_BYTE``.  This
module fixes all three without touching site-packages:

* a private copy of pyrender's shader directory is generated at runtime with
  the single gamma/clamp line of ``mesh.frag`` replaced by a plain linear
  write (it fails loudly if the expected line is not there);
* :class:`_LinearGLRenderer`, a :class:`pyrender.Renderer` subclass, compiles
  its programs from that directory, renders into ``GL_RGBA32F`` multisample
  and resolve renderbuffers and reads them back as ``GL_FLOAT``;
* :class:`LinearRenderer` owns an EGL context (surfaceless, works on Mesa
  llvmpipe without a GPU) and that renderer.

It also provides :class:`OrderedScene`, a :class:`pyrender.Scene` whose mesh
and light nodes iterate in insertion order, so that repeated renders of the
same scene are bit-identical (stock scenes iterate Python sets of nodes, whose
order depends on memory addresses, which changes the floating-point summation
order of the lights from run to run).

Importing this module sets ``PYOPENGL_PLATFORM=egl`` unless the variable is
already set, and defines the ``np.infty`` alias that pyrender 0.1.45 needs on
numpy 2; both must happen before pyrender (or PyOpenGL) is first imported.
"""

from __future__ import annotations

import atexit
import functools
import os
import shutil
import sys
import tempfile
import threading
from pathlib import Path

os.environ.setdefault("PYOPENGL_PLATFORM", "egl")

import numpy as np  # noqa: E402

if not hasattr(np, "infty"):
    # pyrender 0.1.45 reads ``np.infty`` (removed in numpy 2) in Mesh.bounds.
    np.infty = np.inf  # type: ignore[attr-defined]

import pyrender  # noqa: E402
from OpenGL import GL  # noqa: E402
from pyrender.constants import RenderFlags  # noqa: E402
from pyrender.light import DirectionalLight, PointLight, SpotLight  # noqa: E402
from pyrender.shader_program import ShaderProgramCache  # noqa: E402
from pyrender.texture import Texture  # noqa: E402

__all__ = ["LinearRenderer", "OrderedScene", "SharedScene", "linear_shader_dir"]

#: The line of pyrender's ``mesh.frag`` that gamma-encodes and clamps.
GAMMA_LINE = (
    "frag_color = clamp(vec4(pow(color.xyz, vec3(1.0/2.2)), "
    "color.a * base_color.a), 0.0, 1.0);"
)
#: Its linear, unclamped replacement.
LINEAR_LINE = "frag_color = vec4(color.xyz, color.a * base_color.a);"

#: Render flags used by :meth:`LinearRenderer.render` when ``shadows=True``.
#: Point-light shadows are not implemented in pyrender 0.1.45.
SHADOW_FLAGS = RenderFlags.SHADOWS_DIRECTIONAL | RenderFlags.SHADOWS_SPOT

_shader_lock = threading.Lock()
_shader_dir: Path | None = None


def linear_shader_dir() -> Path:
    """Return the private directory holding the linear copy of pyrender's shaders.

    The directory is created on first call (one per process, under the system
    temporary directory, removed at interpreter exit) by copying the installed
    pyrender's ``shaders`` directory and replacing the gamma/clamp output line
    of ``mesh.frag`` with a linear write.

    Returns
    -------
    pathlib.Path
        Directory containing the patched shader sources.

    Raises
    ------
    RuntimeError
        If the installed ``mesh.frag`` does not contain exactly one copy of
        the expected gamma line (i.e. pyrender changed and this patch would
        silently not apply).
    """
    global _shader_dir
    with _shader_lock:
        if _shader_dir is not None and (_shader_dir / "mesh.frag").is_file():
            return _shader_dir
        src = Path(pyrender.__file__).resolve().parent / "shaders"
        text = (src / "mesh.frag").read_text()
        count = text.count(GAMMA_LINE)
        if count != 1:
            raise RuntimeError(
                f"expected exactly one gamma-encoding line in {src / 'mesh.frag'} "
                f"(found {count}); pyrender {pyrender.__version__} is not the "
                f"version this linear patch was written for. Expected line:\n"
                f"    {GAMMA_LINE}"
            )
        dst = Path(tempfile.mkdtemp(prefix="rendspace-linear-shaders-"))
        atexit.register(shutil.rmtree, dst, ignore_errors=True)
        shader_dst = dst / "shaders"
        shutil.copytree(src, shader_dst)
        (shader_dst / "mesh.frag").write_text(text.replace(GAMMA_LINE, LINEAR_LINE))
        _shader_dir = shader_dst
        return _shader_dir


class OrderedScene(pyrender.Scene):
    """A :class:`pyrender.Scene` whose mesh and light nodes iterate in insertion order.

    pyrender keeps nodes in sets; the renderer sums lights (and draws meshes
    with equal camera distance) in set iteration order, which depends on
    object addresses.  This subclass returns ``light_nodes`` and
    ``mesh_nodes`` as lists sorted by insertion order, so that a given scene
    renders bit-identically every time and in every process.

    Parameters are those of :class:`pyrender.Scene`.
    """

    def __init__(self, *args, **kwargs):
        self._insertion_order: dict = {}
        self._insertion_counter = 0
        super().__init__(*args, **kwargs)

    def add_node(self, node, parent_node=None):  # noqa: D102 (pyrender API)
        super().add_node(node, parent_node=parent_node)
        self._insertion_order[node] = self._insertion_counter
        self._insertion_counter += 1

    def _remove_node(self, node):
        super()._remove_node(node)
        self._insertion_order.pop(node, None)

    def clear(self):  # noqa: D102 (pyrender API)
        super().clear()
        self._insertion_order = {}

    def _ordered(self, nodes):
        return sorted(nodes, key=self._insertion_order.__getitem__)

    @property
    def mesh_nodes(self):
        """list of :class:`pyrender.Node` : Mesh nodes, in insertion order."""
        return self._ordered(self._mesh_nodes)

    @property
    def light_nodes(self):
        """list of :class:`pyrender.Node` : Light nodes, in insertion order."""
        return self._ordered(
            self._point_light_nodes | self._spot_light_nodes | self._directional_light_nodes
        )


class _LinearGLRenderer(pyrender.Renderer):
    """pyrender Renderer producing linear float32 colour (needs a current GL context).

    Parameters
    ----------
    viewport_width, viewport_height : int
        Framebuffer size in pixels.
    shadow_map_size : int
        Side of the square depth texture used for each shadowed light (a
        power of two).  pyrender's default is 2048.
    max_point_lights : int
        Size of the shader's point-light array (pyrender's default ``MAX_N_LIGHTS``
        is 4 and further lights are silently dropped).
    """

    def __init__(self, viewport_width, viewport_height, *, shadow_map_size, max_point_lights):
        super().__init__(viewport_width, viewport_height)
        self.shadow_map_size = int(shadow_map_size)
        self.max_point_lights = int(max_point_lights)
        self._program_cache = ShaderProgramCache(shader_dir=str(linear_shader_dir()))
        self._dummy_shadow_texture = None

    # -- lights and shadows -------------------------------------------------

    def _compute_max_n_lights(self, flags):
        max_n = super()._compute_max_n_lights(flags)
        if not flags & RenderFlags.SHADOWS_POINT:
            # Unshadowed point lights use no texture units: only the uniform
            # array size limits them.
            max_n[2] = self.max_point_lights
        return max_n

    def render(self, scene, flags, seg_node_map=None):
        # Allocate shadow maps at our size before pyrender allocates its 2048^2
        # default (it only creates a texture when the light has none).
        for light in scene.lights:
            wants = (
                (isinstance(light, DirectionalLight) and flags & RenderFlags.SHADOWS_DIRECTIONAL)
                or (isinstance(light, SpotLight) and flags & RenderFlags.SHADOWS_SPOT)
                or (isinstance(light, PointLight) and flags & RenderFlags.SHADOWS_POINT)
            )
            if wants and light.shadow_texture is None:
                light._generate_shadow_texture(size=self.shadow_map_size)
        if self._dummy_shadow_texture is None:
            # Created here, not while binding lights: Texture._add_to_context
            # ends with glBindTexture(..., 0) on the active unit, which would
            # unbind a shadow map bound just before.
            self._dummy_shadow_texture = Texture(
                width=1, height=1, source_channels="D", data_format=GL.GL_FLOAT
            )
            self._dummy_shadow_texture._add_to_context()
        return super().render(scene, flags, seg_node_map)

    def _bind_lighting(self, scene, program, node, flags):
        super()._bind_lighting(scene, program, node, flags)
        # Point every unused shadow-map sampler slot at one persistent dummy
        # depth texture.  Otherwise those samplers keep stale unit numbers from
        # earlier passes, the texture state seen by the shader differs from
        # pass to pass, and Mesa's llvmpipe JIT-compiles a new variant of the
        # (large) mesh shader each time -- up to ~1 s per new light set.
        max_n = self._compute_max_n_lights(flags)
        unused = []
        if flags & RenderFlags.SHADOWS_DIRECTIONAL:
            n = len(scene.directional_light_nodes)
            unused += [f"directional_lights[{i}].shadow_map" for i in range(n, max_n[0])]
        if flags & RenderFlags.SHADOWS_SPOT:
            n = len(scene.spot_light_nodes)
            unused += [f"spot_lights[{i}].shadow_map" for i in range(n, max_n[1])]
        if unused:
            self._bind_texture(self._dummy_shadow_texture, unused[0], program)
            unit = self._texture_alloc_idx - 1
            for name in unused[1:]:
                program.set_uniform(name, unit)

    def delete(self):
        if self._dummy_shadow_texture is not None:
            self._dummy_shadow_texture.delete()
            self._dummy_shadow_texture = None
        super().delete()

    def _configure_shadow_mapping_viewport(self, light, flags):
        super()._configure_shadow_mapping_viewport(light, flags)
        size = light.shadow_texture.width
        GL.glViewport(0, 0, size, size)

    # -- float framebuffers ---------------------------------------------------

    def _configure_main_framebuffer(self):
        # Same as pyrender's, with GL_RGBA32F colour storage.
        if self._main_fb is not None and (
            self.viewport_width != self._main_fb_dims[0]
            or self.viewport_height != self._main_fb_dims[1]
        ):
            self._delete_main_framebuffer()
        if self._main_fb is not None:
            return
        w, h = self.viewport_width, self.viewport_height

        self._main_cb, self._main_db = GL.glGenRenderbuffers(2)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_cb)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_RGBA32F, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_db)
        GL.glRenderbufferStorage(GL.GL_RENDERBUFFER, GL.GL_DEPTH_COMPONENT24, w, h)
        self._main_fb = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
        GL.glFramebufferRenderbuffer(
            GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, self._main_cb
        )
        GL.glFramebufferRenderbuffer(
            GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, self._main_db
        )
        _check_framebuffer("resolve")

        self._main_cb_ms, self._main_db_ms = GL.glGenRenderbuffers(2)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_cb_ms)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, 4, GL.GL_RGBA32F, w, h)
        GL.glBindRenderbuffer(GL.GL_RENDERBUFFER, self._main_db_ms)
        GL.glRenderbufferStorageMultisample(GL.GL_RENDERBUFFER, 4, GL.GL_DEPTH_COMPONENT24, w, h)
        self._main_fb_ms = GL.glGenFramebuffers(1)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb_ms)
        GL.glFramebufferRenderbuffer(
            GL.GL_DRAW_FRAMEBUFFER, GL.GL_COLOR_ATTACHMENT0, GL.GL_RENDERBUFFER, self._main_cb_ms
        )
        GL.glFramebufferRenderbuffer(
            GL.GL_DRAW_FRAMEBUFFER, GL.GL_DEPTH_ATTACHMENT, GL.GL_RENDERBUFFER, self._main_db_ms
        )
        _check_framebuffer("multisample")
        self._main_fb_dims = (w, h)

    def _read_main_framebuffer(self, scene, flags):
        # Same as pyrender's (MSAA resolve, linear depth), colour read as GL_FLOAT.
        width, height = self._main_fb_dims
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb_ms)
        GL.glBindFramebuffer(GL.GL_DRAW_FRAMEBUFFER, self._main_fb)
        GL.glBlitFramebuffer(
            0, 0, width, height, 0, 0, width, height, GL.GL_COLOR_BUFFER_BIT, GL.GL_NEAREST
        )
        GL.glBlitFramebuffer(
            0, 0, width, height, 0, 0, width, height, GL.GL_DEPTH_BUFFER_BIT, GL.GL_NEAREST
        )
        GL.glBindFramebuffer(GL.GL_READ_FRAMEBUFFER, self._main_fb)
        GL.glPixelStorei(GL.GL_PACK_ALIGNMENT, 1)

        depth_buf = GL.glReadPixels(0, 0, width, height, GL.GL_DEPTH_COMPONENT, GL.GL_FLOAT)
        depth_im = _as_image(depth_buf, height, width, 1)[..., 0]
        inf_inds = depth_im == 1.0
        depth_im = 2.0 * depth_im - 1.0
        z_near = scene.main_camera_node.camera.znear
        z_far = scene.main_camera_node.camera.zfar
        noninf = ~inf_inds
        if z_far is None:
            depth_im[noninf] = 2 * z_near / (1.0 - depth_im[noninf])
        else:
            depth_im[noninf] = (2.0 * z_near * z_far) / (
                z_far + z_near - depth_im[noninf] * (z_far - z_near)
            )
        depth_im[inf_inds] = 0.0
        if flags & RenderFlags.DEPTH_ONLY:
            return depth_im

        fmt, nch = (GL.GL_RGBA, 4) if flags & RenderFlags.RGBA else (GL.GL_RGB, 3)
        color_buf = GL.glReadPixels(0, 0, width, height, fmt, GL.GL_FLOAT)
        color_im = _as_image(color_buf, height, width, nch)
        return color_im, depth_im

    def __del__(self):
        # pyrender's __del__ issues glDelete* calls in whatever context happens
        # to be current, which can free another renderer's objects.  Resources
        # are released explicitly by LinearRenderer.delete() instead.
        pass


def _check_framebuffer(which):
    status = GL.glCheckFramebufferStatus(GL.GL_DRAW_FRAMEBUFFER)
    if status != GL.GL_FRAMEBUFFER_COMPLETE:
        raise RuntimeError(f"incomplete float32 {which} framebuffer (status 0x{int(status):x})")


def _as_image(buf, height, width, channels):
    """Convert a glReadPixels float buffer to a top-down (H, W, C) float32 array."""
    arr = np.frombuffer(buf, dtype=np.float32)
    if arr.size != height * width * channels:
        raise RuntimeError(
            f"glReadPixels returned {arr.size} floats, expected {height * width * channels}"
        )
    return np.ascontiguousarray(arr.reshape(height, width, channels)[::-1])


@functools.cache
def _shared_display_platform_class():
    from pyrender.platforms import egl

    class _SharedDisplayEGLPlatform(egl.EGLPlatform):
        """pyrender's EGL platform, minus ``eglTerminate``.

        pyrender's ``EGLPlatform.delete_context`` -- also run by
        ``Platform.__del__`` whenever a platform object is garbage collected
        -- terminates the EGL display.  The display is shared by every
        context in the process, so that breaks all other live renderers
        (``EGL_BAD_DISPLAY``).  This subclass only destroys its own context.
        """

        def delete_context(self):
            from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglDestroyContext, eglMakeCurrent

            if self._egl_display is not None and self._egl_context is not None:
                eglMakeCurrent(self._egl_display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)
                eglDestroyContext(self._egl_display, self._egl_context)
            self._egl_context = None

        def release(self):
            from OpenGL.EGL import EGL_NO_CONTEXT, EGL_NO_SURFACE, eglMakeCurrent

            eglMakeCurrent(self._egl_display, EGL_NO_SURFACE, EGL_NO_SURFACE, EGL_NO_CONTEXT)

    return _SharedDisplayEGLPlatform


def _create_platform(width, height):
    platform = os.environ.get("PYOPENGL_PLATFORM")
    if platform != "egl":
        raise RuntimeError(
            f"LinearRenderer needs PYOPENGL_PLATFORM=egl (it is {platform!r}); set it "
            "before PyOpenGL or pyrender is first imported"
        )
    from pyrender.platforms import egl

    device_id = int(os.environ.get("EGL_DEVICE_ID", "0"))
    cls = _shared_display_platform_class()
    plat = cls(width, height, device=egl.get_device_by_index(device_id))
    plat.init_context()
    return plat


class LinearRenderer:
    """Offscreen EGL renderer returning linear float32 radiance.

    Output is the raw sum of pyrender's per-light shading terms: no gamma, no
    clamping, no 8-bit quantisation, so it is linear in every light's colour
    and intensity (up to float32 rounding).  Background pixels take the
    scene's ``bg_color``; use ``[0, 0, 0, 0]`` for ground truth.

    Notes
    -----
    * Keep one long-lived instance per process; it may be resized freely.
    * A pyrender mesh is uploaded to the first renderer that draws it: do not
      share a scene between renderers.
    * Shadows are supported for spot and directional lights only (pyrender
      0.1.45 has no point-light shadows); ambient light is never shadowed.
    * :meth:`render` raises instead of silently dropping lights beyond the
      shader's per-type capacity (see :meth:`capacity`).
    * EGL contexts are per thread; calls are serialised by an internal lock
      and the context is released after each render.
    * :meth:`delete` and garbage collection destroy only this renderer's
      context, never the process-wide EGL display.  Stock
      ``pyrender.OffscreenRenderer.delete()`` (and the garbage collection of
      any stock pyrender EGL platform) *does* terminate it, breaking every
      other renderer in the process: avoid mixing the two.

    Parameters
    ----------
    width, height : int
        Image size in pixels.
    shadow_map_size : int, optional
        Side, in texels, of each light's square shadow map (power of two).
    max_point_lights : int, optional
        Maximum number of (unshadowed) point lights per render.
    """

    def __init__(self, width, height, *, shadow_map_size=1024, max_point_lights=16):
        size = int(shadow_map_size)
        if size <= 0 or size & (size - 1):
            raise ValueError(
                f"shadow_map_size must be a positive power of two, got {shadow_map_size!r}")
        self.width = width
        self.height = height
        self._lock = threading.Lock()
        self._context = _create_platform(self.width, self.height)
        try:
            self._renderer = _LinearGLRenderer(
                self.width, self.height, shadow_map_size=size, max_point_lights=max_point_lights
            )
        finally:
            self._context.release()

    @property
    def width(self) -> int:
        """int : Image width in pixels."""
        return self._width

    @width.setter
    def width(self, value):
        self._width = _positive_int(value, "width")

    @property
    def height(self) -> int:
        """int : Image height in pixels."""
        return self._height

    @height.setter
    def height(self, value):
        self._height = _positive_int(value, "height")

    @property
    def shadow_map_size(self) -> int:
        """int : Side of each light's shadow map, in texels."""
        return self._renderer.shadow_map_size

    def capacity(self, *, shadows=True) -> dict[str, int]:
        """Maximum number of lights of each type one render can use.

        Parameters
        ----------
        shadows : bool, optional
            Whether spot/directional shadows are enabled (shadowed lights each
            take a texture unit).

        Returns
        -------
        dict
            ``{"directional": n, "spot": n, "point": n}``.
        """
        flags = SHADOW_FLAGS if shadows else RenderFlags.NONE
        with self._lock:
            self._context.make_current()
            try:
                d, s, p = self._renderer._compute_max_n_lights(flags)
            finally:
                self._context.release()
        return {"directional": int(d), "spot": int(s), "point": int(p)}

    def render(self, scene, *, shadows=True):
        """Render a scene to linear float32 colour and linear depth.

        Parameters
        ----------
        scene : pyrender.Scene
            Scene with a main camera.  Use :class:`OrderedScene` for
            bit-reproducible results and a black ``bg_color``.
        shadows : bool, optional
            Enable shadow mapping for spot and directional lights.

        Returns
        -------
        color : numpy.ndarray, shape (H, W, 3), float32
            Linear radiance in pyrender's units (light ``color * intensity``
            times BRDF; unbounded above), row 0 at the top of the image.
        depth : numpy.ndarray, shape (H, W), float32
            Camera-space depth in scene units, 0 where nothing was hit.

        Raises
        ------
        ValueError
            If the scene has more lights of one type than :meth:`capacity`
            allows (pyrender would drop the extra ones silently).
        """
        flags = RenderFlags.OFFSCREEN | (SHADOW_FLAGS if shadows else RenderFlags.NONE)
        with self._lock:
            if self._renderer is None:
                raise RuntimeError("LinearRenderer has been deleted")
            self._context.make_current()
            try:
                d, s, p = self._renderer._compute_max_n_lights(flags)
                counts = {
                    "directional": (len(scene.directional_light_nodes), d),
                    "spot": (len(scene.spot_light_nodes), s),
                    "point": (len(scene.point_light_nodes), p),
                }
                for kind, (n, cap) in counts.items():
                    if n > cap:
                        raise ValueError(
                            f"scene has {n} {kind} lights but one render supports at most "
                            f"{cap} (shadows={shadows}); render in several passes and sum"
                        )
                self._renderer.viewport_width = self.width
                self._renderer.viewport_height = self.height
                color, depth = self._renderer.render(scene, flags)
            finally:
                self._context.release()
        return color, depth

    def delete(self):
        """Free this renderer's GL resources and destroy its EGL context.

        Other renderers in the process are unaffected (the shared EGL display
        is not terminated).
        """
        with self._lock:
            if self._renderer is None:
                return
            self._context.make_current()
            try:
                self._renderer.delete()
            finally:
                self._renderer = None
                self._context.delete_context()

    def __del__(self):
        if sys is None or sys.is_finalizing():
            return
        try:
            self.delete()
        except Exception:  # pragma: no cover - best effort during garbage collection
            pass


def _positive_int(value, name):
    ivalue = int(value)
    if ivalue != value or ivalue <= 0:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return ivalue


class SharedScene:
    """One renderer and one scene per process for a fixture, built on first use.

    pyrender binds meshes to the first renderer that draws them, and tearing EGL renderers down
    is fragile, so each fixture keeps one of each. ``lock`` serialises everything that changes
    the renderer or the scene (size, lights, poses) and renders.
    """

    def __init__(self, build_scene, *, width: int, height: int, shadow_map_size: int):
        self._build = build_scene
        self._size = (width, height, shadow_map_size)
        self._pair = None
        self.lock = threading.Lock()

    def get(self):
        """``(renderer, scene)``, created the first time."""
        with self.lock:
            if self._pair is None:
                w, h, smap = self._size
                self._pair = (LinearRenderer(w, h, shadow_map_size=smap), self._build())
            return self._pair

