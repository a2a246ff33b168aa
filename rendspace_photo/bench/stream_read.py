"""Stream-read bench: a streamed pass over a space file against OpenImageIO alone reading it.

The issue-10 goal for a streamed relight is 1.2× the time of reading the file when the page
cache is cold, 1.3× the in-memory relight when it is warm. The scale entry (``bench/scale.py``)
runs each job in a fresh process for its peak RSS; this entry runs the jobs one after the other
in one process, alternating, so that the ratio of each pair is measured under the same load
(the machine it was written on is shared: wall times move by 2× between runs, ratios less).

The space is :func:`~rendspace_photo.bench.scale.write_space_rows` of ``cfg.lights`` ×
``cfg.megapixels`` half (``--quick``: 8 × 0.25 MP). Each round runs, in order: ``read``
(:func:`~rendspace_photo.bench.scale.read_file`: every scanline with OpenImageIO alone, in 64
MiB blocks on its thread pool), a streamed relight under the scale entry's budget (a quarter of
the half basis), and the same under a budget of 4 GiB (every decoder the machine has); then the
same three after evicting the file's pages (:func:`~rendspace_photo.bench.scale.evict`) before
each. Rows are the best of ``max(2, repeats // 2)`` rounds.

Row keys beyond the harness's: ``cpu_seconds`` (user + system of the process over the same
call: what the job costs when other jobs share the cores), ``ratio_to_read`` (seconds / the
read's seconds of the same cache state), ``cpu_ratio_to_read``, ``decoders`` (threads of the
streamed read, :func:`rendspace_photo.blocks.read_threads`), ``budget_mib``, ``page_cache``,
``load_average`` (1-minute, at the row's start). ``max_rel_error``: the streamed relight against
the in-memory one (0: bit for bit).
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

from . import BenchConfig, register

__all__ = ["timed", "LARGE_BUDGET"]

#: The second streamed relight's budget [bytes]: room for every decoder.
LARGE_BUDGET = 4 << 30


def timed(fn) -> tuple:
    """``(result, wall seconds, cpu seconds)`` of ``fn()`` (cpu: user + system of this process,
    every thread)."""
    t0, c0 = time.perf_counter(), os.times()
    out = fn()
    c1 = os.times()
    return out, time.perf_counter() - t0, (c1.user - c0.user) + (c1.system - c0.system)


def _decoders(path, budget: int) -> int:
    from ..blocks import read_threads
    from ..budget import memory_limit
    from ..io.store import load_space
    from ..relight.stream import relight_memory

    with memory_limit(budget):
        space = load_space(path)
        held, _ = relight_memory(space.basis, 3)
        return read_threads(space.basis, budget - held)


@register("stream_read")
def bench_stream_read(cfg: BenchConfig, say) -> list[dict]:
    from .scale import evict, read_file, run_job, write_space_rows

    MiB = 1 << 20
    mp = 0.25 if cfg.quick else cfg.megapixels
    lights = 8 if cfg.quick else cfg.lights
    rounds = max(2, cfg.repeats // 2)
    rows: list[dict] = []
    with tempfile.TemporaryDirectory(prefix="rendspace-stream-", dir=os.environ.get(
            "RENDSPACE_BENCH_DIR")) as d:
        path = Path(d) / "space.exr"
        say(f"  stream_read: writing {lights} × {mp:g} MP half")
        N, H, W, C = write_space_rows(path, BenchConfig(lights=lights, megapixels=mp,
                                                         seed=cfg.seed))
        basis = N * H * W * C * 2
        small = max(8 * MiB, basis // 4)
        ref = run_job(path, "relight", lazy=False)        # also compiles / loads the kernels
        case = f"{N} × {H * W / 1e6:.2f} MP half"
        jobs = [("read, OpenImageIO alone", None),
                (f"relight streamed (budget {small // MiB} MiB)", small),
                (f"relight streamed (budget {LARGE_BUDGET >> 20} MiB)", LARGE_BUDGET)]
        best: dict = {}
        for _ in range(rounds):
            for cold in (False, True):
                for method, budget in jobs:
                    cache = "warm"
                    if cold:
                        cache = f"cold (evicted: Cached fell {evict(path) / MiB:.0f} MiB)"
                    load = os.getloadavg()[0]
                    if budget is None:
                        got, secs, cpu = timed(lambda: read_file(path))
                        err = None
                    else:
                        got, secs, cpu = timed(lambda: run_job(path, "relight", lazy=True,
                                                               budget=f"{budget // MiB}M"))
                        err = float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
                    key = (method, cold)
                    if key not in best or secs < best[key]["seconds"]:
                        best[key] = {"bench": "stream_read", "case": case, "method": method +
                                     (" (cold)" if cold else ""), "seconds": secs,
                                     "cpu_seconds": cpu, "max_rel_error": err,
                                     "decoders": (None if budget is None
                                                  else _decoders(path, budget)),
                                     "budget_mib": None if budget is None else budget / MiB,
                                     "page_cache": cache, "load_average": load,
                                     "file_mib": path.stat().st_size / MiB}
        for (method, cold), row in best.items():
            read = best[(jobs[0][0], cold)]
            row["ratio_to_read"] = row["seconds"] / read["seconds"]
            row["cpu_ratio_to_read"] = row["cpu_seconds"] / max(1e-9, read["cpu_seconds"])
            rows.append(row)
    return rows
