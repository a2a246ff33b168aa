"""Mixer fixtures: spaces of three kinds on disk, an in-process server, a real browser."""
from __future__ import annotations

import shutil
import threading

import numpy as np
import pytest

from rendspace_photo.bench.mix import CHROMIUM_ARGS  # headless WebGL2 in software


@pytest.fixture(scope="session")
def plain_space_file(room, tmp_path_factory):
    """The room, enlarged 3× (192×144: three pyramid levels), stored as half like ingest does."""
    from rendspace_photo import LightInfo, RenderingSpace, save_space

    imgs = np.repeat(np.repeat(room.images, 3, axis=1), 3, axis=2)
    sp = RenderingSpace(imgs, room.names, lights=[LightInfo(kind=k) for k in room.kinds])
    path = tmp_path_factory.mktemp("mix") / "room.exr"
    save_space(sp, path)
    return path


@pytest.fixture(scope="session")
def dome():
    from rendspace_photo._fixtures.dome import render_dome

    return render_dome()


@pytest.fixture(scope="session")
def sun_space_file(dome, tmp_path_factory):
    """12 sun captures of the dome (clear sky) and one artificial lamp."""
    from rendspace_photo import LightInfo, RenderingSpace, save_space
    from rendspace_photo.daylight.patches import fibonacci_hemisphere
    from rendspace_photo._fixtures.dome import sun_capture_space

    sun = sun_capture_space(dome, fibonacci_hemisphere(12))
    lamp = np.zeros((1,) + sun.images.shape[1:], np.float32)
    lamp[0, 20:50, 30:70] = [0.3, 0.25, 0.2]
    imgs = np.concatenate([sun.images, lamp])
    lights = list(sun.lights) + [LightInfo(kind="light")]
    sp = RenderingSpace(imgs, list(sun.names) + ["lamp"], lights=lights,
                        colour_space="linear-srgb")
    path = tmp_path_factory.mktemp("mix") / "sun.exr"
    save_space(sp, path)
    return path


@pytest.fixture(scope="session")
def patch_space_file(dome, tmp_path_factory):
    from rendspace_photo import save_space
    from rendspace_photo._fixtures.dome import patch_space

    path = tmp_path_factory.mktemp("mix") / "patches.exr"
    save_space(patch_space(dome), path)
    return path


class Served:
    """A running mixer server on a free loopback port, with its log lines."""

    def __init__(self, session):
        from rendspace_photo.mix.server import MixServer

        self.session = session
        self.logs: list[str] = []
        self.server = MixServer(session, port=0, log=self.logs.append)
        self.url = self.server.url
        self.thread = threading.Thread(target=self.server.serve_forever, daemon=True)
        self.thread.start()

    def close(self):
        self.server.shutdown()
        self.server.server_close()
        self.thread.join(5)


@pytest.fixture
def serve(tmp_path):
    """``serve(space_path, **kw)`` → a :class:`Served` mixer writing into ``tmp_path/out``."""
    from rendspace_photo.mix import open_session

    out = tmp_path / "out"
    out.mkdir()
    running = []

    def start(space_path, **kw):
        kw.setdefault("folder", out)
        s = Served(open_session(space_path, **kw))
        running.append(s)
        return s

    yield start
    for s in running:
        s.close()


@pytest.fixture(scope="session")
def browser():
    """Debian's chromium through playwright (no browser download; `make test` installs it)."""
    exe = shutil.which("chromium") or shutil.which("chromium-browser")
    assert exe, ("the browser tests need Debian's chromium: `make test` installs it "
                 "(apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as pw:
        b = pw.chromium.launch(executable_path=exe, args=CHROMIUM_ARGS)
        yield b
        b.close()


@pytest.fixture
def page(browser):
    ctx = browser.new_context(viewport={"width": 1100, "height": 700})
    pg = ctx.new_page()
    errors: list[str] = []
    pg.on("pageerror", lambda e: errors.append(str(e)))
    pg.errors = errors
    yield pg
    ctx.close()
    assert not errors, errors


def open_mixer(page, url, query=""):
    page.goto(url + query)
    page.evaluate("window.rendspaceMixer.ready")
    page.evaluate("window.rendspaceMixer.idle()")
    return page


def pixels(page):
    """The page's linear mix at the shown level: (h, w, 3) float32, and the level and region."""
    r = page.evaluate("""async () => { const p = await window.rendspaceMixer.pixels();
        const s = window.rendspaceMixer.state();
        return {w: p.width, h: p.height, d: Array.from(p.data), level: s.level,
                region: s.region}; }""")
    return np.asarray(r["d"], np.float32).reshape(r["h"], r["w"], 3), r["level"], r["region"]


def shown(page) -> str:
    """What the picture shows: the visible canvas's PNG data URL and where it is placed."""
    page.evaluate("window.rendspaceMixer.idle()")
    return page.evaluate("""() => { const c = document.querySelector('#view canvas:not([hidden])');
        return c.toDataURL() + '|' + c.style.transform; }""")
