"""What an ingest says about itself: the space's lights and provenance, and the report.

The provenance (stored in the space file's header) records where every value came from:
reference light and exposure, white balance, response, camera matrix, alignment mode and the
files; the report (returned, printed by ``ingest --json``) adds per light the decode, merge,
alignment and ambient-subtraction results, the EXR canvas and the layers left out.
"""
from __future__ import annotations

import numpy as np

from ..space import LightInfo
from .decode import Decoded
from .manifest import IngestPlan
from .prepare import Prepared, exr_left_out
from .transfer import Transfer

__all__ = ["lights_of", "provenance", "report", "ambient_reports"]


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


def ambient_reports(plan: IngestPlan, dec: Decoded, tally: dict, values: int) -> None:
    """The ambient subtraction's report per light; ``values`` per frame (``H·W·C``)."""
    amb = [li.name for li in plan.lights if li.role == "ambient"]
    for e in dec.entries:
        if e["name"] in tally:
            count, pos, neg = tally[e["name"]]
            e["ambient_subtracted"] = {"ambient": amb[0], "negative_fraction": count / values,
                                       "negative_energy_ratio": neg / pos if pos > 0 else None}


def lights_of(prep: Prepared, dec: Decoded) -> list[LightInfo]:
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


def provenance(prep: Prepared, dec: Decoded) -> dict:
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


def report(prep: Prepared, dec: Decoded, align_ref: str, secs: dict) -> dict:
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
