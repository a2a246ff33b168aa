"""Linearisation of display-referred (8-bit) frames: the sRGB EOTF, or a camera response recovered
from an exposure bracket.

A camera's JPEG engine maps the exposure ``X`` collected by each channel to a code ``z = f_c(X)``
through a monotone, non-linear response. :func:`recover_response` estimates the inverse
``f_c⁻¹`` from frames of a static scene taken at known exposure times (Debevec & Malik 1997;
Robertson, Borman & Stevenson 2003, both through OpenCV) and returns it as a
:class:`ResponseCurve`: a (256, 3) table of relative linear exposure per code, which
:meth:`ResponseCurve.linearise` applies by lookup. :func:`save_response` / :func:`load_response`
store it as JSON (``rendspace --response FILE``).

Scale and white balance
-----------------------
Brackets determine each channel's inverse response only up to a positive factor: scaling
``f_c⁻¹`` by ``k_c`` and the scene's channel-``c`` radiance by ``1/k_c`` explains the same codes.
Cross-channel ratios are therefore *not* knowable from the bracket, and the solvers' own outputs
are already fixed per channel at the middle code. The table is normalised so that **code 128
maps to 1.0 in every channel**: equal codes at mid grey linearise to a neutral value, i.e. the
white balance the camera baked into its JPEGs (which encode a white-balanced grey as
R = G = B) is kept, and no colour cast is introduced. Values are relative exposure: divide by the
frame's exposure time (and ISO/N² factors) for a common scene-referred scale; the absolute scale
is arbitrary, as for any response recovered without a photometric reference.

Channel order
-------------
Frames are RGB unless ``channel_order='bgr'`` is given (arrays from ``cv2.imread``). OpenCV's
calibrators treat channels independently — nothing in them depends on BGR — so RGB arrays are
passed as they are; BGR input is reordered to RGB first. The table's columns are always R, G, B.

References
----------
.. [1] P. E. Debevec and J. Malik, "Recovering high dynamic range radiance maps from photographs",
   SIGGRAPH 1997, https://doi.org/10.1145/258734.258884
.. [2] M. A. Robertson, S. Borman and R. L. Stevenson, "Estimation-theoretic approach to dynamic
   range enhancement using multiple exposures", J. Electron. Imaging 12(2), 2003,
   https://doi.org/10.1117/1.1557695
.. [3] M. D. Grossberg and S. K. Nayar, "Determining the camera response from images: what is
   knowable?", IEEE TPAMI 25(11), 2003, https://doi.org/10.1109/TPAMI.2003.1240119
"""
from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..colourspaces import srgb_eotf
from ..errors import FormatError, InputError, ShapeError
from ..io.atomic import atomic_output

__all__ = [
    "RESPONSE_METHODS",
    "RESPONSE_SCHEMA",
    "REFERENCE_CODE",
    "ResponseCurve",
    "srgb_eotf",
    "srgb_decode",
    "recover_response",
    "save_response",
    "load_response",
]

#: Schema tag of response files written by :func:`save_response`.
RESPONSE_SCHEMA = "rendspace_photo.response/1"

#: Code that every channel of a :class:`ResponseCurve` maps to 1.0.
REFERENCE_CODE = 128

_LDR = 256


# -- sRGB ----------------------------------------------------------------------------------------

def srgb_decode(codes) -> np.ndarray:
    """Linearise integer sRGB codes with the sRGB EOTF.

    Parameters
    ----------
    codes : ndarray of uint8 or uint16
        Display-referred code values of any shape; normalised by 255 or 65535 (the dtype's full
        scale — no other integer type is accepted, so nothing is rescaled by guess).

    Returns
    -------
    ndarray of float32, linear (sRGB primaries), in [0, 1], same shape

    Raises
    ------
    InputError
        For any other dtype.
    """
    c = np.asarray(codes)
    if c.dtype not in (np.uint8, np.uint16):
        raise InputError(f"sRGB codes must be uint8 or uint16, got {c.dtype}")
    top = np.iinfo(c.dtype).max
    lut = srgb_eotf(np.arange(top + 1, dtype=np.float64) / top)
    return lut[c]


# -- the response curve --------------------------------------------------------------------------

def _check_table(table, what: str, error=InputError) -> np.ndarray:
    try:
        t = np.array(table, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise error(f"{what}: table is not numeric ({exc})") from None
    if t.shape != (_LDR, 3):
        raise error(f"{what}: table must be {_LDR}×3 (code × R, G, B), got shape {t.shape}")
    if not np.isfinite(t).all():
        raise error(f"{what}: table holds NaN or infinite values")
    if (t < 0).any() or (t[REFERENCE_CODE] <= 0).any():
        raise error(f"{what}: table must be ≥ 0, and > 0 at code {REFERENCE_CODE}")
    if (np.diff(t, axis=0) < 0).any():
        bad = sorted({int(i) + 1 for i in np.nonzero(np.diff(t, axis=0) < 0)[0]})
        raise error(f"{what}: table decreases at code(s) {bad[:8]} (a response is monotone)")
    return t


@dataclass(frozen=True)
class ResponseCurve:
    """Inverse camera response: code → relative linear exposure, per channel.

    Attributes
    ----------
    table : (256, 3) ndarray of float64
        ``table[z, c]``: relative exposure of code ``z`` in channel ``c`` (R, G, B); monotone
        non-decreasing, 1.0 at code :data:`REFERENCE_CODE` in every channel (see the module notes
        on scale and white balance).
    method : str
        How it was obtained (``'debevec'``, ``'robertson'`` or a user's label).
    info : dict
        JSON-compatible provenance (options, number of frames, exposure times).
    """

    table: np.ndarray
    method: str
    info: dict = field(default_factory=dict)

    def __post_init__(self):
        t = _check_table(self.table, "response curve")
        t.setflags(write=False)
        object.__setattr__(self, "table", t)

    def linearise(self, codes) -> np.ndarray:
        """Look up the relative exposure of 8-bit codes.

        Parameters
        ----------
        codes : (..., 3) ndarray of uint8, RGB

        Returns
        -------
        (..., 3) ndarray of float32, linear, relative exposure (not divided by exposure time)

        Raises
        ------
        ShapeError
            If the last axis is not 3 channels.
        InputError
            If ``codes`` is not uint8.
        """
        c = np.asarray(codes)
        if c.dtype != np.uint8:
            raise InputError(f"codes must be uint8 (8-bit display-referred), got {c.dtype}")
        if c.ndim < 1 or c.shape[-1] != 3:
            raise ShapeError("codes must have 3 channels (R, G, B) on the last axis",
                             expected="(..., 3)", actual=c.shape)
        lut = self.table.astype(np.float32)
        out = np.empty(c.shape, dtype=np.float32)
        for ch in range(3):
            out[..., ch] = lut[:, ch][c[..., ch]]
        return out

    def to_json(self) -> dict:
        """JSON-compatible dict with the schema tag; floats round-trip exactly."""
        return {"schema": RESPONSE_SCHEMA, "method": self.method,
                "reference_code": REFERENCE_CODE, "channels": ["R", "G", "B"],
                "table": self.table.tolist(), "info": self.info}

    @classmethod
    def from_json(cls, data) -> ResponseCurve:
        """Inverse of :meth:`to_json`.

        Raises
        ------
        FormatError
            Wrong schema tag, missing or malformed fields, or an invalid table.
        """
        if not isinstance(data, dict):
            raise FormatError(f"a response must be a JSON object, got {type(data).__name__}")
        if data.get("schema") != RESPONSE_SCHEMA:
            raise FormatError(f"not a response file: schema {data.get('schema')!r}, expected "
                              f"{RESPONSE_SCHEMA!r}")
        if data.get("channels", ["R", "G", "B"]) != ["R", "G", "B"]:
            raise FormatError(f"response channels must be R, G, B, got {data.get('channels')!r}")
        if data.get("reference_code", REFERENCE_CODE) != REFERENCE_CODE:
            raise FormatError(f"response reference code must be {REFERENCE_CODE}")
        if "table" not in data:
            raise FormatError("response has no 'table'")
        method = data.get("method", "unknown")
        info = data.get("info", {})
        if not isinstance(method, str) or not isinstance(info, dict):
            raise FormatError("response 'method' must be a string and 'info' an object")
        table = _check_table(data["table"], "response", error=FormatError)
        return cls(table=table, method=method, info=info)


# -- recovery ------------------------------------------------------------------------------------

def _validate_bracket(images, exposure_times, channel_order):
    if channel_order not in ("rgb", "bgr"):
        raise InputError(f"channel_order must be 'rgb' or 'bgr', got {channel_order!r}")
    frames = [np.asarray(im) for im in images]
    times = np.asarray(exposure_times, dtype=np.float64).reshape(-1)
    if len(frames) < 2:
        raise InputError(f"response recovery needs at least 2 frames, got {len(frames)}")
    if len(frames) != times.size:
        raise InputError(f"{len(frames)} frames but {times.size} exposure times")
    if not (np.isfinite(times).all() and (times > 0).all()):
        raise InputError(f"exposure times must be finite and > 0, got {times.tolist()}")
    if np.unique(times).size < 2:
        raise InputError("exposure times are all equal: a bracket needs different exposures")
    shape = frames[0].shape
    for k, f in enumerate(frames):
        if f.dtype != np.uint8:
            raise InputError(f"frame {k} is {f.dtype}: response recovery takes 8-bit (uint8) "
                             "display-referred frames")
        if f.ndim != 3 or f.shape[2] != 3:
            raise ShapeError(f"frame {k} must be (H, W, 3)", expected="(H, W, 3)", actual=f.shape)
        if f.shape != shape:
            raise ShapeError(f"frame {k} differs in shape from frame 0", expected=shape,
                             actual=f.shape)
    if channel_order == "bgr":
        frames = [f[..., ::-1] for f in frames]
    return [np.ascontiguousarray(f) for f in frames], times


def _code_counts(frames) -> np.ndarray:
    """(256, 3) number of samples of each code, per channel, over all frames."""
    n = np.zeros((_LDR, 3), dtype=np.float64)
    for f in frames:
        for ch in range(3):
            n[:, ch] += np.bincount(f[..., ch].ravel(), minlength=_LDR)
    return n


def _hat() -> np.ndarray:
    z = np.arange(_LDR, dtype=np.float64)
    return np.minimum(z + 1.0, _LDR - z) / (_LDR / 2)


def _smooth_log_response(raw, counts, smoothness) -> np.ndarray:
    """Refit ``log(raw)`` with a second-difference penalty, weighted by code populations.

    Minimises :math:`\\sum_z p_z (g_z - \\log r_z)^2 + \\lambda \\sum_z (h_z \\Delta^2 g_z)^2`
    per channel, where ``p_z`` is the fraction of samples at code ``z`` (0 where the raw value is
    missing; codes 0 and 255 excluded, as they are clipped) and ``h`` Debevec's hat weight.
    Codes never observed are filled by the smoothness term (linear extrapolation of ``g``).
    """
    import scipy.sparse as sp
    import scipy.sparse.linalg as spl

    h = _hat()[1:-1]
    ones = np.ones(_LDR - 2)
    D = sp.diags_array([ones, -2.0 * ones, ones], offsets=[0, 1, 2], shape=(_LDR - 2, _LDR))
    P = sp.diags_array(h) @ D
    R = smoothness * (P.T @ P)
    out = np.empty((_LDR, 3), dtype=np.float64)
    for ch in range(3):
        r = raw[:, ch]
        ok = np.isfinite(r) & (r > 0)
        ok[[0, _LDR - 1]] = False
        w = np.where(ok, counts[:, ch], 0.0)
        if w.sum() <= 0:
            raise InputError("the bracket has no usable (unclipped) codes")
        w = w / w.sum()
        g = np.log(np.where(ok, r, 1.0))
        A = sp.csc_array(sp.diags_array(w) + R)
        out[:, ch] = spl.spsolve(A, w * g)
    return np.exp(out)


def _recover_debevec(frames, times, *, samples, smoothness, robertson_iter, robertson_threshold):
    import cv2

    cal = cv2.createCalibrateDebevec(int(samples), float(smoothness), False)
    raw = cal.process(frames, times.astype(np.float32))
    opts = {"samples": int(samples), "smoothness": float(smoothness), "random": False}
    return np.asarray(raw, np.float64).reshape(_LDR, 3), opts


def _recover_robertson(frames, times, *, samples, smoothness, robertson_iter, robertson_threshold):
    import cv2

    cal = cv2.createCalibrateRobertson(int(robertson_iter), float(robertson_threshold))
    with np.errstate(invalid="ignore", divide="ignore"):
        raw = np.asarray(cal.process(frames, times.astype(np.float32)), np.float64)
    raw = raw.reshape(_LDR, 3)
    # OpenCV's Robertson estimate has no smoothness prior; for brackets with a constant exposure
    # ratio it is not unique (Grossberg & Nayar [3]) and jitters from code to code by ±10 % or
    # more. A population-weighted, smoothness-penalised refit in the log domain removes that and
    # fills codes that never occur.
    table = _smooth_log_response(raw, _code_counts(frames), float(smoothness))
    opts = {"max_iter": int(robertson_iter), "threshold": float(robertson_threshold),
            "smoothness": float(smoothness)}
    return table, opts


#: Response recovery methods by name.
RESPONSE_METHODS = {"debevec": _recover_debevec, "robertson": _recover_robertson}

_DEFAULT_SMOOTHNESS = {"debevec": 10.0, "robertson": 100.0}


def _monotone_from_reference(table) -> np.ndarray:
    """Make each column non-decreasing, keeping the well-determined middle: running maximum
    upwards from the reference code, running minimum downwards from it."""
    t = np.array(table, dtype=np.float64)
    r = REFERENCE_CODE
    t[r:] = np.maximum.accumulate(t[r:], axis=0)
    t[: r + 1] = np.minimum.accumulate(t[: r + 1][::-1], axis=0)[::-1]
    return t


def recover_response(images: Sequence, exposure_times, *, method: str = "debevec",
                     channel_order: str = "rgb", samples: int = 70,
                     smoothness: float | None = None, max_iter: int = 30,
                     threshold: float = 0.01) -> ResponseCurve:
    """Recover the inverse camera response from an exposure bracket of 8-bit frames.

    Parameters
    ----------
    images : sequence of (H, W, 3) ndarray of uint8
        Frames of a static scene (aligned), display-referred codes, in ``channel_order``.
    exposure_times : (N,) array_like of float
        Exposure of each frame [s] (or any quantity proportional to the light collected); > 0,
        not all equal.
    method : {'debevec', 'robertson'}, optional
        Debevec & Malik [1] (``cv2.createCalibrateDebevec`` on a deterministic grid of
        ``samples`` pixels, log-domain smoothness ``smoothness``), or Robertson et al. [2]
        (``cv2.createCalibrateRobertson`` over all pixels, ``max_iter``/``threshold``, then a
        smoothness-penalised refit, weight ``smoothness``).
    channel_order : {'rgb', 'bgr'}, optional
        Channel order of ``images``; the result is always R, G, B.
    samples : int, optional
        Debevec only: number of sample pixels.
    smoothness : float, optional
        Weight of the smoothness term; default 10 (Debevec's λ) or 100 (Robertson's refit).
    max_iter, threshold : optional
        Robertson only: Gauss–Seidel iterations and convergence threshold.

    Returns
    -------
    ResponseCurve
        Monotone table, 1.0 at code 128 in every channel (see the module notes).

    Raises
    ------
    InputError
        Unknown method (the message lists the valid ones), fewer than 2 frames, a frame/time count
        mismatch, non-positive or all-equal times, non-uint8 frames.
    ShapeError
        Frames that are not (H, W, 3) or differ in shape.
    """
    if method not in RESPONSE_METHODS:
        raise InputError(f"unknown response method {method!r}; valid methods: "
                         f"{', '.join(sorted(RESPONSE_METHODS))}")
    frames, times = _validate_bracket(images, exposure_times, channel_order)
    lam = _DEFAULT_SMOOTHNESS[method] if smoothness is None else float(smoothness)
    if not (math.isfinite(lam) and lam > 0):
        raise InputError(f"smoothness must be finite and > 0, got {smoothness!r}")
    raw, opts = RESPONSE_METHODS[method](frames, times, samples=samples, smoothness=lam,
                                         robertson_iter=max_iter, robertson_threshold=threshold)
    table = _monotone_from_reference(raw)
    table = table / table[REFERENCE_CODE]
    info = {"frames": len(frames), "exposure_times": times.tolist(), "options": opts,
            "normalisation": f"1.0 at code {REFERENCE_CODE} per channel"}
    return ResponseCurve(table=table, method=method, info=info)


# -- files ---------------------------------------------------------------------------------------

def save_response(path, curve: ResponseCurve, *, force: bool = False) -> Path:
    """Write ``curve`` as JSON (schema :data:`RESPONSE_SCHEMA`), atomically.

    Raises
    ------
    OutputExistsError
        If ``path`` exists and ``force`` is False.
    """
    p = Path(path)
    text = json.dumps(curve.to_json(), indent=1, allow_nan=False)
    with atomic_output(p, force=force) as tmp:
        tmp.write_text(text + "\n", encoding="utf-8")
    return p


def load_response(path) -> ResponseCurve:
    """Read a response written by :func:`save_response`.

    Raises
    ------
    FormatError
        Missing or unreadable file, invalid JSON, wrong schema, or an invalid table (shape,
        non-finite, negative, decreasing).
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise FormatError(f"response file {str(p)!r} does not exist") from None
    except (OSError, UnicodeDecodeError) as exc:
        raise FormatError(f"cannot read response file {str(p)!r}: {exc}") from None
    try:
        data = json.loads(text)
    except json.JSONDecodeError as exc:
        raise FormatError(f"response file {str(p)!r} is not valid JSON: {exc}") from None
    try:
        return ResponseCurve.from_json(data)
    except FormatError as exc:
        raise FormatError(f"response file {str(p)!r}: {exc}") from None
