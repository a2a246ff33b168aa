"""Build a rendering space from linear frames, one file per light.

At this stage inputs are linear float EXR/TIFF (see :func:`rendspace_photo.io.images.read_linear`):
each becomes one basis image as it is — no rescaling, no clamping. RAW decoding, display-referred
inputs, exposure normalisation, brackets and alignment extend this pipeline.
"""
from __future__ import annotations

import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from ..errors import InputError, ShapeError
from ..io.images import read_linear
from ..space import LightInfo, RenderingSpace

__all__ = ["ingest_files", "parse_light_args"]

_NAME_ARG = re.compile(r"^([^=/\\]+)=(.+)$")


def parse_light_args(args: Sequence[str]) -> list[tuple[str, str]]:
    """``[NAME=]FILE`` arguments → ``(name, path)`` pairs; a plain path is named by its stem.

    An argument that names an existing file is a plain path even if it contains ``=``.
    """
    out = []
    for a in args:
        m = _NAME_ARG.match(a)
        if m and not Path(a).exists():
            out.append((m.group(1), m.group(2)))
        else:
            out.append((Path(a).stem, a))
    return out


def ingest_files(items: Sequence[tuple[str, str]], *, ambient: Sequence[str] = (),
                 suns=None, colour_space: str = "linear-srgb", allow_nonfinite: bool = False,
                 progress=None) -> RenderingSpace:
    """Read one linear frame per light and stack them into a :class:`RenderingSpace`.

    Parameters
    ----------
    items : sequence of (name, path)
        Light name and its file, in basis order.
    ambient : sequence of str, optional
        Names of ambient frames (kind ``ambient``).
    suns : mapping of str to (3,) direction, optional
        Sun captures (kind ``sun``) and the direction towards the sun of each.
    colour_space : str, optional
        Working colour space the frames are in (they are linear already; nothing is converted).
    allow_nonfinite : bool, optional
        Replace NaN/Inf by 0 (counted) instead of refusing.
    progress : callable, optional
        Called as ``progress(i, n, name)`` after each file.

    Raises
    ------
    InputError
        Duplicate names, unknown ambient names, frames of different sizes or band counts, and
        every error of :func:`read_linear`.
    """
    if not items:
        raise InputError("no input files")
    names = [n for n, _ in items]
    seen: set[str] = set()
    dups = sorted({n for n in names if n in seen or seen.add(n)})
    if dups:
        raise InputError(f"duplicate light name(s) {', '.join(dups)}: name files with NAME=FILE")
    suns = dict(suns or {})
    for flag, given in (("--ambient", list(ambient)), ("--sun", list(suns))):
        unknown = [a for a in given if a not in names]
        if unknown:
            raise InputError(f"{flag} names unknown light(s) {', '.join(unknown)}; lights: "
                             f"{', '.join(names)}")
    both = sorted(set(ambient) & set(suns))
    if both:
        raise InputError(f"{', '.join(both)}: a frame is ambient or a sun capture, not both")
    images = None
    files = []
    for i, (name, path) in enumerate(items):
        img, info = read_linear(path)
        if images is None:
            images = np.empty((len(items),) + img.shape, np.float32)
        elif img.shape != images.shape[1:]:
            raise ShapeError(f"{path!r} has a different size or band count than "
                             f"{items[0][1]!r}", expected=images.shape[1:], actual=img.shape)
        images[i] = img
        files.append({"name": name, "path": str(path), "format": info["format"],
                      "pixel_type": info["pixel_type"], "file_colour_space": info["colour_space"]})
        if progress is not None:
            progress(i + 1, len(items), name)
    lights = [LightInfo(kind="sun", direction=tuple(suns[n]), extra={"file": str(p)}) if n in suns
              else LightInfo(kind="ambient" if n in ambient else "light", extra={"file": str(p)})
              for n, p in items]
    return RenderingSpace(images, names, lights=lights, colour_space=colour_space,
                          provenance={"ingest": "linear", "files": files},
                          allow_nonfinite=allow_nonfinite)
