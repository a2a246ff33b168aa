"""A look relit at full resolution and written to a file: what ``rendspace relight`` does.

One function, so the command line and the mixer's **Export** produce the same file for the same
look (same kernel, same colour-space choice, same writer); :func:`relight_many` writes several
looks of one loaded space, all or none of them.
"""
from __future__ import annotations

import time
from collections.abc import Sequence

__all__ = ["relight_to_file", "relight_many", "LOOK_FIELDS"]

#: The per-look keyword arguments of :func:`relight_to_file` that a job of
#: :func:`relight_many` may carry.
LOOK_FIELDS = ("weights", "only", "exposure", "output_matrix", "output_colour_space")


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


def relight_many(space, jobs: Sequence[dict], *, half: bool = False, display: str = "srgb",
                 force: bool = False, source: str | None = None) -> list[dict]:
    """Relight several looks of one space and write them all, or none.

    Every job's weights are resolved against the space before the first relight (a bad look is
    refused before any work), then each look is relit and written through
    :func:`relight_to_file` inside one :func:`~rendspace_photo.io.atomic.output_group`: the
    files appear together when the last one is complete, and a failure (a non-finite result, a
    full disk) leaves none of them. Memory: one relit image at a time besides the space.

    Parameters
    ----------
    space : RenderingSpace
        Loaded once for all the looks.
    jobs : sequence of dict
        ``{"path": …}`` plus any of :data:`LOOK_FIELDS` (as for :func:`relight_to_file`).
    half, display, force, source : optional
        As for :func:`relight_to_file`, the same for every job.

    Returns
    -------
    list of dict
        The report of each job, in order.

    Raises
    ------
    InputError
        Two jobs writing the same file; unknown job keys.
    WeightError
        A look whose weights do not fit the space (before anything is relit).
    """
    from pathlib import Path

    from ..errors import InputError
    from ..io.atomic import output_group
    from . import resolve_for

    paths = [Path(j["path"]).resolve() for j in jobs]
    if len(set(paths)) != len(paths):
        raise InputError("several looks would write the same output file")
    for j in jobs:
        unknown = sorted(set(j) - {"path", *LOOK_FIELDS})
        if unknown:
            raise InputError(f"unknown relight job key(s) {', '.join(unknown)}")
        resolve_for(space, j.get("weights"), only=j.get("only"),
                    exposure=j.get("exposure", 0.0), output_matrix=j.get("output_matrix"))
    reports = []
    with output_group():
        for j in jobs:
            reports.append(relight_to_file(space, j["path"], half=half, display=display,
                                           force=force, source=source,
                                           **{k: j[k] for k in LOOK_FIELDS if k in j}))
    return reports
