"""Sky subdivisions for daylight coefficients: Tregenza's 145 patches and Reinhart's MF:n.

Radiance's definition (``reinsrc.cal`` / ``reinhartb.cal``, after Tregenza 1987 and Reinhart &
Walkenhorst 2001) with multiplication factor ``MF``: the upper hemisphere is cut into
``7·MF`` bands of altitude, each ``α = 90° / (7·MF + ½)`` high, and a polar cap of angular
radius ``α/2``. Band ``r`` (0 at the horizon) holds ``MF · n[⌊r/MF⌋]`` patches, with
``n = (30, 30, 24, 24, 18, 12, 6)``; the cap is one patch. MF:1 is Tregenza's sky: rows at
0°, 12°, …, 72° altitude and the 84°–90° cap, 30 + 30 + 24 + 24 + 18 + 12 + 6 + 1 = 145 patches.
MF:2 has 577 sky patches, MF:4 2305, in general ``144·MF² + 1``.

Patch ``k`` of row ``r`` spans the azimuths ``[(k − ½) w, (k + ½) w]`` with ``w = 360°/n_r``,
so its centre is at azimuth ``k·w``, and the altitudes ``[r α, (r + 1) α]``; its solid angle is
exact:

.. math::  \\Omega = w\\, (\\sin((r+1)\\alpha) - \\sin(r\\alpha)), \\qquad
           \\Omega_\\text{cap} = 2\\pi (1 - \\cos(\\alpha/2)),

and the patches sum to ``2π`` sr (the rows to ``2π cos(α/2)``).

Frame and order. Directions are unit vectors *towards* the sky in the scene frame of
:mod:`rendspace_photo.daylight.sun` (x east, y north, z up), with the azimuth measured from north
towards east (clockwise seen from above) — the convention of the sun position, and the one
Radiance's ``reinsrc.cal`` uses (``Dx = sin(azi) cos(alt)``, ``Dy = cos(azi) cos(alt)``): the first
patch of every row is centred on north, the next lies towards the east. Patches are numbered
from 0 here, row by row from the horizon up, the zenith cap last. Radiance numbers them from 1
and keeps bin 0 for the ground (the lower hemisphere); there is no ground patch here — the
ground of a scene is geometry — so patch ``i`` here is Radiance's bin ``i + 1``.

References
----------
Tregenza, P. R. (1987). Subdivision of the sky hemisphere for luminance measurements.
*Lighting Research and Technology* 19(1), 13–14. doi:10.1177/096032718701900103

Reinhart, C. F. & Walkenhorst, O. (2001). Validation of dynamic RADIANCE-based daylight
simulations for a test office with external blinds. *Energy and Buildings* 33(7), 683–697.
doi:10.1016/S0378-7788(01)00058-5
"""
from __future__ import annotations

import functools
from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["Subdivision", "get_subdivision", "SUBDIVISIONS", "TREGENZA_ROW_PATCHES",
           "MAX_MF", "patch_index", "fibonacci_hemisphere"]

#: Patches per altitude band of Tregenza's sky, from the horizon up (the zenith cap not counted).
TREGENZA_ROW_PATCHES = (30, 30, 24, 24, 18, 12, 6)
#: Largest Reinhart multiplication factor accepted (MF:16 has 36 865 patches).
MAX_MF = 16
#: Names :func:`get_subdivision` accepts (``reinhart:N`` for any 1 ≤ N ≤ MAX_MF).
SUBDIVISIONS = ("tregenza", "reinhart:N")


@dataclass(frozen=True, eq=False)
class Subdivision:
    """A subdivision of the upper hemisphere into sky patches (see the module notes).

    Attributes
    ----------
    name : str
        ``tregenza`` or ``reinhart:N``.
    mf : int
        Reinhart's multiplication factor (1 for Tregenza).
    row_alt : (R + 1,) ndarray of float64
        Altitude bounds of the rows [rad], ``row_alt[0] = 0``, the last ``π/2``; the last row
        is the zenith cap.
    row_count : (R,) ndarray of int
        Patches per row (the cap row has 1).
    row_start : (R + 1,) ndarray of int
        Index of the first patch of each row; ``row_start[-1]`` is the number of patches.
    """

    name: str
    mf: int
    row_alt: np.ndarray
    row_count: np.ndarray
    row_start: np.ndarray

    @property
    def n_patches(self) -> int:
        return int(self.row_start[-1])

    @property
    def band_height(self) -> float:
        """``α`` [rad], the altitude height of every band (the cap's radius is ``α/2``)."""
        return float(self.row_alt[1] - self.row_alt[0])

    @functools.cached_property
    def rows(self) -> np.ndarray:
        """(P,) row of every patch."""
        return np.repeat(np.arange(len(self.row_count)), self.row_count)

    @functools.cached_property
    def columns(self) -> np.ndarray:
        """(P,) position of every patch in its row (0 is centred on north)."""
        return np.arange(self.n_patches) - self.row_start[self.rows]

    @functools.cached_property
    def bounds(self) -> np.ndarray:
        """(P, 4) ``(alt0, alt1, az0, az1)`` of every patch [rad]; azimuths may start below 0.

        The cap spans the azimuths ``[−π, π]``.
        """
        r, k = self.rows, self.columns
        w = 2 * np.pi / self.row_count[r]
        az0 = np.where(self.row_count[r] == 1, -np.pi, (k - 0.5) * w)
        out = np.stack([self.row_alt[r], self.row_alt[r + 1], az0, az0 + w], axis=1)
        out.flags.writeable = False
        return out

    @functools.cached_property
    def solid_angles(self) -> np.ndarray:
        """(P,) exact solid angle of every patch [sr]; they sum to 2π."""
        a0, a1, z0, z1 = self.bounds.T
        out = (z1 - z0) * (np.sin(a1) - np.sin(a0))
        out.flags.writeable = False
        return out

    @functools.cached_property
    def directions(self) -> np.ndarray:
        """(P, 3) unit centre direction of every patch (scene frame; the cap's is the zenith).

        The centre is Radiance's (``x1 = x2 = ½``): mid-altitude and mid-azimuth of the patch.
        """
        r, k = self.rows, self.columns
        mid = 0.5 * (self.row_alt[r] + self.row_alt[r + 1])
        alt = np.where(self.row_count[r] == 1, np.pi / 2, mid)
        az = k * 2 * np.pi / self.row_count[r]
        out = np.stack([np.sin(az) * np.cos(alt), np.cos(az) * np.cos(alt), np.sin(alt)], axis=1)
        out[self.row_count[r] == 1] = (0.0, 0.0, 1.0)
        out.flags.writeable = False
        return out

    def patch_names(self) -> tuple[str, ...]:
        """Light names ``patch000`` … (zero-padded to the width of the largest index)."""
        width = len(str(self.n_patches - 1))
        return tuple(f"patch{i:0{width}d}" for i in range(self.n_patches))

    def index(self, directions) -> np.ndarray:
        """Patch containing each direction; see :func:`patch_index`."""
        return patch_index(directions, self)

    def to_json(self) -> dict:
        return {"name": self.name, "mf": self.mf, "patches": self.n_patches}


@functools.lru_cache(maxsize=None)
def _make(mf: int) -> Subdivision:
    alpha = np.radians(90.0 / (7 * mf + 0.5))
    counts = [mf * TREGENZA_ROW_PATCHES[r // mf] for r in range(7 * mf)] + [1]
    row_alt = np.append(np.arange(7 * mf + 1) * alpha, np.pi / 2)
    row_count = np.asarray(counts, dtype=np.int64)
    row_start = np.concatenate([[0], np.cumsum(row_count)])
    for a in (row_alt, row_count, row_start):
        a.flags.writeable = False
    return Subdivision(name="tregenza" if mf == 1 else f"reinhart:{mf}", mf=mf, row_alt=row_alt,
                       row_count=row_count, row_start=row_start)


def get_subdivision(name) -> Subdivision:
    """The subdivision called ``name``: ``tregenza`` (= ``reinhart:1``) or ``reinhart:N``.

    A :class:`Subdivision` is returned as is.

    Raises
    ------
    InputError
        Unknown name, or N outside 1 … :data:`MAX_MF`.
    """
    if isinstance(name, Subdivision):
        return name
    key = str(name).strip().lower()
    if key == "tregenza":
        return _make(1)
    if key.startswith("reinhart:"):
        try:
            mf = int(key[9:])
        except ValueError:
            mf = 0
        if 1 <= mf <= MAX_MF:
            return _make(mf)
    raise InputError(f"unknown sky subdivision {name!r}; valid: tregenza, reinhart:N "
                     f"(N = 1 … {MAX_MF}; reinhart:1 is tregenza)")


def patch_index(directions, subdivision="tregenza") -> np.ndarray:
    """Patch containing each direction (vectorised).

    Parameters
    ----------
    directions : (..., 3) array_like
        Directions towards the sky, scene frame (normalised here), ``u_z ≥ 0``. A direction on
        a row boundary belongs to the upper row; on a column boundary, to the patch east of it.
    subdivision : str or Subdivision, optional

    Returns
    -------
    (...,) ndarray of int64

    Raises
    ------
    InputError
        Non-finite or zero directions, or directions below the horizon.
    """
    sub = get_subdivision(subdivision)
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim == 0 or d.shape[-1] != 3:
        raise InputError(f"directions must be (..., 3), got shape {d.shape}")
    norm = np.linalg.norm(d, axis=-1, keepdims=True)
    if not np.all(np.isfinite(d)) or np.any(norm == 0):
        raise InputError("directions must be finite and non-zero")
    d = d / norm
    if np.any(d[..., 2] < 0):
        raise InputError("a direction is below the horizon (u_z < 0): sky patches cover the "
                         "upper hemisphere only")
    alt = np.arcsin(np.clip(d[..., 2], 0.0, 1.0))
    n_rows = len(sub.row_count)
    row = np.minimum((alt / sub.band_height).astype(np.int64), n_rows - 1)
    n = sub.row_count[row]
    az = np.arctan2(d[..., 0], d[..., 1])                  # from north towards east
    col = np.floor(az / (2 * np.pi / n) + 0.5).astype(np.int64) % n
    return sub.row_start[row] + col


def fibonacci_hemisphere(n: int) -> np.ndarray:
    """``n`` well-spread unit directions on the upper hemisphere (a Fibonacci spiral), (n, 3).

    Equal-area in ``z`` (``z_i = 1 − (i + ½)/n``) with the golden-angle azimuth step: the
    quadrature points of hemisphere fits and the naive capture spread the planner is compared with.
    """
    i = np.arange(n) + 0.5
    z = 1 - i / n
    r = np.sqrt(1 - z ** 2)
    a = np.pi * (3 - np.sqrt(5)) * i
    return np.stack([r * np.cos(a), r * np.sin(a), z], axis=1)
