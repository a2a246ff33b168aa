"""The memory budget: how many bytes a job may hold, and the refusal when it cannot fit.

The budget is, in order: the innermost :func:`memory_limit` context, the ``RENDSPACE_MEMORY``
environment variable, or a quarter of the machine's RAM (:func:`default_budget`). The commands
take ``--memory`` (``rendspace relight … --memory 2G``). Streaming jobs size their row blocks
from it (:mod:`rendspace_photo.blocks`), and every job estimates what it must hold besides the
blocks (its output, a fit's target) before it starts, refusing with an
:class:`~rendspace_photo.errors.InputError` that says what would fit (:func:`require`).

Sizes are bytes; ``parse_memory`` accepts ``512M``, ``2G``, ``1.5GiB``, ``800000000`` (binary
multiples: ``K`` = 2¹⁰, ``M`` = 2²⁰, ``G`` = 2³⁰, ``T`` = 2⁴⁰).
"""
from __future__ import annotations

import contextlib
import contextvars
import os
import re

from .errors import InputError, param

__all__ = ["parse_memory", "default_budget", "current_budget", "memory_limit", "require",
           "format_bytes", "ENV_VAR", "MIN_BUDGET"]

#: Environment variable holding the default budget.
ENV_VAR = "RENDSPACE_MEMORY"
#: The smallest budget accepted (1 MiB): below it not even a row block fits.
MIN_BUDGET = 1 << 20
_UNITS = {"": 1, "K": 1 << 10, "M": 1 << 20, "G": 1 << 30, "T": 1 << 40}
_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+)\s*([KMGT]?)(?:I?B)?\s*$", re.IGNORECASE)
_LIMIT: contextvars.ContextVar[int | None] = contextvars.ContextVar("rendspace_memory",
                                                                     default=None)


def parse_memory(text) -> int:
    """Bytes from ``'2G'``, ``'512M'``, ``'1.5GiB'`` or a plain number; InputError otherwise."""
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value = int(text)
    else:
        m = _RE.match(str(text))
        if not m:
            raise InputError(f"memory size {text!r} not understood; give bytes or a number with "
                             "K, M, G or T (binary multiples), e.g. 2G")
        value = int(float(m.group(1)) * _UNITS[m.group(2).upper()])
    if value < MIN_BUDGET:
        raise InputError(f"memory budget {text!r} is below the minimum {format_bytes(MIN_BUDGET)}")
    return value


def default_budget() -> int:
    """A quarter of the machine's physical memory [bytes]."""
    try:
        ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (AttributeError, OSError, ValueError):   # pragma: no cover (non-POSIX)
        ram = 8 << 30
    return max(MIN_BUDGET, int(ram) // 4)


def current_budget() -> int:
    """The budget in force: :func:`memory_limit`, else ``RENDSPACE_MEMORY``, else the default."""
    limit = _LIMIT.get()
    if limit is not None:
        return limit
    env = os.environ.get(ENV_VAR)
    if env:
        try:
            return parse_memory(env)
        except InputError as exc:
            raise InputError(f"{ENV_VAR}: {exc}") from None
    return default_budget()


@contextlib.contextmanager
def memory_limit(budget):
    """Run the block with ``budget`` (bytes or a size string; None keeps the current one)."""
    if budget is None:
        yield current_budget()
        return
    token = _LIMIT.set(parse_memory(budget))
    try:
        yield _LIMIT.get()
    finally:
        _LIMIT.reset(token)


def format_bytes(n: float) -> str:
    """``'1.5 GiB'`` style, for messages."""
    n = float(n)
    for unit in ("B", "KiB", "MiB", "GiB", "TiB"):
        if abs(n) < 1024 or unit == "TiB":
            return f"{n:.0f} {unit}" if unit == "B" else f"{n:.1f} {unit}"
        n /= 1024
    raise AssertionError  # pragma: no cover


def require(what: str, held: int, block: int, *, budget: int | None = None,
            advice: str = "", held_name: str = "held") -> int:
    """Check that a job fits the budget before it starts.

    Parameters
    ----------
    what : str
        The job, for the message (``"relight of 16 lights × 6000×4000"``).
    held : int
        Bytes the job holds whatever the block size (its output, a fit's target) [bytes].
    block : int
        Bytes of the smallest block the job can stream [bytes].
    budget : int, optional
        Default :func:`current_budget`.
    advice : str, optional
        What else would fit (half storage, fewer lights, fewer frames per group).
    held_name : str, optional
        What ``held`` is, for the message (``"the output"``).

    Returns
    -------
    int
        The bytes left for blocks (``budget − held``).

    Raises
    ------
    InputError
        When ``held + block`` exceeds the budget, with the budget that would fit.
    """
    budget = current_budget() if budget is None else int(budget)
    need = int(held) + int(block)
    if need > budget:
        more = f"; or {advice}" if advice else ""
        raise InputError(
            f"{what} needs at least {format_bytes(need)} ({held_name} {format_bytes(held)}, "
            f"{format_bytes(block)} per block) but the memory budget is "
            f"{format_bytes(budget)}: give {param('memory')} {_ceil_size(need)} (or {ENV_VAR})"
            f"{more}")
    return budget - int(held)


def _ceil_size(n: int) -> str:
    for unit, k in (("G", 1 << 30), ("M", 1 << 20)):
        if n >= k:
            return f"{-(-n // k)}{unit}"
    return "1M"
