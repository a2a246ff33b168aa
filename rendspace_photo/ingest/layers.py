"""Multi-layer EXRs whose layers are light groups: one light per layer.

Two namings are recognised:

- Blender light groups: ``<ViewLayer>.Combined_<group>.R/G/B`` — one light per group; the plain
  ``Combined`` pass (the beauty, the sum of the groups) and other passes are ignored;
- plain layers: ``<name>.R/G/B`` (other renderers, and rendspace's own space files).

OpenEXR sorts channels by name, so the order of lights is the order of the layer names.
"""
from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from ..errors import FormatError

__all__ = ["light_layers", "read_layer"]

_BLENDER = re.compile(r"^(?:.+\.)?Combined_(?P<group>[^.]+)$")


def _channels(path) -> tuple[list[str], object]:
    from ..io.oiio_files import open_input

    inp = open_input(Path(path))
    try:
        spec = inp.spec()
        return list(spec.channelnames), spec
    finally:
        inp.close()


def light_layers(path) -> dict[str, list[str]]:
    """Light-group layers of an EXR: ``{light name: [R, G, B channel names]}``, {} if none.

    A file with plain ``R, G, B`` channels (a single frame) has no layers.
    """
    if Path(path).suffix.lower() != ".exr":
        return {}
    names, _ = _channels(path)
    layers: dict[str, dict[str, str]] = {}
    for ch in names:
        prefix, dot, band = ch.rpartition(".")
        if dot and band in ("R", "G", "B"):
            layers.setdefault(prefix, {})[band] = ch
    full = {k: [v["R"], v["G"], v["B"]] for k, v in sorted(layers.items()) if len(v) == 3}
    groups = {m.group("group"): chans for k, chans in full.items() if (m := _BLENDER.match(k))}
    if groups:
        return groups
    return {k: chans for k, chans in full.items() if "." not in k}


def read_layer(path, channels) -> np.ndarray:
    """The (H, W, 3) float32 pixels of three named channels of a multi-layer EXR."""
    from ..io.oiio_files import open_input

    p = Path(path)
    inp = open_input(p)
    try:
        spec = inp.spec()
        names = list(spec.channelnames)
        missing = [c for c in channels if c not in names]
        if missing:
            raise FormatError(f"{str(p)!r} has no channel(s) {', '.join(missing)}")
        data = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if data is None or inp.geterror():
            raise FormatError(f"{str(p)!r} is corrupt or truncated: {inp.geterror()}")
    finally:
        inp.close()
    data = np.asarray(data, np.float32).reshape(spec.height, spec.width, spec.nchannels)
    return np.ascontiguousarray(data[:, :, [names.index(c) for c in channels]])
