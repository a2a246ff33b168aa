"""``rendspace bench``: run time against error, side by side with what a user would write instead.

The harness is a registry: each capability adds an entry (a function returning rows) with
:func:`register`. A row is a dict with at least ``bench``, ``case``, ``method``, ``seconds``
and ``max_rel_error`` (``max |out − ref| / max |ref|`` against a float64 reference); relight rows
also carry ``gb_per_s`` and ``fraction_of_bound``. Timings are the best of ``repeats`` runs after
one warm-up run (JIT compilation excluded). Tests check the errors; nothing asserts a time.
"""
from __future__ import annotations

import math

import os
import platform
import time
from dataclasses import dataclass

__all__ = ["BenchConfig", "register", "run_bench", "format_bench", "best_time", "traced_peak",
           "BENCHES"]

#: name → function(config, progress) -> list of row dicts.
BENCHES: dict = {}


@dataclass(frozen=True)
class BenchConfig:
    """Sizes of one bench run."""

    quick: bool = False
    lights: int = 16
    megapixels: float = 4.0
    repeats: int = 5
    seed: int = 20261213


def register(name: str):
    """Decorator adding a bench entry under ``name``."""
    def deco(fn):
        BENCHES[name] = fn
        return fn
    return deco


def traced_peak(fn):
    """``(fn(), peak)``: the result and the most memory [MB] Python held at once during the
    call (``tracemalloc``; numpy buffers included, C libraries' own buffers not)."""
    import tracemalloc

    tracemalloc.start()
    try:
        out = fn()
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    return out, peak / 1e6


def best_time(fn, repeats: int) -> float:
    """Best wall-clock time [s] of ``repeats`` calls of ``fn`` after one warm-up call."""
    fn()
    best = float("inf")
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        fn()
        best = min(best, time.perf_counter() - t0)
    return best


def _machine() -> dict:
    import numba
    import numpy as np

    info = {"python": platform.python_version(), "numpy": np.__version__,
            "numba": numba.__version__, "cpus": os.cpu_count(),
            "numba_threads": numba.get_num_threads(), "processor": platform.processor(),
            "OPENBLAS_CORETYPE": os.environ.get("OPENBLAS_CORETYPE")}
    try:
        from threadpoolctl import threadpool_info

        info["blas"] = [{k: d.get(k) for k in ("internal_api", "version", "num_threads",
                                                "architecture")} for d in threadpool_info()]
    except ImportError:  # optional
        pass
    return info


#: Largest sizes a bench takes (beyond them the basis alone outgrows a workstation's memory).
MAX_LIGHTS = 256
MAX_MEGAPIXELS = 100.0
MAX_REPEATS = 1000


def run_bench(*, quick: bool = False, lights: int | None = None, megapixels: float | None = None,
              repeats: int | None = None, only=None, progress=None) -> dict:
    """Run the registered benches.

    Parameters
    ----------
    quick : bool, optional
        Small sizes (8 lights × 0.25 MP, 3 repeats) for CI.
    lights, megapixels, repeats : optional
        Override the sizes (defaults 16 lights × 4 MP, 5 repeats).
    only : sequence of str, optional
        Names of the benches to run (default all).
    progress : callable, optional
        Receives one-line progress messages.

    Returns
    -------
    dict
        ``config``, ``machine``, ``rows`` and ``warnings`` (per entry, the distinct
        :class:`RendspaceWarning` messages its runs raised).
    """
    from ..errors import InputError
    from . import relight as _relight  # noqa: F401  (registers its entries)
    from . import sun as _sun  # noqa: F401
    from . import plan as _plan  # noqa: F401
    from . import fit as _fit  # noqa: F401  (registers its entries)
    from . import dome as _dome  # noqa: F401
    from . import ingest as _ingest  # noqa: F401
    from . import mix as _mix  # noqa: F401
    from . import exr as _exr  # noqa: F401
    from . import batch as _batch  # noqa: F401
    from . import align as _align  # noqa: F401
    from . import startup as _startup  # noqa: F401
    from . import animation as _animation  # noqa: F401
    from . import scale as _scale  # noqa: F401
    from . import stream_read as _stream_read  # noqa: F401
    from . import neardup as _neardup  # noqa: F401
    from . import weather as _weather  # noqa: F401
    from . import compress as _compress  # noqa: F401

    cfg = BenchConfig(
        quick=quick,
        lights=lights if lights is not None else (8 if quick else 16),
        megapixels=megapixels if megapixels is not None else (0.25 if quick else 4.0),
        repeats=repeats if repeats is not None else (3 if quick else 5),
    )
    for what, value, hi in (("--lights", cfg.lights, MAX_LIGHTS),
                            ("--megapixels", cfg.megapixels, MAX_MEGAPIXELS),
                            ("--repeats", cfg.repeats, MAX_REPEATS)):
        if not (math.isfinite(value) and 0 < value <= hi):
            raise InputError(f"bench {what} must be a positive number up to {hi:g}, "
                             f"got {value:g}")
    names = list(BENCHES) if only is None else list(only)
    unknown = [n for n in names if n not in BENCHES]
    if unknown:
        raise InputError(f"unknown bench(es) {', '.join(unknown)}; valid: {', '.join(BENCHES)}")
    say = progress or (lambda m: None)
    rows = []
    warned: dict[str, list[str]] = {}
    from ..errors import MissingExtraError, collect_warnings
    from ..extras import requires_extra

    for name in names:
        say(f"bench {name} …")
        try:
            # the synthetic inputs clip on purpose: what the library says about them is kept
            # with the result (``warnings``), not printed among the rows
            with collect_warnings() as said:
                rows.extend(BENCHES[name](cfg, say))
            if said:
                warned[name] = list(dict.fromkeys(said))
        except ImportError as exc:   # the rendered ground truths need the demo extra
            err = requires_extra(exc, f"the {name} bench")
            if not isinstance(err, MissingExtraError):
                raise
            say(f"  skipped: {err}")
            rows.append({"bench": name, "case": "skipped", "storage": "", "method": "—",
                         "seconds": None, "max_rel_error": None, "note": str(err)})
    return {"config": cfg.__dict__, "machine": _machine(), "rows": rows, "warnings": warned}


def _fmt(v, spec):
    if v is None:
        width = "".join(ch for ch in spec.split(".")[0] if ch.isdigit())
        return "—".rjust(int(width or 1))
    return format(v, spec)


def format_bench(result: dict) -> str:
    """Plain-text table of a bench result."""
    cfg = result["config"]
    lines = [f"rendspace bench: {cfg['lights']} lights × {cfg['megapixels']:g} MP, best of "
             f"{cfg['repeats']} (machine: {result['machine']['cpus']} CPUs, numba "
             f"{result['machine']['numba_threads']} threads)"]
    head = (f"{'bench':<9} {'case':<22} {'storage':<8} {'method':<30} {'seconds':>9} "
            f"{'GB/s':>6} {'of bound':>8} {'max rel err':>11}")
    lines += [head, "-" * len(head)]
    for r in result["rows"]:
        lines.append(
            f"{r['bench']:<9} {r['case']:<22} {r.get('storage', ''):<8} {r['method']:<30} "
            f"{_fmt(r.get('seconds'), '9.4f')} {_fmt(r.get('gb_per_s'), '6.1f')} "
            f"{_fmt(r.get('fraction_of_bound'), '8.2f')} {_fmt(r.get('max_rel_error'), '11.2e')}"
        )
    notes = [r["note"] for r in result["rows"] if r.get("note")]
    if notes:
        lines.append("")
        lines += [f"note: {n}" for n in dict.fromkeys(notes)]
    return "\n".join(lines)
