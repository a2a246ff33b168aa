"""The mixer in a real browser (Debian's chromium, headless, software WebGL2 via SwiftShader)."""
import json

import numpy as np
import pytest

from rendspace_photo.io.store import load_space
from rendspace_photo.mix.pyramid import downsample
from rendspace_photo.relight import relight
from tests.helpers import read_pixels
from tests.mix.conftest import open_mixer, pixels, shown

pytestmark = pytest.mark.slow   # the whole module: see CONTRIBUTING.md

#: pixels() against the reduced full-resolution relight: the level's half rounding (2⁻¹¹)
#: plus float32 sums, well inside the 1e-3 the mixer promises.
RTOL_PAGE = 1e-3

WEIGHTS = {"key": {"kelvin": 3200, "intensity": 1.5}, "fill": [0.6, 0.5, 0.4], "rim": 0.3,
           "lamp": 2.0, "ambient": 0.5}


def reference(space_path, weights, level, region):
    img = relight(load_space(space_path), weights)
    for _ in range(level):
        img = downsample(img)
    x, y, w, h = region
    return img[y:y + h, x:x + w]


def expose_to_fit(page):
    """An exposure that puts the brightest pixel at 0.8, so a change shows in 8 bits."""
    img = pixels(page)[0]
    ev = float(np.log2(0.8 / img.max()))
    page.evaluate("ev => window.rendspaceMixer.set({exposure: ev})", ev)


def assert_page_equals(page, space_path, weights):
    got, level, region = pixels(page)
    ref = reference(space_path, weights, level, region)
    assert got.shape == ref.shape
    rel = np.abs(got - ref) / np.maximum(np.abs(ref), 1e-6 * np.abs(ref).max())
    assert rel.max() <= RTOL_PAGE, rel.max()
    return level, region


@pytest.mark.parametrize("path", ["server", "gpu"])
def test_pixels_equal_the_exact_kernel_on_each_path(serve, page, plain_space_file, path):
    s = serve(plain_space_file)
    open_mixer(page, s.url, f"?path={path}")
    assert page.evaluate("window.rendspaceMixer.state().path") == path
    page.evaluate("w => window.rendspaceMixer.set({weights: w, exposure: -1})", WEIGHTS)
    level, region = assert_page_equals(page, plain_space_file, WEIGHTS)
    assert level == 0                                   # the room is smaller than the screen
    # zoomed out to 0.3 screen px per image px: level 1 is enough, and is what is mixed
    page.evaluate("window.rendspaceMixer.view({zoom: 0.3})")
    level, region = assert_page_equals(page, plain_space_file, WEIGHTS)
    assert level == 1 and region == [0, 0, 96, 72]
    # zoomed to 8:1 on a corner: level 0, only the visible region
    page.evaluate("window.rendspaceMixer.view({zoom: 8, cx: 40, cy: 30})")
    level, region = assert_page_equals(page, plain_space_file, WEIGHTS)
    assert level == 0 and region[0] == 0 and region[2] < 192
    assert s.logs == []


def test_paths_agree_and_auto_picks_the_faster(serve, page, plain_space_file):
    s = serve(plain_space_file)
    open_mixer(page, s.url)
    st = page.evaluate("window.rendspaceMixer.state()")
    t = st["measured"]      # the timings the choice was made on (st["timing"] moves per frame)
    assert t["server"] is not None and t["gpu"] is not None      # both measured
    assert st["path"] == ("gpu" if t["gpu"] < t["server"] else "server")
    page.evaluate("w => window.rendspaceMixer.set({weights: w})", WEIGHTS)
    a = pixels(page)[0]
    page.evaluate("window.rendspaceMixer.usePath(window.rendspaceMixer.state().path === 'gpu'"
                  " ? 'server' : 'gpu')")
    b = pixels(page)[0]
    np.testing.assert_allclose(a, b, rtol=1e-5, atol=1e-6 * float(np.abs(a).max()))


def test_every_control_changes_the_picture(serve, page, plain_space_file):
    s = serve(plain_space_file)
    open_mixer(page, s.url, "?path=server")
    strip = '[data-light="fill"] '
    steps = [
        ("#exposure-num", "fill", "1.5"),
        ("#display", "select", "display-p3"),
        (strip + '[data-control="on"]', "uncheck", None),
        (strip + '[data-control="on"]', "check", None),
        (strip + '[data-control="solo"]', "click", None),
        (strip + '[data-control="solo"]', "click", None),
        (strip + '[data-control="stops-num"]', "fill", "1.25"),
        ("#before-after", "click", None),          # as shot …
        ("#before-after", "click", None),          # … and back
        (strip + '[data-control="linear"]', "fill", "0.3"),
        (strip + '[data-control="colour"]', "select", "kelvin"),
        (strip + '[data-control="kelvin-num"]', "fill", "2700"),
        (strip + '[data-control="colour"]', "select", "rgb"),
        (strip + '[data-control="rgb0"]', "fill", "0.2"),
        ("#allow-negative", "check", None),        # a permission: the picture stays …
        (strip + '[data-control="negate"]', "click", None),
        ("#allow-negative", "uncheck", None),      # … but withdrawing it drops the negative
        ("#allow-negative", "check", None),
        (strip + '[data-control="negate"]', "click", None),
        ("#one", "click", None),
        ("#fit", "click", None),
    ]
    before = shown(page)
    for sel, action, value in steps:
        loc = page.locator(sel)
        if action == "fill":
            loc.fill(value)
            loc.dispatch_event("change")
        elif action == "select":
            loc.select_option(value)
        else:
            getattr(loc, action)()
        after = shown(page)
        if sel == "#allow-negative" and action == "check":
            assert after == before
            assert page.locator(strip + '[data-control="negate"]').is_enabled()
        else:
            assert after != before, f"{sel} {action} {value} did not change the picture"
        before = after
    # the range sliders too
    page.locator(strip + '[data-control="stops"]').fill("-3")
    assert shown(page) != before
    look = page.evaluate("window.rendspaceMixer.look()")
    assert look["weights"]["fill"] == [-0.2 * 0.125, -0.125, -0.125]
    assert look["exposure"] == 1.5
    assert page.evaluate("window.rendspaceMixer.state().message") == ""


def test_clipped_fraction_and_shares_are_shown(serve, page, plain_space_file):
    s = serve(plain_space_file)
    open_mixer(page, s.url, "?path=server")
    page.evaluate("window.rendspaceMixer.set({exposure: 6})")
    st = page.evaluate("window.rendspaceMixer.state()")
    assert st["clipped"] > 0.2
    assert page.inner_text("#clipped").startswith("clipped ")
    assert abs(sum(st["shares"]) - 1) < 1e-9
    assert page.inner_text('[data-light="key"] .share').endswith("%")


def test_saved_look_and_export_equal_the_cli(serve, page, plain_space_file, cli):
    s = serve(plain_space_file)
    out = s.session.folder
    open_mixer(page, s.url, "?path=server")
    page.evaluate("w => window.rendspaceMixer.set({weights: w, exposure: 0.5})", WEIGHTS)
    page.fill("#save-name", "mine.json")
    page.click("#save")
    page.wait_for_function("document.getElementById('message').textContent.startsWith('saved')")
    saved = json.loads((out / "mine.json").read_text())
    assert saved == page.evaluate("window.rendspaceMixer.look()")
    assert saved["weights"]["key"] == {"kelvin": 3200, "intensity": 1.5}
    page.fill("#export-name", "page.exr")
    page.click("#export")
    page.wait_for_function("document.getElementById('message').textContent.startsWith('exported')")
    res = cli("relight", plain_space_file, "--look", out / "mine.json", "-o", out / "cli.exr")
    assert res.code == 0, res.err
    a, _ = read_pixels(out / "page.exr")
    b, _ = read_pixels(out / "cli.exr")
    np.testing.assert_array_equal(a, b)                    # float EXR: identical values
    # the page itself equals the CLI's image reduced to the shown level (before exposure)
    got, level, region = pixels(page)
    ref = b / np.float32(2 ** 0.5)
    for _ in range(level):
        ref = downsample(ref)
    np.testing.assert_allclose(got, ref, rtol=RTOL_PAGE, atol=1e-6)
    # a second Export onto the file: the page asks; declining changes nothing
    before = (out / "page.exr").read_bytes()
    page.once("dialog", lambda d: d.dismiss())
    page.click("#export")
    page.wait_for_function("document.getElementById('message').textContent.includes('exists')")
    assert (out / "page.exr").read_bytes() == before
    page.once("dialog", lambda d: d.accept())
    page.evaluate("window.rendspaceMixer.set({weights: {key: 0}})")
    page.click("#export")
    page.wait_for_function("document.getElementById('message').textContent.startsWith('exported')")
    assert (out / "page.exr").read_bytes() != before


def test_open_look_file_and_fit_json(serve, page, plain_space_file, tmp_path):
    s = serve(plain_space_file)
    open_mixer(page, s.url, "?path=server")
    f = tmp_path / "fit.json"
    f.write_text(json.dumps({"weights": {"key": 0.7, "rim": -0.2}, "only": ["key", "rim"],
                             "residual": {"relative": 0.01}}))
    page.set_input_files("#open-look", str(f))
    page.wait_for_function("document.getElementById('message').textContent.startsWith('opened')")
    page.evaluate("window.rendspaceMixer.idle()")
    look = page.evaluate("window.rendspaceMixer.look()")
    assert look["weights"] == {"key": 0.7, "fill": 0, "rim": -0.2, "lamp": 0, "ambient": 0}
    assert page.is_checked("#allow-negative")               # the look removes light
    assert_page_equals(page, plain_space_file, look["weights"])
    bad = tmp_path / "bad.json"
    bad.write_text('{"weights": {"spot": 1}}')
    page.set_input_files("#open-look", str(bad))
    page.wait_for_function("document.getElementById('message').textContent.includes('unknown')")
    assert page.evaluate("window.rendspaceMixer.look()") == look   # nothing changed


def test_bad_weights_from_the_hook_are_refused_and_the_page_keeps_working(serve, page,
                                                                         plain_space_file):
    s = serve(plain_space_file)
    open_mixer(page, s.url, "?path=server")
    err = page.evaluate("window.rendspaceMixer.set({weights: {key: 1e300}}).then(() => 'ok',"
                        " e => e.message)")
    assert "float32" in err
    assert any(ln.startswith("mix: 400 POST /api/frame") for ln in s.logs)
    page.evaluate("window.rendspaceMixer.set({weights: {key: 2}})")
    assert_page_equals(page, plain_space_file, {"key": 2})


def test_sun_space_page_steers_daylight_with_the_library(serve, page, sun_space_file):
    from rendspace_photo.daylight import Site, daylight_weights, sun_position

    s = serve(sun_space_file, site={"latitude": 48.85, "longitude": 2.35, "elevation": 0})
    open_mixer(page, s.url, "?path=server")
    assert page.is_visible("#daylight")
    assert page.locator(".light").count() == 1               # the lamp; sun captures are steered
    page.evaluate("window.rendspaceMixer.daylight({date: '2026-06-21', minutes: 15 * 60,"
                  " offset: '+02:00', cloudiness: 0.2})")
    look = page.evaluate("window.rendspaceMixer.look()")
    pos = sun_position(["2026-06-21T15:00:00+02:00"], Site(latitude=48.85, longitude=2.35))
    dw = daylight_weights(s.session.space, pos.direction[0], cloudiness=0.2)
    for n, w in dw.weights.items():
        assert look["weights"][n] == w
    assert look["mixer"]["daylight"]["time"] == "2026-06-21T15:00:00+02:00"
    assert_page_equals(page, sun_space_file, look["weights"])
    expose_to_fit(page)
    before = shown(page)
    for sel, value in [('[data-control="time"]', "600"), ('[data-control="cloudiness"]', "0.8"),
                       ('[data-control="lat"]', "10"), ('[data-control="order"]', "1"),
                       ('[data-control="date"]', "2026-12-21"),
                       ('[data-control="daylight-ev"]', "1")]:
        loc = page.locator("#daylight " + sel)
        loc.fill(value)
        loc.dispatch_event("change")
        after = shown(page)
        assert after != before, sel
        before = after
    page.locator('#daylight [data-control="sky"]').select_option("overcast")
    assert shown(page) != before
    # order 3 needs 16 captures: the field refuses it, nothing changes
    before = shown(page)
    page.locator('#daylight [data-control="order"]').fill("3")
    page.locator('#daylight [data-control="order"]').dispatch_event("change")
    assert shown(page) == before
    assert page.evaluate("window.rendspaceMixer.look().mixer.daylight.order") == 1
    page.locator('[data-light="lamp"] [data-control="stops-num"]').fill("3")
    page.locator('[data-light="lamp"] [data-control="stops-num"]').dispatch_event("change")
    look = page.evaluate("window.rendspaceMixer.look()")
    assert look["weights"]["lamp"] == 8
    assert_page_equals(page, sun_space_file, look["weights"])
    page.locator('#daylight [data-control="daylight-on"]').uncheck()
    page.evaluate("window.rendspaceMixer.idle()")
    look = page.evaluate("window.rendspaceMixer.look()")
    assert all(look["weights"][n] == 0 for n in dw.weights)


def test_sky_patch_space_page(serve, page, patch_space_file):
    from rendspace_photo.daylight.coefficients import coefficient_matrix

    s = serve(patch_space_file, site={"latitude": 40.0, "longitude": -3.7, "elevation": 600})
    open_mixer(page, s.url, "?path=server")
    assert "145 patches" in page.inner_text("#daylight h3")
    assert page.locator(".light").count() == 0
    page.evaluate("window.rendspaceMixer.daylight({sky: 'cie:7', irradiance: 0.5})")
    look = page.evaluate("window.rendspaceMixer.look()")
    r = s.session.daylight(look["mixer"]["daylight"])
    W = coefficient_matrix(s.session.space, "cie:7", [r["sun"]["direction"]], sun_irradiance=0.5)[0]
    assert [look["weights"][n] for n in s.session.space.names] == W.tolist()
    assert_page_equals(page, patch_space_file, look["weights"])
    expose_to_fit(page)
    before = shown(page)
    page.locator('#daylight [data-control="sky"]').select_option("overcast")
    assert shown(page) != before


def test_settled_picture_is_the_exact_frame(serve, page, plain_space_file):
    """While a slider moves frames may travel as JPEG; once still, the canvas holds the exact
    RGBA8 codes the server encodes for that look (the display transform of pixels())."""
    s = serve(plain_space_file)
    open_mixer(page, s.url, "?path=server")
    page.evaluate("w => window.rendspaceMixer.set({weights: w, exposure: 0.7})", WEIGHTS)
    page.evaluate("window.rendspaceMixer.idle()")
    st = page.evaluate("window.rendspaceMixer.state()")
    assert st["exact"]
    got = np.asarray(page.evaluate("""() => { const c = document.getElementById('picture2d');
        return Array.from(c.getContext('2d').getImageData(0, 0, c.width, c.height).data); }"""),
                     np.uint8)
    look = page.evaluate("window.rendspaceMixer.look()")
    data, _ = s.session.frame(dict(look, level=st["level"], region=st["region"]))
    np.testing.assert_array_equal(got, np.frombuffer(data, np.uint8))
    jpeg, _ = s.session.frame(dict(look, level=st["level"], region=st["region"], format="jpeg"))
    assert jpeg[:2] == b"\xff\xd8" and len(jpeg) < len(data) / 4


def test_display_p3_codes_reach_a_p3_canvas(serve, page, plain_space_file):
    """Display P3 frames are drawn into a canvas in the display-p3 colour space, codes intact."""
    s = serve(plain_space_file)
    open_mixer(page, s.url, "?path=server")
    page.evaluate("w => window.rendspaceMixer.set({weights: w, display: 'display-p3'})", WEIGHTS)
    page.evaluate("window.rendspaceMixer.idle()")
    got = page.evaluate("""() => { const c = document.getElementById('picture2d');
        const ctx = c.getContext('2d', {colorSpace: 'display-p3'});
        return [c.dataset.space, ctx.getContextAttributes().colorSpace,
                Array.from(ctx.getImageData(0, 0, c.width, c.height,
                                            {colorSpace: 'display-p3'}).data)]; }""")
    assert got[0] == "display-p3" and got[1] == "display-p3"
    st = page.evaluate("window.rendspaceMixer.state()")
    look = page.evaluate("window.rendspaceMixer.look()")
    data, _ = s.session.frame(dict(look, level=st["level"], region=st["region"],
                                   display="display-p3"))
    np.testing.assert_array_equal(np.asarray(got[2], np.uint8), np.frombuffer(data, np.uint8))


def test_daylight_looks_round_trip(serve, page, sun_space_file, tmp_path):
    """A look saved with steered daylight reopens with the same weights and settings; sun
    weights from elsewhere (a FIT.json, set()) are kept exactly as given."""
    s = serve(sun_space_file, site={"latitude": 48.85, "longitude": 2.35, "elevation": 0})
    open_mixer(page, s.url, "?path=server")
    page.evaluate("window.rendspaceMixer.daylight({date: '2026-03-20', minutes: 600,"
                  " offset: '+01:00', cloudiness: 0.4, ev: 1})")
    saved = page.evaluate("window.rendspaceMixer.look()")
    assert saved["mixer"]["source"] == "steered" and saved["mixer"]["daylight_ev"] == 1
    f = tmp_path / "day.json"
    f.write_text(json.dumps(saved))
    s2 = serve(sun_space_file, look_path=f)
    open_mixer(page, s2.url, "?path=server")
    assert page.evaluate("window.rendspaceMixer.look()") == saved
    assert page.input_value('#daylight [data-control="cloudiness"]') == "0.4"
    # a FIT.json's sun weights: exact, not re-steered
    fit = {"weights": {n: 0.01 * (i + 1) for i, n in enumerate(s.session.sun_names)}}
    f2 = tmp_path / "fit.json"
    f2.write_text(json.dumps(fit))
    s3 = serve(sun_space_file, look_path=f2)
    open_mixer(page, s3.url, "?path=server")
    look = page.evaluate("window.rendspaceMixer.look()")
    assert all(look["weights"][n] == w for n, w in fit["weights"].items())
    page.evaluate("window.rendspaceMixer.set({weights: {sun00: 0.5}})")
    look = page.evaluate("window.rendspaceMixer.look()")
    assert look["weights"]["sun00"] == 0.5 and look["weights"]["sun01"] == 0.02
    assert_page_equals(page, sun_space_file, look["weights"])


@pytest.fixture(scope="module")
def compressed_room(plain_space_file, tmp_path_factory):
    """The room compressed to rank 3 of 5 (float components): the scene as shot is representable
    (its bound is below the stated error, 0.19), ambient minus lamp is not (0.77)."""
    from rendspace_photo.io.compressor import compress_space

    path = tmp_path_factory.mktemp("cmix") / "room_r3.exr"
    compress_space(load_space(plain_space_file), path, rank=3, storage="float",
                   tile_min_pixels=1)
    return path


@pytest.mark.parametrize("path", ["server", "gpu"])
def test_a_compressed_space_on_each_path(serve, page, compressed_room, path):
    """The page on the factors: each path equals the relight of the compressed space (what it
    represents), reduced to the level; a weight the kept rank cannot represent is refused with
    the reason shown on the page, which keeps working."""
    s = serve(compressed_room)
    open_mixer(page, s.url, f"?path={path}")
    assert page.evaluate("window.rendspaceMixer.state().path") == path
    w = {"key": 1.5, "fill": 0.6, "rim": 1.0, "lamp": 1.0, "ambient": 1.0}
    page.evaluate("w => window.rendspaceMixer.set({weights: w, exposure: -1})", w)
    assert_page_equals(page, compressed_room, w)
    if path == "gpu":       # the GPU holds the 3 components (one slot at level 0), not 5 lights
        st = page.evaluate("window.rendspaceMixer.state()")
        assert st["gpuFactors"] and st["gpuLayers"] == 3
    page.evaluate("window.rendspaceMixer.view({zoom: 0.3})")
    level, _ = assert_page_equals(page, compressed_room, w)
    assert level == 1
    bad = {"key": 0.0, "fill": 0.0, "rim": 0.0, "lamp": -1.0, "ambient": 1.0}   # bound 0.77
    err = page.evaluate("w => window.rendspaceMixer.set({weights: w}).then(() => 'ok',"
                        " e => e.message)", bad)
    assert "cannot represent" in err and "cannot represent" in page.inner_text("#message")
    page.evaluate("w => window.rendspaceMixer.set({weights: w})", w)
    assert_page_equals(page, compressed_room, w)


@pytest.fixture(scope="module")
def compressed_wide(tmp_path_factory):
    """8 lights of rank 3 (+ noise) over 97 × 4200 px, compressed in 32-row tiles: from level 6
    on, a level row holds pieces of several tiles (the GPU's factors need several slots)."""
    from rendspace_photo import RenderingSpace, save_space
    from rendspace_photo.io.compressor import compress_space

    rng = np.random.default_rng(0)
    B = np.tensordot(rng.random((8, 3)), rng.random((3, 97, 4200, 3)), 1)
    B += 1e-3 * rng.standard_normal(B.shape)
    d = tmp_path_factory.mktemp("cwide")
    save_space(RenderingSpace(B.astype(np.float32), [f"l{i}" for i in range(8)]), d / "full.exr",
               storage="float")
    compress_space(load_space(d / "full.exr"), d / "small.exr", error=0.01, tile_min_pixels=1)
    return d / "small.exr"


def test_compressed_factors_on_the_gpu_where_tiles_merge(serve, page, compressed_wide):
    """The WebGL path on a compressed space's factors at levels 0, 3 and 6: the pixels equal the
    reduced relight of the compressed space, and at level 6 the rows of several tiles are summed
    from several slots of components."""
    s = serve(compressed_wide)
    open_mixer(page, s.url, "?path=gpu")
    assert page.evaluate("window.rendspaceMixer.state().path") == "gpu"
    w = {f"l{i}": 0.2 + 0.1 * i for i in range(8)}
    page.evaluate("w => window.rendspaceMixer.set({weights: w, exposure: -2})", w)
    layers = {}
    for zoom, want in ((1.0, 0), (0.125, 3), (1 / 64, 6)):
        page.evaluate(f"window.rendspaceMixer.view({{zoom: {zoom}, cx: 2100, cy: 48}})")
        level, _ = assert_page_equals(page, compressed_wide, w)
        st = page.evaluate("window.rendspaceMixer.state()")
        assert level == want and st["gpuFactors"]
        layers[level] = st["gpuLayers"]
    k = load_space(compressed_wide).compressed.kmax
    assert layers[0] <= k < layers[6]                       # more than one slot where tiles merge
    assert s.logs == []


def test_a_view_beyond_the_gpus_layers_falls_back_to_the_server(serve, page, compressed_wide):
    """Where a level's factors need more texture layers than the GPU has (capped low here), the
    page says so and the server draws the view, exactly; nothing is refused."""
    s = serve(compressed_wide)
    k = load_space(compressed_wide).compressed.kmax
    open_mixer(page, s.url, f"?path=gpu&gpu-layers={k}")
    assert page.evaluate("window.rendspaceMixer.state().path") == "gpu"   # one slot at level 0
    w = {f"l{i}": 0.3 for i in range(8)}
    page.evaluate("w => window.rendspaceMixer.set({weights: w, exposure: -2})", w)
    page.evaluate("window.rendspaceMixer.view({zoom: 1 / 64, cx: 2100, cy: 48})")   # level 6
    level, _ = assert_page_equals(page, compressed_wide, w)
    st = page.evaluate("window.rendspaceMixer.state()")
    assert level == 6 and st["path"] == "server" and not st["gpuFactors"]
    assert "layers exceed" in st["message"] and "server draws" in st["message"]
    assert page.evaluate("document.getElementById('picturegl').hidden")   # the GL canvas is off
    assert s.logs == []
