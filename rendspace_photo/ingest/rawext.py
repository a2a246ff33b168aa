"""Which files are camera RAW files, by extension: without importing the decoder (rawpy, numba)
of :mod:`.raw`, so that a command can sort its inputs before it knows it needs one."""
from __future__ import annotations

from pathlib import Path

__all__ = ["RAW_EXTENSIONS", "is_raw"]

#: File extensions decoded through rawpy.
RAW_EXTENSIONS = (".dng", ".cr2", ".cr3", ".nef", ".nrw", ".arw", ".srf", ".sr2", ".raf", ".orf",
                  ".rw2", ".pef", ".srw", ".x3f", ".3fr", ".iiq", ".rwl", ".erf", ".mrw", ".kdc")


def is_raw(path) -> bool:
    """Whether ``path`` is decoded as a camera RAW (by extension)."""
    return Path(path).suffix.lower() in RAW_EXTENSIONS
