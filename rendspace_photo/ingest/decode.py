"""Pass 1 of an ingest: every light decoded, exposure-normalised and merged, into a spool.

Light by light, in plan order: each file through :func:`.frames.decode_frame` (RAW decodes a
few frames ahead in threads, :class:`.frames.RawPrefetch`), scaled by ``E_ref / E``
(``E = t·ISO/100/N²``, :mod:`.metadata`; 1.0 is the sensor's full scale at the reference
exposure), a bracket merged in the linear domain (:mod:`.merge`); the finished light goes to the
:class:`~.spool.FrameSpool` and is let go, so the pass holds one light's frames at a time.
"""
from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..errors import InputError, ShapeError, warn
from .frames import RawPrefetch, decode_frame
from .manifest import IngestPlan, LightPlan
from .prepare import Prepared
from .raw import libraw_messages
from .spool import FrameSpool

if TYPE_CHECKING:
    from .inplace import FrameFiles

__all__ = ["Decoded", "decode", "read_light"]


@dataclass
class Decoded:
    """The result of pass 1: the frames (in plan order) and their reports."""

    spool: FrameSpool | FrameFiles  # FrameFiles: the frames read in place (:mod:`.inplace`)
    entries: list[dict]             # per light: files, exposure, clipping, merge report
    lit: list[int]                  # per light: pixels lit (the default alignment reference)
    units: list[str]                # what 1.0 means, per kind of frame


def read_light(li: LightPlan, *, plan: IngestPlan, wb, response, prefetch, exposures, ref_exp,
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
                    image, entry = read_light(li, plan=plan, wb=prep.wb, response=prep.response,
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
