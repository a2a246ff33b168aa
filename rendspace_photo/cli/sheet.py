"""The ``sheet`` command: a labelled contact sheet of every light and look."""
from __future__ import annotations

from pathlib import Path

from ..errors import InputError
from .common import emit, end_bar, progress

__all__ = ["add_parser", "run"]


def run(args) -> int:
    from ..io.atomic import check_not_input, check_output
    from ..io.images import write_image
    from ..io.store import load_space
    from ..relight import load_look
    from ..relight.sheet import space_sheet

    out = Path(args.output)
    if out.suffix.lower() not in (".png", ".jpg", ".jpeg", ".tif", ".tiff"):
        raise InputError(f"a contact sheet is a display image: -o must be .png, .jpg or .tif, "
                         f"got {args.output!r}")
    check_output(out, force=args.force)
    check_not_input(out, [args.space, *(args.look or ())])
    looks = [(Path(p).stem, load_look(p)) for p in args.look or ()]
    space = load_space(args.space)
    sheet, info = space_sheet(space, looks, tile_width=args.tile_width, exposure=args.exposure,
                              columns=args.columns, progress=progress(args.json))
    end_bar()
    rep = write_image(out, sheet, colour_space=space.colour_space, display=args.display,
                      force=args.force, metadata={"rendspace/source": str(args.space)})
    rep.update(info, space=str(args.space),
               note="display-encoded preview of linear data (one exposure for every tile)")
    text = (f"wrote {out}: {len(info['tiles'])} tiles ({space.n_lights} lights alone, "
            f"{len(looks)} looks) of {info['tile_size'][0]}×{info['tile_size'][1]} px, a "
            f"{args.display} preview of linear data at exposure {info['exposure']:+.2f} EV "
            f"({info['exposure_source']})")
    emit(args, rep, text)
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``sheet`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("sheet", parents=parents, help="contact sheet of the lights and looks",
                       description="One image of every light alone and every --look, labelled: "
                       "a display-encoded preview of the linear data, every tile at one "
                       "exposure (default: the all-lights-on image's 99.5th percentile at 0.9).")
    s.add_argument("space", metavar="SPACE.exr")
    s.add_argument("-o", "--output", required=True, metavar="SHEET.(png|jpg|tif)")
    s.add_argument("--look", action="append", metavar="LOOK.json", help="add a look's tile "
                   "(repeatable)")
    s.add_argument("--tile-width", type=int, default=320, metavar="PX",
                   help="tile width (default 320; smaller frames are not enlarged)")
    s.add_argument("--columns", type=int, default=None, help="tiles per row")
    s.add_argument("--exposure", type=float, default=None, metavar="EV",
                   help="display exposure of every tile (default: automatic, reported)")
    s.add_argument("--display", default="srgb", choices=["srgb", "display-p3"])
    s.add_argument("--force", action="store_true", help="replace an existing output")
    s.set_defaults(func=run)
