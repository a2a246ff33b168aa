"""Safe output: never a partial file, never an overwrite without ``force``, never an input.

Every file rendspace writes goes through :func:`atomic_output`: the data is written to a
temporary file in the destination directory (same extension, so format-by-extension writers
work), then renamed over the destination in one step. A failure removes the temporary file.
"""
from __future__ import annotations

import contextlib
import os
import secrets
from collections.abc import Iterable, Iterator
from pathlib import Path

from ..errors import InputError, OutputExistsError

__all__ = ["atomic_output", "check_output", "check_not_input"]


def check_output(path, *, force: bool = False) -> Path:
    """Validate an output path before any work is done.

    Raises
    ------
    InputError
        If the directory does not exist, or the path is a directory.
    OutputExistsError
        If the file exists and ``force`` is False.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise InputError(f"output directory {str(parent)!r} does not exist")
    if p.is_dir():
        raise InputError(f"output {str(p)!r} is a directory")
    if p.exists() and not force:
        raise OutputExistsError(f"output {str(p)!r} exists (use --force to replace it)")
    return p


def check_not_input(output, inputs: Iterable) -> None:
    """Refuse an output path that names one of the inputs (it would be overwritten)."""
    out = Path(output)
    for src in inputs:
        s = Path(src)
        same = False
        if out.exists() and s.exists():
            same = os.path.samefile(out, s)
        else:
            same = out.resolve() == s.resolve()
        if same:
            raise InputError(f"output {str(out)!r} is also an input; choose another name")


@contextlib.contextmanager
def atomic_output(path, *, force: bool = False) -> Iterator[Path]:
    """Context manager yielding a temporary path that becomes ``path`` on success.

    Parameters
    ----------
    path : path-like
        Final destination.
    force : bool, optional
        Replace an existing file.
    """
    final = check_output(path, force=force)
    tmp = final.with_name(f".{final.stem}.{secrets.token_hex(4)}.partial{final.suffix}")
    try:
        yield tmp
        if not tmp.exists():
            raise OSError(f"writer produced no file for {str(final)!r}")
        if final.exists() and not force:  # appeared while we worked
            raise OutputExistsError(f"output {str(final)!r} exists (use --force to replace it)")
        os.replace(tmp, final)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
