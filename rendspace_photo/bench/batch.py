"""Batch bench: several looks of one space in one command against one command per look.

``rendspace relight SPACE --look A --look B … -o DIR/`` loads the space once and writes every
look in one output group (:func:`rendspace_photo.relight.output.relight_many`); what a user would
otherwise do is run ``rendspace relight`` once per look, which loads the space each time
(``load_space`` + :func:`~rendspace_photo.relight.output.relight_to_file` per look; the
interpreter start-up of separate processes is not counted, so the alternative is flattered).
Both write the same files: ``max_rel_error`` is ``max |a − b| / max |b|`` between them (0 when
the same kernel computes the same sums).
"""
from __future__ import annotations

import dataclasses
import tempfile
from pathlib import Path

import numpy as np

from . import BenchConfig, best_time, register

__all__ = ["LOOKS"]

#: Looks per batch (the bench's K).
LOOKS = 4
#: Quick rows stay small (a few seconds): at most this many megapixels, one timed repeat.
QUICK_MEGAPIXELS = 0.05


@register("batch")
def bench_batch(cfg: BenchConfig, say) -> list[dict]:
    """K looks written by one ``relight -o DIR/`` against K single-look runs."""
    from ..io.store import load_space, save_space
    from ..relight.output import relight_many, relight_to_file
    from ..space import RenderingSpace
    from .relight import make_basis

    mp = min(cfg.megapixels, QUICK_MEGAPIXELS) if cfg.quick else cfg.megapixels
    B = make_basis(dataclasses.replace(cfg, megapixels=mp))
    N, H, W, _ = B.shape
    names = [f"light{n:02d}" for n in range(N)]
    rng = np.random.default_rng(cfg.seed + 11)
    looks = [{n: float(w) for n, w in zip(names, rng.uniform(0.0, 1.5, (N,)))}
             for _ in range(LOOKS)]
    case = f"{LOOKS} looks, {N}×{H * W / 1e6:.2f}MP half space → EXR"
    say(f"  batch ({case}) …")
    with tempfile.TemporaryDirectory(prefix="rendspace-bench-") as tmp:
        d = Path(tmp)
        save_space(RenderingSpace(B, names), d / "space.exr", storage="half")
        del B

        def batch():
            space = load_space(d / "space.exr")
            relight_many(space, [{"path": d / f"batch{k}.exr", "weights": w}
                                 for k, w in enumerate(looks)], force=True)

        def one_by_one():
            for k, w in enumerate(looks):
                relight_to_file(load_space(d / "space.exr"), d / f"single{k}.exr", weights=w,
                                force=True)

        repeats = 1 if cfg.quick else cfg.repeats
        t_batch = best_time(batch, repeats)
        t_single = best_time(one_by_one, repeats)
        from ..io.images import read_linear

        err = 0.0
        for k in range(LOOKS):
            a = read_linear(d / f"batch{k}.exr")[0].astype(np.float64)
            b = read_linear(d / f"single{k}.exr")[0].astype(np.float64)
            err = max(err, float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300)))
    row = {"bench": "batch", "case": case, "storage": "half"}
    return [row | {"method": "relight --look ×K -o DIR/ (one load)", "seconds": t_batch,
                   "max_rel_error": err, "speedup": t_single / t_batch},
            row | {"method": "K × relight --look (a load each)", "seconds": t_single,
                   "max_rel_error": 0.0}]
