"""Where numba keeps the package's compiled kernels: a user cache folder, not the package tree.

numba caches ``cache=True`` functions next to their source (``__pycache__`` inside the
installed package) unless ``NUMBA_CACHE_DIR`` says otherwise; an installed package tree may be
read-only or shared, and a cache inside it is lost with every reinstall. Imported first by the
package's ``__init__`` (before any module imports numba), this sets ``NUMBA_CACHE_DIR`` to

* ``$XDG_CACHE_HOME/rendspace_photo/numba`` or ``~/.cache/rendspace_photo/numba`` (Linux, BSD),
* ``~/Library/Caches/rendspace_photo/numba`` (macOS),
* ``%LOCALAPPDATA%\\rendspace_photo\\Cache\\numba`` (Windows),

the folders ``platformdirs.user_cache_dir`` names, unless the user set ``NUMBA_CACHE_DIR``
(then theirs is kept) or the folder cannot be created (then numba's default stays). numba names
each cached file after the source file's full path, so several checkouts share the folder
without clashing. ``rendspace warmup`` (``make setup`` runs it) fills it once, so no command pays
the compilation (:mod:`rendspace_photo.warmup`).
"""
from __future__ import annotations

import os
import sys
from typing import Any
from pathlib import Path

__all__ = ["cache_dir", "configure"]


def cache_dir() -> Path:
    """The user cache folder for the package's compiled kernels (see the module docstring)."""
    if sys.platform == "win32":
        base = Path(os.environ.get("LOCALAPPDATA") or Path.home() / "AppData" / "Local")
        return base / "rendspace_photo" / "Cache" / "numba"
    if sys.platform == "darwin":
        return Path.home() / "Library" / "Caches" / "rendspace_photo" / "numba"
    xdg = os.environ.get("XDG_CACHE_HOME")
    base = Path(xdg) if xdg and Path(xdg).is_absolute() else Path.home() / ".cache"
    return base / "rendspace_photo" / "numba"


def configure() -> str | None:
    """Set ``NUMBA_CACHE_DIR`` (see the module docstring); returns the folder numba will use."""
    if os.environ.get("NUMBA_CACHE_DIR"):
        return os.environ["NUMBA_CACHE_DIR"]
    try:
        path = cache_dir()
        path.mkdir(parents=True, exist_ok=True)
    except (OSError, RuntimeError):   # no home folder, read-only file system: numba's default
        return None
    os.environ["NUMBA_CACHE_DIR"] = str(path)
    config: Any = sys.modules.get("numba.core.config")
    if config is not None and not getattr(config, "CACHE_DIR", ""):
        config.CACHE_DIR = str(path)   # numba was imported first: it read the environment already
    return str(path)


configure()
