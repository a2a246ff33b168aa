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

The space file is written row block by row block (:func:`write_space_rows`: the basis is never
held, so the issue's 24 MP and 64-light sizes can be built directly in the store) through
``SpaceWriter`` (the file ``rendspace ingest`` writes), without a stored Gram matrix (a fit
runs its Gram pass), in a temporary folder of ``RENDSPACE_BENCH_DIR``
(default the system's temporary folder), PIZ-compressed (or ``RENDSPACE_BENCH_COMPRESSION``:
``none`` makes a space larger than RAM a file larger than the page cache, read at the disk's
speed). The in-memory rows are run only while the half
basis fits :data:`IN_MEMORY_FRACTION` of RAM (reading it whole holds it twice).

``scheduler``: the streamed ``info``, ``relight`` and ``fit`` also run on Dask
(:mod:`rendspace_photo.cluster`): ``threads`` (Dask's thread pool) and ``cluster`` (a
``distributed.LocalCluster`` of two single-thread workers in the child process,
``processes=False``, started before the clock; its workers' memory is in the child's RSS).

Cold page cache: :func:`evict` drops the file's own pages from the page cache
(``posix_fadvise(POSIX_FADV_DONTNEED)`` on the file, no root, nothing else evicted; the row
records how much ``Cached`` fell). The ``read`` job (OpenImageIO alone reading every scanline,
in 64 MiB blocks: the disk's and the decoder's time) and a streamed relight then run cold, each
after an eviction.

Ingest: :func:`write_frames` writes one half PIZ EXR frame per light of the same values, the
``decode`` job reads them whole with OpenImageIO alone (the decode bound) and the ``ingest`` job
runs ``rendspace ingest`` on them within the budget (the frames read in place), and the
``ingest-spooled`` job the same ingest through the scratch spool (the path before); the ingested
space's ``info`` must equal the bench space's (``max_rel_error``). Left out when the disk cannot
hold the frames and the output, or (the spooled row) the scratch spool (a row says so).

Row keys beyond the harness's: ``peak_rss_mib``, ``base_rss_mib``, ``budget_mib``,
``basis_mib`` (the half basis in memory), ``file_mib``, ``page_cache``, ``scheduler``;
``max_rel_error`` is the result against the in-memory one, or against the local streamed one
when the in-memory job was not run (``max |a − b| / max |b|``; 0 = identical).
"""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

from ..inverse.fit import fit_memory
from . import BenchConfig, register

__all__ = ["JOBS", "QUICK_JOBS", "SCHEDULED_JOBS", "SCHEDULERS", "run_job", "peak_rss",
           "write_space_rows", "write_frames", "decode_frames", "ingest_frames",
           "ingest_budget", "evict",
           "read_file"]

#: The jobs, as the child process runs them.
JOBS = ("info", "relight", "fit", "daylight")
#: With ``--quick`` (CI): five child processes, a few seconds.
QUICK_JOBS = ("info", "relight")
#: Streamed jobs also run on each Dask scheduler of :data:`SCHEDULERS`.
SCHEDULED_JOBS = ("info", "relight", "fit")
#: ``local`` (no Dask), ``threads`` (Dask's thread pool), ``cluster`` (a two-worker LocalCluster).
SCHEDULERS = ("local", "threads", "cluster")
#: The in-memory rows run while the half basis is at most this fraction of RAM.
IN_MEMORY_FRACTION = 0.125
#: Daylight frames run while the half basis is at most this [bytes] (48 frames of 24 MP are 13 GB
#: of output).
DAYLIGHT_MAX_BASIS = 1 << 30
#: Above this half basis [bytes] every job is a decode of gigabytes (minutes on the 2-core
#: machine): only ``relight`` runs on every scheduler, ``info`` and ``fit`` locally.
LARGE_BASIS = 2 << 30
_FRAMES = 48        # a day of daylight frames (one steering matrix row each)

_CHILD = r"""
import json, sys, time
import numpy as np
from rendspace_photo.bench.scale import peak_rss, run_job
path, job, lazy, budget, sched, out = sys.argv[1], sys.argv[2], sys.argv[3] == "1", \
    sys.argv[4], sys.argv[5], sys.argv[6]
lc = None
if sched == "cluster":
    from distributed import LocalCluster
    lc = LocalCluster(n_workers=2, threads_per_worker=1, processes=False, dashboard_address=":0")
    sched = lc.scheduler_address
base = peak_rss()
t0 = time.perf_counter()
result = run_job(path, job, lazy=lazy, budget=None if budget == "-" else budget,
                 scheduler=None if sched == "local" else sched)
secs = time.perf_counter() - t0
np.save(out, result)
print(json.dumps({"seconds": secs, "base_rss": base, "peak_rss": peak_rss()}))
if lc is not None:
    lc.close()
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


def run_job(path, job: str, *, lazy: bool, budget=None, scheduler=None) -> np.ndarray:
    """Run one job on the space at ``path`` (on ``scheduler``: :mod:`rendspace_photo.cluster`);
    its numeric result (for the comparison)."""
    from ..analysis import space_report
    from ..budget import memory_limit
    from ..cluster import use_scheduler
    from ..daylight.animate import day_frames
    from ..inverse.fit import fit
    from ..io.store import load_space
    from ..relight import relight

    if job == "read":
        return read_file(path)
    if job == "decode":
        return decode_frames(path)
    if job == "ingest":
        return ingest_frames(path, Path(path).parent / "ingested.exr", budget)
    if job == "ingest-spooled":
        return ingest_frames(path, Path(path).parent / "ingested.exr", budget, in_place=False)
    with memory_limit(budget), use_scheduler(scheduler):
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


def read_file(path, *, block_bytes: int = 64 << 20) -> np.ndarray:
    """Every scanline of an EXR file read with OpenImageIO alone, as stored, in blocks of about
    ``block_bytes`` (32-row multiples): the read bound of a streamed pass. Returns the sum of
    the last block (so the read cannot be skipped)."""
    from ..io.oiio_files import _oiio, open_input

    oiio = _oiio()
    inp = open_input(path, streamed=True)
    try:
        spec = inp.spec()
        row = spec.width * spec.nchannels * 2
        rows = max(32, block_bytes // row // 32 * 32)
        last = None
        for y0 in range(0, spec.height, rows):
            last = inp.read_scanlines(0, 0, y0, min(spec.height, y0 + rows), 0, 0,
                                      spec.nchannels, oiio.HALF)
    finally:
        inp.close()
    return np.array([float(np.asarray(last, np.float32).sum())])


def evict(path) -> int:
    """Drop ``path``'s pages from the page cache (``POSIX_FADV_DONTNEED``; clean pages only, so
    after its fsync); returns by how much ``Cached`` of ``/proc/meminfo`` fell [bytes]."""
    before = _cached()
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
        os.posix_fadvise(fd, 0, 0, os.POSIX_FADV_DONTNEED)
    finally:
        os.close(fd)
    return before - _cached()


def _cached() -> int:
    with open("/proc/meminfo", encoding="ascii") as f:
        for line in f:
            if line.startswith("Cached:"):
                return int(line.split()[1]) * 1024
    return 0   # pragma: no cover


#: Rows of one noise band of :func:`_basis_rows` (each drawn from its own generator).
_NOISE_ROWS = 32


def _basis_rows(cfg: BenchConfig, H: int, W: int, y0: int, y1: int,
                lights=None) -> np.ndarray:
    """Rows ``y0 … y1 − 1`` of a smooth positive noisy basis ``(n, rows, W, 3)`` float32 (the
    model of :func:`~rendspace_photo.bench.relight.make_basis`: a soft spot per light, 10 %
    noise), drawn from generators seeded by (seed, light) and, for the noise, by (seed, light,
    band) for bands of :data:`_NOISE_ROWS` rows, so that the values do not depend on how the
    rows are cut into blocks (the space file and the per-light frames of the ``ingest`` job are
    written in blocks of different heights); ``lights`` (default all ``cfg.lights``) are the
    light indices wanted."""
    idx = range(cfg.lights) if lights is None else lights
    out = np.empty((len(idx), y1 - y0, W, 3), np.float32)
    y = np.linspace(-1, 1, H, dtype=np.float32)[y0:y1, None]
    x = np.linspace(-1, 1, W, dtype=np.float32)[None, :]
    B = _NOISE_ROWS
    for i, n in enumerate(idx):
        g = np.random.default_rng((cfg.seed, n))
        cx, cy = g.uniform(-0.7, 0.7, 2)
        amp, colour = np.float32(g.uniform(0.2, 2.0)), g.uniform(0.5, 1.0, 3).astype(np.float32)
        base = amp / (1 + 4 * ((x - cx) ** 2 + (y - cy) ** 2))
        noise = np.empty((y1 - y0, W, 3), np.float32)
        for b in range(y0 // B, -(-y1 // B)):
            band = np.random.default_rng((cfg.seed, n, b)).random((min(B, H - b * B), W, 3),
                                                                  np.float32)
            r0, r1 = max(y0, b * B), min(y1, (b + 1) * B)
            noise[r0 - y0:r1 - y0] = band[r0 - b * B:r1 - b * B]
        out[i] = base[:, :, None] * (np.float32(0.9) + np.float32(0.1) * noise) * colour
    return out


def _size(cfg: BenchConfig) -> tuple[int, int]:
    """``(H, W)`` of a ``cfg.megapixels`` image of 4:3 aspect."""
    W = int(round(np.sqrt(cfg.megapixels * 1e6 * 4 / 3)))
    return int(round(cfg.megapixels * 1e6 / W)), W


def _block_rows(n_values_per_row: int, block_bytes: int) -> int:
    """Rows of a float32 block of about ``block_bytes`` (a multiple of 32, at least 32)."""
    return max(32, block_bytes // (n_values_per_row * 4) // 32 * 32)


def write_frames(folder, cfg: BenchConfig, *, block_bytes: int = 256 << 20) -> list[Path]:
    """One half RGB EXR frame per light of :func:`_basis_rows` (PIZ, as a renderer's light
    group or a converted capture would be), ``folder/l000.exr`` …, written row block by row
    block: the input of the ``ingest`` job, whose space equals :func:`write_space_rows`'s."""
    from ..io.halfconv import to_half_interleaved
    from ..io.oiio_files import _oiio

    oiio = _oiio()
    H, W = _size(cfg)
    rows = _block_rows(W * 3, block_bytes)
    paths = []
    for n in range(cfg.lights):
        path = Path(folder) / f"l{n:03d}.exr"
        spec = oiio.ImageSpec(W, H, 3, oiio.HALF)
        spec.channelnames = ("R", "G", "B")
        spec.attribute("compression", "piz")
        out = oiio.ImageOutput.create(str(path))
        if out is None or not out.open(str(path), spec):
            raise OSError(f"cannot write {str(path)!r}: {oiio.geterror()}")
        try:
            for y0 in range(0, H, rows):
                y1 = min(H, y0 + rows)
                inter, _ = to_half_interleaved(_basis_rows(cfg, H, W, y0, y1, [n]))
                if not out.write_scanlines(y0, y1, 0, inter):
                    raise OSError(f"cannot write {str(path)!r}: {out.geterror()}")
        finally:
            out.close()
        paths.append(path)
    return paths


def decode_frames(folder) -> np.ndarray:
    """Every ``*.exr`` frame of ``folder`` read whole as float32 by OpenImageIO alone, one after
    the other (the decode bound of an ingest). Returns each frame's maximum."""
    from ..io.oiio_files import _oiio, open_input

    oiio = _oiio()
    maxima = []
    for path in sorted(Path(folder).glob("*.exr")):
        inp = open_input(path)
        try:
            img = inp.read_image(0, 0, 0, 3, oiio.FLOAT)
        finally:
            inp.close()
        maxima.append(float(np.max(img)))
        del img
    return np.array(maxima)


def ingest_frames(folder, output, budget, *, in_place: bool | None = None) -> np.ndarray:
    """``rendspace ingest folder/*.exr -o output --memory budget`` in this process (the command
    a user runs: streamed, the frames read in place, the Gram matrix accumulated on the way).
    Returns ``[exit status]``. ``in_place=False``: the same ingest through the scratch spool
    (what ``rendspace ingest`` ran before the frames were read in place), through the API."""
    from ..cli.main import main

    frames = [f"{p.stem}={p}" for p in sorted(Path(folder).glob("*.exr"))]
    if in_place is False:
        from ..budget import memory_limit, parse_memory
        from ..ingest import ingest_to_file, plan_from_args

        with memory_limit(parse_memory(budget)):
            ingest_to_file(plan_from_args(frames), output, force=True, in_place=False)
        return np.array([0])
    status = main(["ingest", *frames, "-o", str(output), "--force"]
                  + (["--memory", budget] if budget else []))
    if status:
        raise RuntimeError(f"rendspace ingest exited with {status} (its error is above)")
    return np.array([status])


def ingest_budget(n: int, H: int, W: int) -> int:
    """The ``ingest`` job's budget [bytes]: a quarter of the half basis, or what an ingest
    holds whatever the budget when that is more (:data:`~rendspace_photo.ingest.pipeline.\
FRAMES_HELD` float32 frames, OpenEXR's line buffers, 64 rows of blocks:
    :func:`~rendspace_photo.ingest.pipeline.write_plan`)."""
    from ..blocks import PIZ_ROWS
    from ..ingest.pipeline import FRAMES_HELD
    from ..io.writer import EXR_THREADS, exr_buffer_bytes

    held = FRAMES_HELD["decode"] * H * W * 3 * 4 + exr_buffer_bytes(
        EXR_THREADS, PIZ_ROWS * W * n * 3 * 2) + 64 * n * W * 3 * 9
    return max(n * H * W * 3 * 2 // 4, held + (8 << 20))


def write_space_rows(path, cfg: BenchConfig, *, block_bytes: int = 256 << 20,
                     compression: str = "piz") -> tuple:
    """Write a ``cfg.lights`` × ``cfg.megapixels`` half space file of :func:`_basis_rows` row
    block by row block (blocks of about ``block_bytes`` as float32; the basis is never held)
    through :class:`~rendspace_photo.io.writer.SpaceWriter` — the file ``rendspace ingest``
    writes — without a stored Gram matrix (a fit runs its Gram pass), with ``compression``
    (:data:`~rendspace_photo.io.writer.COMPRESSIONS`). Returns the basis shape ``(N, H, W, 3)``.
    """
    from ..io.store import header
    from ..io.writer import SpaceWriter
    from ..space import RenderingSpace

    N = cfg.lights
    H, W = _size(cfg)
    names = [f"l{n:03d}" for n in range(N)]
    meta = header(RenderingSpace(np.zeros((N, 1, 1, 3), np.float32), names), "half")
    rows = _block_rows(N * W * 3, block_bytes)
    with SpaceWriter(path, meta=meta, shape=(N, H, W, 3), force=True, gram=False,
                     compression=compression) as out:
        for y0 in range(0, H, rows):
            out.write(_basis_rows(cfg, H, W, y0, min(H, y0 + rows)))
    return N, H, W, 3


def _child(path, job, lazy, budget, out, scheduler="local") -> dict:
    res = subprocess.run([sys.executable, "-c", _CHILD, str(path), job, "1" if lazy else "0",
                          budget or "-", scheduler, str(out)], capture_output=True, text=True,
                         timeout=3600)
    if res.returncode:
        raise RuntimeError(f"scale bench job {job} failed: {res.stderr.strip()[-400:]}")
    return json.loads(res.stdout.strip().splitlines()[-1])


def plan(cfg: BenchConfig, basis: int, in_memory: bool) -> list[tuple]:
    """The child jobs of one run, in order: ``(job, streamed, scheduler, cold)``.

    Every job runs in memory (when ``in_memory``) and streamed on each scheduler, then a cold
    ``read`` and a cold streamed ``relight``. Above :data:`LARGE_BASIS` (every job a decode of
    gigabytes) the relight and its cold pair come first and run on every scheduler, ``info``
    and ``fit`` run streamed and local only, and no daylight day; above four times that, every
    job runs locally only.
    """
    if cfg.quick:
        return [(j, lazy, s, False) for j in QUICK_JOBS for lazy, s in
                ((False, "local"), (True, "local")) + (((True, "threads"),)
                                                       if j == "relight" else ())]
    large = basis > LARGE_BASIS
    out = []
    cold = [("read", False, "local", True), ("relight", True, "local", True)]
    for job in (("relight", "info", "fit") if large else JOBS):
        if in_memory and not (large and job != "relight"):
            out.append((job, False, "local", False))
        scheds = SCHEDULERS if job in SCHEDULED_JOBS and not (large and job != "relight") \
            and basis <= 4 * LARGE_BASIS else ("local",)
        out += [(job, True, s, False) for s in scheds]
        if large and job == "relight":
            out += cold
    return out if large else out + cold


@register("scale")
def bench_scale(cfg: BenchConfig, say) -> list[dict]:
    MiB = 1 << 20
    rows: list[dict] = []
    ram = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    with tempfile.TemporaryDirectory(prefix="rendspace-scale-", dir=os.environ.get(
            "RENDSPACE_BENCH_DIR")) as d:
        path = Path(d) / "space.exr"
        compression = os.environ.get("RENDSPACE_BENCH_COMPRESSION", "piz")
        say(f"  scale: writing {cfg.lights} × {cfg.megapixels:g} MP half, {compression}")
        N, H, W, C = write_space_rows(path, cfg, compression=compression)
        basis = N * H * W * C * 2
        case = f"{N} × {H * W / 1e6:.2f} MP half"
        common = {"bench": "scale", "case": case, "storage": "half", "basis_mib": basis / MiB,
                  "file_mib": path.stat().st_size / MiB, "compression": compression}
        refs: dict = {}
        for job, lazy, sch, cold in plan(cfg, basis, basis <= IN_MEMORY_FRACTION * ram):
            budget = max(8 * MiB, basis // 4)
            if job == "fit":   # the target and its companions are held whatever the budget
                budget += fit_memory(H, W, C) + 32 * MiB
            cache = "warm (just written or read)"
            if cold:
                cache = f"cold (evicted: Cached fell {evict(path) / MiB:.0f} MiB)"
            method = ("read, OpenImageIO alone" if job == "read" else
                      f"{job} {'streamed' if lazy else 'in memory'}"
                      + ("" if sch == "local" else f" on {sch}")) + (" (cold)" if cold else "")
            say(f"  scale {method} {case}")
            out = Path(d) / f"{job}_{int(lazy)}_{sch}_{int(cold)}.npy"
            r = _child(path, job, lazy, f"{budget // MiB}M" if lazy else None, out, sch)
            got = np.load(out)
            ref = refs.setdefault(job, got)   # the first run of a job: in memory, or local
            err = None if got is ref else (float(np.max(np.abs(got - ref)))
                                           / (float(np.max(np.abs(ref))) or 1.0))
            rows.append(dict(common, method=method, scheduler=sch if job != "read" else "-",
                             seconds=r["seconds"], max_rel_error=err,
                             peak_rss_mib=r["peak_rss"] / MiB, base_rss_mib=r["base_rss"] / MiB,
                             budget_mib=budget / MiB if lazy else None, page_cache=cache))
        rows += _ingest_rows(cfg, Path(d), common, refs.get("info"), say)
    return rows


def _ingest_rows(cfg: BenchConfig, d: Path, common: dict, info_ref, say) -> list[dict]:
    """The ``decode`` and ``ingest`` jobs on one half EXR frame per light (:func:`write_frames`),
    and ``info`` of the ingested space against ``info_ref`` (the bench space's): the lights'
    maxima (``max_rel_error``) and the condition number (``condition_rel_diff``: from the
    stored cross-band Gram against a Gram pass, so equal to its rounding times the condition).
    Then ``ingest-spooled``, the same ingest through the scratch spool (the path before the
    frames were read in place), when the disk holds the spool.

    Left out, with a row saying so, when the disk cannot hold the frames and the ingested space
    (and the spooled row when it cannot also hold the scratch spool, ``N·H·W·12`` bytes):
    measured against :func:`shutil.disk_usage` first."""
    import shutil

    MiB = 1 << 20
    H, W = _size(cfg)
    N = cfg.lights
    need = 2 * int(common["file_mib"] * MiB) + (1 << 30)
    spool = N * H * W * 12
    free = shutil.disk_usage(d).free
    if free < need:
        say(f"  scale ingest: left out ({need / 2**30:.1f} GiB of disk needed, "
            f"{free / 2**30:.1f} free)")
        return [dict(common, method="ingest streamed", scheduler="local", seconds=None,
                     max_rel_error=None, skipped=f"needs {need / 2**30:.1f} GiB of disk "
                     f"(frames, output), {free / 2**30:.1f} GiB free")]
    frames = d / "frames"
    frames.mkdir()
    say(f"  scale: writing {N} half EXR frames of {H * W / 1e6:.2f} MP")
    write_frames(frames, cfg)
    frames_mib = sum(f.stat().st_size for f in frames.iterdir()) / MiB
    budget = ingest_budget(N, H, W)
    rows = []
    jobs = [("decode", False), ("ingest", True)]
    if shutil.disk_usage(d).free >= need - int(common["file_mib"] * MiB) + spool:
        jobs.append(("ingest-spooled", True))
    else:
        rows.append(dict(common, method="ingest through the scratch spool (before)",
                         scheduler="local", seconds=None, max_rel_error=None,
                         skipped=f"its spool needs {spool / 2**30:.1f} GiB of disk more"))
    for job, lazy in jobs:
        say(f"  scale {job} {common['case']}")
        out = d / f"{job}.npy"
        r = _child(frames, job, lazy, f"{budget // MiB}M" if lazy else None, out)
        err = cond = None
        if job != "decode":
            ingested = d / "ingested.exr"
            _child(ingested, "info", True, f"{budget // MiB}M", d / "info_ingested.npy")
            got = np.load(d / "info_ingested.npy")
            if info_ref is not None:   # the lights' maxima, then the condition number
                err = float(np.max(np.abs(got[:-1] - info_ref[:-1]))) / (
                    float(np.max(np.abs(info_ref[:-1]))) or 1.0)
                cond = abs(float(got[-1] - info_ref[-1])) / abs(float(info_ref[-1]))
            ingested.unlink()
        rows.append(dict(common, method={
            "decode": "decode, OpenImageIO alone",
            "ingest": "ingest streamed (rendspace ingest, frames read in place)",
            "ingest-spooled": "ingest through the scratch spool (before)"}[job],
                         scheduler="local", seconds=r["seconds"], max_rel_error=err,
                         peak_rss_mib=r["peak_rss"] / MiB, base_rss_mib=r["base_rss"] / MiB,
                         budget_mib=budget / MiB if lazy else None, frames_mib=frames_mib,
                         condition_rel_diff=cond, page_cache="warm (frames just written)"))
    shutil.rmtree(frames)
    return rows
