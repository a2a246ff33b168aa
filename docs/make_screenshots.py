"""Screenshots of the mixer for the README and docs/mixer.md (``make screenshots``).

Made by the browser the tests use (Debian's chromium through playwright, software WebGL2):

* ``docs/images/mixer_plain.png``: the demo room (``make demo`` writes ``demo_out/space.exr``;
  rendered here if missing) with a warm key, a cool fill and the rim removed;
* ``docs/images/mixer_daylight.png``: 25 sun captures of the outdoor dome scene and a lamp,
  steered to a summer afternoon in Paris with some cloud.
"""
from __future__ import annotations

import shutil
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
IMAGES = ROOT / "docs" / "images"
sys.path.insert(0, str(ROOT))


def _serve(space_path, folder, **kw):
    from rendspace_photo.mix import open_session
    from rendspace_photo.mix.server import MixServer

    server = MixServer(open_session(space_path, folder=folder, **kw), port=0,
                       log=lambda line: None)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    return server


def _demo_space(tmp) -> Path:
    path = ROOT / "demo_out" / "space.exr"
    if path.exists():
        return path
    from rendspace_photo.demo import run_demo

    run_demo(Path(tmp) / "demo", force=True)
    return Path(tmp) / "demo" / "space.exr"


def _daylight_space(tmp) -> Path:
    from rendspace_photo import LightInfo, RenderingSpace, save_space
    from rendspace_photo.daylight.patches import fibonacci_hemisphere
    from rendspace_photo._fixtures.dome import render_dome, sun_capture_space

    dome = render_dome(width=480, height=360)
    sun = sun_capture_space(dome, fibonacci_hemisphere(25))
    lamp = np.zeros((1,) + sun.images.shape[1:], np.float32)
    y, x = np.mgrid[0:360, 0:480]
    lamp[0] = (np.exp(-((x - 330) ** 2 + (y - 250) ** 2) / 4000.0)[:, :, None]
               * np.array([0.9, 0.6, 0.3], np.float32) * 0.2)
    sp = RenderingSpace(np.concatenate([sun.images, lamp]), list(sun.names) + ["lamp"],
                        lights=list(sun.lights) + [LightInfo(kind="light")])
    path = Path(tmp) / "daylight.exr"
    save_space(sp, path)
    return path


def main() -> None:
    from playwright.sync_api import sync_playwright

    from rendspace_photo.bench.mix import CHROMIUM_ARGS

    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    if exe is None:
        raise SystemExit("error: chromium is needed (make screenshots installs it)")
    IMAGES.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp, sync_playwright() as pw:
        browser = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        page = browser.new_page(viewport={"width": 1280, "height": 760})

        server = _serve(_demo_space(tmp), tmp)
        page.goto(server.url)
        page.evaluate("window.rendspaceMixer.ready")
        page.evaluate("""window.rendspaceMixer.set({weights: {
            key: {kelvin: 3000, intensity: 1.6}, fill: {kelvin: 9000, intensity: 0.7},
            rim: 0, lamp: {kelvin: 2400, intensity: 3}, ambient: 0.5}, exposure: 1.2})""")
        page.evaluate("window.rendspaceMixer.idle()")
        page.screenshot(path=str(IMAGES / "mixer_plain.png"))
        server.shutdown()

        server = _serve(_daylight_space(tmp), tmp,
                        site={"latitude": 48.85, "longitude": 2.35, "elevation": 35})
        page.goto(server.url)
        page.evaluate("window.rendspaceMixer.ready")
        page.evaluate("""window.rendspaceMixer.daylight({date: '2026-06-21', minutes: 17 * 60 + 30,
            offset: '+02:00', cloudiness: 0.25})""")
        px = page.evaluate("window.rendspaceMixer.pixels()"
                           ".then(p => p.data.reduce((a, b) => Math.max(a, b), 0))")
        page.evaluate(f"window.rendspaceMixer.set({{exposure: {np.log2(0.9 / px):.3f}}})")
        page.evaluate("window.rendspaceMixer.idle()")
        page.screenshot(path=str(IMAGES / "mixer_daylight.png"))
        server.shutdown()
        browser.close()
    print(f"wrote {IMAGES / 'mixer_plain.png'} and {IMAGES / 'mixer_daylight.png'}")


if __name__ == "__main__":
    main()
