"""``rendspace`` command line: one library call per command.

Results go to stdout (``--json`` for machine-readable output), progress and warnings to stderr.
Errors are one line ``error: …`` on stderr with exit status 2 for bad input or usage and 1 for
anything else; ``--debug`` shows the traceback instead.

One module per command (``ingest``, ``info``, ``relight``, ``sheet``, ``mix``, ``fit``, ``sun``,
``daylight``, ``plan``, ``demo``, ``bench``, ``warmup``), each with ``add_parser`` and ``run``;
:mod:`.common` holds what they share and :mod:`.main` the parser and the entry point.
"""
from __future__ import annotations

from .main import build_parser, main

__all__ = ["main", "build_parser"]
