"""Contact sheets: every light alone and every look of a space, labelled, on one image.

A sheet is a **display-encoded preview of linear data**: the tiles are relit linear images
(paper eq. 4), downscaled by area averaging in the linear domain, all at one exposure (by default
the one that puts the 99.5th percentile of the all-lights-on luminance at 0.9, so the tiles
compare), labelled, and the writer applies the display transform (sRGB or Display P3, clipping
reported, no tone mapping). It is for looking at, not for measuring: labels cover the top band
of each tile.
"""
from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from ..colourspaces import luminance_weights
from ..errors import InputError
from .look import Look

__all__ = ["contact_sheet", "auto_exposure", "space_sheet", "TILE_WIDTH"]

#: Default width of a sheet tile [px].
TILE_WIDTH = 320


def _label(tile: np.ndarray, text: str) -> np.ndarray:
    import cv2

    out = tile.copy()
    h = max(14, tile.shape[0] // 14)
    out[:h] *= 0.35
    scale = h / 30.0
    mask = np.zeros(out.shape[:2], np.uint8)  # OpenCV draws text on 8-bit images only
    # Hershey fonts have ASCII glyphs only: other characters are drawn as '?'
    text = text.encode("ascii", "replace").decode("ascii")
    cv2.putText(mask, text, (4, int(h * 0.78)), cv2.FONT_HERSHEY_SIMPLEX, scale, 255,
                max(1, int(round(scale * 1.5))), cv2.LINE_AA)
    a = (mask.astype(np.float32) / 255.0)[:, :, None]
    return out * (1.0 - a) + a  # white text, anti-aliased


def contact_sheet(tiles: list[tuple[str, np.ndarray]], *, columns: int,
                  gap: int = 4) -> np.ndarray:
    """Labelled grid of linear ``(H, W, 3)`` images, linear (encode it for display).

    Parameters
    ----------
    tiles : list of (label, (H, W, 3) ndarray)
        All of one size.
    columns : int
        Tiles per row.
    gap : int, optional
        Black border between tiles [px].

    Returns
    -------
    (rows·H + (rows+1)·gap, columns·W + (columns+1)·gap, 3) ndarray of float32
    """
    H, W, _ = tiles[0][1].shape
    rows = -(-len(tiles) // columns)
    sheet = np.zeros((rows * H + (rows + 1) * gap, columns * W + (columns + 1) * gap, 3),
                     np.float32)
    for i, (name, img) in enumerate(tiles):
        r, c = divmod(i, columns)
        y, x = gap + r * (H + gap), gap + c * (W + gap)
        sheet[y:y + H, x:x + W] = _label(np.asarray(img, np.float32), name)
    return sheet


def auto_exposure(img: np.ndarray, colour_space: str) -> float:
    """Stops that put the 99.5th percentile of luminance at 0.9 (display only, reported)."""
    Y = img.reshape(-1, 3) @ luminance_weights(colour_space)
    p = float(np.percentile(Y, 99.5))
    return float(np.log2(0.9 / p)) if p > 0 else 0.0


def _shrink(img: np.ndarray, width: int) -> np.ndarray:
    """Area-averaged downscale to ``width`` columns (linear light), aspect kept."""
    H, W = img.shape[:2]
    if W <= width:
        return np.ascontiguousarray(img, np.float32)
    import cv2

    h = max(1, int(round(H * width / W)))
    return cv2.resize(np.ascontiguousarray(img, np.float32), (width, h),
                      interpolation=cv2.INTER_AREA)


def space_sheet(space, looks: Sequence[tuple[str, Look]] = (), *, tile_width: int = TILE_WIDTH,
                exposure: float | None = None, columns: int | None = None,
                progress=None) -> tuple[np.ndarray, dict]:
    """The contact sheet of a space: each light alone, then each look.

    Parameters
    ----------
    space : RenderingSpace
        Three bands with known primaries (the sheet is for a display).
    looks : sequence of (name, Look)
        Looks (:class:`~rendspace_photo.relight.look.Look`) to show after the lights; a look
        must keep the space's bands (no output matrix).
    tile_width : int, optional
        Width of a tile [px] (8 … 4096); smaller frames are not enlarged.
    exposure : float, optional
        Display exposure of every tile [stops]; default :func:`auto_exposure` of the image with
        every light at weight 1. A look's own exposure adds to it.
    columns : int, optional
        Tiles per row (default: the number of lights, at least 4, at most 8).
    progress : callable, optional
        ``progress(i, n, label)`` after each tile.

    Returns
    -------
    sheet : (H, W, 3) ndarray of float32
        Linear, exposed; encode it with :func:`rendspace_photo.io.images.write_image`.
    info : dict
        ``exposure`` [stops], ``exposure_source`` (``'auto'`` or ``'given'``), ``tiles`` (labels
        in order), ``tile_size`` ``[w, h]``, ``columns``.

    Raises
    ------
    InputError
        A space without three RGB bands, a look that changes the bands, a bad tile width.
    WeightError
        A look whose weights do not fit the space (checked before any relight).
    """
    from ..colourspaces import is_rgb_space
    from . import relight, resolve_for

    if space.n_bands != 3 or not is_rgb_space(space.colour_space):
        raise InputError(f"a contact sheet is a display preview: a {space.colour_space!r} space "
                         f"({space.n_bands} bands, no display primaries) cannot be shown")
    if isinstance(tile_width, bool) or not isinstance(tile_width, int) \
            or not 8 <= tile_width <= 4096:
        raise InputError(f"tile width must be an integer from 8 to 4096 px, got {tile_width!r}")
    if exposure is not None and not np.isfinite(exposure):
        raise InputError(f"exposure must be a finite number of stops, got {exposure!r}")
    if columns is not None and (isinstance(columns, bool) or not isinstance(columns, int)
                                or columns < 1):
        raise InputError(f"columns must be a positive integer, got {columns!r}")
    for name, look in looks:
        if look.output_matrix is not None:
            raise InputError(f"look {name!r} has an output matrix: a sheet shows looks in the "
                             "space's own bands")
        resolve_for(space, look.weights, only=look.only, exposure=look.exposure)
    source = "given"
    if exposure is None:
        exposure, source = auto_exposure(relight(space), space.colour_space), "auto"
    # (label, weights, only, exposure added to the sheet's [stops]): each light, then each look
    jobs: list[tuple[str, dict | None, Sequence[str] | None, float]]
    jobs = [(f"{n} ({k})", None, [n], 0.0) for n, k in zip(space.names, space.kinds)]
    jobs += [(f"look: {n}", lk.weights, lk.only, lk.exposure) for n, lk in looks]
    tiles = []
    for i, (label, weights, only, extra) in enumerate(jobs):
        img = relight(space, weights, only=only, exposure=exposure + extra)
        tiles.append((label, _shrink(img, tile_width)))
        if progress is not None:
            progress(i + 1, len(jobs), label)
    cols = columns or min(8, max(4, space.n_lights))
    sheet = contact_sheet(tiles, columns=min(cols, len(tiles)))
    h, w = tiles[0][1].shape[:2]
    return sheet, {"exposure": float(exposure), "exposure_source": source,
                   "tiles": [t for t, _ in tiles], "tile_size": [w, h],
                   "columns": min(cols, len(tiles))}
