"""Image files through OpenImageIO: read linear frames, write relit results.

Reading (:func:`read_linear`) accepts scene-referred float files — OpenEXR (half/float) and
floating-point TIFF — as linear, as their formats define. Integer-coded files (8/16-bit TIFF,
PNG, JPEG) are display-referred: refused here unless sRGB decoding is asked for; the ingest
pipeline linearises them through a camera response (:mod:`rendspace_photo.ingest.response`).

Writing (:func:`write_image`) picks the format from the extension: ``.exr`` linear (float32 or
half), ``.png``/``.jpg`` 8-bit and ``.tif`` 16-bit display-referred (see
:mod:`rendspace_photo.display`). Every write is atomic.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from ..colourspaces import chromaticities, is_rgb_space
from ..display import OIIO_COLOUR_SPACE, to_display
from ..errors import FormatError, InputError, NonFiniteError, param
from ..space import HALF_MAX
from .atomic import atomic_output
from .oiio_files import oiio as _oiio
from .oiio_files import open_input, write_pixels

__all__ = ["read_linear", "read_codes", "write_image", "write_codes", "check_finite_image",
           "OUTPUT_FORMATS", "LINEAR_INPUTS"]

#: Output extension → (OpenImageIO pixel type name, linear?).
OUTPUT_FORMATS = {".exr": ("float", True), ".png": ("uint8", False), ".jpg": ("uint8", False),
                  ".jpeg": ("uint8", False), ".tif": ("uint16", False), ".tiff": ("uint16", False)}
LINEAR_INPUTS = (".exr", ".tif", ".tiff")


def read_linear(path, *, display_referred: str = "refuse") -> tuple[np.ndarray, dict]:
    """Read a linear float image.

    Parameters
    ----------
    path : path-like
        An OpenEXR or floating-point TIFF file with R, G, B channels (alpha and other channels
        are ignored), or a single-channel file (returned with one band).
    display_referred : {'refuse', 'srgb'}, optional
        What to do with integer-coded (8/16-bit PNG, JPEG, TIFF) files: refuse them (default), or
        decode their normalised code values ``v / (2^bits − 1)`` with the sRGB EOTF
        (IEC 61966-2-1, colour-science) into linear values in sRGB primaries — for targets such
        as paint-overs, whose absolute scale is arbitrary anyway.

    Returns
    -------
    image : (H, W, C) ndarray of float32
    info : dict
        ``path``, ``format``, ``pixel_type``, ``channels`` (the ones used), ``colour_space``
        (the file's ``oiio:ColorSpace`` attribute, if any).

    Raises
    ------
    FormatError
        Missing, unreadable or corrupt file; integer-coded (display-referred) data; no RGB.
    """
    p = Path(path)
    inp = open_input(p)
    try:
        spec = inp.spec()
        fmt = inp.format_name()
        base = str(spec.format)
        types = {str(t) for t in spec.channelformats} or {base}
        integer = not types <= {"half", "float", "double"}
        if display_referred not in ("refuse", "srgb"):
            raise ValueError(
                f"display_referred must be 'refuse' or 'srgb', got {display_referred!r}")
        if integer and display_referred == "refuse":
            raise FormatError(
                f"{str(p)!r} holds integer ({', '.join(sorted(types))}) pixels, which are "
                "display-referred; read_linear takes linear float EXR/TIFF (rendspace ingest "
                "linearises 8/16-bit files)"
            )
        names = list(spec.channelnames)
        if all(c in names for c in ("R", "G", "B")):
            used = ["R", "G", "B"]
        elif spec.nchannels == 1:
            used = [names[0]]
        elif spec.nchannels in (3, 4) and fmt == "tiff":
            used = names[:3]
        else:
            raise FormatError(
                f"{str(p)!r} has channels {', '.join(names[:8])}: expected R, G, B "
                "(multi-layer light-group EXRs are not a single frame)"
            )
        data = inp.read_image(0, 0, 0, spec.nchannels, "float")
        if data is None:
            raise FormatError(f"cannot read pixels of {str(p)!r}: {inp.geterror()}")
        err = inp.geterror()
        if err:
            raise FormatError(f"{str(p)!r} is corrupt or truncated: {err.splitlines()[0]}")
    finally:
        inp.close()
    data = np.asarray(data, dtype=np.float32).reshape(spec.height, spec.width, spec.nchannels)
    idx = [names.index(c) for c in used]
    img = np.ascontiguousarray(data[:, :, idx])
    info = {"path": str(p), "format": fmt, "pixel_type": base, "channels": used,
            "colour_space": spec.getattribute("oiio:ColorSpace"), "decoded": None}
    if integer:
        from ..colourspaces import srgb_eotf

        img = srgb_eotf(img)
        info.update({"decoded": "sRGB EOTF", "colour_space": "linear-srgb"})
    return img, info


def read_codes(path) -> tuple[np.ndarray, int, dict]:
    """Integer code values (H, W, 3) of an 8/16-bit file, its top code (255 or 65535), and
    ``format``, ``pixel_type``, ``file_colour_space``; FormatError for other pixel types."""
    p = Path(path)
    inp = open_input(p)
    try:
        spec = inp.spec()
        fmt = str(spec.format)
        if fmt not in ("uint8", "uint16"):
            raise FormatError(f"{str(p)!r}: {fmt} pixels are neither linear float nor 8/16-bit")
        if spec.nchannels < 3:
            raise FormatError(f"{str(p)!r} has {spec.nchannels} channel(s); RGB is needed")
        data = inp.read_image(0, 0, 0, 3, fmt)
        if data is None or inp.geterror():
            raise FormatError(f"{str(p)!r} is corrupt or truncated: {inp.geterror()}")
        info = {"format": inp.format_name(), "pixel_type": fmt,
                "file_colour_space": spec.getattribute("oiio:ColorSpace")}
    finally:
        inp.close()
    codes = np.asarray(data).reshape(spec.height, spec.width, 3)
    return codes, (255 if fmt == "uint8" else 65535), info


def check_finite_image(image, *, allow: bool = False) -> int:
    """Count the NaN/Inf values of a result; refuse them unless ``allow``.

    Raises
    ------
    NonFiniteError
        With the count, when ``allow`` is False and there are any.
    """
    img = np.asarray(image)
    bad = int(img.size - np.count_nonzero(np.isfinite(img)))
    if bad and not allow:
        raise NonFiniteError(f"the result has {bad} NaN/Inf value(s) of {img.size} (weights or "
                             "exposure beyond the float32 range?); nothing written")
    return bad


def write_image(path, image, *, colour_space: str | None, bands=None, half: bool = False,
                display: str = "srgb", exposure: float = 0.0, force: bool = False,
                metadata: dict | None = None, allow_nonfinite: bool = False) -> dict:
    """Write a relit image, format chosen by extension.

    Parameters
    ----------
    path : path-like
        ``.exr`` (linear), ``.png``/``.jpg`` (8-bit) or ``.tif`` (16-bit) display-referred.
    image : (H, W, M) ndarray of float32, linear
    colour_space : str or None
        Working space of ``image``; None when it is not known (e.g. bands changed by matrix
        weights without an ``output_colour_space``): EXR only, recorded as ``unspecified``.
    bands : sequence of str, optional
        Channel names for EXR, default R, G, B for 3 bands.
    half : bool, optional
        EXR only: store half floats (values above 65504 are an error).
    display : {'srgb', 'display-p3'}, optional
        Display encoding for PNG/JPEG/TIFF.
    exposure : float, optional
        Extra exposure [stops] for display output only.
    force : bool, optional
        Replace an existing file.
    metadata : dict, optional
        String attributes to store in the file header.
    allow_nonfinite : bool, optional
        Write NaN/Inf values (EXR only) instead of refusing them.

    Returns
    -------
    dict
        ``path``, ``format``, ``linear`` and, for display files, the clip report.

    Raises
    ------
    NonFiniteError
        The image holds NaN or infinite values (weights or an exposure beyond float32), unless
        ``allow_nonfinite`` is given for an EXR file: nothing is written.
    """
    oiio = _oiio()
    p = Path(path)
    ext = p.suffix.lower()
    if ext not in OUTPUT_FORMATS:
        raise InputError(f"unknown output format {p.suffix or '(none)'!r}; use one of "
                         f"{', '.join(sorted(OUTPUT_FORMATS))}")
    img = np.asarray(image, dtype=np.float32)
    if img.ndim == 2:
        img = img[:, :, None]
    H, W, M = img.shape
    check_finite_image(img, allow=allow_nonfinite and ext == ".exr")
    report: dict = {"path": str(p), "format": ext.lstrip("."), "width": W, "height": H}
    attrs = dict(metadata or {})
    if ext == ".exr":
        if bands is None:
            bands = ("R", "G", "B") if M == 3 else tuple(f"b{i}" for i in range(M))
        if half:
            amax = float(np.max(np.abs(img))) if img.size else 0.0
            if amax > HALF_MAX:
                raise InputError(f"value {amax:.6g} exceeds the half-float maximum {HALF_MAX:g}; "
                                 f"write float32 ({param('half', False)}) or lower the exposure")
        pixel = oiio.HALF if half else oiio.FLOAT
        spec = oiio.ImageSpec(W, H, M, pixel)
        spec.channelnames = tuple(bands)
        spec.attribute("compression", "zip")
        if M == 3 and colour_space is not None and is_rgb_space(colour_space):
            spec.attribute("chromaticities", "float[8]", chromaticities(colour_space))
        attrs.setdefault("rendspace/colour_space", colour_space or "unspecified")
        attrs.setdefault("rendspace/linear", "true")
        data: np.ndarray = img.astype(np.float16) if half else img
        report.update({"linear": True, "pixel_type": "half" if half else "float"})
    else:
        if colour_space is None:
            raise InputError("the output's colour space is not known (its bands differ from the "
                             "space's): set output_colour_space in the look file, or write EXR")
        if OUTPUT_FORMATS[ext][0] == "uint8":
            from .display_codes import display_codes

            data, clip = display_codes(img, colour_space=colour_space, display=display,
                                       exposure=exposure)
        else:
            enc, clip = to_display(img, colour_space=colour_space, display=display,
                                   exposure=exposure)
            data = np.round(enc * 65535.0).astype(np.uint16)
        report.update({"linear": False, "display": display, "bits": 8 * data.itemsize,
                       "clipped": clip.to_json()})
        write_codes(p, data, display=display, force=force, metadata=attrs)
        return report
    for k, v in attrs.items():
        spec.attribute(str(k), str(v))
    with atomic_output(p, force=force) as tmp:
        write_pixels(tmp, spec, data, final=p)
    return report


def write_codes(path, codes, *, display: str = "srgb", force: bool = False,
                metadata: dict | None = None) -> None:
    """Write display codes as they are (no conversion): 8-bit PNG/JPEG or 16-bit TIFF.

    Parameters
    ----------
    path : path-like
        ``.png``/``.jpg``/``.jpeg`` for uint8 codes, ``.tif``/``.tiff`` for uint16.
    codes : (H, W, 3) ndarray of uint8 or uint16
        Display-encoded values, e.g. from
        :func:`rendspace_photo.io.display_codes.display_codes`.
    display : {'srgb', 'display-p3'}, optional
        Recorded as the file's colour space.
    force : bool, optional
        Replace an existing file.
    metadata : dict, optional
        String attributes to store in the file header.
    """
    oiio = _oiio()
    p = Path(path)
    ext = p.suffix.lower()
    want = OUTPUT_FORMATS.get(ext, (None, True))
    data = np.asarray(codes)
    if want[1] or data.dtype != np.dtype(want[0]) or data.ndim != 3 or data.shape[2] != 3:
        raise InputError(f"{p.suffix or '(none)'!r} takes (H, W, 3) {want[0] or 'display'} "
                         f"codes; got {data.dtype} {data.shape}")
    if display not in OIIO_COLOUR_SPACE:
        raise InputError(f"unknown display {display!r}; valid: {', '.join(OIIO_COLOUR_SPACE)}")
    H, W, _ = data.shape
    spec = oiio.ImageSpec(W, H, 3, oiio.UINT8 if data.dtype == np.uint8 else oiio.UINT16)
    spec.attribute("oiio:ColorSpace", OIIO_COLOUR_SPACE[display])
    if ext in (".jpg", ".jpeg"):
        spec.attribute("Compression", "jpeg:95")
    for k, v in (metadata or {}).items():
        spec.attribute(str(k), str(v))
    with atomic_output(p, force=force) as tmp:
        write_pixels(tmp, spec, data, final=p)
