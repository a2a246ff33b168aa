"""The Gram matrix kept with a rendering space — moved to :mod:`rendspace_photo.gram`.

The space file stores the cross-band Gram (:mod:`rendspace_photo.io.store`), so its code lives
below the io layer now; these names are kept so that existing imports keep working.
"""
from ..gram import (MAX_STORED_UNKNOWNS, attach_gram, band_energy, cross_gram, decode_gram,
                    encode_gram, grams_from_cross)

__all__ = ["cross_gram", "grams_from_cross", "band_energy", "encode_gram", "decode_gram",
           "MAX_STORED_UNKNOWNS", "attach_gram"]
