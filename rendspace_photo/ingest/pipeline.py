"""Captures → a rendering space: decode → normalise → merge → align → subtract → stack.

Every frame is brought to the same linear, scene-referred units and registered to the same
pixels, because the paper's linear algebra holds only then:

1. **decode** — RAW through rawpy with one set of white-balance multipliers for the whole space
   (:mod:`.raw`); 8/16-bit files through the camera response (:mod:`.response`: a recovered or
   given curve, else the sRGB EOTF); linear EXR/TIFF as they are; the light groups of
   renderer EXRs (every part; :mod:`.layers`, :mod:`.passes`) as one light each, EXR frames
   placed on their display window, their ``chromaticities`` converted to the working space;
2. **normalise** exposure — ``signal · E_ref / E`` with ``E = t·ISO/100/N²`` from EXIF or the
   manifest (:mod:`.metadata`); ``E_ref`` is the reference light's exposure, so 1.0 is the
   sensor's full scale at that exposure;
3. **merge** brackets (several files of one light) in the linear domain, excluding clipped and
   near-black pixels (:mod:`.merge`), optionally correcting aperture flicker first;
4. **align** every light to the reference light on lighting-robust images (:mod:`.align`); only
   a frame whose motion is significant (beyond its uncertainty, and the threshold) is
   resampled, and ECC's failures fall back to phase correlation with a warning;
5. **subtract** the ambient frame from every light frame (``role = "ambient"``), keeping small
   negative noise and reporting it;
6. stack into a :class:`~rendspace_photo.space.RenderingSpace` whose provenance records all of it.
"""
from __future__ import annotations

import dataclasses
import re
import time
from collections.abc import Sequence
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from ..directions import unit_vectors
from ..errors import InputError, ShapeError, param
from ..errors import warn
from ..space import LightInfo, RenderingSpace
from ..io.images import read_codes
from .frames import RawPrefetch, decode_frame, is_display
from .manifest import IngestPlan, LightPlan
from .metadata import capture_time, read_metadata, resolve_exposures
from .raw import is_raw, libraw_messages, raw_metadata, raw_white_balance
from .transfer import Transfer, parse_response

if TYPE_CHECKING:                        # layers is imported where EXRs are read
    from .layers import LayerRef

__all__ = ["ingest", "ingest_files", "parse_light_args", "plan_from_args", "light_name_of",
           "STAGES"]

_NAME_ARG = re.compile(r"^([^=/\\]+)=(.+)$")
#: The timed stages of an ingest, in order (``report["seconds"]``).
STAGES = ("metadata", "decode", "normalise", "merge", "align", "subtract", "stack")


def parse_light_args(args: Sequence[str]) -> list[tuple[str, str]]:
    """``[NAME=]FILE`` arguments → ``(name, path)`` pairs; a plain path is named by its stem
    (made valid by :func:`light_name_of`).

    An argument that names an existing file is a plain path even if it contains ``=``.
    """
    out = []
    for a in args:
        m = _NAME_ARG.match(a)
        if m and not Path(a).exists():
            out.append((m.group(1), m.group(2)))
        else:
            out.append((light_name_of(Path(a).stem), a))
    return out


def plan_from_args(args: Sequence[str], *, ambient: Sequence[str] = (), suns=None,
                   layers: Sequence[str] = (), exclude_layers: Sequence[str] = (),
                   **options) -> IngestPlan:
    """An :class:`IngestPlan` from CLI-style ``[NAME=]FILE`` arguments.

    Files given the same explicit ``NAME=`` form one bracket; plain paths with the same stem are
    an error (a bracket must be named); a stem with dots gives a name with ``_`` for them. A
    multi-layer EXR given as a plain path becomes one light per light layer (``NAME=`` prefixes
    the layer names as ``NAME-layer``); ``layers``/``exclude_layers`` are globs that choose them
    (:func:`rendspace_photo.ingest.layers.light_layers`).
    """
    from .layers import is_exr, light_layers

    lights: dict[str, LightPlan] = {}
    order: list[str] = []
    stems: set[str] = set()
    notes: list[str] = []
    derived: dict[str, str] = {}
    layers, exclude_layers = tuple(layers), tuple(exclude_layers)
    for a in args:
        m = _NAME_ARG.match(a)
        prefix, path = (m.group(1), m.group(2)) if m and not Path(a).exists() else (None, a)
        named = prefix is not None                  # NAME=FILE (not a file with '=' in its name)
        found = {}
        if Path(path).is_file() and is_exr(path):
            found = light_layers(path, layers=layers, exclude_layers=exclude_layers)
        if found:
            for lname, ref in found.items():
                full = f"{prefix}-{lname}" if named else lname
                if full in lights:
                    raise InputError(f"duplicate light name(s) {full}: layers of two files clash; "
                                     "name the files (A=FILE B=FILE) to prefix their layers "
                                     "(A-Key, B-Key)")
                lights[full] = LightPlan(name=full, files=[Path(path)], layer=ref)
                order.append(full)
            continue
        name = prefix if prefix is not None else light_name_of(Path(a).stem)
        if not named and name != Path(a).stem:
            derived[name] = Path(a).stem
            notes.append(f"light {name!r} named from the file stem {Path(a).stem!r} (light "
                         "names hold no '.', ',' or '='; name it with NAME=FILE)")
        if name in lights:
            if not named or name in stems:
                raise InputError(f"duplicate light name(s) {name}: name files with NAME=FILE "
                                 "(the same NAME= on several files makes them one bracket)")
            if lights[name].layer is not None:
                raise InputError(f"duplicate light name(s) {name}: a layer cannot be bracketed")
            lights[name].files.append(Path(path))
            lights[name].exposures.append(None)
        else:
            if not named:
                stems.add(name)
            lights[name] = LightPlan(name=name, files=[Path(path)])
            order.append(name)
    suns = dict(suns or {})
    for flag, given in ((param("ambient"), list(ambient)), (param("suns"), list(suns))):
        unknown = [a for a in given if a not in lights]
        if unknown:
            raise InputError(f"{flag} names unknown light(s) {', '.join(unknown)}; lights: "
                             f"{', '.join(order)}")
    both = sorted(set(ambient) & set(suns))
    if both:
        raise InputError(f"{', '.join(both)}: a frame is ambient or a sun capture, not both")
    for n in ambient:
        lights[n].role = "ambient"
    for n, d in suns.items():
        lights[n].role = "sun"
        lights[n].sun = {"direction": tuple(d)}
    plan = IngestPlan(lights=[lights[n] for n in order], layers=layers,
                      exclude_layers=exclude_layers, notes=notes, **options)
    plan.derived_names = derived
    return plan


def light_name_of(stem: str) -> str:
    """A valid light name from a file stem: ``.`` (the EXR layer separator), ``,`` and ``=``
    (the command line's separators) and control characters become ``_``; ``cat.0`` → ``cat_0``,
    ``render.0001`` → ``render_0001``."""
    import unicodedata

    out = "".join("_" if ch in ".,=" or unicodedata.category(ch).startswith("C") else ch
                  for ch in stem).strip()
    return out or "_"


# --- frames -----------------------------------------------------------------------------------
# --- stages -----------------------------------------------------------------------------------
def _metadata(plan: IngestPlan) -> tuple[dict, dict]:
    """Per-file metadata and exposures; the policy checks happen before any pixel is decoded
    (:func:`.metadata.resolve_exposures`: all frames together)."""
    metas: dict = {}
    frames = []
    brackets, linear = set(), set()
    for li in plan.lights:
        for f, override in zip(li.files, li.exposures):
            key = (li.name, str(f))
            if li.layer is not None:
                meta = {}
            elif is_raw(f):
                rm = raw_metadata(f)
                meta = {**read_metadata(f, raw_meta=rm), "colour_matrix": rm["colour_matrix"],
                        "camera_white_balance": rm["camera_white_balance"]}
            else:
                meta = read_metadata(f)
            if li.layer is not None or not (is_raw(f) or is_display(f)):
                linear.add(key)
            metas[key] = meta
            frames.append((key, f, meta, override))
            if len(li.files) > 1:
                brackets.add(key)
    return metas, resolve_exposures(frames, brackets=brackets, linear=linear)


def _camera_space(plan: IngestPlan, metas: dict) -> IngestPlan:
    """Decode in camera space when a RAW frame has no colour matrix and none is given."""
    bare = [path for (_, path), m in metas.items() if m.get("colour_matrix") is False]
    if not bare or plan.colour_space == "camera" or plan.camera_matrix is not None:
        return plan
    names = ", ".join(Path(b).name for b in bare[:3]) + (" …" if len(bare) > 3 else "")
    warn(f"{names}: no usable camera colour matrix (LibRaw knows none for this camera): "
         f"decoded in camera space (colour space 'camera', white-balanced camera RGB) instead "
         f"of {plan.colour_space}; give the camera RGB → XYZ matrix ({param('camera_matrix')}, "
         "also a manifest key) to decode in a working space")
    return dataclasses.replace(plan, colour_space="camera")


def _white_balance(plan: IngestPlan, metas: dict):
    wb = plan.white_balance
    if not isinstance(wb, str):
        w = np.asarray(wb, float).reshape(3)
        if not np.all(np.isfinite(w)) or np.any(w <= 0):
            raise InputError(f"white-balance multipliers must be positive, got {list(wb)}")
        return w / w[1], "given"
    order = sorted(plan.lights, key=lambda li: li.name != plan.reference_name)
    raws = [(li.name, f) for li in order for f in li.files if is_raw(f)]
    if not raws:
        return None, None
    name, first = raws[0]
    meta = metas.get((name, str(first)), {})
    if wb == "daylight" and meta.get("colour_matrix") is False:
        # LibRaw's daylight multipliers come from the matrix; without one they are 1, 1, 1.
        if plan.camera_matrix is not None:
            from .raw import matrix_white_balance

            return matrix_white_balance(plan.camera_matrix), "daylight of the given camera matrix"
        # Otherwise the decode is in camera space (_camera_space): any one set of multipliers
        # for all frames keeps it linear; the report says which.
        shot = meta.get("camera_white_balance")
        if shot is not None:
            return np.asarray(shot, float), f"camera of {first.name} (no daylight without a matrix)"
        return np.ones(3), "unit (no matrix, no as-shot multipliers)"
    return raw_white_balance(first, source=wb), f"{wb} of {first.name}"


def _response(plan: IngestPlan, exposures: dict):
    from . import response as resp

    if plan.response is not None:
        given = parse_response(plan.response)
        if isinstance(given, Transfer):
            return given, f"given: {given.label}"
        return resp.load_response(given), f"file {given}"
    for li in plan.lights:
        disp = [f for f in li.files if is_display(f)]
        if len(disp) >= 2 and len(disp) == len(li.files):
            read = [read_codes(f) for f in disp]
            if any(top != 255 for _, top, _ in read):
                continue           # 16-bit files: no 256-code table; they use the sRGB EOTF
            codes = [c for c, _, _ in read]
            exps = [exposures[(li.name, str(f))] for f in disp]
            if any(e is None or e.time is None for e in exps):
                raise InputError(f"light {li.name!r}: response recovery needs exposure times")
            times = [e.value for e in exps]
            curve = resp.recover_response(codes, times)
            return curve, f"recovered from the bracket of {li.name!r} ({curve.method})"
    return None, None


def _flicker(frames, levels, *, lo=0.05, hi=0.9) -> list[float]:
    """Flicker gains of the frames of a bracket.

    The gain of each frame against the best-exposed one is the median ratio on pixels well
    exposed in both; which frame got its nominal exposure is unknowable, so the gains are
    divided by their median (one frame off is corrected, the bracket's scale kept).
    """
    counts = [np.count_nonzero((lv > lo) & (lv < hi)) for lv in levels]
    ref = int(np.argmax(counts))
    gains = []
    for i, (f, lv) in enumerate(zip(frames, levels)):
        if i == ref:
            gains.append(1.0)
            continue
        ok = (lv > lo) & (lv < hi) & (levels[ref] > lo) & (levels[ref] < hi)
        a, b = f[ok].mean(axis=-1), frames[ref][ok].mean(axis=-1)
        good = a > 0
        gains.append(float(np.median(b[good] / a[good])) if np.count_nonzero(good) > 100 else 1.0)
    mid = float(np.median(gains))
    return [g / mid for g in gains]


def _sun(light: LightPlan, plan: IngestPlan, meta: dict):
    from ..daylight import Site, parse_time, sun_position

    sun = light.sun or {}
    if "direction" in sun:
        d = unit_vectors(sun["direction"], what=f"light {light.name!r}: sun direction",
                         single=True)
        if d[2] <= 0:
            raise InputError(f"light {light.name!r}: sun direction {d.tolist()} is below the "
                             "horizon")
        return tuple(d), None, "given"
    when: datetime | None
    if "time" in sun:
        when, source = parse_time(sun["time"]), "manifest"
    else:
        when, source = capture_time(meta, path=light.files[0]), "exif"
        if when is None:
            raise InputError(f"light {light.name!r}: a sun capture needs sun = {{ direction = "
                             "[x, y, z] } or { time = … }, or a capture time in its EXIF")
    site = plan.site or meta.get("gps")
    if site is None:
        raise InputError(f"light {light.name!r}: its sun time needs a site: [site] latitude/"
                         "longitude in the manifest (or GPS in the EXIF)")
    pos = sun_position([when], Site(**site))
    if pos.zenith[0] >= 90:
        raise InputError(f"light {light.name!r}: the sun is below the horizon at "
                         f"{when.isoformat()} (zenith {pos.zenith[0]:.2f}°)")
    return tuple(float(v) for v in pos.direction[0]), when.isoformat(), source


def _exr_frames(plan: IngestPlan) -> tuple[dict, tuple | None]:
    """The EXR layer of every EXR file of the plan, and the canvas they are placed on (their
    common display window; None without EXR files). Headers only."""
    from .layers import frame_canvas, frame_layer, is_exr

    refs: dict[tuple[str, str], LayerRef] = {}
    for li in plan.lights:
        for f in li.files:
            if li.layer is not None:
                refs[(li.name, str(f))] = li.layer
            elif is_exr(f):
                refs[(li.name, str(f))] = frame_layer(f)
    canvas = frame_canvas([(k[1], r.part) for k, r in refs.items()])
    return refs, canvas


def _exr_left_out(refs: dict) -> dict:
    """Per EXR file, the layers no light uses, with their kind and the reason."""
    from .layers import scan_exr

    used: dict = {}
    for (_, path), ref in refs.items():
        used.setdefault(path, set()).add(ref.name)
    return {path: [{"layer": ly.name, "kind": ly.kind, "reason": ly.reason}
                   for ly in scan_exr(path)[1] if ly.name not in names]
            for path, names in used.items()}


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
            gains = _flicker(frames, levels)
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


def _broadest(images: dict) -> str:
    """The light that lights the largest part of the frame: the default alignment reference
    (a spot that lights a fifth of the frame constrains rotation poorly)."""
    def lit(img):
        lum = img.mean(axis=2)
        top = np.percentile(lum, 99.5)
        return np.count_nonzero(lum > 0.05 * top) if top > 0 else 0
    return max(images, key=lambda n: lit(images[n]))


def ingest(plan: IngestPlan, *, allow_nonfinite: bool = False,
           progress=None) -> tuple[RenderingSpace, dict]:
    """Run the ingest pipeline of an :class:`IngestPlan`.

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
    plan.validate()
    for note in plan.notes:
        warn(note)
    secs = dict.fromkeys(STAGES, 0.0)
    t = time.perf_counter()
    with libraw_messages() as caught:
        metas, exposures = _metadata(plan)
        plan = _camera_space(plan, metas)
        exr_refs, canvas = _exr_frames(plan)
        wb, wb_source = _white_balance(plan, metas)
        response, response_source = _response(plan, exposures)
        ref_name = plan.reference_name
        ref_light = next(li for li in plan.lights if li.name == ref_name)
        ref_exp = exposures[(ref_name, str(ref_light.files[0]))]
        # Sun directions now: a naive time, a missing site or a sun below the horizon is an
        # error before any pixel is decoded.
        suns = {li.name: _sun(li, plan, metas[(li.name, str(li.files[0]))])
                for li in plan.lights if li.role == "sun"}
        secs["metadata"] = time.perf_counter() - t
        n_files = sum(len(li.files) for li in plan.lights)
        done = [0]

        def tick(what):
            done[0] += 1
            if progress is not None:
                progress(done[0], n_files, what)

        images: dict[str, np.ndarray] = {}
        report_lights: list[dict] = []
        first: dict = {}
        from .layers import LayerReader

        exr_reader = LayerReader((k[1], r) for k, r in exr_refs.items())
        with RawPrefetch(plan, wb) as prefetch:
            for li in plan.lights:
                image, entry = _read_light(li, plan=plan, wb=wb, response=response,
                                           prefetch=prefetch, exposures=exposures,
                                           ref_exp=ref_exp, first=first, secs=secs,
                                           tick=tick, exr_refs=exr_refs, canvas=canvas,
                                           exr_reader=exr_reader)
                images[li.name] = image
                report_lights.append(entry)
    for line in dict.fromkeys(caught.lines):
        warn(f"C library message while reading: {line}")
    units = sorted({_unit(f, ref_exp) for e in report_lights for f in e["files"]})
    if len(units) > 1:
        warn("the frames do not share one unit (" + "; ".join(units) + "): weights between "
             "lights of different kinds are relative to different references")
    by_name = {e["name"]: e for e in report_lights}
    # Alignment to the reference light.
    t = time.perf_counter()
    align_ref = ref_name
    if plan.align != "off" and len(plan.lights) > 1:
        from ..errors import AlignmentError
        from .align import apply_alignment, estimate_alignment

        align_ref = plan.reference or _broadest(images)
        ref_img = images[align_ref]
        moving = [li.name for li in plan.lights if li.name != align_ref]
        by_name[align_ref]["alignment"] = {"reference": True}
        for j, name in enumerate(moving):
            if progress is not None:
                progress(j, len(moving), f"aligning {name} to {align_ref}")
            try:
                al = estimate_alignment(ref_img, images[name], model=plan.align,
                                        skip_below_px=plan.align_threshold_px)
            except AlignmentError as exc:
                raise AlignmentError(f"light {name!r}: alignment to {align_ref!r} failed: "
                                     f"{exc}") from None
            if progress is not None:
                progress(j + 1, len(moving), f"aligned {name}")
            if al.fallback is not None:
                warn(f"light {name!r}: {al.fallback}")
            rep = al.to_json()
            if not al.skipped:
                warped, valid = apply_alignment(images[name], al)
                images[name] = warped
                rep["invalid_fraction"] = float(1.0 - valid.mean())
            by_name[name]["alignment"] = rep
    secs["align"] = time.perf_counter() - t
    # Ambient subtraction.
    t = time.perf_counter()
    ambients = [li.name for li in plan.lights if li.role == "ambient"]
    if plan.subtract_ambient:
        if len(ambients) != 1:
            raise InputError(f"subtracting the ambient needs exactly one ambient frame, got "
                             f"{len(ambients)} ({', '.join(ambients)})")
        amb = images[ambients[0]]
        for li in plan.lights:
            if li.role != "light":
                continue
            img = images[li.name] - amb
            neg = img < 0
            pos_energy = float(np.sum(img, where=~neg, dtype=np.float64))
            neg_energy = float(-np.sum(img, where=neg, dtype=np.float64))
            by_name[li.name]["ambient_subtracted"] = {
                "ambient": ambients[0], "negative_fraction": float(neg.mean()),
                "negative_energy_ratio": neg_energy / pos_energy if pos_energy > 0 else None}
            images[li.name] = img
    secs["subtract"] = time.perf_counter() - t
    # Stack.
    t = time.perf_counter()
    lights = []
    patch_extra = None
    if plan.sky_patches is not None:
        from ..daylight.coefficients import patch_lights

        patch_extra = [pl.extra for pl in patch_lights(plan.sky_patches)[1]]
    for i, li in enumerate(plan.lights):
        entry = by_name[li.name]
        extra = {"files": [f["path"] for f in entry["files"]]}
        if patch_extra is not None:
            extra.update(patch_extra[i])
        if li.role == "sun":
            direction, when, source = suns[li.name]
            entry["sun"] = {"direction": list(direction), "time": when, "source": source}
            lights.append(LightInfo(kind="sun", direction=direction, time=when, extra=extra))
        else:
            lights.append(LightInfo(kind=li.role, extra=extra))
    stack = np.empty((len(plan.lights),) + first["shape"], np.float32)
    for i, li in enumerate(plan.lights):
        stack[i] = images.pop(li.name)
    provenance = {
        "ingest": plan.source,
        "reference": ref_name,
        "reference_exposure": None if ref_exp is None else ref_exp.to_json(),
        "scale": units[0] if len(units) == 1 else units,
        "white_balance": None if wb is None else {"multipliers": wb.tolist(),
                                                  "source": wb_source},
        "response": response_source,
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
                  for e in report_lights for f in e["files"]],
    }
    space = RenderingSpace(stack, [li.name for li in plan.lights], lights=lights,
                           colour_space=plan.colour_space, provenance=provenance,
                           allow_nonfinite=allow_nonfinite)
    secs["stack"] = time.perf_counter() - t
    report = {"lights": report_lights, "reference": ref_name,
              "derived_names": dict(plan.derived_names),
              "alignment_reference": None if plan.align == "off" else align_ref,
              "reference_exposure": provenance["reference_exposure"],
              "white_balance": provenance["white_balance"], "response": response_source,
              "canvas": _canvas_report(canvas, report_lights), "notes": list(plan.notes),
              "exr_left_out": _exr_left_out(exr_refs),
              "seconds": secs}
    return space, report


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
