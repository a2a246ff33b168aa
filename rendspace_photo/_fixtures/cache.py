"""On-disk cache of rendered fixture arrays, keyed by their parameters.

An entry is an uncompressed ``.npz`` file named ``<sha256>.npz`` where the
hash is taken over :func:`canonical_json` of the parameter mapping (image
size, light rig, scene version, pyrender version, ...).  The canonical JSON is
also stored inside the file and checked on load, so a stale or foreign file
is never returned.  Files are written to a temporary name in the same
directory and moved into place with :func:`os.replace`, so concurrent
writers and interrupted runs never leave a partial entry under the final name.

The cache directory is ``$RENDSPACE_FIXTURE_CACHE`` if that variable is set
(and non-empty), else ``rendspace_photo/_fixtures/.cache/`` next to this module.
"""

from __future__ import annotations

import hashlib
import json
import os
import tempfile
import zipfile
from collections.abc import Mapping
from pathlib import Path

import numpy as np

__all__ = ["ENV_VAR", "cache_dir", "cache_key", "cache_path", "canonical_json", "load", "store"]

#: Environment variable overriding the cache directory.
ENV_VAR = "RENDSPACE_FIXTURE_CACHE"

_PARAMS_FIELD = "__params_json__"


def cache_dir() -> Path:
    """Return the cache directory (not created).

    Returns
    -------
    pathlib.Path
        ``$RENDSPACE_FIXTURE_CACHE`` if set and non-empty, else the ``.cache``
        directory inside the ``rendspace_photo._fixtures`` package.
    """
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env).expanduser()
    return Path(__file__).resolve().parent / ".cache"


def canonical_json(params: Mapping) -> str:
    """Serialise parameters deterministically.

    Parameters
    ----------
    params : Mapping
        JSON-compatible mapping (str keys; str, bool, int, float, None, lists
        and nested mappings).  NaN and infinity are rejected.

    Returns
    -------
    str
        Compact JSON with sorted keys; floats use Python's shortest
        round-tripping representation.
    """
    return json.dumps(params, sort_keys=True, separators=(",", ":"), allow_nan=False)


def cache_key(params: Mapping) -> str:
    """Return the hex SHA-256 of :func:`canonical_json` of ``params``."""
    return hashlib.sha256(canonical_json(params).encode("utf-8")).hexdigest()


def cache_path(params: Mapping) -> Path:
    """Return the file an entry for ``params`` is (or would be) stored in."""
    return cache_dir() / f"{cache_key(params)}.npz"


def load(params: Mapping) -> dict[str, np.ndarray] | None:
    """Load the cached arrays for ``params``.

    Parameters
    ----------
    params : Mapping
        The parameters the entry was stored with.

    Returns
    -------
    dict of str to numpy.ndarray or None
        The stored arrays (fresh in-memory copies), or ``None`` if there is
        no entry, it cannot be read, or its embedded parameters differ.
    """
    path = cache_path(params)
    if not path.is_file():
        return None
    expected = canonical_json(params)
    try:
        with np.load(path, allow_pickle=False) as npz:
            if _PARAMS_FIELD not in npz.files or str(npz[_PARAMS_FIELD][()]) != expected:
                return None
            return {name: npz[name] for name in npz.files if name != _PARAMS_FIELD}
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None


def store(params: Mapping, arrays: Mapping[str, np.ndarray]) -> Path:
    """Atomically write ``arrays`` as the cache entry for ``params``.

    Parameters
    ----------
    params : Mapping
        Parameters identifying the entry (see :func:`cache_key`).
    arrays : Mapping of str to numpy.ndarray
        Non-object arrays to store; names must be valid identifiers.

    Returns
    -------
    pathlib.Path
        The final path of the entry.
    """
    if _PARAMS_FIELD in arrays:
        raise ValueError(f"array name {_PARAMS_FIELD!r} is reserved")
    path = cache_path(params)
    path.parent.mkdir(parents=True, exist_ok=True)
    payload = {name: np.asarray(a) for name, a in arrays.items()}
    payload[_PARAMS_FIELD] = np.array(canonical_json(params))
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.stem}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "wb") as f:
            np.savez(f, **payload)  # type: ignore[arg-type]  # numpy's stub types **kwds as bool
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except FileNotFoundError:
            pass
        raise
    return path
