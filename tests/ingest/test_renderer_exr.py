"""Renderer EXRs through `rendspace ingest`: every part read, light groups found by each
renderer's naming, non-additive passes left out, windows placed, chromaticities converted, deep
files refused — each case ingesting to exactly the expected lights and pixels, or one clean
error."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo._fixtures.renderer_exr import RENDERERS, Part, write_parts, \
    write_renderer_exr
from rendspace_photo.io.store import load_space
from tests.helpers import HALF_REL, assert_clean_error, assert_untouched, snapshot, write_exr

H, W = 12, 16


def _ingest(cli, tmp_path, *args, name="s.exr"):
    out = tmp_path / name
    res = cli("ingest", *args, "-o", out, "--json", "--float")
    assert res.code == 0, res.err
    return load_space(out), json.loads(res.out), res


@pytest.mark.parametrize("renderer", RENDERERS)
def test_each_renderer_ingests_to_exactly_its_light_groups(tmp_path, cli, rng, renderer):
    p = tmp_path / f"{renderer}.exr"
    truth = write_renderer_exr(renderer, p, rng=rng, height=H, width=W)
    space, rep, _ = _ingest(cli, tmp_path, p)
    assert sorted(space.names) == sorted(truth)          # no beauty, IDs, depth, albedo …
    for name, img in zip(space.names, space.images):
        np.testing.assert_array_equal(img, truth[name])   # float stored, float read: exact
    layers = {e["name"]: e["files"][0]["layer"] for e in rep["light_reports"]}
    assert all(name in layers[name] for name in truth), layers
    left = rep["exr_left_out"][str(p)]             # everything else is said, with a reason
    assert {ly["kind"] for ly in left} >= {"beauty", "data"} and all(ly["reason"] for ly in left)
    assert not {ly["layer"] for ly in left} & set(layers.values())


def test_vray_cryptomatte_file_stores_half_without_overflow(tmp_path, cli, rng):
    """The V-Ray file whose Cryptomatte layers (2e18) broke half storage ingests in half."""
    p = tmp_path / "vray.exr"
    truth = write_renderer_exr("vray", p, rng=rng, height=H, width=W)
    out = tmp_path / "half.exr"
    res = cli("ingest", p, "-o", out)
    assert res.code == 0, res.err
    space = load_space(out)
    for name, img in zip(space.names, space.images):
        np.testing.assert_allclose(img.astype(np.float32), truth[name], rtol=HALF_REL)


def test_parts_with_unprefixed_channels_are_one_light_each(tmp_path, cli, rng):
    """Ten parts named by their light, channels R, G, B: ten lights (part 0 alone before)."""
    imgs = rng.uniform(0, 1, (10, H, W, 3)).astype(np.float32)
    names = [f"lamp{i}" for i in range(10)]
    p = write_parts(tmp_path / "ten.exr", [Part(list("RGB"), im, name=n)
                                           for n, im in zip(names, imgs)])
    space, _, _ = _ingest(cli, tmp_path, p)
    assert space.names == tuple(names)
    np.testing.assert_array_equal(space.images, imgs)
    # The same data in one part (layers lamp0.R …) gives the same space.
    chans = [f"{n}.{b}" for n in names for b in "RGB"]
    one = write_exr(tmp_path / "one.exr", imgs.transpose(1, 2, 0, 3).reshape(H, W, 30),
                    channels=chans)
    space1, _, _ = _ingest(cli, tmp_path, one, name="s1.exr")
    assert sorted(space1.names) == sorted(names)
    for n, img in zip(space1.names, space1.images):
        np.testing.assert_array_equal(img, imgs[names.index(n)])


def test_data_windows_are_placed_on_the_display_window(tmp_path, cli, rng):
    """An autocropped part sits at its offset, zero elsewhere; an overscanned one is cropped;
    the report says both."""
    key = rng.uniform(0.1, 1, (5, 8, 3)).astype(np.float32)      # data window x 2–10, y 3–8
    over = rng.uniform(0.1, 1, (H + 2, W + 4, 3)).astype(np.float32)   # x −2–18, y −1–13
    full = rng.uniform(0.1, 1, (H, W, 3)).astype(np.float32)
    p = write_parts(tmp_path / "win.exr", [
        Part(list("RGB"), full, name="Fill"),
        Part(list("RGB"), key, name="Key", origin=(2, 3), display=(W, H)),
        Part(list("RGB"), over, name="Rim", origin=(-2, -1), display=(W, H))])
    space, rep, res = _ingest(cli, tmp_path, p)
    assert space.names == ("Fill", "Key", "Rim") and space.shape == (H, W)
    want_key = np.zeros((H, W, 3), np.float32)
    want_key[3:8, 2:10] = key
    np.testing.assert_array_equal(space.images[0], full)
    np.testing.assert_array_equal(space.images[1], want_key)
    np.testing.assert_array_equal(space.images[2], over[1:1 + H, 2:2 + W])
    placed = {p["light"]: p for p in rep["canvas"]["placed"]}
    assert set(placed) == {"Key", "Rim"} and rep["canvas"]["window"] == [0, 0, W, H]
    assert placed["Key"]["padded_fraction"] == pytest.approx(1 - 40 / (H * W))
    assert placed["Key"]["data"] == [2, 3, 10, 8] and placed["Key"]["cropped_px"] == 0
    assert placed["Rim"]["cropped_px"] == (H + 2) * (W + 4) - H * W
    text = cli("ingest", p, "-o", tmp_path / "t.exr")
    assert "display window 16×12" in text.out and "Key: 79.2% zero-padded" in text.out


def test_a_cropped_file_beside_a_full_one_is_registered(tmp_path, cli, rng):
    full = rng.uniform(0.1, 1, (H, W, 3)).astype(np.float32)
    crop = rng.uniform(0.1, 1, (4, 6, 3)).astype(np.float32)
    a = write_parts(tmp_path / "a.exr", [Part(list("RGB"), full)])
    b = write_parts(tmp_path / "b.exr", [Part(list("RGB"), crop, origin=(9, 7), display=(W, H))])
    space, _, _ = _ingest(cli, tmp_path, a, b)
    want = np.zeros((H, W, 3), np.float32)
    want[7:11, 9:15] = crop
    np.testing.assert_array_equal(space.images[1], want)


def test_different_display_windows_are_refused(tmp_path, cli, rng):
    a = write_parts(tmp_path / "a.exr", [Part(list("RGB"), np.ones((H, W, 3), np.float32))])
    b = write_parts(tmp_path / "b.exr", [Part(list("RGB"), np.ones((H, W, 3), np.float32),
                                              display=(W + 2, H))])
    before = snapshot(tmp_path)
    res = cli("ingest", a, b, "-o", tmp_path / "s.exr")
    assert_clean_error(res, contains="different size (display window 0,0–18,12)")
    assert_untouched(tmp_path, before)


def _xyz_matrix():
    """Linear sRGB → XYZ with white E, Bradford from D65 — computed here from the primaries,
    independently of the code under test."""
    import colour

    prim = np.array([[0.64, 0.33], [0.30, 0.60], [0.15, 0.06]])
    d65 = np.array([0.3127, 0.3290])
    npm = colour.normalised_primary_matrix(prim, d65)
    cat = colour.adaptation.matrix_chromatic_adaptation_VonKries(
        colour.xy_to_XYZ(d65), np.ones(3), transform="Bradford")
    return cat @ npm


def test_xyz_chromaticities_are_converted_to_the_working_space(tmp_path, cli, rng):
    srgb = rng.uniform(0.05, 1, (H, W, 3))
    xyz = (srgb.reshape(-1, 3) @ _xyz_matrix().T).reshape(H, W, 3).astype(np.float32)
    grey = np.full((H, W, 3), 0.25, np.float32)       # X = Y = Z under white E: neutral
    p = write_parts(tmp_path / "xyz.exr", [Part(list("RGB"), xyz, name="colour"),
                                           Part(list("RGB"), grey, name="grey")],
                    attributes={"chromaticities": (1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1 / 3, 1 / 3)})
    space, rep, _ = _ingest(cli, tmp_path, p)
    # float32 pixels through a 3×3 product: a few float32 ulps (the matrix has entries ~3)
    np.testing.assert_allclose(space.images[0], srgb, rtol=1e-5, atol=1e-6)
    np.testing.assert_allclose(space.images[1], 0.25, rtol=1e-6)   # neutral stays neutral
    chroma = rep["light_reports"][0]["files"][0]["chromaticities"]
    assert chroma["converted"] and chroma["to"] == "linear-srgb"
    text = cli("ingest", p, "-o", tmp_path / "t.exr").out
    assert "chromaticities of 1 file(s) converted to linear-srgb" in text


def test_working_space_chromaticities_leave_pixels_untouched(tmp_path, cli, rng):
    img = rng.uniform(0, 1, (H, W, 3)).astype(np.float32)
    srgb = (0.64, 0.33, 0.30, 0.60, 0.15, 0.06, 0.3127, 0.3290)
    p = write_parts(tmp_path / "k.exr", [Part(list("RGB"), img)],
                    attributes={"chromaticities": srgb})
    space, rep, _ = _ingest(cli, tmp_path, p)
    np.testing.assert_array_equal(space.images[0], img)
    assert rep["light_reports"][0]["files"][0]["chromaticities"]["converted"] is False
    res = cli("ingest", p, "--colour-space", "camera", "-o", tmp_path / "c.exr")
    assert_clean_error(res, contains="declares chromaticities")


def test_deep_exr_is_refused_and_listed(tmp_path, cli):
    p = write_parts(tmp_path / "deep.exr", [Part(["R", "G", "B", "Z"],
                                                 np.zeros((4, 4, 4), np.float32))], deep=True)
    before = snapshot(tmp_path)
    res = cli("ingest", p, "-o", tmp_path / "s.exr")
    assert_clean_error(res, contains="deep OpenEXR")
    assert "--flatten" in res.err
    assert_untouched(tmp_path, before)
    listing = cli("ingest", "--list", p)
    assert listing.code == 0 and "DEEP: refused" in listing.out


def test_beauty_and_components_by_explicit_selection(tmp_path, cli, rng):
    p = tmp_path / "vray.exr"
    truth = write_renderer_exr("vray", p, rng=rng, height=H, width=W)
    space, _, _ = _ingest(cli, tmp_path, p, "--layers", "beauty")
    assert space.names == ("beauty",)
    np.testing.assert_array_equal(space.images[0], np.sum(list(truth.values()), axis=0))
    space, _, _ = _ingest(cli, tmp_path, p, "--layers", "VRayLightMix_*,beauty",
                          "--exclude-layers", "Rim", name="s2.exr")
    assert sorted(space.names) == ["Fill", "Key", "beauty"]


@pytest.mark.parametrize("glob, fragment", [
    ("Crypto*", "Cryptomatte"), ("VRayZDepth", "depth: not additive"),
    ("VRayNormals", "normals"), ("nosuch*", "no layer of"),
])
def test_non_additive_or_missing_layers_chosen_explicitly_are_refused(tmp_path, cli, rng, glob,
                                                                      fragment):
    p = tmp_path / "vray.exr"
    write_renderer_exr("vray", p, rng=rng, height=H, width=W)
    before = snapshot(tmp_path)
    res = cli("ingest", p, "--layers", glob, "-o", tmp_path / "s.exr")
    assert_clean_error(res, contains=fragment)
    assert_untouched(tmp_path, before)


def test_manifest_layers_expand_and_select(tmp_path, cli, rng):
    p = tmp_path / "blender.exr"
    truth = write_renderer_exr("blender", p, rng=rng, height=H, width=W)
    (tmp_path / "m.toml").write_text(
        '[space]\nalign = "off"\nexclude_layers = ["Fill"]\n'
        '[[light]]\nname = "cg"\nfiles = ["blender.exr"]\n'
        '[[light]]\nname = "all"\nfiles = ["blender.exr"]\nlayer = "ViewLayer.Combined"\n')
    space, _, _ = _ingest(cli, tmp_path, "--manifest", tmp_path / "m.toml")
    assert space.names == ("cg-Key", "cg-Rim", "all")
    np.testing.assert_array_equal(space.images[0], truth["Key"])
    np.testing.assert_array_equal(space.images[2], np.sum(list(truth.values()), axis=0))
    (tmp_path / "bad.toml").write_text(
        '[[light]]\nname = "id"\nfiles = ["blender.exr"]\nlayer = "ViewLayer.CryptoObject00"\n')
    res = cli("ingest", "--manifest", tmp_path / "bad.toml", "-o", tmp_path / "b.exr")
    assert_clean_error(res, contains="Cryptomatte")
    (tmp_path / "bad2.toml").write_text('[space]\nlayers = 3\n[[light]]\nname = "a"\n'
                                        'files = ["blender.exr"]\n')
    res = cli("ingest", "--manifest", tmp_path / "bad2.toml", "-o", tmp_path / "b.exr")
    assert_clean_error(res, contains="layers must be a glob")


def test_luminance_layers_are_achromatic_lights(tmp_path, cli, rng):
    y = rng.uniform(0, 1, (2, H, W)).astype(np.float32)
    p = write_exr(tmp_path / "grey.exr", y[0][:, :, None], channels=["Y"])
    space, rep, _ = _ingest(cli, tmp_path, p)
    assert space.names == ("grey",)
    np.testing.assert_array_equal(space.images[0], np.repeat(y[0][:, :, None], 3, axis=2))
    assert "R = G = B" in rep["light_reports"][0]["files"][0]["luminance"]
    q = write_exr(tmp_path / "two.exr", np.ascontiguousarray(y.transpose(1, 2, 0)),
                  channels=["fill.Y", "key.Y"])
    space, _, _ = _ingest(cli, tmp_path, q, name="s2.exr")
    assert space.names == ("fill", "key")
    np.testing.assert_array_equal(space.images[1, :, :, 2], y[1])


def test_list_shows_every_part_and_layer_with_its_classification(tmp_path, cli, rng):
    p = tmp_path / "arnold.exr"
    write_renderer_exr("arnold", p, rng=rng, height=H, width=W)
    png = tmp_path / "plate.png"
    import OpenImageIO as oiio

    assert oiio.ImageBuf(oiio.ImageSpec(4, 3, 3, oiio.UINT8)).write(str(png))
    res = cli("ingest", "--list", p, png, "--json")
    assert res.code == 0, res.err
    files = json.loads(res.out)["files"]
    d = files[0]
    assert len(d["parts"]) == 10 and d["default"] == ["Key", "Fill", "Rim"]
    kinds = {ly["name"]: (ly["kind"], ly["light"]) for ly in d["layers"]}
    assert kinds["RGBA_Key"] == ("light", "Key") and kinds["rgba"] == ("beauty", None)
    assert kinds["ID"][0] == "data" and kinds["crypto_object00"][0] == "data"
    assert all(ly["reason"] for ly in d["layers"])
    assert d["parts"][8]["pixel_types"] == ["uint"]
    assert files[1]["format"] == "png" and files[1]["frame"] == "image"
    text = cli("ingest", "--list", p).out
    assert "RGBA_Key: light 'Key'; arnold light group; part 1" in text
    assert "crypto_object00: excluded (data); ID data (Cryptomatte)" in text
    assert "display window 0,0–16,12" in text
    assert_clean_error(cli("ingest", "--list", p, "-o", tmp_path / "x.exr"), contains="--list")


@pytest.mark.parametrize("stem, name", [("cat.0", "cat_0"), ("render.0001", "render_0001")])
def test_dotted_stems_give_a_valid_light_name_and_say_so(tmp_path, cli, rng, stem, name):
    p = write_exr(tmp_path / f"{stem}.exr", rng.uniform(0, 1, (H, W, 3)))
    space, rep, res = _ingest(cli, tmp_path, p)
    assert space.names == (name,)
    assert f"light {name!r} named from the file stem {stem!r}" in res.err
    assert rep["warnings"] and name in rep["warnings"][0]


def test_an_explicit_dotted_name_is_refused_before_work(tmp_path, cli, rng):
    p = write_exr(tmp_path / "k.exr", rng.uniform(0, 1, (H, W, 3)))
    before = snapshot(tmp_path)
    assert_clean_error(cli("ingest", f"a.b={p}", "-o", tmp_path / "s.exr"),
                       contains="may not contain")
    assert_untouched(tmp_path, before)


def test_layer_names_that_clash_across_view_layers_are_qualified(tmp_path, cli, rng):
    imgs = rng.uniform(0, 1, (2, H, W, 3)).astype(np.float32)
    chans = [f"{vl}.Combined_Key.{b}" for vl in ("Day", "Night") for b in "RGB"]
    p = write_exr(tmp_path / "vl.exr", imgs.transpose(1, 2, 0, 3).reshape(H, W, 6),
                  channels=chans)
    space, _, _ = _ingest(cli, tmp_path, p)
    assert space.names == ("Day_Combined_Key", "Night_Combined_Key")
    np.testing.assert_array_equal(space.images[1], imgs[1])


def test_a_file_is_read_once_for_all_its_light_groups(tmp_path, monkeypatch, rng):
    """OpenEXR decompresses every channel of a chunk: one read per file, not one per light,
    and only the channel range of the light groups (not the Cryptomatte or depth channels)."""
    import rendspace_photo.ingest.layers as layers
    from rendspace_photo.ingest import ingest, plan_from_args

    p = tmp_path / "vray.exr"
    truth = write_renderer_exr("vray", p, rng=rng, height=H, width=W, groups=("a", "b", "c"))
    calls = []
    real = layers.read_part_channels

    def spy(path, part, channels):
        calls.append(list(channels))
        return real(path, part, channels)

    monkeypatch.setattr(layers, "read_part_channels", spy)
    space, _ = ingest(plan_from_args([str(p)]))
    assert len(calls) == 1 and len(calls[0]) == 9, calls
    for name, img in zip(space.names, space.images):
        np.testing.assert_array_equal(img, truth[name])


def test_two_renders_with_the_same_groups_need_names(tmp_path, cli, rng):
    a, b = tmp_path / "karma.exr", tmp_path / "vray.exr"
    ta = write_renderer_exr("karma", a, rng=rng, height=H, width=W, groups=("Key",))
    tb = write_renderer_exr("vray", b, rng=rng, height=H, width=W, groups=("Key",))
    assert_clean_error(cli("ingest", a, b, "-o", tmp_path / "x.exr"), contains="name the files")
    space, _, _ = _ingest(cli, tmp_path, f"day={a}", f"night={b}")
    assert space.names == ("day-Key", "night-Key")
    np.testing.assert_array_equal(space.images[0], ta["Key"])
    np.testing.assert_array_equal(space.images[1], tb["Key"])
