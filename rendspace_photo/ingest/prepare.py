"""The first stage of an ingest: everything decided before a pixel is decoded.

:func:`prepare` reads every file's metadata and resolves the exposures (all frames together,
:func:`.metadata.resolve_exposures`), chooses camera space when a RAW frame has no colour
matrix, fixes one white balance for the whole space, recovers or parses the camera response,
finds the EXR layer of every EXR frame and the canvas they are placed on, and computes the sun
directions — so a bad manifest or file fails before the decode.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from datetime import datetime
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..directions import unit_vectors
from ..errors import InputError, param, warn
from ..io.images import read_codes
from .frames import is_display
from .manifest import IngestPlan, LightPlan
from .metadata import capture_time, read_metadata, resolve_exposures
from .raw import is_raw, raw_metadata, raw_white_balance
from .transfer import Transfer, parse_response

if TYPE_CHECKING:                        # layers is imported where EXRs are read
    from .layers import LayerRef

__all__ = ["Prepared", "prepare", "exr_left_out"]


@dataclass
class Prepared:
    """What :func:`prepare` decided (``plan`` possibly switched to camera space)."""

    plan: IngestPlan
    metas: dict                 # (light, path) → file metadata
    exposures: dict             # (light, path) → Exposure or None
    exr_refs: dict              # (light, path) → LayerRef of EXR frames
    canvas: tuple | None        # the display window EXR frames are placed on
    wb: np.ndarray | None       # white-balance multipliers (green = 1), RAW only
    wb_source: str | None
    response: Any               # Transfer, ResponseCurve or None
    response_source: str | None
    ref_exp: Any                # the reference light's Exposure (or None)
    suns: dict                  # light → (direction, time, source)


def prepare(plan: IngestPlan) -> Prepared:
    """Metadata, exposures, colour space, white balance, response, EXR layers and suns of
    ``plan``, no pixel decoded (RAW metadata is LibRaw's header read)."""
    metas, exposures = _metadata(plan)
    plan = _camera_space(plan, metas)
    exr_refs, canvas = _exr_frames(plan)
    wb, wb_source = _white_balance(plan, metas)
    response, response_source = _response(plan, exposures)
    ref_light = next(li for li in plan.lights if li.name == plan.reference_name)
    ref_exp = exposures[(ref_light.name, str(ref_light.files[0]))]
    # Sun directions now: a naive time, a missing site or a sun below the horizon is an
    # error before any pixel is decoded.
    suns = {li.name: _sun(li, plan, metas[(li.name, str(li.files[0]))])
            for li in plan.lights if li.role == "sun"}
    return Prepared(plan, metas, exposures, exr_refs, canvas, wb, wb_source, response,
                    response_source, ref_exp, suns)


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


def exr_left_out(refs: dict) -> dict:
    """Per EXR file, the layers no light uses, with their kind and the reason."""
    from .layers import scan_exr

    used: dict = {}
    for (_, path), ref in refs.items():
        used.setdefault(path, set()).add(ref.name)
    return {path: [{"layer": ly.name, "kind": ly.kind, "reason": ly.reason}
                   for ly in scan_exr(path)[1] if ly.name not in names]
            for path, names in used.items()}
