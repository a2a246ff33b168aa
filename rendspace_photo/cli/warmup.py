"""The ``warmup`` command: compile the kernels once (set-up)."""
from __future__ import annotations

from .common import emit, message_lines

__all__ = ["add_parser", "run"]


def run(args) -> int:
    from ..warmup import GROUPS, warmup

    groups = [g.strip() for g in args.only.split(",")] if args.only else GROUPS
    result = warmup(groups,
                    progress=message_lines(args))
    text = (f"compiled kernels in {result['total_seconds']:.1f} s, cached in "
            f"{result['cache_dir'] or 'numba default (beside the sources)'}: "
            + ", ".join(f"{k} {v:.1f} s" for k, v in result["seconds"].items()))
    emit(args, result, text)
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``warmup`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("warmup", parents=parents, help="compile the kernels once (set-up)",
                       description="Compile every numba kernel the commands use, on tiny "
                       "inputs, into the user cache (NUMBA_CACHE_DIR, default "
                       "~/.cache/rendspace_photo/numba), so no command pays the compilation; "
                       "'make setup' runs it. A second run only loads the cache.")
    s.add_argument("--only", metavar="G1,G2", help="groups: relight, store, fit, mix, ingest "
                   "(default all)")
    s.set_defaults(func=run)
