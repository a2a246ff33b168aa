"""Pass 1 without a spool: linear EXR frames read in place, row block by row block.

When every light is one linear EXR frame (a renderer's light group, a converted capture) and
nothing needs a whole frame — no alignment, no bracket — the frames need not be decoded ahead
and kept: pass 3 reads the rows of each block from the files themselves
(:class:`FrameFiles`, the :class:`~.spool.FrameSpool` interface), each file part's channel
range once per block for all its lights, and normalises them there (placement on the canvas,
the file's primaries, the exposure). So an ingest of EXR frames holds no frame at all, writes no
scratch file (the spool of a 100 × 45 MP set would be 54 GB of float32), decodes every chunk
once where blocks hold whole chunks (a frame whose data window starts on the canvas's 32-row
grid), and decodes block ``k + 1`` while OpenEXR compresses block ``k``
(:class:`~rendspace_photo.io.writer.SpaceWriter`'s thread). Every value is computed as
:func:`.decode.read_light` computes it from the whole frame, so the space file holds the same
values, bit for bit (``tests/ingest/test_inplace.py``). Tiled frames, and parts whose reads in
flight would leave the budget no block of whole steps, take the spool
(:func:`~.pipeline.ingest_to_file` decides from the headers :func:`scan` read).
"""
from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np

from ..errors import ShapeError, warn
from ..io.lazy import CHUNK_ROWS, DECODE_FACTOR, MIN_READ_ROWS
from .decode import Decoded, _unit
from .layers import LayerReader, Placement, layer_placement
from .prepare import Prepared

__all__ = ["readable_in_place", "FrameFiles", "scan", "READ_WORKERS"]

#: Steps of a block read side by side (OpenImageIO releases the GIL while it decodes).
READ_WORKERS = max(1, min(4, os.cpu_count() or 1))


def readable_in_place(prep: Prepared) -> bool:
    """Whether the plan of ``prep`` lets its frames be read in place: every light one EXR frame
    (its layer and canvas known from the headers) and no alignment. A tiled part cannot be read
    by scanlines either: :attr:`FrameFiles.tiled` says so once :func:`scan` has the headers."""
    plan = prep.plan
    if plan.align != "off" and len(plan.lights) > 1:
        return False
    return all(len(li.files) == 1 and (li.name, str(li.files[0])) in prep.exr_refs
               for li in plan.lights)


class FrameFiles:
    """Every light's frame, read from its file by rows: what pass 3 asks of a spool.

    A block is read in chunk-aligned steps (the file's chunk, at least 32 scanlines), each step
    of a file part once for all of its lights, up to ``workers`` steps side by side. A step
    holds :meth:`step_overhead` bytes beside the block, whatever the block's rows: OpenEXR
    decodes a chunk with every channel of the part.

    Parameters
    ----------
    placements : list of Placement
        One per light, in plan order, all on one canvas.
    scales : list of float
        Each frame's exposure normalisation ``E_ref / E`` (1.0: none).
    secs : dict, optional
        Seconds per stage; the reads are added to ``decode``.
    workers : int, optional
        Steps read side by side (default :data:`READ_WORKERS`).
    half : list of bool, optional
        Per light, whether its channels are stored as half. When every light's are, and nothing
        changes a value (no exposure scale, no primaries to convert), blocks are float16: the
        stored values as they are, with no conversion to float32 and back (:attr:`dtype`).
        The caller passes it only when float16 blocks serve (half storage, no ambient to
        subtract).
    """

    in_memory = False

    def __init__(self, placements: list[Placement], scales: list[float], *, secs=None,
                 workers: int = READ_WORKERS, half=None):
        shapes = {pl.shape for pl in placements}
        if len(shapes) != 1:
            raise ShapeError("frames on different canvases cannot be read in place",
                             expected=placements[0].shape, actual=sorted(shapes)[-1])
        self.shape = placements[0].shape
        self.n = len(placements)
        self.placements = placements
        self.scales = [float(s) for s in scales]
        self.secs = secs
        self.workers = max(1, int(workers))
        as_is = half is not None and all(half) and all(
            sc == 1.0 for sc in self.scales) and all(pl.matrix is None for pl in placements)
        #: the blocks' dtype: float16 when the stored half values pass through unchanged
        self.dtype = np.dtype(np.float16 if as_is else np.float32)
        # (file, part) → its lights, the channel range read once for all of them, its step
        groups: dict[tuple[str, int], list[int]] = {}
        for i, pl in enumerate(placements):
            groups.setdefault((pl.path, pl.ref.part), []).append(i)
        self.groups = []
        self._overhead = 0
        W = self.shape[1]
        self.step_rows = 1
        #: a part is stored in tiles: it cannot be read by scanlines (the spool reads it whole)
        self.tiled = any(pl.part.tiled for pl in placements)
        for (path, part), members in groups.items():
            header = placements[members[0]].part
            names = header.channels
            span = sorted({c for i in members for c in placements[i].ref.channels},
                          key=names.index)
            step = max(MIN_READ_ROWS,
                       CHUNK_ROWS.get(header.compression, max(CHUNK_ROWS.values())))
            self.step_rows = max(self.step_rows, step)
            self.groups.append((path, part, members, span, step))
            dw = header.data_window
            w = max(W, dw[2] - dw[0])
            read = names.index(span[-1]) - names.index(span[0]) + 1   # the range OpenEXR gives
            self._overhead = max(self._overhead, step * w * 4 * (
                DECODE_FACTOR * len(names) + read + len(span) + 3 * self.shape[2]))

    def step_overhead(self) -> int:
        """Bytes one step in flight holds beside the block: :data:`~..io.lazy.DECODE_FACTOR` ×
        a chunk of every channel of the widest part, the channel range read as float32 and the
        lights' channels selected from it, and the working-space copies of one light's rows.
        :attr:`step_rows` is the tallest step (a block of fewer rows decodes chunks again)."""
        return self._overhead

    def read_overhead(self) -> int:
        """Bytes a block read holds beside the block: :attr:`workers` steps in flight."""
        return self.workers * self._overhead

    def _step(self, group, a: int, b: int, y0: int, out: np.ndarray) -> None:
        from ..io.exr_parts import read_part_rows

        path, part, members, span, _ = group
        data = read_part_rows(path, part, span, a, b,
                              pixel="half" if self.dtype == np.float16 else "float",
                              window=self.placements[members[0]].data_window)
        for i in members:
            pl = self.placements[i]
            mine = (data if span == list(pl.ref.channels)
                    else data[:, :, [span.index(c) for c in pl.ref.channels]])
            c0, c1 = a - pl.canvas[1], b - pl.canvas[1]          # canvas rows of the step
            view = out[i, c0 - y0:c1 - y0]
            pl.place(pl.to_working(mine), c0, c1, view)
            if self.scales[i] != 1.0:
                np.multiply(view, np.float32(self.scales[i]), out=view)

    def block(self, y0: int, y1: int) -> np.ndarray:
        """Rows ``y0 … y1 − 1`` of every frame, ``(n, y1 − y0, W, C)`` of :attr:`dtype` (a new
        array: pass 3 subtracts in place); values as :func:`.decode.read_light` gives them."""
        t = time.perf_counter()
        out = np.empty((self.n, y1 - y0) + self.shape[1:], self.dtype)
        steps = []
        for g in self.groups:
            pl, step = self.placements[g[2][0]], g[4]
            a, b = pl.file_rows(y0, y1)
            for i in g[2]:                   # canvas rows the part has no data for
                out[i, :max(0, a - pl.canvas[1] - y0)] = 0
                out[i, max(0, b - pl.canvas[1] - y0):] = 0
            if b <= a:
                continue
            base = pl.data_window[1]         # chunks count from the data window's first row
            cuts = [a] + list(range(base + ((a - base) // step + 1) * step, b, step)) + [b]
            steps += [(g, s0, s1) for s0, s1 in zip(cuts[:-1], cuts[1:])]
        if self.workers > 1 and len(steps) > 1:
            with ThreadPoolExecutor(min(self.workers, len(steps)),
                                    thread_name_prefix="rendspace-frames") as pool:
                futures = [pool.submit(self._step, g, s0, s1, y0, out) for g, s0, s1 in steps]
                try:
                    for f in futures:
                        f.result()
                except BaseException:
                    for f in futures:       # a failed step: the others queued need not run
                        f.cancel()
                    raise
        else:
            for g, s0, s1 in steps:
                self._step(g, s0, s1, y0, out)
        if self.secs is not None:
            self.secs["decode"] += time.perf_counter() - t
        return out

    def close(self) -> None:
        """Nothing is held between blocks."""

    def __enter__(self) -> FrameFiles:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def scan(prep: Prepared, *, secs: dict, progress=None, half_blocks: bool = False) -> Decoded:
    """Pass 1 for frames read in place: each light's report from the headers (layer, windows,
    primaries, exposure), and :class:`FrameFiles` as its spool. Reads no pixel.
    ``half_blocks``: float16 blocks serve pass 3 (:class:`FrameFiles`'s ``half``)."""
    plan = prep.plan
    reader = LayerReader()
    placements: list[Placement] = []
    scales: list[float] = []
    entries: list[dict] = []
    files: list[dict] = []
    n = len(plan.lights)
    t = time.perf_counter()
    for k, li in enumerate(plan.lights):
        f = li.files[0]
        pl, info = layer_placement(f, prep.exr_refs[(li.name, str(f))], canvas=prep.canvas,
                                   colour_space=plan.colour_space, reader=reader)
        e = prep.exposures[(li.name, str(f))]
        scale = 1.0 if e is None else prep.ref_exp.value / e.value
        placements.append(pl)
        scales.append(scale)
        files.append({"path": str(f), "kind": "linear", "scale": scale,
                      "exposure": None if e is None else e.to_json(), "clipped_fraction": None,
                      **info})
        entries.append({"name": li.name, "role": li.role, "files": [files[-1]],
                        "clipped_fraction": None})
        if progress is not None:
            progress(k + 1, n, f"{li.name}: {Path(f).name}")
    secs["decode"] += time.perf_counter() - t
    units = sorted({_unit(f, prep.ref_exp) for f in files})
    if len(units) > 1:
        warn("the frames do not share one unit (" + "; ".join(units) + "): weights between "
             "lights of different kinds are relative to different references")
    half = [f["pixel_type"] == "half" for f in files] if half_blocks else None
    return Decoded(FrameFiles(placements, scales, secs=secs, half=half), entries, [0] * n,
                   units)
