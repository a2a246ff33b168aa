"""A site's typical year from a weather file: hourly sun, irradiances and Perez sky parameters.

EnergyPlus weather files (EPW) and NREL TMY3 files are read through pvlib
(``pvlib.iotools.read_epw``, ``read_tmy3``). Each data row is one hour; its irradiances are
integrated over the hour that *ends* at the row's time (EPW field 4 ``hour`` = 1 … 24; TMY3's
``Time (HH:MM)`` 01:00 … 24:00), so the sun is placed at the hour's middle (Radiance's
``epw2wea`` does the same), at the file's site (NREL SPA, :func:`.sun.spa_frame`). Fields used:
direct normal irradiance ``E_dn`` (EPW field 15, TMY3 ``DNI``), diffuse horizontal ``E_dh``
(16, ``DHI``), global horizontal (14, ``GHI``) and the dew point (8, ``Tdew``) for the Perez
efficacies (:mod:`.perez`).

``hour_of_year`` numbers the rows from 1 (8760 in a typical year): hour 1 is January 1st,
00:00–01:00 local standard time. An hour has daylight (``sun_up``) when the sun is above the
horizon at its middle and some irradiance was measured; its Perez parameters ``ε`` and ``Δ``
(NaN otherwise; ``ε = inf`` where only direct light was measured) are those of
:func:`.perez.sky_clearness` and :func:`.perez.sky_brightness` before the model's limits.
"""
from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import FormatError, InputError
from .perez import perez_sky, sky_brightness, sky_clearness
from .sun import Site, direction_from_angles, spa_frame

__all__ = ["Weather", "read_weather", "WEATHER_FORMATS"]

#: Weather file formats: suffix → pvlib reader.
WEATHER_FORMATS = {".epw": "epw", ".csv": "tmy3"}
_MISSING = 9999.0       # EPW's "missing" for irradiances (TMY3 files have none)


@dataclass(frozen=True)
class Weather:
    """Hourly weather of a site, one entry per row of the file (arrays of shape (T,))."""

    site: Site
    source: str                    # the file
    format: str                    # 'epw' or 'tmy3'
    location: str                  # the file's place name
    utc_offset: float              # of the file's times [h]
    times: tuple                   # ISO 8601 middle of each hour, with the file's offset
    hour_of_year: np.ndarray       # 1 … T (int)
    day_of_year: np.ndarray        # 1 … 366 (int)
    direct_normal: np.ndarray      # E_dn [W m⁻²]
    diffuse_horizontal: np.ndarray  # E_dh [W m⁻²]
    global_horizontal: np.ndarray  # [W m⁻²]
    dew_point: np.ndarray          # [°C]; NaN where missing (the sky then takes W = 2 cm)
    zenith: np.ndarray             # apparent sun zenith at the middle of the hour [°]
    azimuth: np.ndarray            # [°] clockwise from north
    sun: np.ndarray                # (T, 3) towards the sun, scene frame
    sun_up: np.ndarray             # bool
    epsilon: np.ndarray            # Perez ε (NaN without daylight)
    delta: np.ndarray              # Perez Δ (NaN without daylight)

    @property
    def hours(self) -> int:
        return len(self.hour_of_year)

    def index(self, hour_of_year) -> int:
        """Row (0-based) of ``hour_of_year`` (1 … T), or :class:`InputError`."""
        if isinstance(hour_of_year, bool) or not isinstance(hour_of_year, (int, np.integer)):
            raise InputError(f"hour of year must be an integer, got {hour_of_year!r}")
        if not 1 <= hour_of_year <= self.hours:
            raise InputError(f"hour of year {hour_of_year} is outside 1 … {self.hours} "
                             f"({os.path.basename(self.source)})")
        return int(hour_of_year) - 1

    def sky(self, row: int, *, units: str = "luminance", warn: bool = True):
        """The :class:`.perez.PerezSky` of row ``row`` (0-based); the sun must be up."""
        if not self.sun_up[row]:
            raise InputError(f"hour {row + 1} ({self.times[row]}) has no daylight: the sun is "
                             f"{'below the horizon' if self.zenith[row] >= 90 else 'up'}"
                             f"{'' if self.zenith[row] >= 90 else ' but no irradiance'}")
        return perez_sky(self.direct_normal[row], self.diffuse_horizontal[row], self.sun[row],
                         day_of_year=int(self.day_of_year[row]),
                         dew_point=None if np.isnan(self.dew_point[row]) else self.dew_point[row],
                         units=units, warn=warn)

    def summary(self) -> dict:
        return {"source": self.source, "format": self.format, "location": self.location,
                "latitude": self.site.latitude, "longitude": self.site.longitude,
                "elevation": self.site.elevation, "utc_offset": self.utc_offset,
                "hours": self.hours, "daylight_hours": int(self.sun_up.sum())}


def _format(path: str, fmt) -> str:
    if fmt is not None:
        if fmt not in WEATHER_FORMATS.values():
            raise InputError(f"unknown weather format {fmt!r}; valid: epw, tmy3")
        return fmt
    ext = os.path.splitext(path)[1].lower()
    if ext not in WEATHER_FORMATS:
        raise InputError(f"{path}: weather files are .epw (EnergyPlus) or .csv (TMY3)")
    return WEATHER_FORMATS[ext]


def _read(path: str, fmt: str):
    """pvlib's reader → (data, metadata, time of the middle of each hour, UTC offset [h])."""
    import pandas as pd
    from pvlib import iotools

    try:
        if fmt == "epw":
            data, meta = iotools.read_epw(path)
            # pvlib stamps an EPW row at the start of its hour (hour − 1)
            middle = data.index + pd.Timedelta(minutes=30)
            place = str(meta.get("city", ""))
            offset = float(meta["TZ"])
            elevation = float(meta["altitude"])
        else:
            data, meta = iotools.read_tmy3(path, map_variables=True)
            # pvlib stamps a TMY3 row at the end of its hour
            middle = data.index - pd.Timedelta(minutes=30)
            place = str(meta.get("Name", ""))
            offset = float(meta["TZ"])
            elevation = float(meta["altitude"])
        lat, lon = float(meta["latitude"]), float(meta["longitude"])
    except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        raise FormatError(f"{path}: not a readable {fmt.upper()} weather file "
                          f"({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
                          ) from None
    return data, middle, place, offset, Site(latitude=lat, longitude=lon, elevation=elevation)


def _column(data, name, path) -> np.ndarray:
    if name not in data:
        raise FormatError(f"{path}: no {name} column")
    return data[name].to_numpy(dtype=np.float64)


def read_weather(path, *, format: str | None = None) -> Weather:
    """Read a weather file: hourly sun, irradiances and Perez parameters (module docstring).

    Parameters
    ----------
    path : str or os.PathLike
        An EPW file (8 header lines, 35 fields per data line) or a TMY3 CSV.
    format : {'epw', 'tmy3'}, optional
        Default from the suffix (``.epw``, ``.csv``).

    Returns
    -------
    Weather

    Raises
    ------
    InputError
        No such file, unknown format; :class:`~rendspace_photo.errors.FormatError` for a file
        pvlib cannot read, missing columns, or irradiances that are missing (EPW 9999),
        negative or not finite.
    """
    p = os.fspath(path)
    if not os.path.isfile(p):
        raise InputError(f"{p}: no such weather file")
    fmt = _format(p, format)
    data, middle, place, offset, site = _read(p, fmt)
    if len(data) == 0:
        raise FormatError(f"{p}: no data rows")
    dn = _column(data, "dni", p)
    dh = _column(data, "dhi", p)
    gh = _column(data, "ghi", p)
    td = _column(data, "temp_dew", p)
    for name, v in (("direct normal", dn), ("diffuse horizontal", dh)):
        bad = ~np.isfinite(v) | (v < 0) | (v >= _MISSING)
        if np.any(bad):
            k = int(np.argmax(bad))
            raise FormatError(f"{p}: {int(bad.sum())} hours with a missing, negative or "
                              f"non-finite {name} irradiance (first: hour {k + 1}, "
                              f"{v[k]:g} W/m²)")
    td = np.where(np.isfinite(td) & (np.abs(td) < 99), td, np.nan)    # EPW missing: 99.9
    sp = spa_frame(middle.tz_convert("UTC"), site)
    zen = sp["apparent_zenith"].to_numpy(dtype=np.float64)
    az = sp["azimuth"].to_numpy(dtype=np.float64)
    up = (zen < 90.0) & ((dn + dh) > 0)
    doy = np.asarray(middle.day_of_year, dtype=np.int64)
    with np.errstate(divide="ignore", invalid="ignore"):
        eps = np.where(up, sky_clearness(dn, dh, np.minimum(zen, 90.0)), np.nan)
        dlt = np.where(up, sky_brightness(dh, np.minimum(zen, 90.0), doy), np.nan)
    return Weather(site=site, source=p, format=fmt, location=place, utc_offset=offset,
                   times=tuple(t.isoformat() for t in middle),
                   hour_of_year=np.arange(1, len(data) + 1), day_of_year=doy,
                   direct_normal=dn, diffuse_horizontal=dh, global_horizontal=gh,
                   dew_point=td, zenith=zen, azimuth=az, sun=direction_from_angles(zen, az),
                   sun_up=up, epsilon=eps, delta=dlt)

