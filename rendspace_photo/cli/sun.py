"""The ``sun`` command: the sun's position for a site and time (NREL SPA)."""
from __future__ import annotations

from .common import emit

__all__ = ["add_parser", "run"]


def run(args) -> int:
    from ..daylight import Site, sun_position

    site = Site(latitude=args.lat, longitude=args.lon, elevation=args.elevation,
                pressure=args.pressure, temperature=args.temperature)
    pos = sun_position(args.time, site, delta_t=args.delta_t).to_json()
    lines = []
    for p in pos:
        d = ", ".join(f"{v:+.6f}" for v in p["direction"])
        note = "" if p["above_horizon"] else "  (below the horizon)"
        lines.append(f"{p['time']}: zenith {p['zenith']:.5f}°, azimuth {p['azimuth']:.5f}°, "
                     f"direction ({d}){note}")
    emit(args, pos[0] if len(pos) == 1 else {"positions": pos}, "\n".join(lines))
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``sun`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("sun", parents=parents, help="sun position for a site and time",
                       description="Apparent sun zenith, azimuth (clockwise from north) and the "
                       "direction towards the sun (x east, y north, z up), NREL SPA via pvlib.")
    s.add_argument("--lat", type=float, required=True, help="latitude [°], north positive")
    s.add_argument("--lon", type=float, required=True, help="longitude [°], east positive")
    s.add_argument("--time", action="append", required=True, metavar="ISO",
                   help="ISO 8601 time with UTC offset (repeatable)")
    s.add_argument("--elevation", type=float, default=0.0, help="site elevation [m]")
    s.add_argument("--pressure", type=float, default=None, help="air pressure [hPa] "
                   "(default: standard atmosphere at the elevation)")
    s.add_argument("--temperature", type=float, default=12.0, help="air temperature [°C]")
    s.add_argument("--delta-t", type=float, default=None,
                   help="TT − UT1 [s] (default: from the date, pvlib's calculate_deltat)")
    s.set_defaults(func=run)
