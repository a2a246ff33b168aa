"""Safe output: never a partial file, never an overwrite without ``force``, never an input.

Every file rendspace writes goes through :func:`atomic_output`: the data is written to a
temporary file in the destination directory (same extension, so format-by-extension writers
work), flushed to the disk (``fsync``), then renamed over the destination in one step, and the
directory is flushed too, so a completed output survives a power cut. A failure removes the
temporary file.

A command with several outputs wraps them in :func:`output_group`: every file is written to its
temporary name first and only when all of them are complete are they renamed into place, so a
failure (a full disk on the second file) leaves none of them behind.
"""
from __future__ import annotations

import contextlib
import contextvars
import errno
import os
import secrets
from collections.abc import Iterable, Iterator
from pathlib import Path

from ..errors import InputError, OutputExistsError, param

__all__ = ["atomic_output", "output_group", "check_output", "check_not_input",
           "temporary_name"]

#: Marker every temporary name carries (leftovers are easy to spot and to clean up).
PARTIAL = ".partial"
#: The pending (temporary, final, force) renames of the innermost :func:`output_group`.
_GROUP: contextvars.ContextVar[list | None] = contextvars.ContextVar("rendspace_outputs",
                                                                   default=None)


def _name_max(directory: Path) -> int:
    try:
        return int(os.pathconf(directory, "PC_NAME_MAX"))
    except (OSError, ValueError, AttributeError):
        return 255


def temporary_name(final: Path) -> Path:
    """A short, unique temporary name next to ``final``: ``.rs-XXXXXXXX.partial.EXT``.

    It does not repeat the final name, so any name the file system takes as an output fits
    (20 bytes plus the extension; the extension is dropped if even that would not fit).
    """
    parent = final.parent if str(final.parent) else Path(".")
    name = f".rs-{secrets.token_hex(4)}{PARTIAL}"
    if len(os.fsencode(name + final.suffix)) <= _name_max(parent):
        name += final.suffix
    return final.with_name(name)


def _probe_writable(parent: Path) -> None:
    """Create and remove a temporary file in ``parent``: refuse before the work if it fails."""
    probe = temporary_name(parent / "probe")
    try:
        fd = os.open(probe, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o600)
    except OSError as exc:
        raise InputError(f"cannot write into directory {str(parent)!r}: "
                         f"{exc.strerror or exc}") from None
    os.close(fd)
    with contextlib.suppress(OSError):
        os.unlink(probe)


def check_output(path, *, force: bool = False) -> Path:
    """Validate an output path before any work is done.

    Raises
    ------
    InputError
        If the directory does not exist or is not writable, the name is longer than the file
        system allows, or the path is a directory.
    OutputExistsError
        If the file exists and ``force`` is False.
    """
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if parent.exists() and not parent.is_dir():
        raise InputError(f"output directory {str(parent)!r} is a file, not a directory")
    if not parent.is_dir():
        raise InputError(f"output directory {str(parent)!r} does not exist")
    if not p.name or p.name in (".", ".."):
        raise InputError(f"output {str(p)!r} names no file")
    limit = _name_max(parent)
    if len(os.fsencode(p.name)) > limit:
        raise InputError(f"output name {p.name[:40]!r}… is {len(os.fsencode(p.name))} bytes; "
                         f"the file system takes at most {limit}")
    if p.is_dir():
        raise InputError(f"output {str(p)!r} is a directory")
    if p.exists() and not force:
        raise OutputExistsError(f"output {str(p)!r} exists "
                                f"(use {param('force', True)} to replace it)")
    _probe_writable(parent)
    return p


def check_not_input(output, inputs: Iterable) -> None:
    """Refuse an output path that names one of the inputs (it would be overwritten)."""
    out = Path(output)
    for src in inputs:
        s = Path(src)
        same = False
        if out.exists() and s.exists():
            same = os.path.samefile(out, s)
        else:
            same = out.resolve() == s.resolve()
        if same:
            raise InputError(f"output {str(out)!r} is also an input; choose another name")


def _fsync_file(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _fsync_dir(directory: Path) -> None:
    """Flush a directory entry (a rename) to the disk; a no-op where directories cannot be
    opened (Windows)."""
    try:
        fd = os.open(directory, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0))
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError as exc:  # some file systems do not flush directories
        if exc.errno not in (errno.EINVAL, errno.ENOTSUP, errno.EBADF):
            raise
    finally:
        os.close(fd)


def _place(tmp: Path, final: Path, force: bool) -> None:
    if final.exists() and not force:  # appeared while we worked
        raise OutputExistsError(f"output {str(final)!r} exists "
                                f"(use {param('force', True)} to replace it)")
    os.replace(tmp, final)


def _commit(pending: list) -> None:
    """Rename every (temporary, final, force) into place; on a failure undo the new ones."""
    for _, final, force in pending:
        if final.exists() and not force:
            raise OutputExistsError(f"output {str(final)!r} exists "
                                f"(use {param('force', True)} to replace it)")
    placed = []
    try:
        for tmp, final, force in pending:
            existed = final.exists()
            _place(tmp, final, force)
            placed.append((final, existed))
    except BaseException:
        for final, existed in placed:   # an output that was not there before goes again
            if not existed:
                with contextlib.suppress(OSError):
                    final.unlink()
        raise
    for d in dict.fromkeys(f.parent if str(f.parent) else Path(".") for _, f, _ in pending):
        _fsync_dir(d)


@contextlib.contextmanager
def output_group() -> Iterator[None]:
    """All-or-none scope for several outputs.

    Every :func:`atomic_output` inside the scope writes its temporary file as usual but renames
    it into place only when the scope ends without an error; on an error every temporary file
    is removed and no output appears. Nested scopes join the outermost one.
    """
    if _GROUP.get() is not None:
        yield
        return
    pending: list = []
    token = _GROUP.set(pending)
    reset = False
    try:
        yield
        _GROUP.reset(token)
        reset = True
        _commit(pending)
    finally:
        if not reset:
            _GROUP.reset(token)
        for tmp, _, _ in pending:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()


@contextlib.contextmanager
def atomic_output(path, *, force: bool = False) -> Iterator[Path]:
    """Context manager yielding a temporary path that becomes ``path`` on success.

    The temporary file is flushed to the disk before the rename and the directory after it.
    Inside :func:`output_group` the rename waits for the end of the group.

    Parameters
    ----------
    path : path-like
        Final destination.
    force : bool, optional
        Replace an existing file.
    """
    final = check_output(path, force=force)
    tmp = temporary_name(final)
    group = _GROUP.get()
    keep = False
    try:
        yield tmp
        if not tmp.exists():
            raise OSError(f"writer produced no file for {str(final)!r}")
        _fsync_file(tmp)
        if group is not None:
            group.append((tmp, final, force))
            keep = True
        else:
            _place(tmp, final, force)
            _fsync_dir(final.parent if str(final.parent) else Path("."))
    finally:
        if not keep:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
