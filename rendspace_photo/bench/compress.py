"""Compressed basis: error against speed at several ranks, beside the full basis.

Cases: the rendered dome's 145 sky patches (``_fixtures.dome``, 96×72, the daylight bench's
fixture) relit by clear and overcast skies (``sky_patch_weights``), and the demo room (5 lights,
480×360) relit by a look with a 3200 K key. For every rank (and one ``error`` target) a row
with

* ``compress_s`` — :func:`~rendspace_photo.io.compressor.compress_space` from the saved full
  space (two passes), ``bytes`` of the file against ``full_bytes`` of the full (half) space;
* ``seconds`` — open the file and relight (``load_space`` + ``relight``, what ``rendspace
  relight`` does, the weight check included), against ``full_seconds`` for the full space
  file; ``compute_s`` — the product alone, in memory: the relight kernel on the half components
  with ``V_tᵀW`` per tile, against the same kernel on the full half basis (``full_compute_s``);
* ``rel_error`` — ``‖I_k − I‖ / ‖I‖`` of the relit image against the full basis in float64
  (the worst over the weights), ``bound`` — :func:`~rendspace_photo.io.compressed.check_weights`'s
  bound of it, and ``refused`` — how many of the weights the file refuses (bound above its
  stated error).

``route`` rows time the two factorisations of one tile (SVD against the Gram route). The quick
run uses a synthetic 16-light low-rank basis instead of the renders.

``budget`` rows (:func:`budget_rows`): compress of a space file (opened lazily) several times
the memory budget against the same compress with the whole budget of the machine: ``seconds``,
``peak_mb`` (tracemalloc's peak plus the decoder's stated overhead, which it cannot see),
``chunk_rows`` per read, and ``max_rel_diff`` of the reconstruction against the unbounded
file's (the same factors to float64 rounding, stored as float32).
"""
from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from . import BenchConfig, best_time, register

__all__ = ["bench_compress", "compress_rows", "budget_rows"]


def _weights_sets(kind, space):
    """The weights of a case: look-file mappings."""
    if kind == "dome":
        from ..daylight.coefficients import sky_patch_weights

        sun = np.array([0.5, -0.3, 0.81])
        out = []
        for sky in ("clear", "overcast"):
            w = sky_patch_weights(sky, sun / np.linalg.norm(sun))
            out.append({n: float(x) for n, x in zip(space.names, w)})
        return out
    if kind == "room":
        return [{"key": {"kelvin": 3200}, "fill": 0.5}, {}]
    rng = np.random.default_rng(1)
    return [{n: float(x) for n, x in zip(space.names, rng.random(space.n_lights) + .5)}]


def compress_rows(case: str, space, targets, *, kind: str, repeats: int) -> list[dict]:
    """Rows of one case: ``targets`` a list of ``{"rank": k}`` / ``{"error": e}``."""
    from ..io.compressed import check_weights
    from ..io.compressor import compress_space
    from ..relight.compressed import compressed_sum
    from ..io.store import load_space, save_space
    from ..lowrank import project_weights
    from ..relight import relight, resolve_for
    from ..relight.kernel import weighted_sum

    rows = []
    with tempfile.TemporaryDirectory() as d:
        full = Path(d) / "full.exr"
        save_space(space, full, storage="half")
        fspace = load_space(full, lazy=False)
        looks = _weights_sets(kind, fspace)
        Ws = [resolve_for(fspace, w) for w in looks]
        refs = [np.einsum("nmc,nhwc->hwm", W, fspace.images.astype(np.float64)) for W in Ws]
        t_full = best_time(lambda: relight(load_space(full), looks[0]), repeats)
        t_fc = best_time(lambda: weighted_sum(fspace.images, Ws[0]), 4 * repeats)
        rows.append({"bench": "compress", "case": case, "method": "full basis",
                     "storage": "half", "rank": fspace.n_lights, "seconds": t_full,
                     "compute_s": t_fc, "max_rel_error": None, "rel_error": 0.0,
                     "bytes": full.stat().st_size,
                     "note": f"{case}: full basis {fspace.n_lights} lights, open + relight "
                             f"{t_full * 1e3:.1f} ms, kernel {t_fc * 1e3:.2f} ms"})
        for i, tgt in enumerate(targets):
            small = Path(d) / f"c{i}.exr"
            t0 = time.perf_counter()
            rep = compress_space(fspace, small, force=True, **tgt)
            t_c = time.perf_counter() - t0
            c = load_space(small)
            cb = c.compressed
            errs, bounds, refused = [], [], 0
            for W, ref in zip(Ws, refs):   # the error of refused weights too, unchecked
                b = check_weights(cb, W, tolerance=float("inf"))
                refused += b["relative_error_bound"] > cb.tolerance
                out = compressed_sum(cb, W, check=False)
                errs.append(float(np.linalg.norm(out - ref) / np.linalg.norm(ref)))
                bounds.append(b["relative_error_bound"])
            comps = [cb.read_components(y0, y1, int(k), as_stored=True)
                     for (y0, y1), k in zip(cb.tiles, cb.ranks)]
            projected = [project_weights(V, Ws[0]) for V in cb.V]
            H, Wd = fspace.shape
            prod = np.empty((H, Wd, 3), np.float32)

            def compute():   # the same kernel as the full basis, on the components as stored
                for (y0, y1), U, P in zip(cb.tiles, comps, projected):
                    if U.shape[0]:
                        weighted_sum(U, P, out=prod[y0:y1])
                return prod

            def from_file():   # what relight does, the check's cost included, never refused
                s = load_space(small)
                W = resolve_for(s, looks[0])
                check_weights(s.compressed, W, tolerance=float("inf"))
                return compressed_sum(s.compressed, W, check=False)

            t_file = best_time(from_file, repeats)
            t_comp = best_time(compute, 4 * repeats)     # milliseconds: more runs, less noise
            label = (f"rank {tgt['rank']}" if "rank" in tgt else f"error ≤ {tgt['error']:g}")
            rows.append({"bench": "compress", "case": case, "method": f"compressed, {label}",
                         "storage": rep["storage"], "rank": rep["max_rank"], "seconds": t_file,
                         "compute_s": t_comp, "compress_s": t_c, "max_rel_error": None,
                         "rel_error": max(errs), "bound": max(bounds),
                         "refused": int(refused),
                         "weights": len(Ws), "stated_error": rep["stated_error"],
                         "overall_error": rep["overall_error"], "bytes": rep["bytes"],
                         "full_bytes": full.stat().st_size, "full_seconds": t_full,
                         "full_compute_s": t_fc, "speedup_compute": t_fc / t_comp,
                         "note": f"{case}: {label}: relit error {max(errs):.2e} (bound "
                                 f"{max(bounds):.2e}, {refused}/{len(Ws)} refused), open + "
                                 f"relight {t_file * 1e3:.1f} ms vs {t_full * 1e3:.1f} ms full, "
                                 f"product {t_comp * 1e3:.2f} ms vs kernel {t_fc * 1e3:.2f} ms, "
                                 f"{rep['bytes'] / full.stat().st_size:.0%} of the file"})
    return rows


def budget_rows(case: str, space, budget: str, *, target: dict) -> list[dict]:
    """Compress ``space`` (saved as half, opened lazily) unbounded and within ``budget``."""
    from ..blocks import read_overhead
    from ..budget import current_budget, memory_limit, parse_memory
    from ..io.compressed import load_compressed
    from ..io.compressor import compress_space
    from ..io.compressor import _chunk_rows
    from ..io.store import load_space, save_space
    from ..lowrank import tile_rows
    from . import traced_peak

    rows = []
    with tempfile.TemporaryDirectory() as d:
        full = Path(d) / "full.exr"
        save_space(space, full, storage="half")
        lazy = load_space(full)
        over = read_overhead(lazy.basis)
        outs: dict[str, np.ndarray] = {}
        for label, lim in (("whole budget", None), (f"budget {budget}", budget)):
            out = Path(d) / f"{len(outs)}.exr"
            b = current_budget() if lim is None else parse_memory(lim)
            with memory_limit(b):
                t0 = time.perf_counter()
                rep, peak = traced_peak(lambda: compress_space(lazy, out, storage="float",
                                                               **target))
                t = time.perf_counter() - t0
            outs[label] = load_compressed(out).read_all()
            rows.append({"bench": "compress", "case": f"{case} budget", "method": label,
                         "storage": "half", "seconds": t, "max_rel_error": None,
                         "peak_mb": (peak * 1e6 + over) / 2 ** 20, "budget_mb": b / 2 ** 20,
                         "basis_mb": lazy.nbytes() / 2 ** 20,
                         "chunk_rows": _chunk_rows(lazy.basis, tile_rows(*lazy.shape), b),
                         "rank": rep["max_rank"], "routes": rep["routes"]})
        a, c = outs.values()
        diff = float(np.abs(a - c).max() / np.abs(a).max())
        r = rows[-1]
        r.update({"max_rel_diff": diff, "time_ratio": r["seconds"] / rows[0]["seconds"]})
        r["note"] = (f"compress {case} ({r['basis_mb']:.0f} MiB half, lazy) in {budget}: "
                     f"{r['seconds']:.2f} s, peak {r['peak_mb']:.0f} MiB, chunks of "
                     f"{r['chunk_rows']} rows; whole budget {rows[0]['seconds']:.2f} s, peak "
                     f"{rows[0]['peak_mb']:.0f} MiB; reconstructions differ by {diff:.1e}")
    return rows


def _route_rows(case, space, repeats) -> list[dict]:
    from ..lowrank import factor_tile, tile_rows

    rows_t = tile_rows(*space.shape)
    block = space.images[:, :rows_t]
    out = []
    for route in ("svd", "gram"):
        t = best_time(lambda: factor_tile(block, error=1e-3, route=route), repeats)
        f = factor_tile(block, error=1e-3, route=route)
        out.append({"bench": "compress", "case": f"{case} route", "method": f"factor_tile {route}",
                    "storage": "float32", "seconds": t, "max_rel_error": None,
                    "rank": f["rank"], "route_used": f["route"],
                    "note": f"{case}: one tile {block.shape[0]}×{block[0].size} values, "
                            f"{route}: {t * 1e3:.1f} ms, rank {f['rank']} at error 1e-3"})
    return out


@register("compress")
def bench_compress(cfg: BenchConfig, say) -> list[dict]:
    from ..space import RenderingSpace

    if cfg.quick:   # synthetic: no renderer needed, seconds
        rng = np.random.default_rng(cfg.seed)
        B = np.tensordot(rng.random((16, 4)), rng.random((4, 96, 128, 3)), 1)
        B += 1e-3 * rng.standard_normal(B.shape)
        space = RenderingSpace(B.astype(np.float32), [f"l{i}" for i in range(16)])
        return (compress_rows("synthetic 16 × 128×96", space, [{"rank": 2}, {"rank": 4}],
                              kind="synthetic", repeats=cfg.repeats)
                + budget_rows("synthetic 16 × 128×96", space, "6M", target={"rank": 4}))
    from rendspace_photo._fixtures.dome import patch_space, render_dome
    from rendspace_photo._fixtures.room import render_room

    from .dome import DOME_SIZE

    rows = []
    say("  compress: dome sky patches")
    dome = patch_space(render_dome(width=DOME_SIZE[0], height=DOME_SIZE[1]))
    rows += compress_rows("dome 145 patches", dome,
                          [{"rank": k} for k in (4, 8, 16, 32, 64)] + [{"error": 1e-3}],
                          kind="dome", repeats=cfg.repeats)
    rows += _route_rows("dome", dome, cfg.repeats)
    say("  compress: demo room")
    room = render_room(width=480, height=360)
    rspace = RenderingSpace(room.images, room.names, kinds=room.kinds)
    rows += compress_rows("demo room 5 lights", rspace,
                          [{"rank": k} for k in (1, 2, 3, 4)] + [{"error": 1e-2}],
                          kind="room", repeats=cfg.repeats)
    rows += _route_rows("demo room", rspace, cfg.repeats)
    say("  compress: 64 lights × 0.5 MP in a 96 MiB budget")
    rng = np.random.default_rng(cfg.seed)
    B = np.tensordot(rng.random((64, 6)).astype(np.float32),
                     rng.random((6, 1024, 512, 3), dtype=np.float32), 1)
    B += np.float32(1e-3) * rng.standard_normal(B.shape, dtype=np.float32)
    big = RenderingSpace(B, [f"l{i:02d}" for i in range(64)])
    del B
    for target in ({"error": 1e-2}, {"rank": 6, "route": "svd"}):
        rows += budget_rows(f"64 lights × 0.5 MP, {target}", big, "96M", target=target)
    return rows
