"""Opening and writing files with OpenImageIO, with errors turned into rendspace exceptions."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import FormatError

__all__ = ["oiio", "open_input", "write_pixels", "whole_image_limit"]

_configured = False


def oiio():
    """The ``OpenImageIO`` module, imported on first use (0.1–0.2 s: commands that read no
    image never pay it). The one import of OpenImageIO in the library.

    On first use OpenImageIO's own header guard ``limits:imagesize_MB`` (refuse a file whose
    uncompressed pixels exceed min(32 GiB, physical memory), as corrupt) is turned off: a space
    larger than RAM is the case this package streams in row blocks within its memory budget,
    and OpenImageIO 3 refused to open one (100 lights × 45 MP half: "Uncompressed image size
    25747.2 MB exceeds the 24105 MB limit"). :func:`open_input` keeps the same guard for every
    file that is not opened to be streamed."""
    import OpenImageIO

    global _configured
    if not _configured:
        OpenImageIO.attribute("limits:imagesize_MB", 0)
        _configured = True
    return OpenImageIO


def whole_image_limit() -> int:
    """Bytes of pixels above which a file opened to be read whole is refused as corrupt:
    OpenImageIO's default ``limits:imagesize_MB``, min(32 GiB, physical memory)."""
    import os

    phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    return min(32 << 30, phys)


_oiio = oiio


def open_input(path, *, streamed: bool = False):
    """An open ``OpenImageIO.ImageInput`` for ``path``; the caller closes it.

    Parameters
    ----------
    path : path-like
    streamed : bool, optional
        The file is read in blocks sized against the memory budget (a space file): no limit on
        its size. Otherwise a first part of more than :func:`whole_image_limit` bytes of pixels
        is refused, as OpenImageIO itself would.

    Raises
    ------
    FormatError
        Missing file, a directory, a file no OpenImageIO reader accepts (first line of its
        message), or one too large to read whole.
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
    if not streamed:
        size, limit = int(inp.spec().image_bytes()), whole_image_limit()
        if size > limit:
            inp.close()
            raise FormatError(f"cannot read {str(p)!r}: its {size / 2**20:.0f} MiB of pixels "
                              f"exceed the {limit / 2**20:.0f} MiB an image read whole may have "
                              "(a corrupt header, or an image too large for this machine)")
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
