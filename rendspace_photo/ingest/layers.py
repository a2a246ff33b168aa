"""Renderer EXRs → light frames: every part and layer found, the light groups selected, their
pixels placed on one canvas in the working space.

- **Parts.** Every part of a multi-part file is read (:mod:`rendspace_photo.io.exr_parts`); the
  layers of all parts are classified by :mod:`.passes` (light group, beauty, component, data).
- **Selection.** By default the renderer's light groups are the lights (or, in a file without
  any, every plain colour layer); ``layers`` globs choose layers explicitly (the beauty and
  shading components included — non-additive data is refused), ``exclude_layers`` globs drop
  some. A glob matches a layer's listing name, its last name component or its light name.
- **Windows.** Frames are placed on one canvas, their common display window, with zeros where a
  frame has no data (an autocropped pass) and data outside it (overscan) cropped; the report
  says so per frame. Frames whose display windows differ are refused (different pictures).
- **Colour.** A file's ``chromaticities`` are converted into the working space
  (:func:`rendspace_photo.colourspaces.chromaticities_matrix`); a file without them is taken to
  be in the working space. A lone ``Y`` layer is achromatic: R = G = B = Y.
- **Deep** files are refused: their pixels hold several samples each.
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from fnmatch import fnmatchcase
from pathlib import Path

import numpy as np

from ..errors import FormatError, InputError, param
from ..io.exr_parts import ExrPart, read_part_channels, read_part_rows, read_parts
from .passes import Layer, classify, group_layers

__all__ = ["LayerRef", "scan_exr", "light_layers", "frame_layer", "find_layer",
           "frame_canvas", "LayerReader", "read_layer", "describe_exr", "describe_file",
           "safe_light_name", "is_exr", "Placement", "layer_placement", "read_layer_rows",
           "apply_matrix"]


@dataclass(frozen=True)
class LayerRef:
    """Where one light's pixels are inside an EXR file."""

    name: str                     # the layer's listing name (``rendspace ingest --list``)
    part: int
    channels: tuple[str, ...]     # R, G, B channel names, or a lone Y
    kind: str

    def to_json(self) -> dict:
        return {"layer": self.name, "part": self.part, "channels": list(self.channels),
                "layer_kind": self.kind}


def is_exr(path) -> bool:
    return Path(path).suffix.lower() == ".exr"


_UNSAFE = re.compile(r"[.,=\s]+")


def safe_light_name(name: str) -> str:
    """A light name the space and the command line accept: ``.``, ``,``, ``=`` and white space
    become ``_`` (``render.0001`` → ``render_0001``); control characters are dropped."""
    clean = "".join(c for c in str(name) if c.isprintable())
    return _UNSAFE.sub("_", clean.strip()).strip("_") or "light"


def scan_exr(path) -> tuple[list[ExrPart], list[Layer]]:
    """Every part of an EXR and every layer in it, classified (no pixels are read)."""
    parts = read_parts(path)
    layers = []
    for name, pi, chans, types in group_layers(parts):
        layer = classify(name, pi, chans, types, cryptomatte_names=parts[pi].cryptomatte_names)
        if parts[pi].deep:
            layer = Layer(layer.name, pi, layer.channels, layer.read, layer.pixel_types, "data",
                          layer.renderer, layer.group, "deep samples: flatten the file first")
        layers.append(layer)
    return parts, layers


def _refuse_deep(path, parts) -> None:
    deep = [str(p.name or p.index) for p in parts if p.deep]
    if deep:
        raise FormatError(f"{str(path)!r} is a deep OpenEXR (part(s) {', '.join(deep)}): its "
                          "pixels hold many samples each, not one value; flatten it first "
                          f"(oiiotool {Path(path).name} --flatten -o flat.exr)")


def _matches(layer: Layer, globs) -> bool:
    keys = {layer.name, layer.name.rpartition("/")[2].rpartition(".")[2]}
    if layer.group:
        keys.add(layer.group)
    return any(fnmatchcase(k, g) for g in globs for k in keys)


def _light_name(layer: Layer) -> str:
    return layer.group or layer.name.rpartition("/")[2].rpartition(".")[2]


def _check_light(path, layer: Layer) -> None:
    if layer.kind == "data" or not layer.read:
        raise InputError(f"layer {layer.name!r} of {str(path)!r} is {layer.reason}; it cannot be "
                         "a light (see rendspace ingest --list)")


def _listing(layers) -> str:
    return ", ".join(f"{ly.name} ({ly.kind})" for ly in layers) or "none"


def light_layers(path, *, layers=(), exclude_layers=()) -> dict[str, LayerRef]:
    """The light layers of an EXR: ``{light name: LayerRef}``; {} when the file is one frame.

    Parameters
    ----------
    path : path-like
        Any file; only ``.exr`` files can have layers.
    layers : sequence of str, optional
        Globs that choose the layers explicitly (any kind but data). Default: the renderer's
        light groups, else every plain colour layer.
    exclude_layers : sequence of str, optional
        Globs of layers to leave out.

    Raises
    ------
    FormatError
        A deep file; an unreadable one.
    InputError
        ``layers`` that match nothing, or that choose data (IDs, depth, normals …).
    """
    if not is_exr(path):
        return {}
    parts, found = scan_exr(path)
    _refuse_deep(path, parts)
    if layers:
        chosen = [ly for ly in found if _matches(ly, layers)]
        if not chosen:
            raise InputError(f"no layer of {str(path)!r} matches {param('layers')} "
                             f"{','.join(layers)}; "
                             f"layers: {_listing(found)}")
        for ly in chosen:
            _check_light(path, ly)
    else:
        chosen = ([ly for ly in found if ly.kind == "light"]
                  or [ly for ly in found if ly.kind == "plain"])
    chosen = [ly for ly in chosen if not _matches(ly, exclude_layers)]
    if not chosen and layers:
        raise InputError(f"{param('exclude_layers')} leaves no layer of {str(path)!r} chosen by "
                         f"{param('layers')}")
    if not chosen:
        return {}
    names = [safe_light_name(_light_name(ly)) for ly in chosen]
    dup = {n for n in names if names.count(n) > 1}
    names = [safe_light_name(ly.name.replace("/", "-")) if n in dup else n
             for n, ly in zip(names, chosen)]
    return {n: LayerRef(ly.name, ly.part, ly.read, ly.kind) for n, ly in zip(names, chosen)}


def find_layer(path, name: str) -> LayerRef:
    """One layer of an EXR by its listing name or light name (a manifest's ``layer = …``)."""
    if not is_exr(path):
        raise InputError(f"no layer {name!r} in {str(path)!r}: only EXR files have layers")
    parts, found = scan_exr(path)
    _refuse_deep(path, parts)
    hits = [ly for ly in found if name in (ly.name, ly.group, _light_name(ly))]
    if not hits:
        raise InputError(f"no layer {name!r} in {str(path)!r}; layers: {_listing(found)}")
    ly = hits[0]
    _check_light(path, ly)
    return LayerRef(ly.name, ly.part, ly.read, ly.kind)


def frame_layer(path) -> LayerRef:
    """The one frame of an EXR given as a single light: its beauty, else its only colour layer.

    Raises
    ------
    FormatError
        A deep file, or one without a colour (R, G, B) or luminance (Y) image.
    """
    parts, found = scan_exr(path)
    _refuse_deep(path, parts)
    beauty = [ly for ly in found if ly.kind == "beauty" and ly.read]
    colour = [ly for ly in found if ly.read and ly.kind != "data"]
    pick = beauty[:1] or (colour if len(colour) == 1 else [])
    if not pick:
        raise FormatError(f"{str(path)!r} has no R, G, B (or Y) image to use as one frame; "
                          f"layers: {_listing(found)} (choose some with {param('layers')})")
    ly = pick[0]
    return LayerRef(ly.name, ly.part, ly.read, ly.kind)


def frame_canvas(refs) -> tuple[int, int, int, int] | None:
    """The canvas of EXR frames: their common display window.

    ``refs`` are ``(path, part index)`` pairs; None when there are none. Data windows may be
    anything (placed, zero-padded, cropped); display windows must agree — frames of different
    sizes are different pictures, not offsets of one.

    Raises
    ------
    InputError
        Two frames with different display windows.
    """
    first = None
    cache: dict = {}
    for path, part in refs:
        key = str(path)
        if key not in cache:
            cache[key] = read_parts(path)
        w = cache[key][part].display_window
        if first is None:
            first = (w, key, part)
        elif w != first[0]:
            raise InputError(
                f"{key!r} (part {part}) has a different size (display window {_win(w)}) than "
                f"{first[1]!r} (part {first[2]}, {_win(first[0])}): frames must share one "
                "display window")
    return None if first is None else first[0]


def _win(w) -> str:
    return f"{w[0]},{w[1]}–{w[2]},{w[3]}"


def _size(w) -> tuple[int, int]:
    return (w[2] - w[0], w[3] - w[1])


class LayerReader:
    """Reads the layers an ingest needs, each file's part once for all its lights.

    OpenEXR decompresses whole chunks (every channel of a run of scanlines), so reading each
    light group's three channels separately would decompress the file once per light. The
    reader reads, per (file, part), the channel range spanning every channel of the layers
    registered for it, hands out each layer's slice, and lets the range go once every layer of
    it has been read: memory is that range (about the lights' own pixels), time one pass.

    Parameters
    ----------
    layers : iterable of (path, LayerRef)
        Every layer that will be read, each once.
    """

    def __init__(self, layers=()):
        self._want: dict = {}
        self._left: dict = {}
        self._data: dict = {}
        self._parts: dict = {}
        for path, ref in layers:
            key = (str(path), ref.part)
            self._want.setdefault(key, set()).update(ref.channels)
            self._left[key] = self._left.get(key, 0) + 1

    def parts(self, path) -> list[ExrPart]:
        key = str(path)
        if key not in self._parts:
            self._parts[key] = read_parts(path)
        return self._parts[key]

    def channels(self, path, ref: LayerRef) -> np.ndarray:
        """``ref``'s channels over the part's data window, ``(h, w, k)`` float32."""
        key = (str(path), ref.part)
        if key not in self._want:
            return read_part_channels(path, ref.part, ref.channels)
        if key not in self._data:
            names = self.parts(path)[ref.part].channels
            span = sorted(self._want[key], key=names.index)
            self._data[key] = (span, read_part_channels(path, ref.part, span))
        span, data = self._data[key]
        if span == list(ref.channels):       # the file part holds this layer alone: no copy
            out = data
        else:
            out = np.ascontiguousarray(data[:, :, [span.index(c) for c in ref.channels]])
        self._left[key] -= 1
        if self._left[key] <= 0:
            del self._data[key], self._want[key]
        return out


@dataclass(frozen=True, eq=False)
class Placement:
    """How one layer's pixels become canvas rows in the working space (headers only)."""

    path: str
    ref: LayerRef
    part: ExrPart                              # the header of the layer's part
    matrix: np.ndarray | None                  # (3, 3) float32, file primaries → working space
    canvas: tuple[int, int, int, int]

    @property
    def data_window(self) -> tuple[int, int, int, int]:
        return self.part.data_window

    @property
    def shape(self) -> tuple[int, int, int]:
        W, H = _size(self.canvas)
        return (H, W, 3)

    def file_rows(self, y0: int, y1: int) -> tuple[int, int]:
        """The data-window scanlines (file coordinates) that canvas rows ``y0 … y1 − 1`` hold;
        an empty range when none."""
        a = max(self.data_window[1], self.canvas[1] + y0)
        b = min(self.data_window[3], self.canvas[1] + y1)
        return a, max(a, b)

    def window_info(self, display_window) -> dict | None:
        """The report's ``window`` entry: data and display windows, canvas, padded fraction,
        cropped pixels; None when the data window is the canvas."""
        canvas, dw = self.canvas, self.data_window
        if dw == canvas:
            return None
        W, H = _size(canvas)
        x0, y0 = max(dw[0], canvas[0]), max(dw[1], canvas[1])
        x1, y1 = min(dw[2], canvas[2]), min(dw[3], canvas[3])
        inside = (x1 - x0) * (y1 - y0) if x1 > x0 and y1 > y0 else 0
        dwW, dwH = _size(dw)
        return {"data": list(dw), "display": list(display_window), "canvas": list(canvas),
                "padded_fraction": 1.0 - inside / float(W * H), "cropped_px": dwW * dwH - inside}

    def to_working(self, data: np.ndarray) -> np.ndarray:
        """The layer's channels ``(h, w, k)`` float32 → ``(h, w, 3)`` in the working space: a
        lone Y repeated, the file's primaries converted. Per pixel, so rows give the values the
        whole image gives."""
        if len(self.ref.channels) == 1:
            data = np.repeat(data, 3, axis=2)
        if self.matrix is not None:
            data = apply_matrix(data, self.matrix)
        return data

    def place(self, data: np.ndarray, y0: int, y1: int, out: np.ndarray) -> None:
        """Write canvas rows ``y0 … y1 − 1`` into ``out`` ``(y1 − y0, W, 3)`` from ``data``, the
        working-space pixels of :meth:`file_rows` (zeros where the part has no data)."""
        canvas, dw = self.canvas, self.data_window
        a, b = self.file_rows(y0, y1)
        x0, x1 = max(dw[0], canvas[0]), min(dw[2], canvas[2])
        if dw == canvas:
            out[...] = data
            return
        out[...] = 0
        if b > a and x1 > x0:
            out[a - canvas[1] - y0:b - canvas[1] - y0, x0 - canvas[0]:x1 - canvas[0]] = \
                data[:, x0 - dw[0]:x1 - dw[0]]


def apply_matrix(data: np.ndarray, matrix: np.ndarray) -> np.ndarray:
    """``data`` ``(..., 3)`` float32 through a 3×3 ``matrix`` (``out = M · rgb`` per pixel), in
    float32, each value ``(r·M₀ + g·M₁) + b·M₂`` whatever the array's size (a BLAS product may
    round a pixel differently in blocks than in the whole image)."""
    m = np.asarray(matrix, np.float32)
    out = np.empty(data.shape, np.float32)
    r, g, b = data[..., 0], data[..., 1], data[..., 2]
    tmp = np.empty(r.shape, np.float32)
    for i in range(3):
        o = out[..., i]
        np.multiply(r, m[i, 0], out=o)
        np.multiply(g, m[i, 1], out=tmp)
        o += tmp
        np.multiply(b, m[i, 2], out=tmp)
        o += tmp
    return out


def layer_placement(path, ref: LayerRef, *, canvas=None, colour_space: str = "linear-srgb",
                    reader: LayerReader | None = None) -> tuple[Placement, dict]:
    """Where and how one layer lands on the canvas, and its report (no pixels are read).

    Returns
    -------
    placement : Placement
    info : dict
        :func:`read_layer`'s ``info``.

    Raises
    ------
    FormatError
        A deep file.
    InputError
        Chromaticities with a colour space that has no primaries.
    """
    reader = reader or LayerReader()
    parts = reader.parts(path)
    _refuse_deep(path, parts)
    part = parts[ref.part]
    info: dict = {"format": "openexr", **ref.to_json(),
                  "pixel_type": "/".join(sorted({part.pixel_types[part.channels.index(c)]
                                                 for c in ref.channels}))}
    matrix = None
    if part.chromaticities is not None:
        from ..colourspaces import chromaticities_matrix, is_rgb_space

        if not is_rgb_space(colour_space):
            raise InputError(f"{str(path)!r} declares chromaticities (its primaries); colour space "
                             f"{colour_space!r} has none to convert them to: choose an RGB "
                             "working space (linear-srgb, acescg, …)")
        matrix = chromaticities_matrix(part.chromaticities, colour_space)
        info["chromaticities"] = {"file": list(part.chromaticities),
                                  "converted": matrix is not None,
                                  "to": colour_space}
    if len(ref.channels) == 1:
        info["luminance"] = "Y → R = G = B (achromatic)"
    pl = Placement(str(path), ref, part,
                   None if matrix is None else np.asarray(matrix, np.float32),
                   tuple(canvas) if canvas is not None else part.display_window)
    window = pl.window_info(part.display_window)
    if window is not None:
        info["window"] = window
    return pl, info


def read_layer(path, ref: LayerRef, *, canvas=None, colour_space: str = "linear-srgb",
               reader: LayerReader | None = None) -> tuple[np.ndarray, dict]:
    """One layer's pixels on the canvas, in the working space.

    Parameters
    ----------
    path : path-like
    ref : LayerRef
    canvas : (x0, y0, x1, y1), optional
        Default the part's display window.
    colour_space : str, optional
        The working space the file's ``chromaticities`` are converted into.
    reader : LayerReader, optional
        Shares one read of a file among its layers (the ingest passes one).

    Returns
    -------
    image : (H, W, 3) ndarray of float32
        Linear; zeros where the part has no data. Its rows are what :func:`read_layer_rows`
        gives, value for value.
    info : dict
        ``format``, ``pixel_type``, the layer (``layer``, ``part``, ``channels``), ``window``
        (data and display windows, canvas, padded fraction, cropped pixels) when the data window
        is not the canvas, ``chromaticities`` (the file's, and whether they were converted),
        ``luminance`` for a Y layer.
    """
    reader = reader or LayerReader()
    pl, info = layer_placement(path, ref, canvas=canvas, colour_space=colour_space,
                               reader=reader)
    data = pl.to_working(reader.channels(path, ref))
    if pl.data_window == pl.canvas:
        return np.ascontiguousarray(data, np.float32), info
    H = pl.shape[0]
    out = np.empty(pl.shape, np.float32)
    a, b = pl.file_rows(0, H)
    pl.place(data[a - pl.data_window[1]:b - pl.data_window[1]], 0, H, out)
    return out, info


def read_layer_rows(pl: Placement, y0: int, y1: int, *, data=None) -> np.ndarray:
    """Canvas rows ``y0 … y1 − 1`` of a layer, ``(y1 − y0, W, 3)`` float32: ``read_layer(…)[0]
    [y0:y1]`` value for value, reading only those rows of the file.

    Parameters
    ----------
    pl : Placement
        From :func:`layer_placement`.
    y0, y1 : int
        Canvas rows.
    data : (b − a, w, k) ndarray, optional
        The layer's channels over :meth:`Placement.file_rows` already read (a file part shared
        by several layers is read once); else they are read here.
    """
    a, b = pl.file_rows(y0, y1)
    out = np.empty((y1 - y0,) + pl.shape[1:], np.float32)
    if b <= a:
        out[...] = 0
        return out
    if data is None:
        data = read_part_rows(pl.path, pl.ref.part, pl.ref.channels, a, b)
    pl.place(pl.to_working(data), y0, y1, out)
    return out


def describe_file(path) -> dict:
    """:func:`describe_exr` for an EXR; for any other image, its format and size as one frame."""
    if is_exr(path):
        return describe_exr(path)
    from ..io.oiio_files import open_input

    inp = open_input(Path(path))
    try:
        spec, fmt = inp.spec(), inp.format_name()
    finally:
        inp.close()
    return {"path": str(path), "format": fmt, "width": spec.width, "height": spec.height,
            "channels": list(spec.channelnames), "pixel_type": str(spec.format),
            "parts": [], "layers": [], "deep": False, "default": [], "frame": "image"}


def describe_exr(path) -> dict:
    """Every part and layer of an EXR with its classification (``rendspace ingest --list``).

    Returns
    -------
    dict
        ``path``, ``parts`` (:meth:`ExrPart.to_json`), ``layers`` (:meth:`Layer.to_json` with
        ``light``: the light name it would get, or None when it is not a default light),
        ``deep``, ``default`` (the lights a plain ingest makes, or ``[]`` for one frame).
    """
    parts, found = scan_exr(path)
    deep = any(p.deep for p in parts)
    chosen = {} if deep else light_layers(path)
    by_layer = {ref.name: n for n, ref in chosen.items()}
    frame = None
    if not chosen and not deep:
        try:
            frame = frame_layer(path).name
        except FormatError:
            frame = None
    layers = []
    for ly in found:
        d = ly.to_json()
        d["light"] = by_layer.get(ly.name)
        d["frame"] = ly.name == frame
        layers.append(d)
    return {"path": str(path), "format": "openexr", "parts": [p.to_json() for p in parts],
            "layers": layers,
            "deep": deep, "default": list(chosen), "frame": frame}
