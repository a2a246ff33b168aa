"""Start-up benchmark: how long a user waits for a command, beside ``python -c pass``.

Each row runs a command in a fresh interpreter (as the ``rendspace`` console script does) and
keeps the best wall time of ``repeats`` runs after one unrecorded run (which warms the file
cache), next to the interpreter's own start (``python -c pass``) and ``import numpy`` measured
in the same run; ``ratio_to_python`` is the command's time over ``python -c pass``. The space
is the demo room's shape (5 lights key, fill, rim, lamp, ambient, 480×360, half), with
synthetic pixels.

The full run adds the first run after a fresh install: ``relight`` and ``fit`` in an empty
numba cache folder (every kernel they use is compiled), then ``rendspace warmup`` into that
folder and the same commands again (the cache is loaded) — the cost ``make setup`` moves out
of the user's first command.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from . import BenchConfig, register

__all__ = ["bench_startup"]

_MAIN = "import sys; from rendspace_photo.cli import main; sys.exit(main(sys.argv[1:]))"
_NAMES = ["key", "fill", "rim", "lamp", "ambient"]


def _env(**extra) -> dict:
    root = str(Path(__file__).resolve().parents[2])
    env = {**os.environ, **extra}
    env["PYTHONPATH"] = os.pathsep.join([root] + [p for p in [env.get("PYTHONPATH")] if p])
    return env


def _wall(argv, env) -> float:
    # cwd: a neutral folder, since `python -c` puts the working folder first on sys.path
    t0 = time.perf_counter()
    subprocess.run(argv, env=env, check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, cwd=tempfile.gettempdir())
    return time.perf_counter() - t0


def _best(argv, env, repeats: int) -> float:
    _wall(argv, env)
    return min(_wall(argv, env) for _ in range(max(1, repeats)))


def _files(d: Path):
    from ..bench.mix import synthetic_basis
    from ..io.images import write_image
    from ..io.store import save_space
    from ..space import LightInfo, RenderingSpace

    imgs = synthetic_basis(len(_NAMES), 480, 360, seed=13)
    sp = RenderingSpace(imgs, _NAMES, lights=[LightInfo()] * 4 + [LightInfo(kind="ambient")])
    save_space(sp, d / "space.exr")
    w = np.array([1.5, 0.5, 1.0, 2.0, 1.0])
    write_image(d / "target.exr", np.tensordot(w, imgs.astype(np.float32), 1),
                colour_space="linear-srgb")
    return d / "space.exr", d / "target.exr"


def _row(method, seconds, base, note=None, **extra):
    r = {"bench": "startup", "case": extra.pop("case", "fresh interpreter"), "storage": "",
         "method": method, "seconds": seconds, "max_rel_error": None,
         "ratio_to_python": seconds / base if base else None, **extra}
    r["note"] = note or f"{method}: {r['ratio_to_python']:.1f}× python -c pass"
    return r


@register("startup")
def bench_startup(cfg: BenchConfig, say) -> list[dict]:
    py = sys.executable
    env = _env()
    reps = min(cfg.repeats, 2) if cfg.quick else max(2, cfg.repeats)
    rows = []
    with tempfile.TemporaryDirectory(prefix="rendspace-bench-startup-") as tmp:
        d = Path(tmp)
        space, target = _files(d)
        cli = [py, "-c", _MAIN]
        cases = [
            ("python -c pass", [py, "-c", "pass"]),
            ('python -c "import numpy"', [py, "-c", "import numpy"]),
            ("rendspace --help", cli + ["--help"]),
            ("rendspace info", cli + ["info", str(space)]),
            ("rendspace relight 3200K → PNG",
             cli + ["relight", str(space), "--set", "key=3200K", "-o", str(d / "x.png"),
                    "--force"]),
            ("rendspace fit (scalar)",
             cli + ["fit", str(space), str(target), "-o", str(d / "f.json"), "--force"]),
        ]
        base = None
        for method, argv in cases:
            t = _best(argv, env, reps)
            base = base or t
            rows.append(_row(method, t, base))
            say(f"  startup: {method} {t:.3f} s")
        if cfg.quick:
            return rows
        # the first run of a fresh install: an empty numba cache, then after `rendspace warmup`
        cache = d / "numba-cache"
        cache.mkdir()
        fresh = _env(NUMBA_CACHE_DIR=str(cache))
        firsts = [c for c in cases if c[0].startswith(("rendspace relight", "rendspace fit"))]
        for method, argv in firsts:
            t = _wall(argv, fresh)
            rows.append(_row(method, t, base, case="first run, empty cache",
                             note=f"{method}, first run of a fresh install (compiles): "
                             f"{t:.1f} s"))
            say(f"  startup: first {method} {t:.1f} s")
        for sub in cache.iterdir():          # the compiled code is gone: a fresh install again
            for f in sub.iterdir():
                f.unlink()
        t = _wall(cli + ["warmup"], fresh)
        rows.append(_row("rendspace warmup", t, base, case="set-up (make setup)",
                         note=f"rendspace warmup into an empty cache: {t:.1f} s, once"))
        for method, argv in firsts:
            t = _wall(argv, fresh)
            rows.append(_row(method, t, base, case="first run after warmup"))
            say(f"  startup: first {method} after warmup {t:.2f} s")
    return rows
