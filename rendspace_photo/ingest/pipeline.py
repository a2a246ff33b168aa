"""Captures → a rendering space, in passes: plan → decode → align → normalise → write.

Every frame is brought to the same linear, scene-referred units and registered to the same
pixels, because the paper's linear algebra holds only then. One function per stage:

1. **plan** (:func:`.prepare.prepare`) — metadata and exposures of every file, colour space,
   one white balance, the camera response, EXR layers and canvas, sun directions: every
   policy check before a pixel is decoded;
2. **decode** (:func:`decode`, pass 1) — each light's files decoded (:mod:`.frames`: RAW through
   LibRaw, 8/16-bit through the response, linear EXR/TIFF and renderer layers as read),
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
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..errors import InputError, ShapeError, warn
from ..space import LightInfo, RenderingSpace
from .args import light_name_of, parse_light_args, plan_from_args
from .frames import RawPrefetch, decode_frame
from .manifest import IngestPlan, LightPlan
from .prepare import Prepared, exr_left_out, prepare
from .raw import libraw_messages
from .spool import FrameSpool
from .transfer import Transfer

__all__ = ["ingest", "ingest_to_file", "ingest_files", "decode", "align", "subtract_ambient",
           "parse_light_args", "plan_from_args", "light_name_of", "STAGES", "FRAMES_HELD"]

#: The timed stages of an ingest, in order (``report["seconds"]``): ``stack`` is the in-memory
#: result's pass 3, ``write`` the file's.
STAGES = ("metadata", "decode", "normalise", "merge", "align", "subtract", "stack", "write")
#: Frames (``H·W·C`` float32 each) an ingest holds besides its row blocks, by pass: decoding
#: (the frame, its clip level and LibRaw's 16-bit output) and alignment (the reference, the
#: moving frame, their lighting-robust images, ECC's float copies, the warped frame and its
#: mask: 10.8 frames traced by tracemalloc, tests/ingest/test_stream.py).
FRAMES_HELD = {"decode": 3, "align": 11}


@dataclass
class Decoded:
    """The result of pass 1: the frames (in plan order) and their reports."""

    spool: FrameSpool
    entries: list[dict]             # per light: files, exposure, clipping, merge report
    lit: list[int]                  # per light: pixels lit (the default alignment reference)
    units: list[str]                # what 1.0 means, per kind of frame


def _read_light(li: LightPlan, *, plan: IngestPlan, wb, response, prefetch, exposures, ref_exp,
                first: dict, secs: dict, tick, exr_refs=None, canvas=None,
                exr_reader=None) -> tuple[np.ndarray, dict]:
    """Decode, normalise and (for a bracket) merge the files of one light → image, report."""
    frames, levels, exps, infos = [], [], [], []
    for f in li.files:
        t = time.perf_counter()
        fr = decode_frame(li, f, plan=plan, wb=wb, response=response, prefetch=prefetch,
                          exr=(exr_refs or {}).get((li.name, str(f))), canvas=canvas,
                          exr_reader=exr_reader)
        secs["decode"] += time.perf_counter() - t
        t = time.perf_counter()
        if not first:
            first.update(shape=fr.image.shape, path=f)
        elif fr.image.shape != first["shape"]:
            raise ShapeError(f"{str(f)!r} decodes to a different size than "
                             f"{str(first['path'])!r}", expected=first["shape"],
                             actual=fr.image.shape)
        e = exposures[(li.name, str(f))]
        scale = 1.0 if e is None else ref_exp.value / e.value
        img = fr.image if scale == 1.0 else fr.image * np.float32(scale)
        secs["normalise"] += time.perf_counter() - t
        frames.append(img)
        levels.append(fr.level)
        exps.append(e)
        infos.append({"path": str(f), "kind": fr.kind, "scale": scale,
                      "exposure": None if e is None else e.to_json(),
                      "clipped_fraction": (None if fr.clipped is None
                                           else float(fr.clipped.mean())), **fr.info})
        tick(f"{li.name}: {Path(f).name}")
    t = time.perf_counter()
    entry: dict = {"name": li.name, "role": li.role, "files": infos}
    if len(frames) > 1:
        if any(lv is None for lv in levels):
            raise InputError(f"light {li.name!r}: a bracket needs RAW or 8/16-bit frames "
                             "(linear float files carry no clipping level)")
        if plan.flicker:
            from .merge import flicker_gains

            gains = flicker_gains(frames, levels)
            frames = [f * np.float32(g) for f, g in zip(frames, gains)]
            entry["flicker_gains"] = gains
        from .merge import merge_bracket

        merged, mrep = merge_bracket(frames, levels, [e.value for e in exps])
        entry["merge"] = mrep.to_json()
        clipped = entry["merge"].get("unrecovered_fraction")
        image = merged
    else:
        image = frames[0]
        clipped = infos[0]["clipped_fraction"]
    entry["clipped_fraction"] = clipped
    if clipped is not None and clipped > 0.01:
        warn(f"light {li.name!r}: {100 * clipped:.1f}% of pixels are clipped"
             + ("" if len(frames) > 1 else "; bracket it with a shorter exposure"))
    secs["merge"] += time.perf_counter() - t
    return image, entry


def _canvas_report(canvas, entries) -> dict | None:
    """Where EXR frames were placed: the canvas and the frames padded with zeros or cropped."""
    if canvas is None:
        return None
    moved = [{"light": e["name"], "path": f["path"], **f["window"]}
             for e in entries for f in e["files"] if "window" in f]
    return {"window": list(canvas), "width": canvas[2] - canvas[0],
            "height": canvas[3] - canvas[1],
            "rule": "the frames' display window; data windows placed on it, zero-padded",
            "placed": moved}


def _unit(info: dict, ref_exp) -> str:
    """What 1.0 means for a frame of this kind, after exposure normalisation."""
    at = " at the reference exposure" if ref_exp is not None and info.get("exposure") else ""
    if info["kind"] == "raw":
        return "1.0 = sensor full scale" + at
    if info["kind"] == "display":
        decoded = str(info.get("decoded", ""))
        if decoded.startswith("response"):
            return "1.0 = code 128 through the camera response" + at
        if decoded == "linear":
            return "1.0 = the top code (linear codes)" + at
        return f"1.0 = display white through the {decoded}" + at
    return "as read (linear file)" + at

def _lit(img: np.ndarray) -> int:
    """Pixels lit by a light: the default alignment reference is the light that lights the
    largest part of the frame (a spot that lights a fifth of it constrains rotation poorly)."""
    lum = img[..., 0] + img[..., 1] + img[..., 2]     # 3× the mean: the count is the same
    top = np.percentile(lum, 99.5)
    return int(np.count_nonzero(lum > 0.05 * top)) if top > 0 else 0


def decode(prep: Prepared, *, secs: dict, progress=None, spool_dir=None) -> Decoded:
    """Pass 1: decode, normalise and merge every light, in plan order, into a spool.

    Parameters
    ----------
    prep : Prepared
        From :func:`.prepare.prepare`.
    secs : dict
        Seconds per stage, added to.
    progress : callable, optional
        ``progress(i, n, what)`` after each of the ``n`` files.
    spool_dir : path-like, optional
        Directory of the scratch file the frames wait in; None keeps them in memory.
    """
    plan = prep.plan
    n_files = sum(len(li.files) for li in plan.lights)
    done = [0]

    def tick(what):
        done[0] += 1
        if progress is not None:
            progress(done[0], n_files, what)

    from .layers import LayerReader

    spool: FrameSpool | None = None
    entries, lit = [], []
    need_lit = plan.align != "off" and plan.reference is None and len(plan.lights) > 1
    first: dict = {}
    try:
        with libraw_messages() as caught:
            exr_reader = LayerReader((k[1], r) for k, r in prep.exr_refs.items())
            with RawPrefetch(plan, prep.wb) as prefetch:
                for i, li in enumerate(plan.lights):
                    image, entry = _read_light(li, plan=plan, wb=prep.wb, response=prep.response,
                                               prefetch=prefetch, exposures=prep.exposures,
                                               ref_exp=prep.ref_exp, first=first, secs=secs,
                                               tick=tick, exr_refs=prep.exr_refs,
                                               canvas=prep.canvas, exr_reader=exr_reader)
                    if spool is None:
                        spool = FrameSpool(len(plan.lights), image.shape, directory=spool_dir)
                    lit.append(_lit(image) if need_lit else 0)
                    spool.put(i, image)
                    del image
                    entries.append(entry)
    except BaseException:
        if spool is not None:
            spool.close()
        raise
    for line in dict.fromkeys(caught.lines):
        warn(f"C library message while reading: {line}")
    units = sorted({_unit(f, prep.ref_exp) for e in entries for f in e["files"]})
    if len(units) > 1:
        warn("the frames do not share one unit (" + "; ".join(units) + "): weights between "
             "lights of different kinds are relative to different references")
    assert spool is not None                 # a plan has at least one light
    return Decoded(spool, entries, lit, units)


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


def _ambient_reports(plan: IngestPlan, dec: Decoded, tally: dict, values: int) -> None:
    """The ambient subtraction's report per light; ``values`` per frame (``H·W·C``)."""
    amb = [li.name for li in plan.lights if li.role == "ambient"]
    for e in dec.entries:
        if e["name"] in tally:
            count, pos, neg = tally[e["name"]]
            e["ambient_subtracted"] = {"ambient": amb[0], "negative_fraction": count / values,
                                       "negative_energy_ratio": neg / pos if pos > 0 else None}


def _check_ambient(plan: IngestPlan) -> None:
    ambients = [li.name for li in plan.lights if li.role == "ambient"]
    if plan.subtract_ambient and len(ambients) != 1:
        raise InputError(f"subtracting the ambient needs exactly one ambient frame, got "
                         f"{len(ambients)} ({', '.join(ambients)})")


def _lights(prep: Prepared, dec: Decoded) -> list[LightInfo]:
    """Per light: its kind, sun direction and time, source files, sky patch."""
    plan = prep.plan
    patch_extra = None
    if plan.sky_patches is not None:
        from ..daylight.coefficients import patch_lights

        patch_extra = [pl.extra for pl in patch_lights(plan.sky_patches)[1]]
    lights = []
    for i, (li, entry) in enumerate(zip(plan.lights, dec.entries)):
        extra = {"files": [f["path"] for f in entry["files"]]}
        if patch_extra is not None:
            extra.update(patch_extra[i])
        if li.role == "sun":
            direction, when, source = prep.suns[li.name]
            entry["sun"] = {"direction": list(direction), "time": when, "source": source}
            lights.append(LightInfo(kind="sun", direction=direction, time=when, extra=extra))
        else:
            lights.append(LightInfo(kind=li.role, extra=extra))
    return lights


def _provenance(prep: Prepared, dec: Decoded) -> dict:
    plan, wb, response, ref_exp = prep.plan, prep.wb, prep.response, prep.ref_exp
    units = dec.units
    return {
        "ingest": plan.source,
        "reference": plan.reference_name,
        "reference_exposure": None if ref_exp is None else ref_exp.to_json(),
        "scale": units[0] if len(units) == 1 else units,
        "white_balance": None if wb is None else {"multipliers": wb.tolist(),
                                                  "source": prep.wb_source},
        "response": prep.response_source,
        "response_curve": (None if response is None or isinstance(response, Transfer)
                           else response.to_json()),
        **({"response_transfer": response.to_json()} if isinstance(response, Transfer) else {}),
        "camera_matrix": (None if plan.camera_matrix is None
                          else np.asarray(plan.camera_matrix, float).tolist()),
        "align": plan.align, "subtract_ambient": plan.subtract_ambient,
        "half_size": plan.half_size,
        **({"site": dict(plan.site)} if plan.site else {}),
        "files": [{"name": e["name"], **{k: v for k, v in f.items() if k in
                                         ("path", "format", "pixel_type", "scale", "layer",
                                         "part")}}
                  for e in dec.entries for f in e["files"]],
    }


def _report(prep: Prepared, dec: Decoded, align_ref: str, secs: dict) -> dict:
    plan = prep.plan
    return {"lights": dec.entries, "reference": plan.reference_name,
            "derived_names": dict(plan.derived_names),
            "alignment_reference": None if plan.align == "off" else align_ref,
            "reference_exposure": (None if prep.ref_exp is None else prep.ref_exp.to_json()),
            "white_balance": (None if prep.wb is None else {"multipliers": prep.wb.tolist(),
                                                            "source": prep.wb_source}),
            "response": prep.response_source,
            "canvas": _canvas_report(prep.canvas, dec.entries), "notes": list(plan.notes),
            "exr_left_out": exr_left_out(prep.exr_refs),
            "seconds": secs}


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
        stack = dec.spool.stack               # (N, H, W, C) float32, the frames in place
        tally: dict = {}
        subtract_ambient(stack, prep.plan, tally)
        _ambient_reports(prep.plan, dec, tally, stack[0].size)
        secs["subtract"] += time.perf_counter() - t
        t = time.perf_counter()
        space = RenderingSpace(stack, [li.name for li in prep.plan.lights],
                               lights=_lights(prep, dec), colour_space=prep.plan.colour_space,
                               provenance=_provenance(prep, dec),
                               allow_nonfinite=allow_nonfinite)
        secs["stack"] += time.perf_counter() - t
    return space, _report(prep, dec, align_ref, secs)


class _ShapeOnly:
    """A stand-in basis of the space being written: its shape, for the metadata's checks."""

    dtype = np.dtype(np.float32)

    def __init__(self, shape):
        self.shape = tuple(shape)

    def read_rows(self, *a, **k):   # pragma: no cover (never read: the space is being written)
        raise RuntimeError("the space is being written")


def write_plan(n: int, shape, *, budget: int, align: bool, storage: str = "half") -> dict:
    """How an ingest of ``n`` frames of ``shape`` ``(H, W, C)`` uses ``budget`` bytes.

    Returns
    -------
    dict
        ``frame_bytes``; ``held`` (bytes held besides the row blocks: :data:`FRAMES_HELD`
        frames of the largest pass, OpenEXR's line buffers); ``exr_threads`` (OpenEXR's
        compression threads: as many as the budget affords, up to one per core); ``spool``
        (``'memory'`` when every frame fits beside them in half the budget, else ``'file'``);
        ``rows`` (rows per block of pass 3: whole
        32-row PIZ chunks when they fit); ``row_bytes`` (a one-row block: the stacked float32
        rows, their finiteness mask, their interleaved half copy and the previous block's, in
        flight).
    """
    from ..blocks import PIZ_ROWS
    from ..budget import require
    from ..io.writer import EXR_THREADS, exr_buffer_bytes

    H, W, C = shape
    frame = H * W * C * 4
    held = frame * max(FRAMES_HELD["decode"], FRAMES_HELD["align"] if align else 0)
    in_memory = held + n * frame <= budget // 2
    if in_memory:
        held += n * frame
    # per value of a block: the stacked float32 rows, the finiteness mask, the interleaved
    # half copy and the previous block's, still being compressed
    row = n * W * C * (4 + 1 + 2 + 2)
    # OpenEXR's line buffers: as many compression threads as the budget affords
    chunk = PIZ_ROWS * W * n * C * (2 if storage == "half" else 4)
    threads = EXR_THREADS
    while threads > 0 and held + exr_buffer_bytes(threads, chunk) + row > budget:
        threads -= 1
    held += exr_buffer_bytes(threads, chunk)
    advice = "ingest at half size (a quarter of the pixels)" + (
        f", or without alignment (it holds {FRAMES_HELD['align']} frames)" if align else "")
    left = require(f"ingest of {n} frames × {W}×{H}", held, row, budget=budget,
                   held_name="the frames held", advice=advice)
    rows = max(1, left // row)
    rows = H if rows >= H else (rows // PIZ_ROWS * PIZ_ROWS if rows >= PIZ_ROWS else rows)
    return {"frame_bytes": frame, "held": held, "spool": "memory" if in_memory else "file",
            "rows": rows, "row_bytes": row, "exr_threads": threads}


def ingest_to_file(plan: IngestPlan, path, *, storage: str = "half", force: bool = False,
                   allow_nonfinite: bool = False, progress=None,
                   scratch=None) -> tuple[RenderingSpace, dict]:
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
    from ..io.writer import STORAGES, SpaceWriter

    if storage not in STORAGES:
        raise InputError(f"unknown storage {storage!r}; valid: {', '.join(STORAGES)}")
    out = check_output(path, force=force)
    if out.suffix.lower() != ".exr":
        raise InputError(f"a rendering space is stored as .exr, got {str(out)!r}")
    budget = current_budget()
    secs = dict.fromkeys(STAGES, 0.0)
    prep = _start(plan, secs)
    plan = prep.plan
    n = len(plan.lights)
    hint = _shape_hint(prep)
    mem = None
    if hint is not None:     # refuse before decoding when even the frames cannot fit
        mem = write_plan(n, hint, budget=budget, align=plan.align != "off", storage=storage)
    directory = scratch if scratch is not None else (out.parent if str(out.parent) else ".")
    dec = decode(prep, secs=secs, progress=progress,
                 spool_dir=None if mem is not None and mem["spool"] == "memory" else directory)
    with dec.spool:
        H, W, C = dec.spool.shape
        mem = write_plan(n, (H, W, C), budget=budget, align=plan.align != "off",
                         storage=storage)
        align_ref = align(prep, dec, secs=secs, progress=progress)
        names = [li.name for li in plan.lights]
        shell = RenderingSpace(_ShapeOnly((n, H, W, C)), names, lights=_lights(prep, dec),
                               colour_space=plan.colour_space,
                               provenance=_provenance(prep, dec))
        tally: dict = {}
        rows = mem["rows"]
        with SpaceWriter(out, meta=header(shell, storage), shape=(n, H, W, C), storage=storage,
                         force=force, gram=gram_fits(n * C, budget=budget),
                         allow_nonfinite=allow_nonfinite,
                         threads=mem["exr_threads"]) as writer:
            for y0 in range(0, H, rows):
                y1 = min(H, y0 + rows)
                t = time.perf_counter()
                block = dec.spool.block(y0, y1)
                subtract_ambient(block, plan, tally)
                secs["subtract"] += time.perf_counter() - t
                t = time.perf_counter()
                writer.write(block)
                del block
                secs["write"] += time.perf_counter() - t
        _ambient_reports(plan, dec, tally, H * W * C)
    report = _report(prep, dec, align_ref, secs)
    report["write"] = writer.report()
    report["memory"] = {**mem, "budget": budget}
    return load_space(out, allow_nonfinite=allow_nonfinite), report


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
