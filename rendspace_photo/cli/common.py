"""What the command modules share: the parser class, JSON output, the weight, vector and
cloudiness arguments, progress lines and one-line errors.

Every command module (:mod:`rendspace_photo.cli.ingest`, ``.relight``, ``.fit``, …) imports from
here and from the library, never from another command module.
"""
from __future__ import annotations

import argparse
import json
import sys

from ..errors import InputError

__all__ = ["UsageError", "Parser", "one_line", "finite_json", "emit", "json_default",
           "parse_sets", "parse_vector", "parse_cloudiness", "ProgressLine",
           "option_namer", "error_line", "add_scheduler", "message_lines"]


class UsageError(InputError):
    """A command line argparse refuses (exit status 2, like any bad input)."""


class Parser(argparse.ArgumentParser):
    """An argument parser whose errors are one :class:`UsageError` line, not argparse's exit."""

    def error(self, message):  # one line, exit status 2 through main()
        raise UsageError(f"{message} (see '{self.prog} --help')")


def one_line(exc) -> str:
    """The message of ``exc`` on one line (whitespace runs collapsed)."""
    return " ".join(str(exc).split())


#: Library parameters whose option has another name (parameter → argparse ``dest``).
PARAMETER_OPTIONS = {"suns": "sun", "weights": "set", "start": "date", "end": "until",
                     "step_minutes": "step"}
#: A parameter with a value that one option stands for.
VALUE_OPTIONS: dict[tuple[str, str | None], str] = {("storage", "'float'"): "--float",
                                                    ("storage", "'half'"): "omit --float"}


def option_namer(parser, command: str | None):
    """``option(name, value)`` for :meth:`RendspaceError.message`: a library parameter named
    in an error → the option of ``command`` that sets it (None: keep the library's name).

    A ``store_true`` option given with ``True`` is the flag itself, with ``False`` "omit" it.
    """
    actions = list(parser._actions)
    for a in parser._actions:
        if isinstance(a, argparse._SubParsersAction) and command in a.choices:
            actions += a.choices[command]._actions
    by_dest: dict = {}
    for a in actions:
        if a.option_strings:
            by_dest.setdefault(a.dest, (a, max(a.option_strings, key=len)))

    def option(name: str, value: str | None) -> str | None:
        if (name, value) in VALUE_OPTIONS:
            return VALUE_OPTIONS[(name, value)]
        hit = by_dest.get(PARAMETER_OPTIONS.get(name, name))
        if hit is None:
            return None
        action, flag = hit
        if value is None:
            return flag
        if action.nargs == 0:
            return flag if value == "True" else f"omit {flag}"
        return f"{flag} {value.strip(chr(39))}"

    return option


def error_line(exc, option=None) -> str:
    """The one line of ``exc`` the command line prints, parameters spelled as its options."""
    from ..errors import RendspaceError

    text = exc.message(option) if isinstance(exc, RendspaceError) else str(exc)
    return " ".join(text.split())


def finite_json(o):
    """Strict JSON: non-finite floats (an infinite condition number) become null."""
    import math

    if isinstance(o, float) and not math.isfinite(o):
        return None
    if isinstance(o, dict):
        return {k: finite_json(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [finite_json(v) for v in o]
    return o


def emit(args, result: dict, text: str) -> None:
    """Print ``result`` as strict JSON with ``--json``, else ``text``."""
    if getattr(args, "json", False):
        clean = finite_json(json.loads(json.dumps(result, default=json_default)))
        print(json.dumps(clean, indent=2, allow_nan=False))
    else:
        print(text)


def json_default(o):
    """``json.dumps`` hook for numpy scalars and arrays."""
    import numpy as np

    if isinstance(o, np.generic):
        return o.item()
    if isinstance(o, np.ndarray):
        return o.tolist()
    raise TypeError(f"not JSON serialisable: {type(o).__name__}")


def parse_sets(pairs):
    """``--set NAME=VALUE`` arguments → ``{name: look-file weight}`` (one value per light)."""
    from ..relight.weights import parse_value

    out = {}
    for item in pairs or ():
        if "=" not in item:
            raise InputError(f"--set expects NAME=VALUE, got {item!r}")
        name, value = item.split("=", 1)
        name = name.strip()
        if name in out:
            raise InputError(f"--set gives light {name!r} twice")
        try:
            out[name] = parse_value(value)
        except InputError as exc:
            raise type(exc)(f"--set {name}: {exc}") from None
    return out


def parse_vector(text, what):
    """``X,Y,Z`` → three floats; ``what`` names the option in the error."""
    parts = str(text).split(",")
    try:
        v = [float(p) for p in parts]
    except ValueError:
        v = []
    if len(v) != 3:
        raise InputError(f"{what} expects X,Y,Z, got {text!r}")
    return v


def parse_cloudiness(text, *, allow_fit=False):
    """``--cloudiness`` text: ``fit`` where fitting is offered, else the library's check."""
    from ..daylight.relight import check_cloudiness

    if text is None:
        return None
    t = str(text).strip().lower()
    if allow_fit and t == "fit":
        return "fit"
    try:
        value = float(t)
    except ValueError:
        if allow_fit:
            raise InputError(f"--cloudiness expects fit or a number in [0, 1], got {text!r}"
                             ) from None
        value = text     # refused by the library's check, with its reason
    return check_cloudiness(value)



def message_lines(args, stream=None):
    """A ``progress(message)`` callback printing each message on ``stream`` (default stderr),
    or None.

    Long commands (bench, demo, warmup) say what they are doing. With ``--json`` they do so only
    on a terminal: stdout then holds the JSON, and a pipe or a log gets no lines besides an
    error's; without ``--json`` the lines are part of the text output.
    """
    out = sys.stderr if stream is None else stream
    if getattr(args, "json", False) and not out.isatty():
        return None
    return lambda m: print(m, file=out, flush=True)


class ProgressLine:
    """One progress line on stderr, redrawn in place, owned by one run of :func:`main`.

    Only on a terminal: on a pipe or a log, a failure must leave stderr one 'error: …' line, so
    :meth:`reporter` gives None there. :func:`main` makes one per command line (``args.progress``)
    and ends it before an error line, so the message starts on a line of its own.

    Parameters
    ----------
    stream : file, optional
        Where the line is drawn (default ``sys.stderr`` at construction).
    """

    def __init__(self, stream=None):
        self.stream = sys.stderr if stream is None else stream
        self.open = False       # a line is drawn and not yet ended

    def reporter(self, quiet: bool):
        """A ``report(i, n, name)`` callback for the library's ``progress=``, or None when
        ``quiet`` or not on a terminal."""
        if quiet or not self.stream.isatty():
            return None

        def report(i, n, name):
            # One line redrawn in place; the last call ends it, so later messages start clean.
            self.open = i < n
            width = 24
            done = width * i // max(n, 1)
            bar = "#" * done + "." * (width - done)
            end = "\n" if i >= n else ""
            print(f"\r[{bar}] {i}/{n} {name}"[:120].ljust(60), end=end, file=self.stream,
                  flush=True)
        return report

    def end(self) -> None:
        """End an open line, so the next message starts on a line of its own."""
        if self.open:
            print(file=self.stream)
            self.open = False


def add_scheduler(parser) -> None:
    """The ``--scheduler`` option of the commands that stream a space (docs/cluster.md);
    :func:`rendspace_photo.cli.main.main` runs the command inside
    :func:`rendspace_photo.cluster.use_scheduler` of it."""
    parser.add_argument("--scheduler", metavar="threads|processes|ADDRESS", default=None,
                        help="run the streaming passes on Dask: its thread pool, local "
                             "processes, or the dask.distributed scheduler at ADDRESS "
                             "(tcp://host:8786; the space file at the same path on every "
                             "worker); needs pip install 'rendspace_photo[cluster]'")
