"""Captures → a rendering space, in passes: plan → decode → align → normalise → write.

Every frame is brought to the same linear, scene-referred units and registered to the same
pixels, because the paper's linear algebra holds only then. One function per stage:

1. **plan** (:func:`.prepare.prepare`) — metadata and exposures of every file, colour space,
   one white balance, the camera response, EXR layers and canvas, sun directions: every
   policy check before a pixel is decoded;
2. **decode** (:func:`.decode.decode`, pass 1) — each light's files decoded (:mod:`.frames`:
   RAW through LibRaw, 8/16-bit through the response, linear EXR/TIFF and renderer layers as read),
   exposure-normalised (``signal · E_ref / E``, ``E = t·ISO/100/N²``, :mod:`.metadata`: 1.0 is
   the sensor's full scale at the reference exposure) and, for a bracket, merged in the linear
   domain (:mod:`.merge`); each finished light goes to a :class:`~.spool.FrameSpool` (memory,
   or a scratch file when the set exceeds the memory budget);
3. **align** (:func:`align`, pass 2) — every light to the reference light on lighting-robust
   images (:mod:`.align`), the reference and one moving frame at a time; only a frame whose
   motion is significant is resampled, in the spool;
4. **normalise** (:func:`subtract_ambient`, in pass 3) — the ambient frame subtracted from every
   light frame, row block by row block, keeping small negative noise and reporting it;
5. **write** (pass 3) — the row blocks of all lights stacked in memory (:func:`ingest`) or
   written straight to the space file with its Gram matrix (:func:`ingest_to_file`,
   :class:`~rendspace_photo.io.writer.SpaceWriter`): peak memory is a few frames plus one block,
   whatever the number of lights (docs/memory.md).

Both functions run the same passes on the same values, so the file :func:`ingest_to_file`
writes under any budget holds exactly what :func:`ingest` followed by ``save_space`` writes.
"""
from __future__ import annotations

import time
from collections.abc import Sequence

import numpy as np

from ..errors import InputError, warn
from ..space import RenderingSpace
from .args import light_name_of, parse_light_args, plan_from_args
from .decode import Decoded, decode
from .manifest import IngestPlan
from .prepare import Prepared, prepare
from .raw import libraw_messages
from .report import ambient_reports, lights_of, provenance, report
from .spool import FrameSpool

__all__ = ["ingest", "ingest_to_file", "ingest_files", "decode", "align", "subtract_ambient",
           "write_plan", "parse_light_args", "plan_from_args", "light_name_of", "STAGES",
           "FRAMES_HELD", "IN_PLACE_BLOCK"]

#: The timed stages of an ingest, in order (``report["seconds"]``): ``stack`` is the in-memory
#: result's pass 3, ``write`` the file's.
STAGES = ("metadata", "decode", "normalise", "merge", "align", "subtract", "stack", "write")
#: Frames (``H·W·C`` float32 each) an ingest holds besides its row blocks, by pass: decoding
#: (the frame, its clip level and LibRaw's 16-bit output) and alignment (the reference, the
#: moving frame, their lighting-robust images, ECC's float copies, the warped frame and its
#: mask: 10.8 frames traced by tracemalloc, tests/ingest/test_stream.py).
FRAMES_HELD = {"decode": 3, "align": 11}
#: Float32 bytes of a block of frames read in place at most: blocks small enough that reading
#: one overlaps OpenEXR compressing the one before, large enough that the per-block costs
#: (opening each file, a thread per step) stay small.
IN_PLACE_BLOCK = 64 << 20

def align(prep: Prepared, dec: Decoded, *, secs: dict, progress=None) -> str:
    """Pass 2: align every light to the reference light, resampling the significant motions
    in the spool; the alignment reports go into ``dec.entries``. Returns the reference."""
    plan = prep.plan
    t = time.perf_counter()
    names = [li.name for li in plan.lights]
    align_ref = plan.reference_name
    if plan.align != "off" and len(names) > 1:
        from ..errors import AlignmentError
        from .align import apply_alignment, estimate_alignment

        align_ref = plan.reference or names[int(np.argmax(dec.lit))]
        assert isinstance(dec.spool, FrameSpool)    # frames read in place are never aligned
        r = names.index(align_ref)
        ref_img = dec.spool.get(r)
        dec.entries[r]["alignment"] = {"reference": True}
        moving = [j for j in range(len(names)) if j != r]
        for k, j in enumerate(moving):
            name = names[j]
            if progress is not None:
                progress(k, len(moving), f"aligning {name} to {align_ref}")
            img = dec.spool.get(j)
            try:
                al = estimate_alignment(ref_img, img, model=plan.align,
                                        skip_below_px=plan.align_threshold_px)
            except AlignmentError as exc:
                raise AlignmentError(f"light {name!r}: alignment to {align_ref!r} failed: "
                                     f"{exc}") from None
            if progress is not None:
                progress(k + 1, len(moving), f"aligned {name}")
            if al.fallback is not None:
                warn(f"light {name!r}: {al.fallback}")
            rep = al.to_json()
            if not al.skipped:
                warped, valid = apply_alignment(img, al)
                dec.spool.put(j, warped)
                rep["invalid_fraction"] = float(1.0 - valid.mean())
                del warped, valid
            del img
            dec.entries[j]["alignment"] = rep
    secs["align"] += time.perf_counter() - t
    return align_ref


def subtract_ambient(block: np.ndarray, plan: IngestPlan, tally: dict) -> None:
    """Stage normalise of pass 3: subtract the ambient light's rows from every light's, in
    place, in a row block ``(N, rows, W, C)`` float32; ``tally`` accumulates per light the
    negative count and the positive and negative energy (float64) for the report."""
    if not plan.subtract_ambient:
        return
    amb = [i for i, li in enumerate(plan.lights) if li.role == "ambient"][0]
    for i, li in enumerate(plan.lights):
        if li.role != "light":
            continue
        img = block[i]
        np.subtract(img, block[amb], out=img)
        neg = img < 0
        t = tally.setdefault(li.name, [0, 0.0, 0.0])
        t[0] += int(np.count_nonzero(neg))
        t[1] += float(np.sum(img, where=~neg, dtype=np.float64))
        t[2] += float(-np.sum(img, where=neg, dtype=np.float64))


def _check_ambient(plan: IngestPlan) -> None:
    ambients = [li.name for li in plan.lights if li.role == "ambient"]
    if plan.subtract_ambient and len(ambients) != 1:
        raise InputError(f"subtracting the ambient needs exactly one ambient frame, got "
                         f"{len(ambients)} ({', '.join(ambients)})")


def _start(plan: IngestPlan, secs: dict) -> Prepared:
    """Validation and the plan stage (timed as ``metadata``)."""
    plan.validate()
    _check_ambient(plan)
    for note in plan.notes:
        warn(note)
    t = time.perf_counter()
    with libraw_messages() as caught:
        prep = prepare(plan)
    for line in dict.fromkeys(caught.lines):
        warn(f"C library message while reading: {line}")
    secs["metadata"] = time.perf_counter() - t
    return prep


def ingest(plan: IngestPlan, *, allow_nonfinite: bool = False,
           progress=None) -> tuple[RenderingSpace, dict]:
    """Run the ingest pipeline of an :class:`IngestPlan` into a space in memory.

    Parameters
    ----------
    plan : IngestPlan
        From :func:`~rendspace_photo.ingest.manifest.load_manifest` or :func:`plan_from_args`.
    allow_nonfinite : bool, optional
        Replace NaN/Inf by 0 (counted) instead of refusing.
    progress : callable, optional
        ``progress(i, n, what)`` after each file (``n`` files), then before (``i`` done) and after
        (``i + 1``) each frame's alignment (``n`` frames to align).

    Returns
    -------
    space : RenderingSpace
        Its basis ``(N, H, W, 3)`` float32 is held in memory (``N·H·W·12`` bytes):
        :func:`ingest_to_file` writes a space of any size within the memory budget.
    report : dict
        Per light: files, exposure used, scale, clipped fraction, merge report, alignment
        (:meth:`.align.Alignment.to_json`: transform, motion and its uncertainty, why it was or
        was not resampled, fallback), negative fraction after ambient subtraction; the
        reference exposure, white balance, response; ``canvas`` (the display window EXR frames
        are placed on, and the frames zero-padded or cropped), ``exr_left_out`` (per EXR file,
        the layers no light uses, with kind and reason), ``notes`` (derived light names);
        ``seconds`` per stage (:data:`STAGES`).

    Raises
    ------
    InputError, FormatError, ShapeError
        Bad manifests and files (see the module doc); every message names the file or light.

    Warns
    -----
    RendspaceWarning
        What the user should know about a usable space: assumptions made (equal exposures, a
        camera-space decode, derived light names), heavy clipping, negative ambient residue,
        alignment fallbacks, messages of the C libraries. Collect them for a report with
        :func:`rendspace_photo.errors.collect_warnings`.
    """
    secs = dict.fromkeys(STAGES, 0.0)
    prep = _start(plan, secs)
    dec = decode(prep, secs=secs, progress=progress)
    with dec.spool:
        align_ref = align(prep, dec, secs=secs, progress=progress)
        t = time.perf_counter()
        assert isinstance(dec.spool, FrameSpool)
        stack = dec.spool.stack               # (N, H, W, C) float32, the frames in place
        tally: dict = {}
        subtract_ambient(stack, prep.plan, tally)
        ambient_reports(prep.plan, dec, tally, stack[0].size)
        secs["subtract"] += time.perf_counter() - t
        t = time.perf_counter()
        space = RenderingSpace(stack, [li.name for li in prep.plan.lights],
                               lights=lights_of(prep, dec), colour_space=prep.plan.colour_space,
                               provenance=provenance(prep, dec),
                               allow_nonfinite=allow_nonfinite)
        secs["stack"] += time.perf_counter() - t
    return space, report(prep, dec, align_ref, secs)


class _ShapeOnly:
    """A stand-in basis of the space being written: its shape, for the metadata's checks."""

    dtype = np.dtype(np.float32)

    def __init__(self, shape):
        self.shape = tuple(shape)

    def read_rows(self, *a, **k):   # pragma: no cover (never read: the space is being written)
        raise RuntimeError("the space is being written")


def write_plan(n: int, shape, *, budget: int, align: bool, storage: str = "half",
               in_place: int | None = None) -> dict:
    """How an ingest of ``n`` frames of ``shape`` ``(H, W, C)`` uses ``budget`` bytes.

    Parameters
    ----------
    in_place : int, optional
        The frames are read in place (:mod:`.inplace`): no frame is held, and a block read
        holds this many bytes beside the block (:meth:`.inplace.FrameFiles.read_overhead`).

    Returns
    -------
    dict
        ``frame_bytes``; ``held`` (bytes held besides the row blocks: :data:`FRAMES_HELD`
        frames of the largest pass, or the in-place read's overhead, and OpenEXR's line
        buffers); ``exr_threads`` (OpenEXR's compression threads: as many as the budget
        affords, up to one per core); ``spool`` (``'in place'`` for frames read from their
        files, ``'memory'`` when every frame fits beside them in half the budget, else
        ``'file'``); ``rows`` (rows per block of pass 3: whole 32-row PIZ chunks when they
        fit; in place at most :data:`IN_PLACE_BLOCK` bytes of float32, so that reading a block
        overlaps compressing the one before); ``row_bytes`` (a one-row block: the stacked
        float32 rows, their finiteness mask, their interleaved half copy and the previous
        block's, in flight).
    """
    from ..blocks import PIZ_ROWS
    from ..budget import require
    from ..io.writer import EXR_THREADS, exr_buffer_bytes

    H, W, C = shape
    frame = H * W * C * 4
    if in_place is not None:
        held, in_memory = int(in_place), False
    else:
        held = frame * max(FRAMES_HELD["decode"], FRAMES_HELD["align"] if align else 0)
        in_memory = held + n * frame <= budget // 2
        if in_memory:
            held += n * frame
    # per value of a block: the stacked float32 rows, the finiteness mask, the interleaved
    # half copy and the previous block's, still being compressed
    row = n * W * C * (4 + 1 + 2 + 2)
    # OpenEXR's line buffers: as many compression threads as the budget affords (read in
    # place, beside a block of one whole 32-row step: fewer rows would decode chunks again)
    chunk = PIZ_ROWS * W * n * C * (2 if storage == "half" else 4)
    threads = EXR_THREADS
    least = row * (min(H, PIZ_ROWS) if in_place is not None else 1)
    while threads > 0 and held + exr_buffer_bytes(threads, chunk) + least > budget:
        threads -= 1
    held += exr_buffer_bytes(threads, chunk)
    advice = "ingest at half size (a quarter of the pixels)" + (
        f", or without alignment (it holds {FRAMES_HELD['align']} frames)" if align else "")
    if in_place is not None:     # no frame is held: what grows is every light's row
        advice = "ingest fewer lights into one space"
    left = require(f"ingest of {n} frames × {W}×{H}", held, row, budget=budget,
                   held_name="the frames held" if in_place is None else
                   "the reads in flight and OpenEXR's buffers", advice=advice)
    rows = max(1, left // row)
    if in_place is not None:
        rows = min(rows, max(PIZ_ROWS, IN_PLACE_BLOCK // (n * W * C * 4)))
    rows = H if rows >= H else (rows // PIZ_ROWS * PIZ_ROWS if rows >= PIZ_ROWS else rows)
    spool = "in place" if in_place is not None else "memory" if in_memory else "file"
    return {"frame_bytes": frame, "held": held, "spool": spool,
            "rows": rows, "row_bytes": row, "exr_threads": threads}


def ingest_to_file(plan: IngestPlan, path, *, storage: str = "half", force: bool = False,
                   allow_nonfinite: bool = False, progress=None, scratch=None,
                   in_place: bool | None = None,
                   compression: str = "piz") -> tuple[RenderingSpace, dict]:
    """Run the ingest pipeline of ``plan`` straight into the space file ``path``, within the
    memory budget (:mod:`rendspace_photo.budget`).

    The passes of :func:`ingest`, with the frames waiting in a scratch file when they do not
    fit the budget and pass 3 writing row blocks through
    :class:`~rendspace_photo.io.writer.SpaceWriter` (the Gram matrix accumulated on the way):
    peak memory is :data:`FRAMES_HELD` frames plus one block, whatever the number of frames.
    The file is the one ``save_space(ingest(plan)[0], path)`` writes, bit for bit.

    Parameters
    ----------
    plan : IngestPlan
    path : path-like
        The space file (``.exr``); checked before any work, written atomically (nothing is
        left on a failure).
    storage : {'half', 'float'}, optional
    force : bool, optional
        Replace an existing file.
    allow_nonfinite, progress
        As for :func:`ingest`.
    scratch : path-like, optional
        Directory of the scratch file (default: the output's directory, which must hold the
        space anyway; the scratch holds ``N·H·W·12`` bytes, and is deleted at the end).
    in_place : bool, optional
        Read the frames from their files block by block (:mod:`.inplace`: no frame held, no
        scratch file, the decode overlapping the write). Default: whenever the plan allows it
        (every light one EXR frame, no alignment); False: through the spool; True: refuse a plan
        that does not allow it.
    compression : str, optional
        The space file's lossless compression (:data:`~rendspace_photo.io.writer.COMPRESSIONS`):
        ``'piz'`` (default: the smallest file every OpenEXR reads), ``'zstd'`` (OpenEXR 3.5 or
        later only; reads about twice as fast as PIZ), ``'rle'`` or ``'none'`` (the fastest to
        write, 1.4–2× the file), ``'zip'``, ``'zips'``. Measured in docs/benchmarks.md.

    Returns
    -------
    space : RenderingSpace
        The written file, opened lazily (:func:`~rendspace_photo.io.store.load_space`).
    report : dict
        As :func:`ingest`'s, plus ``write`` (:meth:`SpaceWriter.report`: bytes, half error,
        NaN/Inf replaced) and ``memory`` (:func:`write_plan`).

    Raises
    ------
    InputError
        Besides :func:`ingest`'s: the frames cannot fit the budget (said before the write,
        with what would fit), or the output exists without ``force``.
    """
    from ..budget import current_budget
    from ..io.atomic import check_output
    from ..io.store import gram_fits, header, load_space
    from ..io.writer import STORAGES, SpaceWriter, check_compression

    if storage not in STORAGES:
        raise InputError(f"unknown storage {storage!r}; valid: {', '.join(STORAGES)}")
    check_compression(compression)
    out = check_output(path, force=force)
    if out.suffix.lower() != ".exr":
        raise InputError(f"a rendering space is stored as .exr, got {str(out)!r}")
    budget = current_budget()
    secs = dict.fromkeys(STAGES, 0.0)
    prep = _start(plan, secs)
    plan = prep.plan
    n = len(plan.lights)
    from .inplace import FrameFiles, readable_in_place, scan

    direct = readable_in_place(prep)
    if in_place and not direct:
        raise InputError("frames can be read in place only when every light is one EXR frame "
                         "and alignment is off")
    direct = direct and in_place is not False
    hint = _shape_hint(prep)
    mem = None
    if direct:
        dec = scan(prep, secs=secs, half_blocks=storage == "half" and not plan.subtract_ambient)
        assert isinstance(dec.spool, FrameFiles)
        if dec.spool.tiled and in_place:
            raise InputError("frames can be read in place only by scanlines: a frame is tiled")
        if not dec.spool.tiled:
            try:
                mem = write_plan(n, dec.spool.shape, budget=budget, align=False,
                                 storage=storage, in_place=dec.spool.read_overhead())
            except InputError:
                if in_place:
                    raise
        # a tiled part, or one of many channels or tall chunks, which can need more than the
        # spool: blocks must hold whole steps, else the spool (a few frames) is the better way
        if not in_place and (mem is None or mem["rows"] < min(dec.spool.shape[0],
                                                              dec.spool.step_rows)):
            direct, mem = False, None
        elif progress is not None:
            for k, li in enumerate(plan.lights):
                progress(k + 1, n, f"{li.name}: headers read (its frame is read in place)")
    if not direct:
        if hint is not None:     # refuse before decoding when even the frames cannot fit
            mem = write_plan(n, hint, budget=budget, align=plan.align != "off",
                             storage=storage)
        directory = scratch if scratch is not None else (out.parent if str(out.parent)
                                                         else ".")
        dec = decode(prep, secs=secs, progress=progress,
                     spool_dir=None if mem is not None and mem["spool"] == "memory"
                     else directory)
    with dec.spool:
        H, W, C = dec.spool.shape
        if not direct:           # from the decoded size (read in place: planned above)
            mem = write_plan(n, (H, W, C), budget=budget, align=plan.align != "off",
                             storage=storage)
        assert mem is not None
        align_ref = align(prep, dec, secs=secs, progress=progress)
        names = [li.name for li in plan.lights]
        shell = RenderingSpace(_ShapeOnly((n, H, W, C)), names, lights=lights_of(prep, dec),
                               colour_space=plan.colour_space,
                               provenance=provenance(prep, dec))
        tally: dict = {}
        rows = mem["rows"]
        with SpaceWriter(out, meta=header(shell, storage), shape=(n, H, W, C), storage=storage,
                         force=force, gram=gram_fits(n * C, budget=budget),
                         allow_nonfinite=allow_nonfinite, threads=mem["exr_threads"],
                         compression=compression) as writer:
            for y0 in range(0, H, rows):
                y1 = min(H, y0 + rows)
                t = time.perf_counter()
                block = dec.spool.block(y0, y1)
                if direct:                  # the frames' reads are timed as the decode
                    t = time.perf_counter()
                subtract_ambient(block, plan, tally)
                secs["subtract"] += time.perf_counter() - t
                t = time.perf_counter()
                writer.write(block)
                del block
                secs["write"] += time.perf_counter() - t
        ambient_reports(plan, dec, tally, H * W * C)
    rep = report(prep, dec, align_ref, secs)
    rep["write"] = writer.report()
    rep["memory"] = {**(mem or {}), "budget": budget}
    if isinstance(dec.spool, FrameFiles):
        rep["memory"]["read_as"] = str(dec.spool.dtype)
    return load_space(out, allow_nonfinite=allow_nonfinite), rep


def _shape_hint(prep: Prepared):
    """``(H, W, 3)`` of the frames from the headers (the EXR canvas, LibRaw's output size of
    a RAW frame), or None when only a decode tells (8/16-bit files)."""
    from .raw import is_raw

    if prep.canvas is not None:
        x0, y0, x1, y1 = prep.canvas
        return (y1 - y0, x1 - x0, 3)
    for (_, path), meta in prep.metas.items():
        if is_raw(path) and meta.get("size"):
            w, h = meta["size"]
            return (h // 2, w // 2, 3) if prep.plan.half_size else (h, w, 3)
    return None


def ingest_files(items: Sequence[tuple[str, str]], *, ambient: Sequence[str] = (),
                 suns=None, colour_space: str = "linear-srgb", allow_nonfinite: bool = False,
                 progress=None) -> RenderingSpace:
    """One frame per light, no alignment or subtraction: ``(name, path)`` pairs → a space.

    The simple form of :func:`ingest` for files that are already one linear frame per light.
    """
    args = [f"{n}={p}" for n, p in items]
    names = [n for n, _ in items]
    dups = sorted({n for n in names if names.count(n) > 1})
    if dups:
        raise InputError(f"duplicate light name(s) {', '.join(dups)}: name files with NAME=FILE")
    plan = plan_from_args(args, ambient=ambient, suns=suns, colour_space=colour_space)
    return ingest(plan, allow_nonfinite=allow_nonfinite, progress=progress)[0]
