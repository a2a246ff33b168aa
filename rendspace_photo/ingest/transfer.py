"""How 8/16-bit code values become linear light: a named transfer function or a response table.

``--response`` (and the manifest's ``response``) takes one of

* ``srgb`` — the sRGB EOTF (IEC 61966-2-1), the default for files without a recovered curve;
* ``linear`` — the codes are linear already: ``L = v / v_max``;
* ``rec709`` — the inverse of the ITU-R BT.709 OETF, ``L = v/4.5`` below ``v = 0.081``, else
  ``((v + 0.099)/1.099)^(1/0.45)``;
* ``gamma:G`` — a pure power law ``L = v^G`` (``0.1 ≤ G ≤ 10``; ``gamma:2.2``);
* a path to a response-curve JSON file (:mod:`.response`: a 256 × 3 table of relative
  exposure per code, ``rendspace_photo.response/1``).

with ``v = code / (2^bits − 1)`` (255 or 65535). Every form applies to 8- **and** 16-bit files:
the named functions are evaluated for every code (a lookup table of 256 or 65 536 entries), and
a 256-entry response table is read at ``code / 257`` for 16-bit codes, linearly interpolated
between its entries (the table samples the same normalised code axis; between two 8-bit codes
the response is taken as linear, an error below the table's own step). What was used is said in
each frame's ``decoded`` field of the ingest report.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, param

__all__ = ["Transfer", "TRANSFER_NAMES", "parse_response", "decode_codes", "describe_response"]

#: The named transfer functions of ``--response`` (``gamma`` is written ``gamma:G``).
TRANSFER_NAMES = ("srgb", "linear", "rec709", "gamma")
#: Range of the exponent of ``gamma:G``.
GAMMA_RANGE = (0.1, 10.0)


@dataclass(frozen=True)
class Transfer:
    """A named decoding function from normalised code ``v ∈ [0, 1]`` to linear light.

    Attributes
    ----------
    name : {'srgb', 'linear', 'rec709', 'gamma'}
    gamma : float or None
        The exponent ``G`` of ``'gamma'`` (``L = v^G``); ``None`` otherwise.
    """

    name: str
    gamma: float | None = None

    def __post_init__(self):
        if self.name not in TRANSFER_NAMES:
            raise InputError(f"unknown response {self.name!r}; valid: srgb, linear, rec709, "
                             "gamma:G or a response-curve FILE.json")
        if (self.name == "gamma") != (self.gamma is not None):
            raise InputError("an exponent goes with 'gamma' only (gamma:G)")
        if self.gamma is not None:
            g = float(self.gamma)
            if not (math.isfinite(g) and GAMMA_RANGE[0] <= g <= GAMMA_RANGE[1]):
                raise InputError(f"gamma:G needs {GAMMA_RANGE[0]:g} ≤ G ≤ {GAMMA_RANGE[1]:g}, "
                                 f"got {self.gamma!r}")

    def decode(self, v) -> np.ndarray:
        """Linear light of normalised codes ``v`` (any shape, float), float64."""
        v = np.asarray(v, np.float64)
        if self.name == "srgb":
            from ..colourspaces import srgb_eotf

            return np.asarray(srgb_eotf(v), np.float64)
        if self.name == "linear":
            return v
        if self.name == "rec709":
            return np.where(v < 0.081, v / 4.5, ((v + 0.099) / 1.099) ** (1 / 0.45))
        assert self.gamma is not None        # 'gamma' always has its G (__post_init__)
        return v ** float(self.gamma)

    @property
    def label(self) -> str:
        """What the report says: ``'sRGB EOTF'``, ``'linear'``, ``'BT.709 inverse OETF'``,
        ``'gamma 2.2'``."""
        if self.name == "gamma":
            return f"gamma {self.gamma:g}"
        return {"srgb": "sRGB EOTF", "linear": "linear", "rec709": "BT.709 inverse OETF"}[self.name]

    def to_json(self) -> dict:
        return {"name": self.name, "gamma": self.gamma}


#: The default decoding of 8/16-bit frames without a response.
SRGB = Transfer("srgb")


def parse_response(spec, *, base: Path | None = None):
    """A ``--response`` value → a :class:`Transfer` or the :class:`~pathlib.Path` of a curve file.

    Parameters
    ----------
    spec : str or Path or Transfer
        ``srgb``, ``linear``, ``rec709``, ``gamma:G``, or a file path (relative paths are taken
        relative to ``base`` when given: the manifest's folder).

    Raises
    ------
    InputError
        A malformed ``gamma:G``; a file that does not exist.
    """
    if isinstance(spec, Transfer):
        return spec
    text = str(spec)
    low = text.strip().lower()
    if low in ("srgb", "linear", "rec709"):
        return Transfer(low)
    if low.startswith("gamma:"):
        try:
            g = float(low.partition(":")[2])
        except ValueError:
            raise InputError(f"{param('response')} gamma:G needs a number G, got {text!r}"
                             ) from None
        return Transfer("gamma", g)
    p = Path(text)
    if base is not None and not p.is_absolute():
        p = base / p
    if not p.is_file():
        raise InputError(f"response file {str(p)!r} does not exist (and {text!r} is not one of "
                         "srgb, linear, rec709, gamma:G)")
    return p


def _lut(transfer: Transfer, top: int) -> np.ndarray:
    return transfer.decode(np.arange(top + 1, dtype=np.float64) / top).astype(np.float32)


def decode_codes(codes, top: int, response=None) -> tuple[np.ndarray, str]:
    """Linearise integer code values.

    Parameters
    ----------
    codes : (..., 3) ndarray of uint8 or uint16
        Code values, R, G, B on the last axis.
    top : {255, 65535}
        The top code of the file's bit depth.
    response : Transfer or ResponseCurve or None
        ``None`` is the sRGB EOTF.

    Returns
    -------
    image : (..., 3) ndarray of float32, linear
        For a transfer, 1.0 is the top code; for a response curve, 1.0 is code 128 (8-bit) or
        32 896 (16-bit, ``128 · 257``).
    label : str
        What was used, for the report (``'sRGB EOTF'``, ``'response curve (debevec)'``,
        ``'response curve (debevec), interpolated for 16-bit codes'``).
    """
    c = np.asarray(codes)
    if top not in (255, 65535):
        raise InputError(f"codes must be 8- or 16-bit (top code 255 or 65535), got {top}")
    if response is None or isinstance(response, Transfer):
        tr = response or SRGB
        return _lut(tr, top)[c], tr.label
    if top == 255:
        return response.linearise(c), f"response curve ({response.method})"
    axis = np.arange(256, dtype=np.float64)
    out = np.empty(c.shape, np.float32)
    x = np.arange(65536, dtype=np.float64) / 257.0
    for ch in range(3):
        lut = np.interp(x, axis, response.table[:, ch]).astype(np.float32)
        out[..., ch] = lut[c[..., ch]]
    return out, f"response curve ({response.method}), interpolated for 16-bit codes"


def describe_response(response) -> str:
    """The report's one-line name of a response (``None``: the sRGB EOTF)."""
    if response is None or isinstance(response, Transfer):
        return (response or SRGB).label
    return f"response curve ({response.method})"
