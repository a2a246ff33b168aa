"""The rendering-space file: one multi-layer OpenEXR, one layer per light.

Layout
------
* channels ``<light>.<band>`` (``key.R``, ``key.G``, ``key.B``; spectral ``sky.b0`` …), one layer
  per light, readable as ordinary layers by any EXR tool (Nuke, Blender, ``oiiotool``);
* a string header attribute ``rendspace/space`` holding JSON: the light order (EXR sorts channels
  by name, so the order must be recorded), per-light metadata, colour space, band names,
  storage and provenance — see :func:`header`;
* the standard ``chromaticities`` attribute for RGB spaces with known primaries;
* in the same JSON, under ``gram``, the cross-band Gram matrix of the stored values (for
  ``N·C ≤ 192``), so fits need one pass instead of two (see :mod:`rendspace_photo.gram`);
* pixel type half (default) or float. Half keeps 11 significant bits: relative rounding error
  ≤ 2⁻¹¹ ≈ 4.9e-4 for |x| ≥ 2⁻¹⁴ ≈ 6.1e-5, absolute error ≤ 2⁻²⁵ below that, and values above
  65504 cannot be stored (an error: use float). Float round-trips exactly.
"""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ..colourspaces import chromaticities, is_rgb_space
from ..errors import FormatError, InputError, param
from ..gram import (MAX_STORED_UNKNOWNS, attach_gram, cross_gram, decode_gram, encode_gram,
                    warn_gram_mismatch)
from ..space import HALF_MAX, HALF_RELATIVE_ERROR, RenderingSpace
from .atomic import atomic_output
from .oiio_files import oiio as _oiio
from .oiio_files import open_input, write_pixels

__all__ = ["save_space", "load_space", "read_header", "HEADER_KEY", "FORMAT_VERSION"]

HEADER_KEY = "rendspace/space"
FORMAT_NAME = "rendspace-space"
FORMAT_VERSION = 1
_STORAGES = ("half", "float")


def _half_report(images: np.ndarray) -> tuple[np.ndarray, dict]:
    """Half-float interleaved ``(H, W, N·C)`` pixels and the measured rounding error."""
    if images.dtype == np.float16:   # already half: nothing is rounded
        N, H, W, C = images.shape
        inter = np.ascontiguousarray(np.moveaxis(images, 0, 2).reshape(H, W, N * C))
        st = {"max_abs": float(np.max(np.abs(images))) if images.size else 0.0,
              "max_relative_error": 0.0, "max_abs_error_below_2^-14": 0.0,
              "values_flushed_to_zero": 0}
    else:
        from .halfconv import to_half_interleaved

        inter, st = to_half_interleaved(images)
    if st["max_abs"] > HALF_MAX:
        raise InputError(
            f"basis value {st['max_abs']:.6g} exceeds the half-float maximum {HALF_MAX:g}: save "
            f"with {param('storage', 'float')}, or normalise the exposure to a smaller scale"
        )
    return inter, {
        "relative_error_bound": HALF_RELATIVE_ERROR,
        "max_relative_error": st["max_relative_error"],
        "max_abs_error_below_2^-14": st["max_abs_error_below_2^-14"],
        "values_flushed_to_zero": st["values_flushed_to_zero"],
    }


def header(space: RenderingSpace, storage: str) -> dict:
    """The JSON object stored in the ``rendspace/space`` header attribute."""
    meta = space.metadata()
    meta.update({"format": FORMAT_NAME, "version": FORMAT_VERSION, "storage": storage,
                 "channels": [f"{n}.{b}" for n in space.names for b in space.bands]})
    return meta


def save_space(space: RenderingSpace, path, *, storage: str = "half", force: bool = False) -> dict:
    """Write ``space`` to ``path`` as one multi-layer OpenEXR file, atomically.

    Parameters
    ----------
    space : RenderingSpace
    path : path-like
        Destination, must end in ``.exr``.
    storage : {'half', 'float'}, optional
        Pixel type. Half halves the file and the memory traffic of relighting; its error is
        reported (see module docstring).
    force : bool, optional
        Replace an existing file.

    Returns
    -------
    dict
        ``path``, ``storage``, ``bytes`` and, for half, the measured conversion error.
    """
    oiio = _oiio()
    if storage not in _STORAGES:
        raise InputError(f"unknown storage {storage!r}; valid: {', '.join(_STORAGES)}")
    p = Path(path)
    if p.suffix.lower() != ".exr":
        raise InputError(f"a rendering space is stored as .exr, got {str(p)!r}")
    N = space.n_lights
    H, W = space.shape
    C = space.n_bands
    report: dict = {"path": str(p), "storage": storage}
    # (N, H, W, C) → (H, W, N·C) interleaved, channel k = n·C + c
    if storage == "half":
        inter, err = _half_report(space.images)
        report["half"] = err
        fmt = oiio.HALF
    else:
        inter = np.ascontiguousarray(np.moveaxis(space.images.astype(np.float32, copy=False),
                                                 0, 2).reshape(H, W, N * C))
        fmt = oiio.FLOAT
    data = inter.reshape(H, W, N, C).transpose(2, 0, 1, 3)   # the stored values, (N, H, W, C)
    spec = oiio.ImageSpec(W, H, N * C, fmt)
    spec.channelnames = tuple(f"{n}.{b}" for n in space.names for b in space.bands)
    # PIZ (lossless wavelet): on noisy photographic bases it wrote 1.9× faster than ZIP and 12%
    # smaller here (4 lights × 1 MP half: 0.16 s / 12.1 MB against 0.30 s / 13.7 MB), reading
    # 0.09 s against 0.07 s.
    spec.attribute("compression", "piz")
    meta = header(space, storage)
    if N * C <= MAX_STORED_UNKNOWNS:  # the fit's Gram matrix, of the values as stored
        meta["gram"] = encode_gram(cross_gram(data))
    spec.attribute(HEADER_KEY, json.dumps(meta, sort_keys=True))
    if is_rgb_space(space.colour_space):
        spec.attribute("chromaticities", "float[8]", chromaticities(space.colour_space))
    with atomic_output(p, force=force) as tmp:
        write_pixels(tmp, spec, inter, final=p)
    report["bytes"] = p.stat().st_size
    return report


def read_header(path) -> dict:
    """The ``rendspace/space`` header of a space file, validated; raises FormatError otherwise."""
    inp = open_input(path)
    try:
        return _parse_header(inp.spec(), path)
    finally:
        inp.close()


def _parse_header(spec, path) -> dict:
    raw = spec.getattribute(HEADER_KEY)
    if raw is None:
        raise FormatError(
            f"{str(path)!r} is not a rendering space (no {HEADER_KEY} header); make one with "
            "'rendspace ingest'"
        )
    try:
        meta = json.loads(raw)
    except (TypeError, json.JSONDecodeError) as exc:
        raise FormatError(f"{str(path)!r}: corrupt {HEADER_KEY} header ({exc})") from None
    if not isinstance(meta, dict) or meta.get("format") != FORMAT_NAME:
        raise FormatError(f"{str(path)!r}: {HEADER_KEY} header is not a rendspace space")
    if meta.get("version") != FORMAT_VERSION:
        raise FormatError(
            f"{str(path)!r}: unsupported space format version {meta.get('version')!r}")
    for key in ("names", "bands", "lights", "colour_space", "storage"):
        if key not in meta:
            raise FormatError(f"{str(path)!r}: {HEADER_KEY} header lacks {key!r}")
    return meta


def load_space(path, *, allow_nonfinite: bool = False, lazy: bool = True) -> RenderingSpace:
    """Open a rendering space written by :func:`save_space`.

    Parameters
    ----------
    path : path-like
    allow_nonfinite : bool, optional
        Replace NaN/Inf by 0 instead of refusing the file (a lazy space: the blocks that hold
        them, as they are read).
    lazy : bool, optional
        True (default): read the header only; the basis is a
        :class:`~rendspace_photo.io.lazy.LazyBasis` that relight, fit, info, daylight and the
        mixer read in row blocks within the memory budget, and ``space.images`` reads whole on
        first access. The stored Gram matrix is checked against the pixels on its first use
        (:func:`rendspace_photo.inverse.cache.stored_gram`). False: read every pixel now (one
        block beyond the basis) and check the Gram matrix now.

    Returns
    -------
    RenderingSpace
        With the basis float16 for half files and float32 for float files, as stored.
    """
    inp = open_input(path)
    try:
        spec = inp.spec()
        meta = _parse_header(spec, path)
    finally:
        inp.close()
    names, bands = list(meta["names"]), list(meta["bands"])
    pos = {c: i for i, c in enumerate(spec.channelnames)}
    want = [f"{n}.{b}" for n in names for b in bands]
    missing = [c for c in want if c not in pos]
    if missing:
        raise FormatError(f"{str(path)!r}: channel(s) {', '.join(missing[:6])} listed in the "
                          "header are missing")
    if meta["storage"] not in _STORAGES:
        raise FormatError(f"{str(path)!r}: unknown storage {meta['storage']!r}")
    N, C = len(names), len(bands)
    from .lazy import LazyBasis

    opened = LazyBasis(path, [pos[c] for c in want], (N, spec.height, spec.width, C),
                       np.float16 if meta["storage"] == "half" else np.float32,
                       allow_nonfinite=allow_nonfinite, file_channels=spec.nchannels,
                       compression=spec.get_string_attribute("compression", "piz"))
    basis: LazyBasis | np.ndarray = opened
    if not lazy:
        basis = _read_whole(opened, path)
    else:   # the last rows are the last chunk written: a truncated file fails here, cheaply
        opened.read_rows(spec.height - 1, spec.height, check_finite=False)
    space = RenderingSpace(basis, names, lights=meta["lights"],
                           colour_space=meta["colour_space"], bands=bands,
                           provenance=meta.get("provenance"), allow_nonfinite=allow_nonfinite)
    F = decode_gram(meta["gram"], N * C) if "gram" in meta else None
    if "gram" in meta and lazy:
        space.derived["gram_stored"] = F      # checked against the pixels on first use
    elif "gram" in meta and not space.nonfinite_count:
        if F is None or not attach_gram(space, F):
            warn_gram_mismatch(path)
    return space


def _read_whole(basis, path) -> np.ndarray:
    """Every pixel of a lazy basis, NaN/Inf kept for the space's own check (which counts them)."""
    return basis.read_all(check_finite=False)
