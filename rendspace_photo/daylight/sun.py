"""Sun position from a site and a time zone-aware instant (NREL SPA through pvlib).

Directions are unit vectors *towards* the sun in the scene frame: x east, y north, z up;
azimuth is measured clockwise from north, zenith from the vertical:

.. math::

    \\hat s = (\\sin\\theta \\sin\\phi,\\ \\sin\\theta \\cos\\phi,\\ \\cos\\theta)

with θ the apparent (refraction-corrected) topocentric zenith angle — where the sun is seen,
which is what lights the scene — and φ the azimuth. pvlib's ``spa_python`` implements the NREL
Solar Position Algorithm (Reda & Andreas 2004, doi:10.1016/j.solener.2003.12.003, ±0.0003°).

Naive timestamps are refused: a time without its UTC offset is ambiguous by up to a day's
worth of sun positions (pvlib would silently take it as UTC).
"""
from __future__ import annotations

from collections.abc import Sequence
import math
from dataclasses import dataclass
from datetime import datetime

import numpy as np

from ..directions import unit_vectors
from ..errors import InputError, param

__all__ = ["Site", "SunPosition", "parse_time", "sun_position", "spa_frame",
           "direction_from_angles",
           "angles_from_direction", "unit_direction", "check_angles"]


#: Site elevations [m] the SPA is given (the Dead Sea shore to above the highest summits).
ELEVATION_RANGE = (-1000.0, 10000.0)
#: Air temperatures [°C] of the refraction model (below the coldest and above the hottest
#: ever measured at the surface).
TEMPERATURE_RANGE = (-100.0, 100.0)
#: Largest |TT − UT1| [s] taken: about its value 4000 years from now or ago.
DELTA_T_MAX = 86400.0
#: Years whose ΔT pvlib's ``spa.calculate_deltat`` models (Espenak & Meeus; it warns beyond).
DELTA_T_YEARS = (-1999, 3000)
#: Years the SPA is valid for (Reda & Andreas 2008), with ΔT given.
SPA_YEARS = (-2000, 6000)


@dataclass(frozen=True)
class Site:
    """Where the scene is.

    Parameters
    ----------
    latitude, longitude : float
        [°], north and east positive.
    elevation : float
        Height above sea level [m].
    pressure : float, optional
        Mean air pressure [hPa]; default from the elevation (ISA: ``pvlib.atmosphere.alt2pres``).
    temperature : float
        Mean air temperature [°C] (refraction).
    """

    latitude: float
    longitude: float
    elevation: float = 0.0
    pressure: float | None = None
    temperature: float = 12.0

    def __post_init__(self):
        for name in ("latitude", "longitude", "elevation", "temperature"):
            v = getattr(self, name)
            if isinstance(v, bool) or not np.isfinite(float(v)):
                raise InputError(f"site {name} must be a finite number, got {v!r}")
        if not -90 <= self.latitude <= 90:
            raise InputError(f"latitude {self.latitude:g}° is outside [-90, 90]")
        if not -180 <= self.longitude <= 360:
            raise InputError(f"longitude {self.longitude:g}° is outside [-180, 360]")
        lo, hi = ELEVATION_RANGE
        if not lo <= self.elevation <= hi:
            raise InputError(f"site elevation {self.elevation:g} m is outside [{lo:g}, {hi:g}]")
        lo, hi = TEMPERATURE_RANGE
        if not lo <= self.temperature <= hi:
            raise InputError(f"air temperature {self.temperature:g} °C is outside "
                             f"[{lo:g}, {hi:g}]")
        if self.pressure is not None and not (0 < float(self.pressure) < 2000):
            raise InputError(f"pressure {self.pressure!r} hPa is not a plausible air pressure")

    @property
    def pressure_pa(self) -> float:
        if self.pressure is not None:
            return float(self.pressure) * 100.0
        from pvlib.atmosphere import alt2pres

        return float(alt2pres(self.elevation))


@dataclass(frozen=True)
class SunPosition:
    """Sun positions for one site at several instants (arrays of shape (T,))."""

    times: tuple[str, ...]
    zenith: np.ndarray            # apparent (refracted) topocentric zenith [°]
    azimuth: np.ndarray           # [°] clockwise from north
    zenith_geometric: np.ndarray  # without refraction [°]
    direction: np.ndarray         # (T, 3) unit vectors, scene frame

    def to_json(self) -> list[dict]:
        return [{"time": t, "zenith": float(z), "azimuth": float(a),
                 "zenith_geometric": float(g), "elevation": float(90 - z),
                 "direction": [float(v) for v in d], "above_horizon": bool(z < 90)}
                for t, z, a, g, d in zip(self.times, self.zenith, self.azimuth,
                                         self.zenith_geometric, self.direction)]


def parse_time(text) -> datetime:
    """An ISO 8601 instant with its UTC offset (``2026-06-21T09:00:00+02:00``, or ``…Z``)."""
    if isinstance(text, datetime):
        t = text
    else:
        s = str(text).strip()
        if s.endswith(("Z", "z")):
            s = s[:-1] + "+00:00"
        try:
            t = datetime.fromisoformat(s)
        except ValueError:
            raise InputError(f"cannot read time {text!r}: expected ISO 8601 such as "
                             "2026-06-21T09:00:00+02:00") from None
    if t.tzinfo is None or t.utcoffset() is None:
        raise InputError(f"time {str(text)!r} has no UTC offset: give one (e.g. +02:00 or Z); "
                         "naive times are ambiguous")
    return t


def direction_from_angles(zenith, azimuth) -> np.ndarray:
    """Unit vectors (…, 3) towards the sun from zenith and azimuth angles [°] (any values:
    user input goes through :func:`check_angles` first)."""
    th = np.radians(np.asarray(zenith, dtype=np.float64))
    ph = np.radians(np.asarray(azimuth, dtype=np.float64))
    return np.stack([np.sin(th) * np.sin(ph), np.sin(th) * np.cos(ph), np.cos(th)], axis=-1)


def check_angles(zenith, azimuth) -> tuple[float, float]:
    """Validate a sun zenith and azimuth [°] given by a user.

    Raises
    ------
    InputError
        A non-finite angle, or a zenith outside [0, 180]° (a negative zenith or one past the
        nadir would silently stand for another azimuth).
    """
    z, a = float(zenith), float(azimuth)
    if not (math.isfinite(z) and math.isfinite(a)):
        raise InputError(f"sun zenith and azimuth must be finite numbers, got {z:g} and {a:g}")
    if not 0.0 <= z <= 180.0:
        raise InputError(f"sun zenith must be in [0, 180]°, got {z:g}")
    return z, a


def unit_direction(direction, what: str = "the sun direction") -> np.ndarray:
    """A finite, non-zero 3-vector scaled to unit length without overflow.

    Raises
    ------
    InputError
        Not three finite numbers, or the zero vector.
    """
    return unit_vectors(direction, what=what, single=True)


def angles_from_direction(direction) -> tuple[np.ndarray, np.ndarray]:
    """Zenith and azimuth [°] of unit vectors (…, 3); azimuth in [0, 360), 0 at the zenith.

    ``arccos`` is guarded: a normalised vector whose z rounds to 1 + ε gives zenith 0, not NaN.
    """
    d = np.asarray(direction, dtype=np.float64)
    d = d / np.linalg.norm(d, axis=-1, keepdims=True)
    zen = np.degrees(np.arccos(np.clip(d[..., 2], -1.0, 1.0)))
    az = np.degrees(np.arctan2(d[..., 0], d[..., 1])) % 360.0
    return zen, az


def spa_frame(index, site: Site, *, delta_t: float | None = None):
    """pvlib's NREL SPA (``spa_python``) at a UTC ``pandas.DatetimeIndex``: its DataFrame
    (``apparent_zenith``, ``zenith``, ``elevation``, ``azimuth`` … [°]). The one SPA call of
    the package (:func:`sun_position`, the planner's sun path). ``delta_t=None``: pvlib's
    ``spa.calculate_deltat`` for each instant's year and month.

    Raises
    ------
    InputError
        An instant outside :data:`DELTA_T_YEARS` without ``delta_t`` (pvlib would warn and
        extrapolate), or outside :data:`SPA_YEARS`.
    """
    from pvlib.solarposition import spa_python

    lo, hi = SPA_YEARS if delta_t is not None else DELTA_T_YEARS
    years = np.asarray(index.year)
    if years.size and not (lo <= years.min() and years.max() <= hi):
        bad = index[(years < lo) | (years > hi)][0]
        raise InputError(
            f"time {bad.isoformat()} is outside the years {lo}…{hi} "
            + ("the SPA is valid for" if delta_t is not None else
               f"whose ΔT is modelled: give {param('delta_t')} (TT − UT1 in seconds)"))
    return spa_python(index, site.latitude, site.longitude, altitude=site.elevation,
                      pressure=site.pressure_pa, temperature=site.temperature,
                      delta_t=delta_t)


def sun_position(times: Sequence | str, site: Site, *,
                 delta_t: float | None = None) -> SunPosition:
    """Sun position at each instant (vectorised).

    Parameters
    ----------
    times : str, datetime, or sequence of them
        Zone-aware instants (see :func:`parse_time`).
    site : Site
    delta_t : float, optional
        TT − UT1 [s] for the SPA. Default: from each instant's date through pvlib's
        ``spa.calculate_deltat`` (Espenak & Meeus polynomials: 64.5 s in October 2003, where
        the SPA worked example fixes 67 s; 75.7 s in December 2026). An error of one second
        moves the sun by about 0.004°, in hour angle only.

    Returns
    -------
    SunPosition
    """
    import pandas as pd

    dt = None if delta_t is None else float(delta_t)
    if dt is not None and not (math.isfinite(dt) and abs(dt) <= DELTA_T_MAX):
        raise InputError(f"{param('delta_t')} {delta_t!r} s is not a finite number within "
                         f"±{DELTA_T_MAX:g} s")
    if isinstance(times, (str, datetime)):
        times = [times]
    parsed = [parse_time(t) for t in times]
    if not parsed:
        raise InputError("no time given")
    idx = pd.DatetimeIndex([pd.Timestamp(t).tz_convert("UTC") for t in parsed])
    sp = spa_frame(idx, site, delta_t=dt)
    zen = sp["apparent_zenith"].to_numpy(dtype=np.float64)
    az = sp["azimuth"].to_numpy(dtype=np.float64)
    return SunPosition(times=tuple(t.isoformat() for t in parsed), zenith=zen, azimuth=az,
                       zenith_geometric=sp["zenith"].to_numpy(dtype=np.float64),
                       direction=direction_from_angles(zen, az))
