"""rendspace_photo — relight a photographed scene after the fact.

Light adds linearly: the linear, aligned, exposure-normalised frames of a static scene shot once
per light form a *rendering space* (Nimeroff, Dorsey, Simoncelli & Badler 1995), and every
lighting the basis spans is a weighted sum of it, with scalar, RGB, 3×3 or M×N module weights.

The public names are imported when first used (module ``__getattr__``, PEP 562), so that
``import rendspace_photo`` — and every ``rendspace`` command — loads only what it needs
(numba, for instance, only for the commands that run a compiled kernel; docs/architecture.md,
start-up).

``rendspace_photo.relight`` is the relight subpackage, and calling it relights:
``relight(space, weights)`` is :func:`rendspace_photo.relight.relight` (the subpackage is a
callable module), so ``from rendspace_photo import relight`` gives the same object whether or
not ``rendspace_photo.relight.kernel`` was imported first.
"""
import warnings as _warnings

from . import _numba_cache  # noqa: F401  (NUMBA_CACHE_DIR before numba is imported)
from ._lazy import lazy_exports as _lazy_exports

# colour-science warns on import when matplotlib, for its plotting, is missing; rendspace never
# plots through colour, and matplotlib is only the optional `docs` extra.
_warnings.filterwarnings("ignore", message='"Matplotlib" related API features are not available')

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

#: Public name → the module that defines it (imported on first use); ``relight`` is the
#: callable subpackage itself.
__getattr__, __dir__ = _lazy_exports(__name__, {
    "RenderingSpace": ".space",
    "LightInfo": ".space",
    "load_space": ".io.store",
    "save_space": ".io.store",
    "RendspaceError": ".errors",
    "InputError": ".errors",
}, modules=("relight",))
