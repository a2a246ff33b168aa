"""The parser of every command and :func:`main`, the console script's entry point.

Each command lives in its own module of this package with ``add_parser(sub, parents)`` and
``run(args)``; a module imports the library it needs inside ``run``, so building the parser (and
``rendspace --help``) imports none of it.
"""
from __future__ import annotations

import argparse
import errno
import sys

from ..errors import InputError, RendspaceError
from . import bench, daylight, demo, fit, info, ingest, mix, plan, relight, sheet, sun, warmup
from .common import Parser, UsageError, end_bar, error_line, one_line, option_namer

__all__ = ["main", "build_parser", "COMMANDS"]

#: The commands in the order ``rendspace --help`` lists them.
COMMANDS = (ingest, info, relight, sheet, mix, fit, sun, daylight, plan, demo, bench, warmup)


def build_parser() -> argparse.ArgumentParser:
    """The ``rendspace`` argument parser with every sub-command."""
    # --json/--debug work before or after the command: the sub-parsers' copies default to
    # SUPPRESS so they do not overwrite a value the main parser already set.
    common = Parser(add_help=False)
    common.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                        help="show tracebacks")
    common.add_argument("--json", action="store_true", default=argparse.SUPPRESS,
                        help="machine-readable output on stdout")
    common.add_argument("--memory", metavar="SIZE", default=argparse.SUPPRESS,
                        help="memory budget, e.g. 4G or 512M (default $RENDSPACE_MEMORY, else a "
                             "quarter of RAM): spaces are streamed in blocks within it, and a "
                             "job that cannot fit is refused before it starts")

    from .. import __version__

    p = Parser(prog="rendspace", description="Relight a photographed scene after the fact.")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.add_argument("--json", action="store_true", help="machine-readable output on stdout")
    p.add_argument("--version", action="version", version=f"rendspace {__version__}")
    sub = p.add_subparsers(dest="command", parser_class=Parser, metavar="COMMAND")
    for command in COMMANDS:
        command.add_parser(sub, [common])
    return p


def _check_option_values(argv) -> None:
    """Refuse ``--opt=--``: argparse turns that value into an empty list (found by fuzzing)."""
    for a in argv:
        if a == "--":
            return
        opt, sep, value = a.partition("=")
        if a.startswith("-") and sep and value == "--":
            raise UsageError(f"option {opt} has no value ('--' is not one)")


def main(argv=None) -> int:
    """Entry point of the ``rendspace`` console script; returns the exit status."""
    argv = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in argv
    import warnings

    def _show(message, category, filename, lineno, file=None, line=None):
        print(f"warning: {one_line(message)}", file=sys.stderr)

    warnings.showwarning = _show
    parser = build_parser()
    args = None
    try:
        _check_option_values(argv)
        args = parser.parse_args(argv)
        if not getattr(args, "command", None):
            raise UsageError("a command is required: ingest, info, relight, sheet, mix, fit, "
                              "sun, plan, daylight, demo, bench or warmup (see 'rendspace "
                              "--help')")
        from ..budget import memory_limit

        with memory_limit(getattr(args, "memory", None)):
            return int(args.func(args) or 0)
    except InputError as exc:
        if debug:
            raise
        end_bar()
        option = option_namer(parser, getattr(args, "command", None))
        print(f"error: {error_line(exc, option)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("error: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # `rendspace info … | head`: the reader left, nothing to report
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as exc:
        if debug:
            raise
        end_bar()
        print(f"error: {one_line(exc)}", file=sys.stderr)
        # a path longer than the file system takes is the user's input, found while validating
        return 2 if exc.errno == errno.ENAMETOOLONG else 1
    except (RendspaceError, MemoryError) as exc:
        if debug:
            raise
        end_bar()
        option = option_namer(parser, getattr(args, "command", None))
        print(f"error: {error_line(exc, option)}", file=sys.stderr)
        return 1
    except Exception as exc:  # a bug: say so in one line, the traceback is behind --debug
        if debug:
            raise
        end_bar()
        print(f"error: internal error ({type(exc).__name__}: {one_line(exc)}); rerun with "
              "--debug", file=sys.stderr)
        return 1

