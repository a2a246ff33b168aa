"""Renderer-EXR bench: `ingest` of a V-Ray-named file against reading it by hand.

The file is :func:`rendspace_photo._fixtures.renderer_exr.write_renderer_exr`'s V-Ray layout
(one part: the beauty, ``cfg.lights`` ``VRayLightMix_*`` light groups, four Cryptomatte layers,
albedo, reflection, lighting, depth, velocity, normals — 26 + 3·lights float channels) at
``cfg.megapixels`` (capped at :data:`MAX_MEGAPIXELS`; :data:`QUICK_MEGAPIXELS` with
``--quick``). Methods:

* ``rendspace ingest`` — :func:`~rendspace_photo.ingest.ingest` of the plain path: layers
  classified, light groups chosen, each read as its own channel range, stacked into a space;
* ``OpenImageIO read_image + numpy`` — what a user writes who knows the channel names: one
  ``read_image`` of every channel, then a numpy slice per light group (no space built).

Row keys beyond the harness's: ``lights_found`` (the lights each method returns: the light
groups only, for both), ``peak_mb`` (the largest memory held at once during the call, measured
by :mod:`tracemalloc`: numpy arrays included), ``channels`` (of the file). ``max_rel_error`` is
against the light-group images written (0: both are exact).
"""
from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np

from . import BenchConfig, best_time, register, traced_peak

__all__ = ["MAX_MEGAPIXELS", "QUICK_MEGAPIXELS"]

#: Image size caps of the bench [MP]: the file holds 26 + 3·lights float channels.
MAX_MEGAPIXELS = 0.5
QUICK_MEGAPIXELS = 0.02


def _by_hand(path, groups):
    import OpenImageIO as oiio

    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    data = inp.read_image(0, 0, 0, spec.nchannels, "float")
    inp.close()
    names = list(spec.channelnames)
    return {g: np.ascontiguousarray(data[:, :, [names.index(f"VRayLightMix_{g}.{b}")
                                                  for b in "RGB"]]) for g in groups}


@register("exr")
def bench_exr(cfg: BenchConfig, progress) -> list[dict]:
    from rendspace_photo._fixtures.renderer_exr import write_renderer_exr

    from ..ingest import ingest, plan_from_args

    mp = min(cfg.megapixels, QUICK_MEGAPIXELS if cfg.quick else MAX_MEGAPIXELS)
    W = max(8, int(round((mp * 1e6 * 4 / 3) ** 0.5)))
    H = max(6, int(round(W * 3 / 4)))
    groups = [f"light{i:02d}" for i in range(cfg.lights)]
    rng = np.random.default_rng(cfg.seed)
    rows = []
    with tempfile.TemporaryDirectory(prefix="rendspace-bench-exr-") as tmp:
        path = Path(tmp) / "vray.exr"
        truth = write_renderer_exr("vray", path, rng=rng, height=H, width=W, groups=groups)
        scale = max(float(np.max(np.abs(t))) for t in truth.values())
        channels = 26 + 3 * len(groups)
        case = f"vray {len(groups)} groups {W}x{H}"

        def ours() -> dict[str, np.ndarray]:
            space, _ = ingest(plan_from_args([str(path)]))
            return dict(zip(space.names, space.images))

        def theirs() -> dict[str, np.ndarray]:
            return _by_hand(path, groups)

        for method, fn in (("rendspace ingest", ours),
                           ("OpenImageIO read_image + numpy", theirs)):
            progress(f"  exr: {method} …")
            seconds = best_time(fn, cfg.repeats)
            out, peak = traced_peak(fn)
            err = max(float(np.max(np.abs(out[g] - truth[g]))) for g in groups) / scale
            rows.append({"bench": "exr", "case": case, "storage": "float", "method": method,
                         "seconds": seconds, "max_rel_error": err,
                         "lights_found": sorted(out), "peak_mb": peak, "channels": channels})
    return rows
