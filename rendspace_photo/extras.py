"""Optional dependencies: which extra provides a missing module, and the error that says so."""
from __future__ import annotations

from .errors import MissingExtraError

__all__ = ["RENDERER_MODULES", "requires_extra"]

#: Top-level modules of the optional renderer (the ``demo`` extra) and plotting (``docs``).
RENDERER_MODULES = frozenset({"pyrender", "trimesh", "OpenGL", "matplotlib"})


def requires_extra(exc: ImportError, what: str, extra: str = "demo") -> Exception:
    """The error to raise for ``exc``: a :class:`~.errors.MissingExtraError` naming the extra when
    a module of :data:`RENDERER_MODULES` is missing, else ``exc`` itself.

    Parameters
    ----------
    exc : ImportError
        What the import raised.
    what : str
        The capability that needs it, for the message (``"rendspace demo"``).
    extra : str, optional
        The extra that installs it.
    """
    name = (getattr(exc, "name", None) or "").split(".")[0]
    if name in RENDERER_MODULES:
        return MissingExtraError(f"{what} needs {name}, an optional dependency: "
                                 f"pip install 'rendspace_photo[{extra}]' (make {extra} does it)")
    return exc
