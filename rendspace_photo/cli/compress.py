"""The ``compress`` command: a space → a truncated factorisation per tile (a compressed space)."""
from __future__ import annotations

from .common import emit

__all__ = ["add_parser", "run"]


def run(args) -> int:
    from ..io.compressed import describe
    from ..io.compressor import compress_space
    from ..io.store import load_space

    space = load_space(args.space)
    rep = compress_space(space, args.output, rank=args.rank, error=args.error,
                         storage="float" if args.float else "half", force=args.force,
                         source=args.space)
    rep["source_file_bytes"] = _size(args.space)
    text = (f"{args.output}: {describe(rep)}; stated error {rep['stated_error']:.3g} "
            f"(the source: {rep['source_file_bytes'] / 2**20:.1f} MiB)")
    emit(args, rep, text)
    return 0


def _size(path) -> int:
    from pathlib import Path

    return Path(path).stat().st_size


def add_parser(sub, parents) -> None:
    """Add the ``compress`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("compress", parents=parents,
                       help="a space → a compressed space (truncated factorisation per tile)",
                       description="Keep K components per tile (--rank) or the fewest with "
                       "relative Frobenius error ≤ E per tile (--error); relight, daylight and "
                       "fit and mix read its factors and refuse weights it cannot represent within "
                       "its stated error; info reports its ranks and errors.")
    s.add_argument("space", metavar="SPACE.exr")
    s.add_argument("-o", "--output", required=True, metavar="SMALL.exr")
    how = s.add_mutually_exclusive_group(required=True)
    how.add_argument("--rank", type=int, metavar="K", help="components per tile (1 … N)")
    how.add_argument("--error", type=float, metavar="E",
                     help="relative Frobenius error per tile (0 < E < 1)")
    s.add_argument("--float", action="store_true",
                   help="store the components as float32 (default half)")
    s.add_argument("--force", action="store_true", help="replace an existing output")
    s.set_defaults(func=run)
