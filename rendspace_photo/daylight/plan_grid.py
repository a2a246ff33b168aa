"""The daylight times of a plan's date range, and the sun at each (paper §6.6, the planner).

:func:`candidate_times` runs the SPA at every time of the grid (what the exhaustive planner
searches). The fast planner instead walks a :class:`_Grid` of wall-clock times and decides
daylight on a :class:`_SunPath`: the SPA every :data:`NODE_MINUTES`, the geometric direction
cubic-interpolated in between and refracted by the SPA's own formula; times within
``_EDGE_DEG`` of a threshold are decided by the SPA itself, so both give the same set of times
(tested in ``tests/daylight/test_plan.py``).
"""
from __future__ import annotations

from dataclasses import dataclass
from datetime import date as _date
from datetime import datetime, timedelta, timezone, tzinfo

import numpy as np

from ..errors import InputError, param
from .sun import Site, spa_frame, sun_position

__all__ = ["parse_date", "parse_zone", "candidate_times", "MAX_DAYS", "NODE_MINUTES"]

#: Longest date range [days] a plan takes.
MAX_DAYS = 3 * 366
#: [min] spacing of the SPA nodes between which sun directions are cubic-interpolated
#: (worst error 3e-5° against the SPA at every time, measured at latitudes −33 … 89°).
NODE_MINUTES = 20.0
_EDGE_DEG = 1e-3          # [°] daylight decisions this close to a threshold are redone by the SPA


# --- inputs ---------------------------------------------------------------------------------
def parse_date(text, what: str = "date") -> _date:
    """A calendar date ``YYYY-MM-DD``."""
    if isinstance(text, _date) and not isinstance(text, datetime):
        return text
    try:
        return _date.fromisoformat(str(text).strip())
    except ValueError:
        raise InputError(f"{param(what)}: cannot read date {text!r}; expected YYYY-MM-DD") from None


def parse_zone(*, utc_offset=None, tz=None) -> tzinfo:
    """The zone of the plan: a fixed ``±HH:MM`` offset or an IANA name (``Europe/Paris``)."""
    if (utc_offset is None) == (tz is None):
        raise InputError(f"give the zone of the dates: one of {param('utc_offset')} ±HH:MM or "
                         f"{param('tz')} NAME (naive times are ambiguous)")
    if tz is not None:
        from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

        try:
            return ZoneInfo(str(tz))
        except (ZoneInfoNotFoundError, ValueError):
            raise InputError(f"unknown time zone {tz!r} (an IANA name such as Europe/Paris)"
                             ) from None
    text = str(utc_offset).strip()
    if text.upper() == "Z":
        return timezone.utc
    try:
        off = datetime.fromisoformat(f"2000-01-01T00:00:00{text}").utcoffset()
    except ValueError:
        off = None
    if off is None:
        raise InputError(f"cannot read UTC offset {utc_offset!r}; expected ±HH:MM such as +02:00")
    return timezone(off)


def _check_range(start, end, step_minutes, min_altitude):
    """Validated first and last day and their number of days."""
    d0 = parse_date(start, "start")
    d1 = d0 if end is None else parse_date(end, "end")
    if d1 < d0:
        raise InputError(f"{param('end')} {d1.isoformat()} is before {param('start')} "
                         f"{d0.isoformat()}")
    n_days = (d1 - d0).days + 1
    if n_days > MAX_DAYS:
        raise InputError(f"the date range has {n_days} days; at most {MAX_DAYS}")
    if not (isinstance(step_minutes, (int, float)) and 0.5 <= step_minutes <= 240):
        raise InputError(f"{param('step_minutes')} must be between 0.5 and 240 minutes, got "
                         f"{step_minutes!r}")
    if not (isinstance(min_altitude, (int, float)) and -1.0 <= min_altitude < 90.0):
        raise InputError(f"{param('min_altitude')} must be in [-1, 90) degrees, got "
                         f"{min_altitude!r}")
    return d0, d1, n_days


def _polar_night(site, d0, d1, min_altitude) -> InputError:
    span = d0.isoformat() if d1 == d0 else f"{d0.isoformat()} … {d1.isoformat()}"
    return InputError(f"the sun never rises {min_altitude:g}° above the horizon on {span} at "
                      f"latitude {site.latitude:g}° (polar night?)")


def candidate_times(site: Site, start, end=None, *, zone: tzinfo, step_minutes: float = 10.0,
                    min_altitude: float = 5.0):
    """Times every ``step_minutes`` from ``start`` 00:00 to ``end`` 24:00 (local) with the sun
    at least ``min_altitude`` [°] above the horizon, and their sun positions (the SPA at every
    time of the grid: what the exhaustive planner searches).

    Returns
    -------
    times : list of datetime
        Zone-aware.
    positions : SunPosition
    """
    d0, d1, n_days = _check_range(start, end, step_minutes, min_altitude)
    per_day = int(np.floor(24 * 60 / step_minutes))
    times = []
    for k in range(n_days):
        day = d0 + timedelta(days=k)
        t0 = datetime(day.year, day.month, day.day, tzinfo=zone)
        times += [t0 + timedelta(minutes=step_minutes * i) for i in range(per_day)]
    pos = sun_position(times, site)
    up = 90.0 - pos.zenith >= min_altitude
    if not up.any():
        raise _polar_night(site, d0, d1, min_altitude)
    keep = np.flatnonzero(up)
    from .sun import SunPosition

    sub = SunPosition(times=tuple(pos.times[i] for i in keep), zenith=pos.zenith[keep],
                      azimuth=pos.azimuth[keep], zenith_geometric=pos.zenith_geometric[keep],
                      direction=pos.direction[keep])
    return [times[i] for i in keep], sub


# --- the grid of the fast planner -----------------------------------------------------------
@dataclass(frozen=True)
class _Grid:
    """``per_day`` wall-clock times every ``step`` minutes of ``n_days`` local days from ``d0``;
    time ``f`` (flat index) is slot ``f % per_day`` of day ``f // per_day``."""

    d0: _date
    n_days: int
    per_day: int
    step: float
    zone: tzinfo

    def time(self, flat) -> datetime:
        """The zone-aware time of a flat index (as :func:`candidate_times` makes it)."""
        k, i = divmod(int(flat), self.per_day)
        day = self.d0 + timedelta(days=k)
        return (datetime(day.year, day.month, day.day, tzinfo=self.zone)
                + timedelta(minutes=self.step * i))

    def utc_seconds(self, days) -> np.ndarray:
        """(len(days), per_day) UNIX times [s] of the grid times of the day indices ``days``."""
        slots = self.step * 60.0 * np.arange(self.per_day)
        out = np.empty((len(days), self.per_day))
        epoch = _date(1970, 1, 1).toordinal()
        for row, k in enumerate(days):
            k = int(k)
            first = self.time(k * self.per_day)
            last = self.time(k * self.per_day + self.per_day - 1)
            off = first.utcoffset()
            if off is not None and off == last.utcoffset():
                base = ((self.d0 + timedelta(days=k)).toordinal() - epoch) * 86400.0
                out[row] = base + slots - off.total_seconds()
            else:   # a zone transition on this day: each time with its own offset
                out[row] = [self.time(k * self.per_day + i).timestamp()
                            for i in range(self.per_day)]
        return out


_REFRACTION_SWITCH = -(0.26667 + 0.5667)   # [°] pvlib's SPA refracts no sun below this e0


def _refraction(e0, site: Site):
    """Refraction [°] at geometric elevations ``e0`` [°]: pvlib ``spa`` (NREL SPA eq. 42)."""
    e0 = np.asarray(e0, dtype=np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        de = ((site.pressure_pa / 100.0 / 1010.0) * (283.0 / (273.0 + site.temperature))
              * 1.02 / (60.0 * np.tan(np.radians(e0 + 10.3 / (e0 + 5.11)))))
    return np.where(e0 >= _REFRACTION_SWITCH, de, 0.0)


def _spa_seconds(seconds, site: Site):
    """The SPA (as :func:`.sun.sun_position`) at UNIX times [s]: apparent zenith, geometric
    elevation and azimuth [°]."""
    import pandas as pd

    us = np.round(np.asarray(seconds, dtype=np.float64) * 1e6).astype(np.int64)
    sp = spa_frame(pd.DatetimeIndex(pd.to_datetime(us, unit="us", utc=True)), site)
    return (sp["apparent_zenith"].to_numpy(np.float64), sp["elevation"].to_numpy(np.float64),
            sp["azimuth"].to_numpy(np.float64))


class _SunPath:
    """Sun directions at any instant of ``[t_lo, t_hi]`` (UNIX [s]) from the SPA every
    :data:`NODE_MINUTES`: the geometric (unrefracted, topocentric) direction — a smooth function
    of time — is interpolated by the cubic through the four nearest nodes, then refracted by the
    SPA's own formula (:func:`_refraction`)."""

    def __init__(self, site: Site, t_lo: float, t_hi: float):
        from .sun import direction_from_angles

        self.site, self.h = site, NODE_MINUTES * 60.0
        self.t0 = t_lo - 2 * self.h
        n = int(np.ceil((t_hi - t_lo) / self.h)) + 5
        _, e0, az = _spa_seconds(self.t0 + self.h * np.arange(n), site)
        self.nodes = direction_from_angles(90.0 - e0, az)            # (n, 3) geometric

    def _interp(self, seconds, cols):
        s = (np.asarray(seconds, dtype=np.float64) - self.t0) / self.h
        k = np.floor(s).astype(np.int64)
        u = s - k
        w = (-u * (u - 1) * (u - 2) / 6, (u + 1) * (u - 1) * (u - 2) / 2,
             -(u + 1) * u * (u - 2) / 2, (u + 1) * u * (u - 1) / 6)
        V = self.nodes[:, cols]
        return sum(wj[:, None] * V[k - 1 + j] for j, wj in enumerate(w))

    def elevation(self, seconds):
        """Geometric and apparent elevation [°]."""
        z = self._interp(seconds, [2])[:, 0]
        e0 = np.degrees(np.arcsin(np.clip(z, -1.0, 1.0)))
        return e0, e0 + _refraction(e0, self.site)

    def direction(self, seconds) -> np.ndarray:
        """Apparent unit directions (N, 3) in the scene frame (x east, y north, z up)."""
        v = self._interp(seconds, [0, 1, 2])
        v /= np.linalg.norm(v, axis=1, keepdims=True)
        e0 = np.degrees(np.arcsin(np.clip(v[:, 2], -1.0, 1.0)))
        e = np.radians(e0 + _refraction(e0, self.site))
        hor = np.hypot(v[:, 0], v[:, 1])
        hor[hor == 0] = 1.0
        return np.stack([v[:, 0] / hor * np.cos(e), v[:, 1] / hor * np.cos(e), np.sin(e)], -1)


def _daylight(grid: _Grid, site: Site, min_altitude: float):
    """Flat indices of the grid times with the sun ≥ ``min_altitude`` up, their UNIX times
    [s], and the sun path. Decided on the interpolated path; every time within
    ``_EDGE_DEG`` of the threshold (or of the SPA's refraction switch) is decided by the SPA
    itself, as :func:`candidate_times` does — the same set of times."""
    flat, secs = [], []
    days = np.arange(grid.n_days)
    utc = grid.utc_seconds(days)
    path = _SunPath(site, float(utc.min()), float(utc.max()))
    rows = max(1, (1 << 19) // grid.per_day)
    for lo in range(0, grid.n_days, rows):
        t = utc[lo:lo + rows].ravel()
        e0, e = path.elevation(t)
        up = e >= min_altitude
        edge = np.flatnonzero((np.abs(e - min_altitude) < _EDGE_DEG)
                              | (np.abs(e0 - _REFRACTION_SWITCH) < _EDGE_DEG))
        if len(edge):
            zen, _, _ = _spa_seconds(t[edge], site)
            up[edge] = 90.0 - zen >= min_altitude
        keep = np.flatnonzero(up)
        flat.append(keep + lo * grid.per_day)
        secs.append(t[keep])
    return np.concatenate(flat), np.concatenate(secs), path
