"""Linear RAW decoding through rawpy (LibRaw), with fixed white balance and a clip mask.

LibRaw is asked for as little as possible: black subtraction, scaling to the white level, the
white balance and AHD demosaicing, in camera RGB, with gamma 1, no auto-brightening and
``adjust_maximum_thr=0`` (LibRaw's default 0.75 rescales each frame by its own maximum — its
white level becomes the frame's brightest value when that is above 75 % of the nominal one —
which breaks the comparison between frames). The white balance is one set
of multipliers for every frame of a space; LibRaw applies it divided by its largest multiplier
(``highlight_mode=Ignore``), so the demosaicing sees balanced channels and nothing clips at the
16-bit ceiling; the largest multiplier and the camera → working-space matrix are applied here in
float:

.. math:: \\rho_{work} = M_{work \\leftarrow sRGB}\\, M_{sRGB \\leftarrow cam}\\,
   \\operatorname{diag}(w)\\, \\frac{c - b}{w_l - b}

with ``c`` the raw counts, ``b``/``w_l`` the black and white levels, ``w`` the multipliers
(green = 1) and ``M_{sRGB←cam}`` LibRaw's ``rgb_cam`` (derived from the camera's XYZ matrix).

A camera LibRaw holds no colour matrix for (an old Kodak DC50, a DNG without ColorMatrix1)
decodes in camera space (``colour_space='camera'``: white-balanced camera RGB, no matrix), or
through a matrix the user gives (``camera_matrix``, :func:`check_camera_matrix`): 3×3, **camera
RGB → CIE XYZ** (D65 white, Y = 1 for the white), applied to the camera signal as a fraction of
full scale *before* white balance, so the result does not depend on the multipliers:

.. math:: \\rho_{work} = M_{work \\leftarrow XYZ}\\, M_{user}\\, \\frac{c - b}{w_l - b}

(``M_{work←XYZ}`` Bradford-adapted from D65 to the working space's white). A colour-checker
calibration gives such a matrix directly; a DNG ColorMatrix (XYZ → camera) is its inverse.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numba as nb
import numpy as np

from ..errors import FormatError, InputError, param
from .rawext import RAW_EXTENSIONS, is_raw  # re-exported: their numba-free home is .rawext

__all__ = ["RAW_EXTENSIONS", "RawFrame", "LibRawOutput", "decode_raw", "libraw_decode",
           "to_working", "libraw_messages", "raw_metadata", "raw_white_balance", "is_raw",
           "check_camera_matrix", "matrix_white_balance", "usable_matrix"]

#: Raw counts at or above ``white − CLIP_MARGIN·(white − black)`` count as clipped.
CLIP_MARGIN = 0.002
_WB_CHOICES = ("daylight", "camera")


@dataclass
class RawFrame:
    """One decoded RAW frame.

    Attributes
    ----------
    image : (H, W, 3) ndarray of float32
        Linear, in the requested working space, as a fraction of the sensor's full scale (before
        exposure normalisation): 1 is the white level in the green channel.
    level : (H, W) ndarray of float32
        Largest camera channel (before white balance) as a fraction of full scale — what the
        bracket merge weighs exposures by.
    clipped : (H, W) ndarray of bool
        Pixels within AHD's reach (:data:`AHD_REACH`) of a photosite at the frame's saturation
        level (the white level, or a lower level the camera visibly clips at).
    meta : dict
        ``black``, ``white``, ``white_balance`` (used), ``camera_white_balance``,
        ``daylight_white_balance``, ``rgb_cam`` (3×3), ``exposure_time``, ``f_number``, ``iso``
        (``None`` when LibRaw reports 0), ``timestamp`` (naive local ISO string or ``None``),
        ``size`` (sensor width, height), ``half_size``.
    """

    image: np.ndarray
    level: np.ndarray
    clipped: np.ndarray
    meta: dict = field(default_factory=dict)


def _open(path, *, unpack: bool = True):
    """A LibRaw handle; without ``unpack`` only the metadata is parsed (no pixel data read)."""
    import rawpy

    p = Path(path)
    if not p.is_file():
        raise FormatError(f"{str(p)!r}: no such file")
    try:
        if unpack:
            return rawpy.imread(str(p))
        raw = rawpy.RawPy()
        raw.open_file(str(p))
        return raw
    except (rawpy.LibRawError, OSError, ValueError) as exc:
        raise FormatError(f"{str(p)!r} could not be read as a RAW file ({type(exc).__name__}: "
                          f"{exc})") from None


def _normalised_wb(values) -> np.ndarray | None:
    w = np.asarray(values, float)[:3]
    if w.shape != (3,) or not np.all(np.isfinite(w)) or np.any(w <= 0):
        return None
    return w / w[1]


def raw_white_balance(path, *, source: str = "daylight") -> np.ndarray:
    """White-balance multipliers (R, G, B), green = 1, of a RAW file.

    Parameters
    ----------
    path : path-like
        The reference frame.
    source : {'daylight', 'camera'}
        LibRaw's daylight multipliers (from the camera matrix) or the camera's as-shot ones.

    Raises
    ------
    InputError
        Unknown ``source``, or the file holds no usable multipliers of that kind.
    """
    if source not in _WB_CHOICES:
        raise InputError(f"unknown white balance {source!r}; valid: {', '.join(_WB_CHOICES)} "
                         "or three multipliers R,G,B")
    import rawpy

    with _open(path, unpack=False) as raw:
        try:
            vals = raw.daylight_whitebalance if source == "daylight" else raw.camera_whitebalance
        except rawpy.LibRawError as exc:
            raise FormatError(f"{str(path)!r}: LibRaw could not read it ({type(exc).__name__}: "
                              f"{exc})") from None
    w = _normalised_wb(vals)
    if w is None:
        raise InputError(f"{str(path)!r} holds no {source} white balance; give the multipliers "
                         "(white_balance = [r, g, b])")
    return w


def usable_matrix(rgb_cam) -> bool:
    """Whether LibRaw's ``rgb_cam`` is a real matrix (LibRaw gives zeros for unknown cameras)."""
    m = np.asarray(rgb_cam, float)
    return bool(m.shape == (3, 3) and np.all(np.isfinite(m)) and abs(np.linalg.det(m)) >= 1e-8)


def check_camera_matrix(values) -> np.ndarray:
    """A user's camera RGB → XYZ matrix: 9 numbers (row-major) or 3×3 → (3, 3) float64.

    Raises
    ------
    InputError
        Not 3×3 numbers, not finite, or singular (no inverse: some colours would merge).
    """
    try:
        m = np.asarray(values, float)
    except (TypeError, ValueError):
        raise InputError(f"camera matrix must be 9 numbers (camera RGB → XYZ, row by row), got "
                         f"{values!r}") from None
    if m.size != 9 or m.ndim not in (1, 2) or (m.ndim == 2 and m.shape != (3, 3)):
        raise InputError(f"camera matrix must be 3×3 (9 numbers, camera RGB → XYZ, row by "
                         f"row), got shape {m.shape}")
    m = m.reshape(3, 3)
    if not np.all(np.isfinite(m)):
        raise InputError("camera matrix holds NaN or infinite values")
    if abs(np.linalg.det(m)) < 1e-8 * max(1.0, float(np.abs(m).max()) ** 3):
        raise InputError("camera matrix is singular (determinant ≈ 0): it maps different "
                         "colours to the same XYZ")
    return m


def matrix_white_balance(camera_matrix) -> np.ndarray:
    """Daylight multipliers (R, G, B), green = 1, of a camera RGB → XYZ matrix: those that make
    the camera's signal of the D65 white neutral, ``w ∝ 1 / (M⁻¹ · XYZ_{D65})``."""
    from ..colourspaces import rgb_to_xyz

    white = rgb_to_xyz("linear-srgb") @ np.ones(3)       # D65, Y = 1
    signal = np.linalg.solve(check_camera_matrix(camera_matrix), white)
    if np.any(signal <= 0):
        raise InputError("camera matrix gives a non-positive camera signal for the D65 white; "
                         "give the white balance (R,G,B multipliers)")
    w = 1.0 / signal
    return w / w[1]


def _working_matrix(colour_space: str, rgb_cam, camera_matrix=None, wb=None) -> np.ndarray:
    """(3, 3) white-balanced camera RGB → working space."""
    if colour_space == "camera":
        return np.eye(3)
    from ..colourspaces import rgb_to_xyz, srgb_to_working_matrix

    if camera_matrix is not None:
        xyz_to_work = srgb_to_working_matrix(colour_space) @ np.linalg.inv(
            rgb_to_xyz("linear-srgb"))
        return xyz_to_work @ check_camera_matrix(camera_matrix) @ np.diag(1.0 / np.asarray(wb))
    if rgb_cam is None:
        raise InputError("no usable camera colour matrix: decode with colour space 'camera' or "
                         f"give the matrix ({param('camera_matrix')}, camera RGB → XYZ)")
    return srgb_to_working_matrix(colour_space) @ rgb_cam


def _meta(raw) -> dict:
    other = raw.other
    return {
        "black": float(np.mean(raw.black_level_per_channel)), "white": float(raw.white_level),
        "camera_white_balance": _list_or_none(_normalised_wb(raw.camera_whitebalance)),
        "daylight_white_balance": _list_or_none(_normalised_wb(raw.daylight_whitebalance)),
        "rgb_cam": np.asarray(raw.color_matrix, float)[:, :3].tolist(),
        "colour_matrix": usable_matrix(np.asarray(raw.color_matrix, float)[:, :3]),
        "exposure_time": _positive_or_none(other.shutter_speed),
        "f_number": _positive_or_none(other.aperture),
        "iso": _positive_or_none(other.iso_speed),
        "timestamp": (None if other.timestamp is None or other.timestamp.year < 1980
                      else other.timestamp.isoformat()),
        "size": [int(raw.sizes.width), int(raw.sizes.height)],
    }


def raw_metadata(path) -> dict:
    """LibRaw's metadata of a RAW file without decoding its pixels (see :attr:`RawFrame.meta`)."""
    import rawpy

    with _open(path, unpack=False) as raw:
        try:
            return _meta(raw)
        except rawpy.LibRawError as exc:
            raise FormatError(f"{str(path)!r}: LibRaw could not read it ({type(exc).__name__}: "
                              f"{exc})") from None


@dataclass
class LibRawOutput:
    """What LibRaw returns for one file: 16-bit demosaiced camera RGB and the raw clip map."""

    path: Path
    rgb: np.ndarray              # (H, W, 3) uint16, camera RGB × wb / max(wb), 65535 = full scale
    mosaic_clip: np.ndarray      # (H_raw, W_raw) bool, photosites at the saturation level
    rgb_cam: np.ndarray | None   # (3, 3) LibRaw's sRGB ← white-balanced camera matrix (None:
    #                              LibRaw has none for this camera)
    white_balance: np.ndarray    # (3,) the multipliers applied (green = 1)
    meta: dict
    half_size: bool


#: Output pixels a clipped photosite can reach through LibRaw's AHD demosaicing: measured ±4
#: rows and columns by flipping one photosite of a textured synthetic DNG to the white level.
AHD_REACH = 4


def _saturation(counts: np.ndarray, black: float, white: float) -> float:
    """The raw count at which this frame's photosites saturate.

    Many cameras clip a few per cent below the nominal white level (by ISO, by body). A pile-up
    of photosites within :data:`CLIP_MARGIN` of the frame's maximum — above 85 % of the range,
    more than four times as many as in the band just below it, and at least 16 and 2e-5 of the
    photosites — is taken as the saturation level; otherwise the nominal white level is.
    """
    top = float(counts.max(initial=0))
    tol = CLIP_MARGIN * (white - black)
    if top >= white - tol or top < black + 0.85 * (white - black):
        return white
    pile = np.count_nonzero(counts >= top - tol)
    below = np.count_nonzero((counts >= top - 2 * tol) & (counts < top - tol))
    if pile >= max(16, 2e-5 * counts.size) and pile > 4 * below:
        return top
    return white


def libraw_decode(path, *, white_balance, half_size: bool = False) -> LibRawOutput:
    """LibRaw's part of :func:`decode_raw` (it releases the GIL: frames can decode in threads).

    The multipliers are applied by LibRaw, scaled by ``1/max(wb)`` (``highlight_mode=Ignore``)
    so that nothing clips at 16 bits, because AHD demosaicing assumes balanced channels.
    """
    import rawpy

    wb = np.asarray(white_balance, float).reshape(3)
    if not np.all(np.isfinite(wb)) or np.any(wb <= 0):
        raise InputError(f"white-balance multipliers must be positive, got {wb.tolist()}")
    p = Path(path)
    rgb_cam: np.ndarray | None
    with _open(p) as raw:
        try:
            black = float(np.mean(raw.black_level_per_channel))
            white = float(raw.white_level)
            rgb_cam = np.asarray(raw.color_matrix, float)[:, :3]
            counts = raw.raw_image_visible
            sat = _saturation(counts, black, white)
            mosaic_clip = counts >= sat - CLIP_MARGIN * (white - black)
            rgb = raw.postprocess(gamma=(1, 1), no_auto_bright=True, output_bps=16,
                                  user_wb=[float(wb[0]), float(wb[1]), float(wb[2]),
                                           float(wb[1])],
                                  highlight_mode=rawpy.HighlightMode.Ignore,
                                  demosaic_algorithm=rawpy.DemosaicAlgorithm.AHD,
                                  output_color=rawpy.ColorSpace.raw,
                                  adjust_maximum_thr=0.0, half_size=half_size, user_flip=0,
                                  four_color_rgb=False)
            meta = {**_meta(raw), "half_size": bool(half_size), "saturation": sat,
                    "demosaic": "half-size" if half_size else "AHD"}
        except rawpy.LibRawError as exc:
            raise FormatError(f"{str(p)!r}: LibRaw could not decode it ({type(exc).__name__}: "
                              f"{exc})") from None
    if not usable_matrix(rgb_cam):
        rgb_cam = None         # camera space or a user's matrix only (to_working)
    return LibRawOutput(p, np.ascontiguousarray(rgb), mosaic_clip, rgb_cam, wb, meta, half_size)


def to_working(out: LibRawOutput, *, colour_space: str = "linear-srgb",
               camera_matrix=None) -> RawFrame:
    """The float part of :func:`decode_raw`: camera → working matrix, levels, clip mask.

    Raises
    ------
    InputError
        The camera has no usable colour matrix, and neither ``colour_space='camera'`` nor a
        ``camera_matrix`` was given.
    """
    wb = out.white_balance
    top = float(wb.max())
    # rgb = signal · wb / max(wb) · 65535: undo the 1/max(wb) in the matrix, and the whole
    # multiplier for the level (the signal as a fraction of full scale, before balance).
    try:
        work = _working_matrix(colour_space, out.rgb_cam, camera_matrix, wb)
    except InputError as exc:
        raise InputError(f"{str(out.path)!r}: {exc}") from None
    m = (work * (top / 65535.0)).astype(np.float32)
    inv = (top / wb / 65535.0).astype(np.float32)
    # annotated: numpy's stubs type empty() of a shape of unknown length as 0-d
    image: np.ndarray = np.empty(out.rgb.shape, np.float32)
    level = np.empty(out.rgb.shape[:2], np.float32)
    _camera_to_working(out.rgb, m, inv, image, level)
    if out.half_size:
        h, w = image.shape[:2]
        clip = out.mosaic_clip[: 2 * h, : 2 * w].reshape(h, 2, w, 2).any(axis=(1, 3))
        assert isinstance(clip, np.ndarray)  # (h, w): the stubs allow a scalar for any axis
    else:
        import cv2

        k = 2 * AHD_REACH + 1
        reach = cv2.dilate(out.mosaic_clip.astype(np.uint8), np.ones((k, k), np.uint8))
        clip = reach[: image.shape[0], : image.shape[1]].astype(bool)
    return RawFrame(image=image, level=level, clipped=clip,
                    meta={**out.meta, "white_balance": wb.tolist()})


def decode_raw(path, *, white_balance, colour_space: str = "linear-srgb",
               half_size: bool = False, camera_matrix=None) -> RawFrame:
    """Decode a RAW file to linear float in the working space.

    Parameters
    ----------
    path : path-like
        A camera RAW or DNG file.
    white_balance : (3,) array_like
        Multipliers (R, G, B), the same for every frame of a space (see
        :func:`raw_white_balance`).
    colour_space : str, optional
        Working space: a linear RGB space name (``'linear-srgb'``, ``'acescg'`` …) or
        ``'camera'`` (white-balanced camera RGB, no matrix).
    half_size : bool, optional
        LibRaw's half-size decode (one pixel per 2×2 CFA tile, no demosaicing): a quarter of the
        pixels, for previews.
    camera_matrix : (3, 3) array_like, optional
        Camera RGB → XYZ (D65) in place of LibRaw's matrix (see the module notes); needed for a
        camera without one unless ``colour_space='camera'``.

    Raises
    ------
    InputError
        No usable colour matrix and neither ``camera`` nor ``camera_matrix``.
    FormatError
        Missing, unreadable, truncated or unsupported files, and LibRaw errors during decoding
        (with what LibRaw printed, see :func:`libraw_messages`).
    """
    wb = np.asarray(white_balance, float).reshape(3)
    if not np.all(np.isfinite(wb)) or np.any(wb <= 0):
        raise InputError(f"white-balance multipliers must be positive, got {wb.tolist()}")
    with libraw_messages():
        out = libraw_decode(path, white_balance=wb, half_size=half_size)
    return to_working(out, colour_space=colour_space, camera_matrix=camera_matrix)


class libraw_messages:  # noqa: N801 (a context manager used like a function)
    """Catch what LibRaw prints on the C stderr (e.g. "Unexpected end of file") for a scope.

    Inside the scope file descriptor 2 goes to a temporary file, so the command line's stderr
    stays one ``error:`` line; Python's own ``sys.stderr`` keeps writing to the terminal when it
    is the process's stderr. Any C library writing to fd 2 in the scope (LibRaw, OpenImageIO)
    is caught alike. On leaving, this scope's lines are in :attr:`lines`, and a
    :class:`FormatError` raised inside gets them appended (``LibRaw said: …``). Scopes nest and
    may overlap from several threads: one redirection, counted; the file is append-only and each
    scope reads back only what was written during it.
    """

    _lock = __import__("threading").Lock()
    _depth = 0
    _state: dict = {}

    def __init__(self):
        self.lines: list[str] = []
        self._start = 0

    def __enter__(self):
        import os
        import sys
        import tempfile

        cls = type(self)
        with cls._lock:
            if cls._depth == 0:
                sys.stderr.flush()
                fd, name = tempfile.mkstemp(prefix="rendspace-libraw-")
                os.close(fd)
                buf = os.open(name, os.O_RDWR | os.O_APPEND)
                os.unlink(name)
                saved = os.dup(2)
                os.dup2(buf, 2)
                py = sys.stderr
                try:
                    own = py.fileno() == 2
                except (AttributeError, OSError, ValueError):
                    own = False     # pytest's capture, a StringIO …: leave it alone
                if own:
                    sys.stderr = os.fdopen(os.dup(saved), "w", buffering=1,
                                           encoding=py.encoding, errors=py.errors)
                cls._state = {"buf": buf, "saved": saved, "py": py if own else None}
            cls._depth += 1
            self._start = os.fstat(cls._state["buf"]).st_size
        return self

    def __exit__(self, exc_type, exc, tb):
        import os
        import sys

        cls = type(self)
        with cls._lock:
            st = cls._state
            end = os.fstat(st["buf"]).st_size
            text = os.pread(st["buf"], end - self._start, self._start).decode("utf-8", "replace")
            cls._depth -= 1
            if cls._depth == 0:
                os.dup2(st["saved"], 2)
                os.close(st["saved"])
                os.close(st["buf"])
                if st["py"] is not None:
                    sys.stderr.close()
                    sys.stderr = st["py"]
        self.lines = [ln.strip() for ln in text.splitlines() if ln.strip()]
        if isinstance(exc, FormatError) and self.lines:
            exc.args = (f"{exc.args[0]}; LibRaw said: {' / '.join(dict.fromkeys(self.lines))}",
                        *exc.args[1:])
        return False


@nb.njit(parallel=True, cache=True)
def _camera_to_working(rgb, m, inv, out, level):  # pragma: no cover (compiled)
    """One pass over the 16-bit camera image: ``out = m · rgb`` per pixel and
    ``level = max_c(rgb_c · inv_c)``, the signal as a fraction of full scale."""
    H, W = rgb.shape[0], rgb.shape[1]
    for y in nb.prange(H):
        for x in range(W):
            r = np.float32(rgb[y, x, 0])
            g = np.float32(rgb[y, x, 1])
            b = np.float32(rgb[y, x, 2])
            out[y, x, 0] = m[0, 0] * r + m[0, 1] * g + m[0, 2] * b
            out[y, x, 1] = m[1, 0] * r + m[1, 1] * g + m[1, 2] * b
            out[y, x, 2] = m[2, 0] * r + m[2, 1] * g + m[2, 2] * b
            level[y, x] = max(r * inv[0], g * inv[1], b * inv[2])


def _positive_or_none(v):
    v = float(v)
    return v if np.isfinite(v) and v > 0 else None


def _list_or_none(a):
    return None if a is None else a.tolist()
