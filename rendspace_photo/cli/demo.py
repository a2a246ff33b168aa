"""The ``demo`` command: the main job on the synthetic room."""
from __future__ import annotations

from .common import emit, message_lines

__all__ = ["add_parser", "run"]


def run(args) -> int:
    from ..demo import run_demo

    result = run_demo(args.output, force=args.force, width=args.width, height=args.height,
                      progress=message_lines(args))
    text = "\n".join([f"demo written to {result['directory']}:"]
                     + [f"  {k:<14} {v}" for k, v in result["files"].items()]
                     + [f"  relit 'as shot' vs a single-pass render of all lights on: max error "
                        f"{result['check']['max_rel_error']:.2e} of the image max from the half "
                        f"file, {result['check']['max_rel_error_float32_basis']:.2e} from the "
                        "float32 basis",
                        f"  the same room photographed as RAW files and ingested: median error "
                        f"{100 * result['check']['captured']['median_rel_error']:.2f}% (bias "
                        f"{100 * result['check']['captured']['median_signed_rel_error']:+.3f}%; "
                        "sensor noise)"])
    emit(args, result, text)
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``demo`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("demo", parents=parents, help="the main job on the synthetic room",
                       description="Render (or reuse) synthetic captures of a room, build the "
                       "space, write relit looks and a contact sheet.")
    s.add_argument("-o", "--output", default="demo_out", metavar="DIR")
    s.add_argument("--width", type=int, default=480)
    s.add_argument("--height", type=int, default=360)
    s.add_argument("--force", action="store_true", help="replace existing demo files")
    s.set_defaults(func=run)
