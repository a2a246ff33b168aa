"""Compile the package's kernels once, ahead of the first command (``rendspace warmup``).

numba compiles a ``cache=True`` kernel the first time it is called with a new combination of
argument types and keeps the machine code on disk (:mod:`rendspace_photo._numba_cache`: the
user cache folder). Without a warm-up the user's first relight or fit pays the compilation
(seconds, see docs/benchmarks.md, start-up). :func:`warmup` calls each kernel through the
library functions the commands use, on tiny inputs, with every argument type they pass:

* ``relight`` — the tile-activity map and the scalar, RGB, per-band and matrix kernels, for
  float32 and half bases, 3-band and spectral (5 bands here; the band count is a value, not a
  type, so every count shares the compiled code);
* ``store`` — the half conversion of :func:`~rendspace_photo.io.store.save_space`;
* ``fit`` — the right-hand-side passes of every fit mode, with and without pixel weights;
* ``mix`` — the mixer's pyramid reduction and RGBA encoder;
* ``ingest`` — the camera → working-space conversion of RAW frames.

``make setup`` runs it after installing. Running it again costs the loading of the cached code
only (a second or two).
"""
from __future__ import annotations

import os
import tempfile
import time
from pathlib import Path

import numpy as np

__all__ = ["warmup", "GROUPS"]

GROUPS = ("relight", "store", "fit", "mix", "ingest")


def _spaces():
    from .space import RenderingSpace

    rng = np.random.default_rng(0)
    out = []
    for dtype in (np.float32, np.float16):
        for C in (3, 5):
            imgs = rng.uniform(0.0, 1.0, (2, 12, 16, C)).astype(dtype)
            out.append(RenderingSpace(imgs, ["a", "b"],
                                      colour_space="linear-srgb" if C == 3 else "spectral",
                                      bands=None if C == 3 else [f"b{i}" for i in range(C)]))
    return out


def _relight(spaces):
    # the kernels themselves: relight() sums bases this small in numpy (relight/small.py)
    from .relight import resolve_for, space_activity
    from .relight.kernel import weighted_sum

    for sp in spaces:
        C = sp.n_bands
        act = space_activity(sp)
        for w in ({"a": 0.5},                                          # scalar
                  {"a": [0.5 + 0.1 * i for i in range(C)]},            # per band / RGB
                  {"a": {"matrix": np.eye(C).tolist()}},                # M×N (M = C)
                  {n: {"matrix": np.ones((3, C)).tolist()} for n in sp.names}):  # M ≠ C
            W = resolve_for(sp, w)
            weighted_sum(sp.images, W, activity=act)
            weighted_sum(sp.images, W)


def _store(spaces):
    from .io import _read_kernel  # noqa: F401  (compiled on import: the lazy reads' de-interleave)
    from .io.store import load_space, save_space

    with tempfile.TemporaryDirectory(prefix="rendspace-warmup-") as d:
        for i, sp in enumerate(spaces):
            if sp.storage == "float":
                p = Path(d) / f"s{i}.exr"
                save_space(sp, p, storage="half")
                load_space(p)


def _fit(spaces):
    from .inverse import fit
    from .inverse.normal import residual_pass, rhs_pass
    from .relight.kernel import weighted_sum

    for sp in spaces:
        target = np.asarray(sp.images, np.float32).sum(axis=0)
        mask = np.ones(sp.shape)
        mask[0] = 0.0
        modes = ("scalar", "rgb", "matrix") if sp.n_bands == 3 else ("scalar", "rgb")
        for mode in modes:
            res = fit(sp, target, mode=mode)
            fit(sp, target, mode=mode, mask=mask)
            # the kernels themselves: fit() sums bases this small in numpy (NUMPY_VALUES):
            # the right-hand sides, and the fitted image of its float64 weight matrices
            rhs_pass(mode, sp.images, target, engine="kernel")
            rhs_pass(mode, sp.images, target, mask, engine="kernel")
            weighted_sum(sp.images, res.matrices)
            residual_pass(sp.images, res.matrices, target, engine="kernel")
        fit(sp, target + 0.01, robust="huber", max_iter=2)


def _mix(spaces):
    from .mix.encode import encode_rgba
    from .mix.pyramid import Pyramid

    for sp in spaces:
        if sp.n_bands == 3:
            Pyramid(sp.images)
    from .io._display_kernel import codes_kernel
    from .io.display_codes import code_boundaries

    img = np.random.default_rng(1).uniform(0, 1, (12, 16, 3)).astype(np.float32)
    encode_rgba(img, np.eye(3))
    # the compiled display pass (encode_rgba's small frames go through numpy)
    lut, edges = code_boundaries()
    flat = img.reshape(-1, 3)
    for width in (3, 4):
        codes_kernel(flat, np.eye(3, dtype=np.float32), lut, edges,
                     np.empty((flat.shape[0], width), np.uint8), np.zeros((1, 3), np.int64))


def _ingest(spaces):
    from .ingest.raw import LibRawOutput, to_working

    rgb = np.random.default_rng(2).integers(0, 65535, (12, 16, 3)).astype(np.uint16)
    out = LibRawOutput(path=Path("warmup.dng"), rgb=rgb, mosaic_clip=np.zeros((24, 32), bool),
                       rgb_cam=np.eye(3), white_balance=np.array([2.0, 1.0, 1.5]), meta={},
                       half_size=True)
    to_working(out, colour_space="linear-srgb")


_RUN = {"relight": _relight, "store": _store, "fit": _fit, "mix": _mix, "ingest": _ingest}


def warmup(groups=GROUPS, *, progress=None) -> dict:
    """Compile (or load from the cache) every kernel the commands use.

    Parameters
    ----------
    groups : sequence of str, optional
        Which of :data:`GROUPS` to compile (default all).
    progress : callable, optional
        ``progress(message)`` after each group.

    Returns
    -------
    dict
        ``cache_dir`` (where numba keeps the code; None: numba's default beside the sources),
        ``seconds`` per group and ``total_seconds``.
    """
    from .errors import InputError

    unknown = [g for g in groups if g not in _RUN]
    if unknown:
        raise InputError(f"unknown warm-up group(s) {', '.join(map(repr, unknown))}; valid: "
                         f"{', '.join(GROUPS)}")
    spaces = _spaces()
    seconds = {}
    t_all = time.perf_counter()
    for g in groups:
        t0 = time.perf_counter()
        _RUN[g](spaces)
        seconds[g] = time.perf_counter() - t0
        if progress is not None:
            progress(f"warmup: {g} {seconds[g]:.1f} s")
    return {"cache_dir": os.environ.get("NUMBA_CACHE_DIR") or None, "seconds": seconds,
            "total_seconds": time.perf_counter() - t_all}
