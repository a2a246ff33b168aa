"""Synthetic ground-truth fixtures: linear float renders of a small room, one image per light.

The renderer (``linear_renderer``, pyrender: the ``demo`` extra) is imported on first use of a
name that needs it; importing it sets ``PYOPENGL_PLATFORM=egl`` unless already set (it must
happen before PyOpenGL/pyrender are imported) and renders headless via EGL (Mesa llvmpipe works
without a GPU).
"""

import importlib

#: Public name → the submodule that defines it. Imported on first use, so the analytic sky
#: scene and the DNG writer (``rendspace_photo._fixtures.analytic_sky``, ``.dng``) work without the
#: renderer, which only the room and the dome need (``pip install 'rendspace_photo[demo]'``).
_LAZY = {"LinearRenderer": "linear_renderer", "OrderedScene": "linear_renderer",
         "ROOM_LIGHTS": "room", "LightSpec": "room", "RoomRender": "room",
         "render_lights": "room", "render_room": "room"}


def __getattr__(name):
    if name in _LAZY:
        return getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")

__all__ = [
    "LinearRenderer",
    "LightSpec",
    "OrderedScene",
    "ROOM_LIGHTS",
    "RoomRender",
    "render_lights",
    "render_room",
]
