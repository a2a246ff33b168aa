"""The parts (subimages) of an OpenEXR file: headers, windows, and the pixels of named channels.

An OpenEXR 2 file holds one or more *parts*, each with its own channels, pixel types, *data
window* (the pixels stored) and *display window* (the frame they belong to); renderers write one
part per pass or per light group, and crop passes to their non-empty pixels (autocrop). This
module reads what is there and nothing more: which channels are light is decided by
:mod:`rendspace_photo.ingest.passes`, and where a part's pixels go on a common canvas by
:mod:`rendspace_photo.ingest.layers`.

Windows are ``(x0, y0, x1, y1)`` in pixels, ``x1``/``y1`` exclusive (OpenEXR stores inclusive
maxima; OpenImageIO gives origin and size).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import FormatError
from .oiio_files import open_input

__all__ = ["ExrPart", "read_parts", "read_part_channels", "read_part_rows"]


@dataclass(frozen=True)
class ExrPart:
    """The header of one part of an OpenEXR file."""

    index: int
    name: str | None                       # the part's ``name`` attribute (multi-part files)
    channels: tuple[str, ...]
    pixel_types: tuple[str, ...]            # one per channel: half, float, uint
    data_window: tuple[int, int, int, int]  # (x0, y0, x1, y1), x1/y1 exclusive
    display_window: tuple[int, int, int, int]
    deep: bool
    chromaticities: tuple[float, ...] | None  # Rx Ry Gx Gy Bx By Wx Wy, or None
    cryptomatte_names: tuple[str, ...] = field(default=())  # cryptomatte/<key>/name values
    compression: str = ""                   # the ``compression`` attribute ("piz", "zip", …)
    tiled: bool = False                     # stored in tiles, not scanlines

    def to_json(self) -> dict:
        return {"index": self.index, "name": self.name, "channels": list(self.channels),
                "pixel_types": sorted(set(self.pixel_types)),
                "data_window": list(self.data_window),
                "display_window": list(self.display_window), "deep": self.deep,
                "chromaticities": (None if self.chromaticities is None
                                   else list(self.chromaticities))}


def _window(x, y, w, h) -> tuple[int, int, int, int]:
    return (int(x), int(y), int(x) + int(w), int(y) + int(h))


def read_parts(path) -> list[ExrPart]:
    """The headers of every part of an OpenEXR file, in file order (no pixels are read).

    Raises
    ------
    FormatError
        Missing, unreadable or non-OpenEXR file.
    """
    p = Path(path)
    inp = open_input(p)
    try:
        if inp.format_name() != "openexr":
            raise FormatError(f"{str(p)!r} is not an OpenEXR file ({inp.format_name()})")
        parts = []
        i = 0
        while inp.seek_subimage(i, 0):
            spec = inp.spec()
            types = tuple(str(t) for t in spec.channelformats) or (str(spec.format),) * \
                spec.nchannels
            chroma = spec.getattribute("chromaticities")
            crypto = tuple(sorted(str(a.value) for a in spec.extra_attribs
                                  if a.name.startswith("cryptomatte/")
                                  and a.name.endswith("/name")))
            name = spec.getattribute("oiio:subimagename") or spec.getattribute("name")
            parts.append(ExrPart(
                index=i, name=str(name) if name else None,
                channels=tuple(spec.channelnames), pixel_types=types,
                data_window=_window(spec.x, spec.y, spec.width, spec.height),
                display_window=_window(spec.full_x, spec.full_y, spec.full_width,
                                       spec.full_height),
                deep=bool(spec.deep),
                chromaticities=None if chroma is None else tuple(float(v) for v in chroma),
                cryptomatte_names=crypto,
                compression=str(spec.get_string_attribute("compression") or ""),
                tiled=int(spec.tile_width) > 0))
            i += 1
        inp.geterror()      # seeking past the last part leaves a message; it is not an error
    finally:
        inp.close()
    if not parts:
        raise FormatError(f"{str(p)!r} has no image parts")
    return parts


def _channel_range(p: Path, part: int, spec, channels) -> tuple[list[int], int, int]:
    if spec.deep:
        raise FormatError(f"{str(p)!r} part {part} is a deep image: flatten it first")
    names = list(spec.channelnames)
    missing = [c for c in channels if c not in names]
    if missing:
        raise FormatError(f"{str(p)!r} part {part} has no channel(s) {', '.join(missing)}")
    idx = [names.index(c) for c in channels]
    return idx, min(idx), max(idx) + 1


def _select(data: np.ndarray, idx: list[int], lo: int, hi: int) -> np.ndarray:
    if idx == list(range(lo, hi)):
        return data                       # the range itself, in order: no copy
    return np.ascontiguousarray(data[:, :, [i - lo for i in idx]])


def _corrupt(p: Path, err: str) -> FormatError:
    return FormatError(f"{str(p)!r} is corrupt or truncated: "
                       f"{(err or 'no pixels').splitlines()[0]}")


def read_part_channels(path, part: int, channels) -> np.ndarray:
    """The pixels of named channels of one part over its data window, ``(h, w, k)`` float32.

    Only the channel range spanning ``channels`` is read (a layer's channels are adjacent: OpenEXR
    sorts them by name, and light groups sort together), so memory is bounded by those layers,
    not by the part's other passes.

    Raises
    ------
    FormatError
        A missing channel, a deep part, or a corrupt or truncated file.
    """
    p = Path(path)
    inp = open_input(p)
    try:
        if not inp.seek_subimage(part, 0):
            raise FormatError(f"{str(p)!r} has no part {part}")
        spec = inp.spec()
        idx, lo, hi = _channel_range(p, part, spec, channels)
        data = inp.read_image(part, 0, lo, hi, "float")
        err = inp.geterror()
        if data is None or err:
            raise _corrupt(p, err)
    finally:
        inp.close()
    return _select(np.asarray(data, np.float32).reshape(spec.height, spec.width, hi - lo),
                   idx, lo, hi)


def read_part_rows(path, part: int, channels, y0: int, y1: int, *,
                   pixel: str = "float", window=None) -> np.ndarray:
    """Scanlines ``y0 … y1 − 1`` (file coordinates, inside the part's data window) of named
    channels of one part, ``(y1 − y0, w, k)`` float32 (``pixel='half'``: float16, for channels
    stored as half, which converts nothing): the rows of :func:`read_part_channels`'s image,
    value for value, read without the rest of the part. ``window``: the data window
    ``(x0, y0, x1, y1)`` the caller read from the header before (a file changed since is
    refused).

    OpenEXR decodes whole chunks (32 scanlines for PIZ), so a range of whole chunks decodes each
    once; the file is opened for the call and closed after it (nothing held between blocks).

    Raises
    ------
    FormatError
        As :func:`read_part_channels`, and a range outside the data window.
    """
    p = Path(path)
    inp = open_input(p, streamed=True)
    try:
        if not inp.seek_subimage(part, 0):
            raise FormatError(f"{str(p)!r} has no part {part}")
        spec = inp.spec()
        if window is not None and _window(spec.x, spec.y, spec.width, spec.height) != \
                tuple(window):
            raise FormatError(f"{str(p)!r} part {part} changed since its header was read "
                              f"(data window {_window(spec.x, spec.y, spec.width, spec.height)}"
                              f", was {tuple(window)})")
        if not spec.y <= y0 < y1 <= spec.y + spec.height:
            raise FormatError(f"{str(p)!r} part {part}: rows {y0}…{y1} outside its data window "
                              f"({spec.y}…{spec.y + spec.height})")
        idx, lo, hi = _channel_range(p, part, spec, channels)
        data = inp.read_scanlines(part, 0, int(y0), int(y1), 0, lo, hi, pixel)
        err = inp.geterror()
        if data is None or err:
            raise _corrupt(p, err)
    finally:
        inp.close()
    dtype = np.float16 if pixel == "half" else np.float32
    return _select(np.asarray(data, dtype).reshape(y1 - y0, spec.width, hi - lo), idx, lo, hi)
