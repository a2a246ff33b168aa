"""rendspace_photo — relight a photographed scene after the fact.

Light adds linearly: the linear, aligned, exposure-normalised frames of a static scene shot once
per light form a *rendering space* (Nimeroff, Dorsey, Simoncelli & Badler 1995), and every
lighting the basis spans is a weighted sum of it, with scalar, RGB, 3×3 or M×N module weights.
"""
from .errors import InputError, RendspaceError
from .io.store import load_space, save_space
from .relight import relight
from .space import LightInfo, RenderingSpace

__version__ = "0.1.0"

__all__ = [
    "RenderingSpace",
    "LightInfo",
    "load_space",
    "save_space",
    "relight",
    "RendspaceError",
    "InputError",
    "__version__",
]
