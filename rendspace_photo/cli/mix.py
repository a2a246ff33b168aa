"""The ``mix`` command: the live mixer's server (loopback unless ``--host``)."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from ..errors import InputError

__all__ = ["add_parser", "run"]


def run(args) -> int:
    import ipaddress
    import math

    from ..mix import open_session, serve

    if not 0 <= args.port <= 65535:
        raise InputError(f"--port must be in 0…65535, got {args.port}")
    try:
        ipaddress.ip_address(args.host)
    except ValueError:
        if args.host != "localhost":
            raise InputError(f"--host must be an IP address or localhost, got {args.host!r}") \
                from None
    site = None
    if not math.isfinite(args.elevation):
        raise InputError(f"--elevation must be a finite number of metres, got {args.elevation}")
    if (args.lat is None) != (args.lon is None):
        raise InputError("--lat and --lon go together")
    if args.lat is not None:
        from ..daylight import Site

        s = Site(latitude=args.lat, longitude=args.lon, elevation=args.elevation)
        site = {"latitude": s.latitude, "longitude": s.longitude, "elevation": s.elevation}
    folder = Path(args.dir)
    if not folder.is_dir():
        raise InputError(f"--dir {args.dir!r} is not a folder")
    session = open_session(args.space, look_path=args.look, folder=folder, site=site)

    def ready(server):
        if args.json:
            print(json.dumps({"url": server.url}), flush=True)
        else:
            print(f"serving {server.url}", flush=True)
            print(f"mix: {session.space.n_lights} lights, {session.pyramid.n_levels} preview "
                  f"levels; Save/Export write into {session.folder}; Ctrl-C stops",
                  file=sys.stderr, flush=True)
        if not args.no_browser:
            import webbrowser

            webbrowser.open(server.url)

    serve(session, host=args.host, port=args.port, on_ready=ready)
    print("mix: stopped", file=sys.stderr, flush=True)
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``mix`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("mix", parents=parents, help="live light mixer in the browser",
                       description="Serve a page that relights the space live (sliders per "
                       "light, exposure, display, daylight controls for sun and sky-patch "
                       "spaces); Save look and Export write into --dir. Binds loopback unless "
                       "--host says otherwise.")
    s.add_argument("space", metavar="SPACE.exr")
    s.add_argument("--look", metavar="LOOK.json", help="start from a look file or FIT.json")
    s.add_argument("--port", type=int, default=0, help="TCP port (default 0: a free one)")
    s.add_argument("--host", default="127.0.0.1", help="bind address (default 127.0.0.1)")
    s.add_argument("--dir", default=".", metavar="DIR",
                   help="the folder Save look and Export write into (default: here)")
    s.add_argument("--lat", type=float, help="site latitude [°] for the daylight controls")
    s.add_argument("--lon", type=float, help="site longitude [°]")
    s.add_argument("--elevation", type=float, default=0.0, help="site elevation [m]")
    s.add_argument("--no-browser", action="store_true", help="do not open a browser")
    s.set_defaults(func=run)
