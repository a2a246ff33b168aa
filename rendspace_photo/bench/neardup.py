"""Near-duplicate bench: a fit whose lights include near-duplicates against a fit of distinct
lights, and against the QR pass the solver took for them before the Gram cut
(:func:`rendspace_photo.inverse.solve.gram_cut_is_safe`).

The space is :func:`~rendspace_photo.bench.relight.make_basis` of ``cfg.lights`` ×
``min(cfg.megapixels, MAX_MEGAPIXELS)`` stored half (``--quick``: 8 × 0.25 MP), in memory; the
near-duplicate space replaces light 1 by light 0 (a light shot twice; κ of the half basis
beyond 10⁵, rank N − 1). The target is a relight of the space with random weights
plus 1 % noise. Rows: ``distinct`` (the normal Gram path), ``near-duplicate`` (now: the Gram,
eigen-solved and cut at the storage's rounding), ``near-duplicate, QR pass`` (the old path,
forced by declaring the cut unsafe). Each fit's first call (its Gram pass) and the best of
``repeats`` of the cached-Gram call.

Row keys beyond the harness's: ``first_call_seconds``, ``solver`` (``gram``/``qr``), ``rank``,
``condition``, ``ratio_to_distinct`` (cached-call seconds over the distinct fit's),
``load_average``. ``max_rel_error``: the near-duplicate fit's weights against the QR path's
(``max |a − b| / max |b|``).
"""
from __future__ import annotations

import os
import time

import numpy as np

from . import BenchConfig, best_time, register

__all__ = ["MAX_MEGAPIXELS"]

#: Image size cap of the bench [MP] (the space is held in memory, with its target).
MAX_MEGAPIXELS = 2.0


def _space(cfg: BenchConfig, mp: float, lights: int, dup: bool):
    from ..space import RenderingSpace
    from .relight import make_basis

    B = make_basis(BenchConfig(lights=lights, megapixels=mp, seed=cfg.seed))
    if dup:   # a second exposure of light 0: equal once stored half (κ beyond 10⁵)
        B[1] = B[0]
    return RenderingSpace(B.astype(np.float16), [f"l{n:03d}" for n in range(lights)])


@register("neardup")
def bench_neardup(cfg: BenchConfig, say) -> list[dict]:
    from ..inverse import fit
    from ..inverse import solve as solve_mod
    from ..relight import relight

    mp = 0.25 if cfg.quick else min(cfg.megapixels, MAX_MEGAPIXELS)
    lights = 8 if cfg.quick else cfg.lights
    rng = np.random.default_rng(cfg.seed)
    weights = rng.uniform(0.2, 1.0, lights)
    rows, ref_w = [], None
    base = None
    for method, dup, force_qr in (("distinct", False, False),
                                  ("near-duplicate, QR pass (before)", True, True),
                                  ("near-duplicate, Gram cut (now)", True, False)):
        space = _space(cfg, mp, lights, dup)
        target = relight(space, dict(zip(space.names, map(float, weights))))
        noise = np.random.default_rng(cfg.seed + 2).standard_normal(target.shape)
        target = (target * (1 + 0.01 * noise)).astype(np.float32)   # the same for every row
        say(f"  neardup: {method}, {lights} × {mp:g} MP")
        safe = solve_mod.gram_cut_is_safe
        if force_qr:
            solve_mod.gram_cut_is_safe = lambda rank_rtol: False
        try:
            load = os.getloadavg()[0]
            t0 = time.perf_counter()
            res = fit(space, target)
            first = time.perf_counter() - t0
            secs = best_time(lambda: fit(space, target), max(1, cfg.repeats // 2))
        finally:
            solve_mod.gram_cut_is_safe = safe
        x = res.matrices[:, 0, 0]
        err = None
        if force_qr:
            ref_w = x
        elif ref_w is not None:
            err = float(np.max(np.abs(x - ref_w)) / np.max(np.abs(ref_w)))
        base = secs if base is None else base
        rows.append({"bench": "neardup", "case": f"{lights} × {mp:g} MP half", "method": method,
                     "seconds": secs, "first_call_seconds": first, "solver": res.path,
                     "rank": res.rank, "condition": res.condition, "max_rel_error": err,
                     "ratio_to_distinct": secs / base, "load_average": load})
    return rows
