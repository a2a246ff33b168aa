"""Opening and writing files with OpenImageIO, with errors turned into rendspace exceptions."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FormatError

__all__ = ["oiio", "open_input", "write_pixels"]


def oiio():
    """The ``OpenImageIO`` module, imported on first use (0.1–0.2 s: commands that read no
    image never pay it). The one import of OpenImageIO in the library."""
    import OpenImageIO

    return OpenImageIO


_oiio = oiio


def open_input(path):
    """An open ``OpenImageIO.ImageInput`` for ``path``; the caller closes it.

    Raises
    ------
    FormatError
        Missing file, a directory, or a file no OpenImageIO reader accepts (first line of its
        message).
    """
    oiio = _oiio()
    p = Path(path)
    if not p.exists():
        raise FormatError(f"{str(p)!r} does not exist")
    if p.is_dir():
        raise FormatError(f"{str(p)!r} is a directory")
    inp = oiio.ImageInput.open(str(p))
    if inp is None:
        msg = oiio.geterror().strip().splitlines()
        raise FormatError(f"cannot read {str(p)!r}: {msg[0] if msg else 'unknown format'}")
    return inp


def write_pixels(tmp, spec, data: np.ndarray, *, final) -> None:
    """Write ``data`` with ``spec`` to the temporary path ``tmp`` (named ``final`` in errors)."""
    oiio = _oiio()
    out = oiio.ImageOutput.create(str(tmp))
    if out is None or not out.open(str(tmp), spec):
        msg = oiio.geterror() or (out.geterror() if out is not None else "")
        raise OSError(f"cannot write {str(final)!r}: {msg}")
    ok = out.write_image(np.ascontiguousarray(data))
    msg = out.geterror()
    out.close()
    if not ok:
        raise OSError(f"cannot write {str(final)!r}: {msg}")
