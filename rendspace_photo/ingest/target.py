"""Fit targets in a space's units: RAW photographs decoded like its frames, display files through
the sRGB EOTF, video frames through the BT.1886 EOTF, linear files as they are.

A RAW target is decoded as the ingest decoded the space's frames (:func:`.raw.decode_raw`): the
**same white-balance multipliers** and working colour space (from the space's provenance) and the
same half-size setting, then brought to the space's scale with the exposure normalisation of
:mod:`.metadata`,

.. math:: T = \\rho_{decoded} \\cdot \\frac{E_{ref}}{E_{target}}, \\qquad E = t\\cdot\\frac{S}{100}
   \\cdot\\frac{1}{N^2},

so a target shot like the basis frames, with every light on at its captured power, fits weights
of 1 whatever its shutter, aperture or ISO. Where the space has no RAW white balance (it was built
from EXR/PNG files), the target's own daylight multipliers are used; where either exposure is
unknown, the target keeps its own scale (fraction of the sensor's full scale) and the weights
absorb the exposure difference. Both cases come with a warning. Clipped photosites (dilated by the
demosaicing footprint) are marked so the fit leaves them out.

8/16-bit files are display-referred: their code values ``v / (2^bits − 1)`` go through the sRGB
EOTF (IEC 61966-2-1) into linear sRGB and are converted to the space's primaries; their scale is
whatever the display encoding made it. Video frames are BT.709 video: the BT.1886 EOTF
(``L = V^2.4``) into linear BT.709 (sRGB primaries), or the ``response`` the caller names
(:func:`video_targets`). An 8/16-bit file fitted to a space that was
ingested through a camera response curve (recovered from a bracket or given) or a given transfer
function (``--response linear``, ``rec709``, ``gamma:G``) goes through that response instead, as
the space's own frames did (:mod:`.transfer`).
"""
from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np

from ..errors import FormatError, InputError
from ..inverse.target import TargetImage
from .transfer import Transfer, decode_codes, parse_response

__all__ = ["TargetImage", "load_target", "read_target", "raw_target", "video_targets", "BT1886",
           "TARGET_EXTENSIONS", "directory_targets", "iter_targets", "video_response"]


def _from_srgb(img: np.ndarray, colour_space: str, what: str) -> tuple[np.ndarray, str | None]:
    """Linear sRGB → linear ``colour_space`` (RGB spaces only); the name converted to, or None."""
    from ..colourspaces import is_rgb_space, srgb_image_to

    if colour_space == "linear-srgb":
        return img, None
    if not is_rgb_space(colour_space):
        raise InputError(f"{what} is display-referred sRGB; a {colour_space!r} space needs a "
                         "linear target in its own bands")
    # The same conversion as the ingest's for 8-bit frames, so a target matches its frames.
    return srgb_image_to(img, colour_space), colour_space


def load_target(path, *, colour_space: str, provenance: dict | None = None) -> TargetImage:
    """A target file as linear values in ``colour_space``.

    Parameters
    ----------
    path : path-like
        Camera RAW/DNG (see :func:`raw_target`), linear OpenEXR/float TIFF (taken as they are), or
        an 8/16-bit PNG/JPEG/TIFF (sRGB EOTF, converted from sRGB primaries).
    colour_space : str
        The space's working colour space.
    provenance : dict, optional
        The space's provenance (white balance, reference exposure, half size) for RAW targets.

    Raises
    ------
    FormatError, InputError
        Unreadable files; display-referred or RAW files for a space without RGB primaries.
    """
    from ..io.images import read_linear
    from ..io.video import is_video
    from .rawext import is_raw

    p = Path(path)
    if is_raw(p):
        from .raw import libraw_messages

        with libraw_messages():  # LibRaw's own lines join the error instead of stderr
            return raw_target(p, colour_space=colour_space, provenance=provenance)
    if is_video(p):
        raise InputError(f"{str(p)!r} is a video: read its frames with video_targets (or give it "
                         "to 'rendspace fit' with -o DIRECTORY)")
    prov = provenance or {}
    curve, transfer = prov.get("response_curve"), prov.get("response_transfer")
    if (curve or transfer) and p.suffix.lower() in (".jpg", ".jpeg", ".png", ".tif", ".tiff"):
        from ..io.images import read_codes
        from .response import ResponseCurve
        try:
            codes, top, _ = read_codes(p)
        except FormatError:
            codes, top = None, None          # a float file: linear, read below
        if top is not None:
            # 8/16-bit like the space's own frames: through the response they went through
            response: ResponseCurve | Transfer
            if curve:
                response = ResponseCurve.from_json(curve)
            else:
                assert transfer                 # the space has a curve or a transfer (above)
                response = Transfer(transfer["name"], transfer.get("gamma"))
            img, label = decode_codes(codes, top, response)
            label = ("camera response of the space" + (", interpolated for 16-bit codes"
                                                        if top != 255 else "")
                     if curve else f"{label}, the response of the space")
            info = {"path": str(p), "kind": "display", "decoded": label,
                    "bits": 8 if top == 255 else 16}
            img, conv = _from_srgb(img, colour_space, repr(str(p)))
            if conv is not None:
                info["converted_to"] = conv
            return TargetImage(np.ascontiguousarray(img, dtype=np.float32), info)
    img, info = read_linear(p, display_referred="srgb")
    info["kind"] = "display" if info["decoded"] else "linear"
    if info["decoded"]:
        img, conv = _from_srgb(img, colour_space, repr(str(p)))
        if conv is not None:
            info["converted_to"] = conv
    return TargetImage(img, info)


def read_target(path, *, colour_space: str, provenance: dict | None = None
                ) -> tuple[np.ndarray, dict]:
    """A target image as linear values in ``colour_space``: the ``image`` and ``info`` of
    :func:`load_target` (which also returns the decode's warnings and a RAW target's clipped
    pixels)."""
    t = load_target(path, colour_space=colour_space, provenance=provenance)
    return t.image, t.info


def _fraction(v) -> str:
    return "1" if v == 1 else f"{v:.4g}"


def raw_target(path, *, colour_space: str, provenance: dict | None = None) -> TargetImage:
    """Decode a RAW target like the space's frames and normalise it to the space's exposure.

    Parameters
    ----------
    path : path-like
        A camera RAW or DNG file.
    colour_space : str
        The space's working space: a linear RGB space or ``'camera'``.
    provenance : dict, optional
        The space's provenance: ``white_balance.multipliers`` (else the target's daylight
        multipliers, with a warning), ``reference_exposure`` (else no normalisation, with a
        warning) and ``half_size``.

    Returns
    -------
    TargetImage
        ``info``: ``kind = 'raw'``, ``path``, ``colour_space``, ``half_size``, ``white_balance``
        (``multipliers``, ``source``: ``'space'`` or ``'target daylight'``), ``exposure`` (the
        target's, or ``None``), ``reference_exposure`` (the space's value [s], or ``None``),
        ``scale`` (``E_ref / E``, 1 when not normalised), ``normalised``, ``clipped_pixels``.

    Raises
    ------
    FormatError
        Unreadable, truncated or unsupported RAW files (LibRaw errors).
    InputError
        A space without RGB primaries (spectral), or no usable white balance.
    """
    from ..colourspaces import is_rgb_space
    from .metadata import read_metadata, resolve_exposure
    from .raw import decode_raw, raw_metadata

    p = Path(path)
    prov = dict(provenance or {})
    if colour_space != "camera" and not is_rgb_space(colour_space):
        raise InputError(f"{str(p)!r} is a RAW (RGB) target; a {colour_space!r} space needs a "
                         "linear target in its own bands")
    warnings = []
    wb_prov = prov.get("white_balance") or {}
    if wb_prov.get("multipliers") is not None:
        wb, wb_source = np.asarray(wb_prov["multipliers"], float), "space"
    else:
        # raw_metadata turns LibRaw's errors on a truncated file into a FormatError
        daylight = raw_metadata(p)["daylight_white_balance"]
        if daylight is None:
            raise InputError(f"{str(p)!r} holds no daylight white balance, and the space records "
                             "none to decode it with")
        wb, wb_source = np.asarray(daylight, float), "target daylight"
        warnings.append("the space records no RAW white balance: the target is decoded with its "
                        f"own daylight multipliers ({', '.join(_fraction(v) for v in wb)})")
    half = bool(prov.get("half_size", False))
    frame = decode_raw(p, white_balance=wb, colour_space=colour_space, half_size=half,
                       camera_matrix=prov.get("camera_matrix"))
    meta = read_metadata(p, raw_meta=frame.meta)
    exposure = resolve_exposure(p, meta, None, required=False)
    ref = prov.get("reference_exposure") or None
    own = ("fitted in the target's own scale (1 = sensor full scale at its exposure), so the "
           "weights include the exposure difference")
    scale, normalised = 1.0, False
    if exposure is None:
        missing = [n for k, n in (("exposure_time", "ExposureTime"), ("f_number", "FNumber"),
                                  ("iso", "ISO")) if meta.get(k) is None]
        warnings.append(f"no {', '.join(missing)} in the target's metadata: {own}")
    elif ref is None or ref.get("value") is None:
        warnings.append(f"the space records no reference exposure: {own}")
    elif ref.get("assumed"):
        warnings.append(f"the space's reference exposure assumed {', '.join(ref['assumed'])} "
                        f"(missing in every frame): {own}")
    elif ref.get("scale") is not None:
        warnings.append(f"the space's reference exposure is a manifest scale, not t·ISO/100/N²: "
                        f"{own}")
    else:
        scale, normalised = float(ref["value"]) / exposure.value, True
    image = frame.image if scale == 1.0 else frame.image * np.float32(scale)
    n_clip = int(np.count_nonzero(frame.clipped))
    if n_clip:
        warnings.append(f"{n_clip} clipped target pixel(s) left out of the fit")
    info = {"kind": "raw", "path": str(p), "format": "raw", "decoded": "RAW (LibRaw, linear)",
            "colour_space": colour_space, "half_size": half,
            "white_balance": {"multipliers": np.asarray(wb, float).tolist(),
                              "source": wb_source},
            "exposure": None if exposure is None else exposure.to_json(),
            "reference_exposure": None if ref is None else ref.get("value"),
            "scale": scale, "normalised": normalised, "clipped_pixels": n_clip}
    return TargetImage(image, info, frame.clipped if n_clip else None, warnings)


#: The decoding of a video frame without a ``response``: the ITU-R BT.1886 reference display's
#: EOTF with a zero black level, ``L = V^2.4`` (BT.1886 Annex 1 with ``L_W = 1``, ``L_B = 0``):
#: the light a BT.709 video shows on its reference display, in BT.709 primaries (those of sRGB).
BT1886 = Transfer("gamma", 2.4)
#: How the report names it.
BT1886_LABEL = "BT.1886 EOTF (gamma 2.4, black 0)"
#: Video transfer tags (FFmpeg's names) decoded as tagged rather than as BT.1886.
_TAGGED = {"iec61966-2-1": Transfer("srgb"), "linear": Transfer("linear")}


def video_targets(path, *, colour_space: str, step: int = 1, max_frames: int | None = None,
                  response=None) -> Iterator[TargetImage]:
    """The frames of a video as linear targets, decoded as BT.709 video by default.

    OpenCV's FFmpeg back end gives each frame as 8-bit (or 16-bit) R'G'B' codes (FFmpeg's
    swscale turns the stream's Y'CbCr into R'G'B'); the codes ``V = code / (2^bits − 1)`` are
    display-referred and go through the BT.1886 EOTF (:data:`BT1886`, gamma 2.4) unless a
    ``response`` says otherwise, then from BT.709 (= sRGB) primaries to ``colour_space``. A
    stream tagged with the sRGB transfer (IEC 61966-2-1, as this package's own MP4s are:
    :func:`rendspace_photo.io.video.write_video`) or a linear one is decoded as its tag says
    (:func:`rendspace_photo.io.video.transfer_tag`); every other tag, or none, is BT.1886.

    Parameters
    ----------
    path : path-like
        Any video OpenCV's FFmpeg back end decodes (MP4, MOV, AVI/MJPG, MKV …).
    colour_space : str
        The space's working colour space (an RGB space).
    step, max_frames : optional
        Every ``step``-th frame, at most ``max_frames`` of them (see
        :func:`rendspace_photo.io.video.read_video_frames`).
    response : Transfer or ResponseCurve or str, optional
        The codes' decoding instead of BT.1886 (``--response``, :mod:`.transfer`): ``'rec709'``
        for scene light (the inverse BT.709 OETF), ``'srgb'`` for sRGB-encoded frames (such as
        this package's own MP4s, :func:`rendspace_photo.io.display_codes.display_codes`), a
        gamma or a camera response curve.

    Yields
    ------
    TargetImage
        ``info``: ``kind = 'video'``, ``path``, ``frame`` (index in the file), ``time`` [s] (or
        ``None``), ``decoded``, ``bits`` and ``converted_to`` where the primaries changed.
    """
    from ..io.video import read_video_frames, transfer_tag

    what = repr(str(path))
    decoder = video_response(response)
    tagged = None
    if decoder is None:
        tagged = _TAGGED.get(transfer_tag(path) or "")
        decoder = tagged or BT1886
    for index, t, codes, top in read_video_frames(path, step=step, max_frames=max_frames):
        img, label = decode_codes(codes, top, decoder)
        img, conv = _from_srgb(img, colour_space, what)
        info = {"kind": "video", "path": str(path), "frame": index, "time": t,
                "decoded": (BT1886_LABEL if decoder is BT1886 else
                            f"{label} (the stream's transfer tag)" if tagged else label),
                "bits": 8 if top == 255 else 16}
        if conv is not None:
            info["converted_to"] = conv
        yield TargetImage(np.ascontiguousarray(img, dtype=np.float32), info)


def video_response(response):
    """A ``response`` for :func:`video_targets` as a Transfer or a loaded ResponseCurve (None
    stays None: BT.1886), so a bad one is refused before any frame is read.

    Raises
    ------
    InputError, FormatError
        An unknown name, a malformed ``gamma:G``, a missing or unreadable curve file.
    """
    if response is None or isinstance(response, Transfer):
        return response
    from .response import ResponseCurve, load_response

    if isinstance(response, ResponseCurve):
        return response
    spec = parse_response(response)
    return spec if isinstance(spec, Transfer) else load_response(spec)


#: Image files a directory of targets contributes (camera RAW files too, see :mod:`.raw`).
TARGET_EXTENSIONS = (".exr", ".tif", ".tiff", ".png", ".jpg", ".jpeg")


def directory_targets(folder) -> list[Path]:
    """The target files of a directory: images and camera RAW files, sorted by name.

    Raises
    ------
    InputError
        No target file; two files of one stem (``a.png`` and ``a.exr``), whose fits would have
        one name.
    """
    from .rawext import RAW_EXTENSIONS

    d = Path(folder)
    exts = TARGET_EXTENSIONS + RAW_EXTENSIONS
    files = sorted(p for p in d.iterdir() if p.suffix.lower() in exts)
    if not files:
        raise InputError(f"no image files ({', '.join(TARGET_EXTENSIONS)} or camera RAW) in "
                         f"{str(d)!r}")
    stems = [p.stem for p in files]
    twins = sorted({s for s in stems if stems.count(s) > 1})
    if twins:
        raise InputError(f"targets {', '.join(twins)} appear with several extensions and would "
                         "get the same name")
    return files


def iter_targets(paths, *, colour_space: str, provenance: dict | None = None
                 ) -> Iterator[tuple[str, TargetImage]]:
    """``(path, TargetImage)`` per file, decoded one at a time by :func:`load_target` (for
    :func:`rendspace_photo.inverse.fit_many`)."""
    for p in paths:
        yield str(p), load_target(p, colour_space=colour_space, provenance=provenance)
