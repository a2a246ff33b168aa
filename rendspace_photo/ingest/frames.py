"""One capture file → a linear frame in the working space, with its clip level.

The decode stage of :func:`rendspace_photo.ingest.ingest`, one file at a time: RAW through
:mod:`.raw` (LibRaw decodes run a few frames ahead in threads, :class:`RawPrefetch`), 8/16-bit
files through a camera response or the sRGB EOTF (:mod:`.response`), linear EXR/TIFF as read, a
light-group layer of a multi-layer EXR (:mod:`.layers`).
"""
from __future__ import annotations

import os
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import FormatError, InputError
from ..io.images import read_codes
from .manifest import IngestPlan, LightPlan
from .raw import LibRawOutput, is_raw, libraw_decode, to_working
from .transfer import decode_codes

__all__ = ["Frame", "RawPrefetch", "decode_frame", "is_display", "DISPLAY_CLIP"]

#: 8/16-bit pixels at or above this fraction of the top code count as clipped.
DISPLAY_CLIP = 0.985


@dataclass
class Frame:
    image: np.ndarray                 # (H, W, 3) float32 linear, working space, not normalised
    level: np.ndarray | None          # (H, W) fraction of full scale (None: unknown, float file)
    clipped: np.ndarray | None        # (H, W) bool
    kind: str                         # raw | display | linear
    info: dict


def is_display(path) -> bool:
    ext = Path(path).suffix.lower()
    if ext in (".png", ".jpg", ".jpeg"):
        return True
    if ext in (".tif", ".tiff"):
        from ..io.oiio_files import open_input

        inp = open_input(Path(path))
        try:
            return str(inp.spec().format) in ("uint8", "uint16")
        finally:
            inp.close()
    return False


def _srgb_to(colour_space: str, img: np.ndarray) -> np.ndarray:
    if colour_space == "camera":
        raise InputError("colour space 'camera' needs RAW files: 8-bit files are in sRGB primaries")
    from ..colourspaces import srgb_image_to

    return srgb_image_to(img, colour_space)


class RawPrefetch:
    """LibRaw decodes of the plan's RAW files in plan order, a few frames ahead in threads.

    LibRaw releases the GIL while it demosaics, so on k cores about k frames decode at once;
    at most ``workers + 1`` decoded 16-bit frames wait at a time.
    """

    def __init__(self, plan: IngestPlan, white_balance):
        self.jobs = [(li.name, str(f)) for li in plan.lights if li.layer is None
                     for f in li.files if is_raw(f)]
        self.half_size = plan.half_size
        self.white_balance = white_balance
        self.workers = max(1, min(4, os.cpu_count() or 1))
        self.pool = None
        self.pending: dict = {}
        self.next_job = 0

    def __enter__(self):
        if len(self.jobs) > 1 and self.workers > 1:
            self.pool = ThreadPoolExecutor(self.workers, thread_name_prefix="libraw")
            self._fill()
        return self

    def _fill(self):
        while self.next_job < len(self.jobs) and len(self.pending) <= self.workers:
            key = self.jobs[self.next_job]
            self.next_job += 1
            self.pending[key] = self.pool.submit(libraw_decode, key[1],
                                                 white_balance=self.white_balance,
                                                 half_size=self.half_size)

    def get(self, name: str, path) -> LibRawOutput:
        if self.pool is None:
            return libraw_decode(path, white_balance=self.white_balance,
                                 half_size=self.half_size)
        fut = self.pending.pop((name, str(path)), None)
        if fut is None:
            raise RuntimeError(f"RAW prefetch out of order at {name!r}: {str(path)!r}")
        out = fut.result()
        self._fill()
        return out

    def __exit__(self, *exc):
        if self.pool is not None:
            self.pool.shutdown(wait=True, cancel_futures=True)
        return False


def decode_frame(light: LightPlan, path: Path, *, plan: IngestPlan, wb, response,
                 prefetch: RawPrefetch, exr=None, canvas=None, exr_reader=None) -> Frame:
    """Decode one file of a light; ``exr`` is the :class:`~.layers.LayerRef` of an EXR frame
    (a light-group layer, or a single-frame file's beauty), placed on ``canvas`` and read
    through ``exr_reader`` (a :class:`~.layers.LayerReader`)."""
    if exr is not None:
        from .layers import read_layer

        img, info = read_layer(path, exr, canvas=canvas, colour_space=plan.colour_space,
                               reader=exr_reader)
        return Frame(img, None, None, "linear", info)
    if is_raw(path):
        f = to_working(prefetch.get(light.name, path), colour_space=plan.colour_space,
                       camera_matrix=plan.camera_matrix)
        lvl = np.where(f.clipped, np.float32(1.0), f.level)
        return Frame(f.image, lvl, f.clipped, "raw", {"format": "raw", "decode": f.meta})
    if is_display(path):
        codes, top, info = read_codes(path)
        img, info["decoded"] = decode_codes(codes, top, response)
        level = codes.max(axis=2).astype(np.float32) / top
        clipped = level >= DISPLAY_CLIP
        return Frame(_srgb_to(plan.colour_space, np.asarray(img, np.float32)), level, clipped,
                      "display", info)
    from ..io.images import read_linear

    img, info = read_linear(path)
    if img.shape[2] != 3:
        raise FormatError(f"{str(path)!r} has {img.shape[2]} band(s); RGB frames are needed")
    return Frame(img, None, None, "linear", {k: info[k] for k in ("format", "pixel_type")})
