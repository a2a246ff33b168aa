"""Exception tree of rendspace_photo.

Every error a user can cause by what they pass in derives from :class:`InputError`; the command line
turns those into one ``error: …`` line on stderr and exit status 2.

Messages name the library's parameters, not the command line's options: a parameter is written
with :func:`param`, which reads ``count`` (or ``storage='float'``) in ``str(exc)`` and which the
command line renders as its own option (``--count``, ``--float``) through :func:`render`.
"""
from __future__ import annotations

import contextlib
import re
import warnings as _warnings
from collections.abc import Callable, Iterator

__all__ = [
    "param",
    "render",
    "warn",
    "collect_warnings",
    "RendspaceError",
    "InputError",
    "FormatError",
    "ShapeError",
    "NonFiniteError",
    "WeightError",
    "OutputExistsError",
    "AlignmentError",
    "RendspaceWarning",
    "MissingExtraError",
]


_MARK = "\x1f"   # ASCII unit separator: never part of a message a user typed
_PARAM_RE = re.compile(f"{_MARK}([A-Za-z_][A-Za-z0-9_]*){_MARK}([^{_MARK}]*){_MARK}")


def param(name: str, value=None) -> str:
    """A library parameter, as named in a message.

    Parameters
    ----------
    name : str
        The keyword of the function the caller called (``count``, ``step_minutes``).
    value : optional
        A value to show with it: ``param("storage", "float")`` reads ``storage='float'``.

    Returns
    -------
    str
        A marked fragment for an f-string; :func:`render` (and ``str()`` of a
        :class:`RendspaceError`) turns it into text.
    """
    return f"{_MARK}{name}{_MARK}{'' if value is None else repr(value)}{_MARK}"


def render(message: str, option: Callable[[str, str | None], str | None] | None = None) -> str:
    """``message`` with each :func:`param` fragment written out.

    Parameters
    ----------
    message : str
    option : callable, optional
        ``option(name, value_repr)`` → the command line's spelling (``"--float"``), or None to
        keep the library's (``name`` or ``name=value``).
    """
    def one(m: re.Match) -> str:
        name, value = m.group(1), m.group(2) or None
        shown = option(name, value) if option is not None else None
        if shown:
            return shown
        return name if value is None else f"{name}={value}"

    return _PARAM_RE.sub(one, message)


class RendspaceError(Exception):
    """Base class of every error raised on purpose by rendspace_photo. ``str()`` names the
    library's parameters (see :func:`param`); :meth:`message` lets a caller rename them."""

    def __str__(self) -> str:
        return render(super().__str__())

    def message(self, option: Callable[[str, str | None], str | None] | None = None) -> str:
        """The message, with parameters spelled by ``option`` (see :func:`render`)."""
        return render(super().__str__(), option)


class InputError(RendspaceError, ValueError):
    """Bad input or usage: the caller can fix it (CLI exit status 2)."""


class FormatError(InputError):
    """A file is missing, unreadable, corrupt, or not what it claims to be."""


class ShapeError(InputError):
    """Arrays do not have the shapes they must have.

    Parameters
    ----------
    message : str
        What is wrong.
    expected, actual : tuple of int or str, optional
        The shape that was needed and the one that was given, appended to the message.
    """

    def __init__(self, message: str, *, expected=None, actual=None):
        if expected is not None or actual is not None:
            message = f"{message} (expected {expected}, got {actual})"
        super().__init__(message)
        self.expected = expected
        self.actual = actual


class NonFiniteError(InputError):
    """An image holds NaN or infinite values where finite ones are required."""


class WeightError(InputError):
    """A module weight or look file is malformed or does not fit the rendering space."""


class OutputExistsError(InputError):
    """An output file exists and ``force`` was not given."""


class AlignmentError(InputError):
    """A frame cannot be aligned to the reference with a transform that can be trusted."""


class RendspaceWarning(UserWarning):
    """The one warning category of rendspace_photo: a result is usable but the caller should
    know something (a stale cache, an undetermined quantity). The command line prints each as
    one ``warning: …`` line on stderr."""


class MissingExtraError(RendspaceError):
    """An optional dependency is not installed (CLI exit status 1, with the pip command)."""


def warn(message: str, *, stacklevel: int = 2) -> None:
    """Tell the caller something about a usable result: the one way the package warns.

    ``warnings.warn(message, RendspaceWarning)``; the command line prints each as one
    ``warning: …`` line and lists them in its JSON reports (:func:`collect_warnings`). A
    :func:`param` in ``message`` reads as the library's parameter name.
    """
    _warnings.warn(render(message), RendspaceWarning, stacklevel=stacklevel + 1)


@contextlib.contextmanager
def collect_warnings() -> Iterator[list[str]]:
    """Collect the :class:`RendspaceWarning` messages raised inside the block, in order.

    Yields a list that holds them when the block ends (for a report). Other warnings are not
    collected: filters that turn them into errors still apply, and the rest are shown after the
    block as they would have been.
    """
    collected: list[str] = []
    with _warnings.catch_warnings(record=True) as caught:
        _warnings.simplefilter("always", RendspaceWarning)
        try:
            yield collected
        finally:
            others = [w for w in caught if not issubclass(w.category, RendspaceWarning)]
            collected.extend(str(w.message) for w in caught
                             if issubclass(w.category, RendspaceWarning))
    for w in others:
        _warnings.warn_explicit(w.message, w.category, w.filename, w.lineno)
