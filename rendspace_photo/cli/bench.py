"""The ``bench`` command: run time against error."""
from __future__ import annotations

from .common import emit, message_lines

__all__ = ["add_parser", "run"]


def run(args) -> int:
    from ..bench import run_bench, format_bench

    result = run_bench(quick=args.quick, lights=args.lights, megapixels=args.megapixels,
                       repeats=args.repeats,
                       progress=message_lines(args))
    emit(args, result, format_bench(result))
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``bench`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("bench", parents=parents, help="run time against error",
                       description="Run time against error for every capability: relight "
                       "against numpy, OpenCV, OpenImageIO and the memory-read bound; fits "
                       "against numpy lstsq and scipy NNLS; sun recovery against noise; "
                       "steering and daylight coefficients against the dome truth; the capture "
                       "planner against naive spreads; ingest against LibRaw's own decode; "
                       "alignment's resampling of static and moved frames; a weather year's "
                       "hourly statistics against a relight loop.")
    s.add_argument("--quick", action="store_true", help="small sizes (CI)")
    s.add_argument("--lights", type=int, default=None, help="basis size N (default 16)")
    s.add_argument("--megapixels", type=float, default=None, help="image size (default 4)")
    s.add_argument("--repeats", type=int, default=None, help="timing repeats (best is kept)")
    s.set_defaults(func=run)
