"""The rendering-space file: one multi-layer OpenEXR, one layer per light.

Layout
------
* channels ``<light>.<band>`` (``key.R``, ``key.G``, ``key.B``; spectral ``sky.b0`` …), one layer
  per light, readable as ordinary layers by any EXR tool (Nuke, Blender, ``oiiotool``);
* a string header attribute ``rendspace/space`` holding JSON: the light order (EXR sorts channels
  by name, so the order must be recorded), per-light metadata, colour space, band names,
  storage and provenance — see :func:`header`;
* the standard ``chromaticities`` attribute for RGB spaces with known primaries;
* a second EXR part, ``rendspace/gram``, written after the basis: the cross-band Gram matrix of
  the stored values for any light count (while its ``(N·C)²`` float64 fits an eighth of the
  memory budget, :func:`gram_fits`), so fits need one pass instead of two (see
  :mod:`rendspace_photo.gram`); files written before it carry the Gram in the JSON, under
  ``gram``, for ``N·C ≤ 192``, and still load;
* the basis is written in row blocks (:mod:`rendspace_photo.io.writer`), never held whole;
* pixel type half (default) or float. Half keeps 11 significant bits: relative rounding error
  ≤ 2⁻¹¹ ≈ 4.9e-4 for |x| ≥ 2⁻¹⁴ ≈ 6.1e-5, absolute error ≤ 2⁻²⁵ below that, and values above
  65504 cannot be stored (an error: use float). Float round-trips exactly.
"""
from __future__ import annotations

import json

import numpy as np

from ..errors import FormatError, InputError
from ..gram import attach_gram, decode_gram, warn_gram_mismatch
from ..space import RenderingSpace
from .oiio_files import oiio as _oiio
from .oiio_files import open_input
from .writer import GRAM_PART, HEADER_KEY, STORAGES

__all__ = ["save_space", "load_space", "read_header", "header", "gram_fits", "HEADER_KEY",
           "FORMAT_VERSION"]

FORMAT_NAME = "rendspace-space"
FORMAT_VERSION = 1


def header(space: RenderingSpace, storage: str) -> dict:
    """The JSON object stored in the ``rendspace/space`` header attribute."""
    meta = space.metadata()
    meta.update({"format": FORMAT_NAME, "version": FORMAT_VERSION, "storage": storage,
                 "channels": [f"{n}.{b}" for n in space.names for b in space.bands]})
    return meta


def gram_fits(n_values: int, *, budget: int | None = None) -> bool:
    """Whether the cross-band Gram of ``n_values = N·C`` unknowns is accumulated and stored:
    its ``(N·C)²`` float64 must take at most an eighth of the memory budget (150 RGB lights:
    1.6 MB; 2,305 sky patches: 382 MB, stored from a 3 GiB budget up)."""
    from ..budget import current_budget

    b = current_budget() if budget is None else budget
    return 8 * n_values * n_values <= b // 8


def save_space(space: RenderingSpace, path, *, storage: str = "half", force: bool = False) -> dict:
    """Write ``space`` to ``path`` as one multi-layer OpenEXR file, atomically.

    The basis is written in row blocks through :class:`~rendspace_photo.io.writer.SpaceWriter`
    (a lazy space is read block by block within the memory budget), with its Gram matrix.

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
    from ..blocks import PIZ_ROWS, row_blocks
    from ..budget import current_budget
    from .writer import SpaceWriter

    if storage not in STORAGES:
        raise InputError(f"unknown storage {storage!r}; valid: {', '.join(STORAGES)}")
    N, (H, W), C = space.n_lights, space.shape, space.n_bands
    basis = space.basis
    # blocks of whole PIZ chunks, a sixteenth of the budget each (the block, its float32 and
    # interleaved copies stay within a quarter)
    per_row = N * W * C * 4
    rows = max(PIZ_ROWS, current_budget() // 16 // max(1, per_row) // PIZ_ROWS * PIZ_ROWS)
    with SpaceWriter(path, meta=header(space, storage), shape=(N, H, W, C), storage=storage,
                     force=force, gram=gram_fits(N * C)) as w:
        for _, _, block in row_blocks(basis, rows):
            w.write(block if block.dtype == np.float16 and storage == "half"
                    else block.astype(np.float32, copy=False))
    rep = w.report()
    rep.pop("nonfinite_replaced", None)
    return rep


def read_header(path) -> dict:
    """The ``rendspace/space`` header of a space file, validated; raises FormatError otherwise."""
    inp = open_input(path, streamed=True)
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
    if isinstance(meta, dict) and meta.get("format") == "rendspace-compressed":
        return meta                      # versioned and checked by io/compressed.py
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
        With the basis float16 for half files and float32 for float files, as stored. A
        compressed space (``rendspace compress``, :mod:`rendspace_photo.io.compressed`) opens
        lazily whatever ``lazy`` says: its basis is a
        :class:`~rendspace_photo.io.compressed.CompressedBasis` (float32 reconstruction).
    """
    inp = open_input(path, streamed=True)
    try:
        spec = inp.spec()
        meta = _parse_header(spec, path)
        stored = _read_gram_part(inp, len(meta["names"]) * len(meta["bands"]))
    finally:
        inp.close()
    if meta["format"] != FORMAT_NAME:   # a compressed space: the factors, components on demand
        from .compressed import load_compressed

        return RenderingSpace(load_compressed(path, meta, spec), meta["names"],
                              lights=meta["lights"], colour_space=meta["colour_space"],
                              bands=meta["bands"], provenance=meta.get("provenance"))
    if stored is False and "gram" in meta:     # a file written before the Gram part
        stored = decode_gram(meta["gram"], len(meta["names"]) * len(meta["bands"]))
    names, bands = list(meta["names"]), list(meta["bands"])
    pos = {c: i for i, c in enumerate(spec.channelnames)}
    want = [f"{n}.{b}" for n in names for b in bands]
    missing = [c for c in want if c not in pos]
    if missing:
        raise FormatError(f"{str(path)!r}: channel(s) {', '.join(missing[:6])} listed in the "
                          "header are missing")
    if meta["storage"] not in STORAGES:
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
    if stored is not False and lazy:
        space.derived["gram_stored"] = stored  # checked against the pixels on first use
    elif stored is not False and not space.nonfinite_count:
        if stored is None or not attach_gram(space, stored):
            warn_gram_mismatch(path)
    return space


def _read_gram_part(inp, k: int):
    """The cross-band Gram ``(k, k)`` float64 of the file's :data:`GRAM_PART` part; None when
    the part is there but unreadable or of the wrong size (a truncated or edited file: fits
    recompute it, with a warning), False when the file has no such part."""
    oiio = _oiio()
    if not inp.seek_subimage(1, 0):
        inp.geterror()                          # no second part: clear OIIO's message
        return False
    try:
        spec = inp.spec()
        if spec.getattribute("name") != GRAM_PART:
            return False
        if (spec.width, spec.height, spec.nchannels) != (2 * k, k, 1):
            return None
        data = inp.read_image(1, 0, 0, 1, oiio.UINT)
        if data is None:
            inp.geterror()
            return None
        F = np.ascontiguousarray(np.asarray(data, "<u4").reshape(k, 2 * k)).view("<f8")
        return F.astype(np.float64) if np.all(np.isfinite(F)) else None
    finally:
        inp.seek_subimage(0, 0)


def _read_whole(basis, path) -> np.ndarray:
    """Every pixel of a lazy basis, NaN/Inf kept for the space's own check (which counts them)."""
    return basis.read_all(check_finite=False)
