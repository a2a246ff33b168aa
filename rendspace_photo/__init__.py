"""rendspace_photo — relight a photographed scene after the fact.

Light adds linearly: the linear, aligned, exposure-normalised frames of a static scene shot once
per light form a *rendering space* (Nimeroff, Dorsey, Simoncelli & Badler 1995), and every
lighting the basis spans is a weighted sum of it, with scalar, RGB, 3×3 or M×N module weights.
"""
import warnings as _warnings

# colour-science warns on import when matplotlib, for its plotting, is missing; rendspace never
# plots through colour, and matplotlib is only the optional `docs` extra.
_warnings.filterwarnings("ignore", message='"Matplotlib" related API features are not available')

from .errors import InputError, RendspaceError  # noqa: E402
from .io.store import load_space, save_space  # noqa: E402
from .relight import relight  # noqa: E402
from .space import LightInfo, RenderingSpace  # noqa: E402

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
