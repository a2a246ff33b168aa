"""The Gram matrix kept with a rendering space.

Its code lives below the io layer, in :mod:`rendspace_photo.gram` (the space file stores the
cross-band Gram); these names are kept so that existing imports keep working. Here: the check of
a Gram matrix read lazily with a space against its pixels, on first use (:func:`stored_gram`).
"""
from __future__ import annotations

from ..analysis import basis_stats
from ..gram import (MAX_STORED_UNKNOWNS, attach_gram, band_energy, cross_gram, decode_gram,
                    encode_gram, grams_from_cross, warn_gram_mismatch)

__all__ = ["cross_gram", "grams_from_cross", "band_energy", "encode_gram", "decode_gram",
           "MAX_STORED_UNKNOWNS", "attach_gram", "stored_gram", "warn_gram_mismatch"]


def stored_gram(space, *, energy=None) -> dict | None:
    """The per-mode Gram matrices of a space (``derived['gram']``), checking a Gram matrix read
    lazily from the file against the pixels first: one streamed pass of
    :func:`rendspace_photo.analysis.basis_stats` (or ``energy`` if the caller has it), with the
    warning of an edited file when they differ. None when there is none."""
    pending = space.derived.pop("gram_stored", False)
    if pending is not False and "gram" not in space.derived:
        if energy is None and pending is not None:
            energy = basis_stats(space)["energy"]
        if pending is None or not attach_gram(space, pending, energy=energy):
            warn_gram_mismatch(space.basis.path if hasattr(space.basis, "path") else "space")
    return space.derived.get("gram")

