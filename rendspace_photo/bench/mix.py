"""Mixer benchmarks: time to the first picture, slider-to-picture latency and frames per second.

Measured the way a user meets them, in Debian's headless chromium (software WebGL2 through
SwiftShader here) driven by playwright:

* **first picture**: from starting ``rendspace mix SPACE.exr`` (a new process: imports, reading
  the space, building the pyramid) to the page showing the mix (``rendspaceMixer.ready``);
* **latency**: from ``rendspaceMixer.set()`` with a new weight to the first picture showing it
  or a later state (the promise resolves after the frame is on the canvas), median of the drag;
* **frames per second** while dragging: a light's weight changed at 60 Hz (as a pointer drag
  sends input) for three seconds, without waiting for frames; the page drops superseded states.

Each for the server path (numba kernel + display encoding, RGBA8 over loopback HTTP) and the
WebGL2 path, at 1 MP and 4 MP shown, with 16 and 64 lights. ``max_rel_error`` compares the
page's linear ``pixels()`` with the float64 sum of the same pyramid level. Beside them, in
process: the server's frame (mix + encode) against what a user would write with numpy
(``tensordot`` + colour-science's sRGB encoding). Without chromium the browser rows are left out
with a note.

**Compressed spaces** (``case`` ``… compressed``, :func:`compressed_mix_rows`): the mixer on the
full space file against the same space compressed at several ranks — ``pyramid_s`` (the
session's pyramid: N images per level, or ``k_max`` components per tile), ``seconds`` a slider
move (``MixSession.frame`` of the linear mix at the level the page shows: the weight check and
projection included), ``mix_s`` the mix alone, ``basis_s`` what the WebGL path fetches (the
level's N layers: from the components, the reconstruction), and ``rel_error`` of the level-0
mix against the full basis in float64, beside the file's ``bound``.
"""
from __future__ import annotations

import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

from . import BenchConfig, register

__all__ = ["bench_mix", "synthetic_basis", "compressed_mix_rows", "CHROMIUM_ARGS"]

_PANEL = 392     # the page's side panel [CSS px]
_HEADER = 40
_GPU_UPLOAD_LIMIT = 512 << 20    # the page measures WebGL only below this basis size
#: Headless chromium without a GPU: WebGL2 through SwiftShader; page compositing and 2D canvas
#: on the CPU (through SwiftShader they cost a third of the frame rate here: 15.8 against
#: 24.6 frames/s at 16 lights × 1 MP).
CHROMIUM_ARGS = ["--use-angle=swiftshader", "--enable-unsafe-swiftshader", "--no-sandbox",
                  "--disable-gpu-compositing", "--disable-accelerated-2d-canvas"]


def synthetic_basis(n: int, width: int, height: int, *, seed: int) -> np.ndarray:
    """``(n, height, width, 3)`` float16: soft coloured spots on a dim fill, one per light."""
    rng = np.random.default_rng(seed)
    y = np.linspace(-1, 1, height, dtype=np.float32)[:, None]
    x = np.linspace(-1, 1, width, dtype=np.float32)[None, :]
    out = np.empty((n, height, width, 3), np.float16)
    for i in range(n):
        cx, cy = rng.uniform(-0.8, 0.8, 2)
        r2 = (x - cx) ** 2 + (y - cy) ** 2
        base = np.float32(rng.uniform(0.02, 0.15)) / (1 + 6 * r2) + np.float32(0.002)
        col = rng.uniform(0.5, 1.0, 3).astype(np.float32)
        out[i] = (base[:, :, None] * col).astype(np.float16)
    return out


def _browser():
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        return None, "no chromium on this machine (make test installs it)"
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        return None, "playwright is not installed (pip install -e '.[test]')"
    return (sync_playwright, exe), None


class _Server:
    def __init__(self, space):
        from ..mix.server import MixServer
        from ..mix.session import MixSession

        self.dir = tempfile.mkdtemp(prefix="rendspace-bench-mix-")
        self.session = MixSession(space, path=Path(self.dir) / "bench.exr", folder=self.dir)
        self.server = MixServer(self.session, port=0, log=lambda line: None)
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()
        shutil.rmtree(self.dir, ignore_errors=True)


def _latency(page, names, count: int) -> list[float]:
    """One change at a time: ``set()`` of a new weight until the picture shows it [s]."""
    return page.evaluate("""async ([name, count]) => {
        const m = window.rendspaceMixer, out = [];
        for (let i = 0; i < count; i++) {
            await m.idle();
            const w = {}; w[name] = 0.3 + 1.7 * ((i * 0.6180339887) % 1);
            const t = performance.now();
            await m.set({weights: w});
            out.push((performance.now() - t) / 1000);
        }
        return out;
    }""", [names[0], count])


def _drag(page, names, seconds: float) -> tuple[list[float], float, int]:
    """A drag as a pointer makes one: a new weight every 16.7 ms (60 Hz input), not waiting.

    Returns the latency of each input to the first picture that shows it [s] (inputs that a
    newer frame superseded count until that frame), the frames shown per second, and the count.
    """
    lat = page.evaluate("""async ([name, seconds]) => {
        const m = window.rendspaceMixer; await m.idle();
        const f0 = m.state().frames, t0 = performance.now(), out = [], pending = [];
        let i = 0;
        while (performance.now() - t0 < seconds * 1000) {
            const w = {}; w[name] = 0.3 + 1.7 * ((i * 0.6180339887) % 1); i++;
            const t = performance.now();
            pending.push(m.set({weights: w}).then(() => out.push((performance.now() - t) / 1000)));
            await new Promise((r) => setTimeout(r, 1000 / 60));
        }
        await Promise.all(pending);
        const elapsed = (performance.now() - t0) / 1000;
        return [out, (m.state().frames - f0) / elapsed, m.state().frames - f0];
    }""", [names[0], seconds])
    latencies, fps, frames = lat
    return latencies, fps, frames


def _page_error(page, session, level) -> float:
    """max |pixels() − float64 sum of the level| / max |reference|."""
    from ..relight.look import parse_look

    r = page.evaluate("""async () => { const p = await window.rendspaceMixer.pixels();
        const s = window.rendspaceMixer.state(); const l = window.rendspaceMixer.look();
        return {w: p.width, h: p.height, d: Array.from(p.data), region: s.region, look: l}; }""")
    got = np.asarray(r["d"], np.float32).reshape(r["h"], r["w"], 3)
    W = session.matrices(parse_look(r["look"]))
    x, y, w, h = r["region"]
    lv = session.pyramid.levels[level][:, y:y + h, x:x + w].astype(np.float64)
    ref = np.einsum("nmc,nhwc->hwm", W, lv)
    return float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))


def _browser_rows(cfg, say, cases, tools) -> list[dict]:
    sync_playwright, exe = tools
    rows: list[dict] = []
    with sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        try:
            for n, mp in cases:
                w = int(round(np.sqrt(mp * 1e6 * 16 / 10)))
                h = int(round(mp * 1e6 / w))
                from ..space import RenderingSpace

                space = RenderingSpace(synthetic_basis(n, w, h, seed=cfg.seed),
                                       [f"light{i:02d}" for i in range(n)])
                srv = _Server(space)
                try:
                    for path in ("server", "gpu"):
                        case = f"{n} lights × {mp:g} MP shown"
                        if path == "gpu" and space.images.nbytes > _GPU_UPLOAD_LIMIT:
                            rows.append({"bench": "mix", "case": case, "storage": "half",
                                         "method": "page, WebGL2 path", "seconds": None,
                                         "max_rel_error": None,
                                         "note": f"WebGL2 path not measured at {case}: the "
                                                 f"{space.images.nbytes / 2**20:.0f} MiB basis "
                                                 "is over the page's 512 MiB upload limit"})
                            continue
                        ctx = browser.new_context(viewport={"width": w + _PANEL,
                                                            "height": h + _HEADER})
                        page = ctx.new_page()
                        page.goto(srv.server.url + f"?path={path}")
                        page.evaluate("window.rendspaceMixer.ready")
                        page.evaluate("window.rendspaceMixer.view({zoom: 1, cx: %d, cy: %d})"
                                      % (w // 2, h // 2))
                        st = page.evaluate("window.rendspaceMixer.state()")
                        slow = path == "gpu"      # software WebGL: hundreds of ms a frame
                        one = _latency(page, space.names, 4 if slow else 20)
                        lat, fps, frames = _drag(page, space.names, 1.5 if cfg.quick else 3.0)
                        err = _page_error(page, srv.session, st["level"])
                        med = statistics.median(one)
                        drag = statistics.median(lat)
                        rows.append({
                            "bench": "mix", "case": case, "storage": "half",
                            "method": f"page, {'WebGL2' if path == 'gpu' else 'server'} path",
                            "seconds": med, "latency_ms": 1e3 * med,
                            "drag_latency_ms": 1e3 * drag, "fps": fps,
                            "frames": frames, "max_rel_error": err,
                            "shown": f"{st['region'][2]}×{st['region'][3]} level {st['level']}",
                            "note": f"mix {case}, {path} path: slider-to-picture "
                                    f"{1e3 * med:.1f} ms (median of {len(one)}); dragging "
                                    f"at 60 Hz input {fps:.1f} frames/s, {1e3 * drag:.0f} "
                                    "ms input to picture (goal at 16 lights × 1 MP: "
                                    "≤ 50 ms, ≥ 20 frames/s)"})
                        say(f"  mix {case} {path}: {1e3 * med:.1f} ms, {fps:.1f} fps while "
                            "dragging")
                        ctx.close()
                finally:
                    srv.close()
        finally:
            browser.close()
    return rows


def _first_picture(cfg, say, tools, n, mp) -> dict:
    """``rendspace mix`` in a new process → the page showing the first mix."""
    from ..space import RenderingSpace

    w = int(round(np.sqrt(mp * 1e6 * 3 / 2)))
    h = int(round(mp * 1e6 / w))
    tmp = tempfile.mkdtemp(prefix="rendspace-bench-mix-")
    case = f"{n} lights × {mp:g} MP space"
    try:
        path = Path(tmp) / "space.exr"
        from ..io.store import save_space

        save_space(RenderingSpace(synthetic_basis(n, w, h, seed=cfg.seed),
                                  [f"light{i:02d}" for i in range(n)]), path)
        say(f"  mix first picture: {case} written")
        sync_playwright, exe = tools
        with sync_playwright() as pw:
            browser = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
            try:
                page = browser.new_page(viewport={"width": 1280 + _PANEL, "height": 800 + _HEADER})
                t0 = time.perf_counter()
                proc = subprocess.Popen(
                    [sys.executable, "-m", "rendspace_photo.cli", "mix", str(path), "--json",
                     "--no-browser", "--port", "0", "--dir", tmp], stdout=subprocess.PIPE,
                    stderr=subprocess.DEVNULL, text=True, env=dict(os.environ))
                assert proc.stdout is not None   # stdout=PIPE
                try:
                    url = json.loads(proc.stdout.readline())["url"]
                    t_url = time.perf_counter() - t0
                    page.goto(url)
                    page.evaluate("window.rendspaceMixer.ready")
                    seconds = time.perf_counter() - t0
                    st = page.evaluate("window.rendspaceMixer.state()")
                finally:
                    proc.terminate()
                    proc.wait(20)
                    proc.stdout.close()
            finally:
                browser.close()
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    say(f"  mix first picture {case}: {seconds:.2f} s (server ready {t_url:.2f} s)")
    return {"bench": "mix", "case": case, "storage": "half",
            "method": "rendspace mix → first picture", "seconds": seconds,
            "server_ready_seconds": t_url, "max_rel_error": None, "path": st["path"],
            "note": f"rendspace mix on a {case}: first picture after {seconds:.2f} s (server "
                    f"ready after {t_url:.2f} s: start-up, reading the space, the pyramid), "
                    f"{st['path']} path chosen"}


def _in_process_rows(cfg, say) -> list[dict]:
    """The server's frame without HTTP against numpy + colour-science, at 1 MP shown."""
    from ..display import to_display
    from ..relight.look import parse_look
    from ..space import RenderingSpace
    from . import best_time

    n = cfg.lights
    w, h = (640, 400) if cfg.quick else (1280, 800)
    space = RenderingSpace(synthetic_basis(n, w, h, seed=cfg.seed),
                           [f"light{i:02d}" for i in range(n)])
    from ..mix.session import MixSession

    tmp = tempfile.mkdtemp(prefix="rendspace-bench-mix-")
    try:
        s = MixSession(space, path=Path(tmp) / "x.exr", folder=tmp)
        look = {"weights": {nm: {"kelvin": 2700 + 300 * i, "intensity": 1.2}
                            for i, nm in enumerate(space.names)}, "exposure": 0.5}
        t_frame = best_time(lambda: s.frame(dict(look, level=0)), cfg.repeats)
        W = s.matrices(parse_look(look))
        B = space.images

        def numpy_way():
            img = np.einsum("nmc,nhwc->hwm", W.astype(np.float32), B, optimize=True)
            return to_display(img, colour_space="linear-srgb", exposure=0.5)
        t_np = best_time(numpy_way, max(1, cfg.repeats // 2))
        got = np.frombuffer(s.frame(dict(look, level=0, format="f32"))[0], np.float32)
        ref = np.einsum("nmc,nhwc->hwm", W, B.astype(np.float64)).ravel()
        err = float(np.max(np.abs(got - ref)) / np.max(np.abs(ref)))
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    case = f"{n} lights × {w * h / 1e6:.2g} MP frame"
    say(f"  mix frame in process: {1e3 * t_frame:.1f} ms against numpy {1e3 * t_np:.1f} ms")
    return [{"bench": "mix", "case": case, "storage": "half",
             "method": "MixSession.frame (mix+encode)", "seconds": t_frame,
             "max_rel_error": err},
            {"bench": "mix", "case": case, "storage": "half",
             "method": "numpy einsum + to_display", "seconds": t_np, "max_rel_error": None,
             "note": f"one mixer frame in process ({case}, Kelvin weights, sRGB RGBA8): "
                     f"{1e3 * t_frame:.1f} ms, against {1e3 * t_np:.1f} ms for numpy einsum + "
                     "colour-science encoding"}]


def _level_for_screen(shapes, pixels: float = 1 << 20) -> int:
    """The level the page shows the whole image at on a ~1 MP view: the finest of at most
    ``pixels`` pixels."""
    return next((i for i, (h, w) in enumerate(shapes) if h * w <= pixels), len(shapes) - 1)


def compressed_mix_rows(case: str, space, targets, looks, *, repeats: int) -> list[dict]:
    """Rows of one case: the full space file, then ``targets`` (``{"rank": k}`` or
    ``{"error": e}``) compressed from it; ``looks`` a list of look objects (weights)."""
    from ..io.compressed import check_weights
    from ..io.compressor import compress_space
    from ..io.store import load_space, save_space
    from ..mix.session import MixSession
    from ..errors import WeightError
    from ..relight import resolve_for
    from ..relight.look import parse_look
    from . import best_time

    rows = []
    d = Path(tempfile.mkdtemp(prefix="rendspace-bench-cmix-"))
    try:
        full = d / "full.exr"
        save_space(space, full, storage="half")
        fsp = load_space(full, lazy=False)
        refs = []
        for lk in looks:                       # float64, one light at a time
            W = resolve_for(fsp, lk["weights"])
            ref = np.zeros(fsp.images.shape[1:3] + (W.shape[1],))
            for n in range(fsp.n_lights):
                ref += fsp.images[n].astype(np.float64) @ W[n].T
            refs.append(ref)
        files = [("full basis", full, None)]
        for i, tgt in enumerate(targets):
            small = d / f"c{i}.exr"
            compress_space(fsp, small, **tgt)
            files.append((f"rank {tgt['rank']}" if "rank" in tgt else
                          f"error ≤ {tgt['error']:g}", small, tgt))
        base: tuple[float, float] | None = None      # the full space's move and pyramid [s]
        for label, path, tgt in files:
            sp = load_space(path)
            t0 = time.perf_counter()
            sess = MixSession(sp, path=path, folder=d)
            t_pyr = time.perf_counter() - t0
            lv = _level_for_screen(sess.pyramid.shapes)
            errs, bounds, refused = [], [], 0
            for lk, ref in zip(looks, refs):   # the error of refused weights too, unchecked
                look = parse_look(lk)
                img = sess.mix(look, level=0, weights=sess.matrices(look))
                errs.append(float(np.linalg.norm(img - ref) / np.linalg.norm(ref)))
                if sp.compressed is not None:
                    b = check_weights(sp.compressed, sess.matrices(look),
                                      tolerance=float("inf"))["relative_error_bound"]
                    bounds.append(b)
                    refused += b > sp.compressed.tolerance
            req = dict(looks[0], level=lv, format="f32")
            look0 = parse_look(looks[0])
            W0 = sess.matrices(look0)

            def move():                      # a refused weight: the check, then no picture
                try:
                    sess.frame(req)
                except WeightError:
                    pass
            t_move = best_time(move, 4 * repeats)
            t_mix = best_time(lambda: sess.mix(look0, level=lv, weights=W0), 4 * repeats)
            t_basis = best_time(lambda: sess.basis(lv), repeats)
            basis_mb = len(sess.basis(lv)[0]) / 2 ** 20   # what the WebGL path uploads
            cb = sp.compressed
            row = {"bench": "mix", "case": f"{case} compressed", "method": f"mixer, {label}",
                   "storage": "half" if cb is None else cb.storage, "seconds": t_move,
                   "mix_s": t_mix, "pyramid_s": t_pyr, "basis_s": t_basis, "basis_mb": basis_mb,
                   "pyramid_mb": sess.pyramid.nbytes / 2 ** 20, "level": lv,
                   "level_shape": list(sess.pyramid.shapes[lv]),
                   "rank": sp.n_lights if cb is None else int(cb.kmax),
                   "rel_error": max(errs), "bound": max(bounds) if bounds else 0.0,
                   "refused": int(refused), "weights": len(looks),
                   "stated_error": None if cb is None else cb.tolerance,
                   "max_rel_error": None}
            if base is None:
                base = (t_move, t_pyr)
            else:
                row.update({"speedup_move": base[0] / t_move, "speedup_pyramid": base[1] / t_pyr})
            h, w = sess.pyramid.shapes[lv]
            row["note"] = (f"{case}, {label}: slider move {t_move * 1e3:.2f} ms at level {lv} "
                           f"({w}×{h}; mix {t_mix * 1e3:.2f} ms), pyramid {t_pyr * 1e3:.0f} ms "
                           f"({row['pyramid_mb']:.1f} MiB), WebGL basis {t_basis * 1e3:.1f} "
                           f"ms ({basis_mb:.2f} MiB), error {max(errs):.2e} "
                           f"({refused}/{len(looks)} refused)")
            rows.append(row)
    finally:
        shutil.rmtree(d, ignore_errors=True)
    return rows


def _compressed_cases(cfg, say) -> list[dict]:
    from ..space import RenderingSpace

    rng = np.random.default_rng(cfg.seed)
    if cfg.quick:
        B = np.tensordot(rng.random((16, 3)), rng.random((3, 96, 128, 3)), 1)
        B += 1e-3 * rng.standard_normal(B.shape)
        sp = RenderingSpace(B.astype(np.float32), [f"l{i}" for i in range(16)])
        looks = [{"weights": {n: float(x) for n, x in zip(sp.names, rng.random(16) + .5)}}]
        return compressed_mix_rows("synthetic 16 × 128×96", sp, [{"rank": 3}], looks,
                                   repeats=cfg.repeats)
    from rendspace_photo._fixtures.dome import patch_space, render_dome
    from rendspace_photo._fixtures.room import render_room

    from .compress import _weights_sets
    from .dome import DOME_SIZE

    rows = []
    say("  mix compressed: demo room")
    room = render_room(width=480, height=360)
    rsp = RenderingSpace(room.images, room.names, kinds=room.kinds)
    rows += compressed_mix_rows("demo room 5 lights", rsp, [{"rank": k} for k in (2, 3, 4)],
                                [{"weights": w} for w in _weights_sets("room", rsp)],
                                repeats=cfg.repeats)
    say("  mix compressed: dome sky patches")
    dome = patch_space(render_dome(width=DOME_SIZE[0], height=DOME_SIZE[1]))
    rows += compressed_mix_rows("dome 145 patches", dome,
                                [{"rank": k} for k in (4, 8, 16, 32)],
                                [{"weights": w} for w in _weights_sets("dome", dome)],
                                repeats=cfg.repeats)
    say("  mix compressed: 145 lights × 1 MP, rank 6 + noise")
    B = np.tensordot(rng.random((145, 6)).astype(np.float32),
                     rng.random((6, 768, 1280, 3), dtype=np.float32), 1)
    B += np.float32(1e-3) * rng.standard_normal(B.shape, dtype=np.float32)
    big = RenderingSpace(B.astype(np.float32), [f"l{i:03d}" for i in range(145)])
    del B
    looks = [{"weights": {n: float(x) for n, x in zip(big.names, rng.random(145) + .5)}}]
    rows += compressed_mix_rows("145 lights × 1 MP", big, [{"rank": k} for k in (6, 12)], looks,
                                repeats=cfg.repeats)
    return rows


@register("mix")
def bench_mix(cfg: BenchConfig, say) -> list[dict]:
    rows = _in_process_rows(cfg, say)
    rows += _compressed_cases(cfg, say)
    tools, why = _browser()
    if tools is None:
        rows.append({"bench": "mix", "case": "browser", "storage": "", "method": "page",
                     "seconds": None, "max_rel_error": None,
                     "note": f"mixer page not measured: {why}"})
        return rows
    # playwright's sync API refuses a thread with a running event loop (a test session that
    # drives a page already has one): the browser part runs in a thread of its own.
    from concurrent.futures import ThreadPoolExecutor

    with ThreadPoolExecutor(1) as pool:
        rows += pool.submit(_browser_part, cfg, say, tools).result()
    return rows


def _browser_part(cfg, say, tools) -> list[dict]:
    if cfg.quick:
        return [_first_picture(cfg, say, tools, cfg.lights, cfg.megapixels),
                *_browser_rows(cfg, say, [(cfg.lights, cfg.megapixels)], tools)]
    return [_first_picture(cfg, say, tools, 16, 24.0),
            *_browser_rows(cfg, say, [(16, 1.0), (64, 1.0), (16, 4.0), (64, 4.0)], tools)]
