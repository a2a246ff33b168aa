"""Scale bench: wall time and peak RSS of info, relight, fit and a day of daylight frames on a
space file, streamed from a lazy ``load_space`` within a memory budget against reading the whole
basis first (``load_space(lazy=False)``, what the package did before).

Each job runs in a fresh Python process (``sys.executable``) so that its peak RSS
(``ru_maxrss``) is its own; the child reports the RSS after its imports (``base_rss_mib``, the
interpreter, numpy, numba and OpenImageIO) and the seconds of the job itself, load included,
start-up excluded. The space is :func:`~rendspace_photo.bench.relight.make_basis` of
``cfg.lights`` × ``cfg.megapixels``, stored half, written just before: **the page cache is warm**
(this bench never drops the cache, which needs root and would disturb other jobs on the
machine). Peak RSS is ``VmHWM`` (:func:`peak_rss`). The budget of the streamed rows is a
quarter of the half basis (at least 8 MiB), so every streamed job runs on a space four times
its budget; a fit adds what it holds whatever the budget (:func:`~rendspace_photo.inverse.fit.\
fit_memory`: target, fitted image, pixel weights — 60 bytes a pixel) and 32 MiB for its chunks.

Row keys beyond the harness's: ``peak_rss_mib``, ``base_rss_mib``, ``budget_mib``,
``basis_mib`` (the half basis in memory), ``file_mib``, ``page_cache``; ``max_rel_error`` is
the streamed result against the in-memory one (``max |a − b| / max |b|``; 0 = identical).
"""
from __future__ import annotations

import json
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..inverse.fit import fit_memory
from . import BenchConfig, register
from .relight import make_basis

__all__ = ["JOBS", "QUICK_JOBS", "run_job", "peak_rss"]

#: The jobs, as the child process runs them.
JOBS = ("info", "relight", "fit", "daylight")
#: With ``--quick`` (CI): four child processes, a few seconds.
QUICK_JOBS = ("info", "relight")
_FRAMES = 48        # a day of daylight frames (one steering matrix row each)

_CHILD = r"""
import json, sys, time
import numpy as np
from rendspace_photo.bench.scale import peak_rss, run_job
path, job, lazy, budget, out = sys.argv[1], sys.argv[2], sys.argv[3] == "1", sys.argv[4], \
    sys.argv[5]
base = peak_rss()
t0 = time.perf_counter()
result = run_job(path, job, lazy=lazy, budget=None if budget == "-" else budget)
secs = time.perf_counter() - t0
np.save(out, result)
print(json.dumps({"seconds": secs, "base_rss": base, "peak_rss": peak_rss()}))
"""


def peak_rss() -> int:
    """This process's peak resident set size [bytes]: ``VmHWM`` of ``/proc/self/status`` (the
    high-water mark of this program's own memory; ``ru_maxrss`` would carry the parent's peak
    across ``fork``/``exec`` on Linux), else ``ru_maxrss``."""
    try:
        with open("/proc/self/status", encoding="ascii") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) * 1024
    except OSError:   # pragma: no cover (not Linux)
        pass
    import resource

    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024


def run_job(path, job: str, *, lazy: bool, budget=None) -> np.ndarray:
    """Run one job on the space at ``path``; its numeric result (for the comparison)."""
    from ..analysis import space_report
    from ..budget import memory_limit
    from ..daylight.animate import day_frames
    from ..inverse.fit import fit
    from ..io.store import load_space
    from ..relight import relight

    with memory_limit(budget):
        space = load_space(path, lazy=lazy)
        N = space.n_lights
        rng = np.random.default_rng(5)
        if job == "info":
            rep = space_report(space)
            return np.array([li["max"] for li in rep["lights"]] + [rep["condition"]])
        if job == "relight":
            return relight(space, {n: float(w) for n, w in zip(space.names,
                                                                rng.uniform(0, 1, N))})
        if job == "fit":
            target = relight(space, {n: float(w) for n, w in zip(space.names,
                                                                  rng.uniform(0, 1, N))})
            return fit(space, target).matrices[:, 0, 0]
        if job == "daylight":
            omega = rng.uniform(0, 1, (_FRAMES, N))
            sums = [float(f.sum(dtype=np.float64)) for f in day_frames(space, omega)]
            return np.array(sums)
    raise ValueError(f"unknown scale job {job!r}")


def _child(path, job, lazy, budget, out) -> dict:
    res = subprocess.run([sys.executable, "-c", _CHILD, str(path), job, "1" if lazy else "0",
                          budget or "-", str(out)], capture_output=True, text=True, timeout=3600)
    if res.returncode:
        raise RuntimeError(f"scale bench job {job} failed: {res.stderr.strip()[-400:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


@register("scale")
def bench_scale(cfg: BenchConfig, say) -> list[dict]:
    from ..io.store import save_space
    from ..space import RenderingSpace

    MiB = 1 << 20
    rows = []
    with tempfile.TemporaryDirectory(prefix="rendspace-scale-") as d:
        path = Path(d) / "space.exr"
        B = make_basis(cfg)
        N, H, W, C = B.shape
        save_space(RenderingSpace(B, [f"l{n:03d}" for n in range(N)]), path)
        del B
        basis = N * H * W * C * 2
        case = f"{N} × {H * W / 1e6:.2f} MP half"
        for job in (QUICK_JOBS if cfg.quick else JOBS):
            budget = max(8 * MiB, basis // 4)
            if job == "fit":   # the target and its companions are held whatever the budget
                budget += fit_memory(H, W, C) + 32 * MiB
            say(f"  scale {job} {case}")
            got = {}
            for lazy in (False, True):
                out = Path(d) / f"{job}_{int(lazy)}.npy"
                r = _child(path, job, lazy, f"{budget // MiB}M" if lazy else None, out)
                got[lazy] = np.load(out)
                rows.append({
                    "bench": "scale", "case": case, "storage": "half",
                    "method": f"{job} {'streamed' if lazy else 'in memory'}",
                    "seconds": r["seconds"], "max_rel_error": None,
                    "peak_rss_mib": r["peak_rss"] / MiB, "base_rss_mib": r["base_rss"] / MiB,
                    "budget_mib": budget / MiB if lazy else None, "basis_mib": basis / MiB,
                    "file_mib": path.stat().st_size / MiB, "page_cache": "warm (just written)"})
            ref = got[False]
            scale = float(np.max(np.abs(ref))) or 1.0
            rows[-1]["max_rel_error"] = float(np.max(np.abs(got[True] - ref))) / scale
    return rows
