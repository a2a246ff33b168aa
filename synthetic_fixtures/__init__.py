"""Synthetic ground-truth fixtures: linear float renders of a small room, one image per light.

Importing this package sets ``PYOPENGL_PLATFORM=egl`` unless already set (it
must happen before PyOpenGL/pyrender are imported) and renders headless via
EGL (Mesa llvmpipe works without a GPU).
"""

from .linear_renderer import LinearRenderer, OrderedScene
from .room import ROOM_LIGHTS, LightSpec, RoomRender, render_lights, render_room

__all__ = [
    "LinearRenderer",
    "LightSpec",
    "OrderedScene",
    "ROOM_LIGHTS",
    "RoomRender",
    "render_lights",
    "render_room",
]
