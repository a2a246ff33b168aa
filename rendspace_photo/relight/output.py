"""A look relit at full resolution and written to a file: what ``rendspace relight`` does.

One function, so the command line and the mixer's **Export** produce the same file for the same
look (same kernel, same colour-space choice, same writer).
"""
from __future__ import annotations

import time

__all__ = ["relight_to_file"]


def relight_to_file(space, path, *, weights=None, only=None, exposure: float = 0.0,
                    output_matrix=None, output_colour_space: str | None = None,
                    half: bool = False, display: str = "srgb", force: bool = False,
                    source: str | None = None) -> dict:
    """Relight ``space`` (paper eq. 4) and write the image atomically to ``path``.

    Parameters
    ----------
    space : RenderingSpace
    path : path-like
        ``.exr`` (linear float32, or half with ``half``), ``.png``/``.jpg`` (8-bit) or ``.tif``
        (16-bit), display-referred through ``display``.
    weights, only, exposure, output_matrix : optional
        As for :func:`rendspace_photo.relight` (a look file's fields).
    output_colour_space : str, optional
        Colour space of the output when ``output_matrix`` changes the bands.
    half, display, force : optional
        As for :func:`rendspace_photo.io.images.write_image`.
    source : str, optional
        Recorded in the file header as ``rendspace/source``.

    Returns
    -------
    dict
        The writer's report with ``relight_seconds``, ``exposure`` and ``colour_space``.

    Raises
    ------
    WeightError
        Weights (with the exposure) beyond float32 are refused before the relight.
    NonFiniteError
        If the image holds NaN/Inf anyway (the writer refuses it; nothing is written).
    """
    from ..io.images import write_image
    from . import relight

    t0 = time.perf_counter()
    image = relight(space, weights, only=only, exposure=exposure, output_matrix=output_matrix)
    seconds = time.perf_counter() - t0
    same_bands = image.shape[2] == space.n_bands and output_matrix is None
    out_cs = output_colour_space or (space.colour_space if same_bands else None)
    rep = write_image(path, image, colour_space=out_cs, bands=space.bands if same_bands else None,
                      half=half, display=display, force=force,
                      metadata={"rendspace/source": str(source)} if source else None)
    rep.update({"relight_seconds": seconds, "exposure": float(exposure), "colour_space": out_cs})
    return rep
