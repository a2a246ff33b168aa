"""Exception tree of rendspace_photo.

Every error a user can cause by what they pass in derives from :class:`InputError`; the command line
turns those into one ``error: …`` line on stderr and exit status 2.
"""
from __future__ import annotations

__all__ = [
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


class RendspaceError(Exception):
    """Base class of every error raised on purpose by rendspace_photo."""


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
