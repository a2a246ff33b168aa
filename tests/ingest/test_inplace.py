"""Frames read in place: an ingest of EXR frames without alignment reads each block's rows from
the files (no frame held, no scratch file), and writes the file the spool path writes, bit for
bit — renderer files of several light groups, data windows off the chunk grid, converted
primaries, luminance layers, exposures and ambient subtraction included."""
from __future__ import annotations

import numpy as np
import pytest

from helpers import write_exr
from rendspace_photo._fixtures.renderer_exr import Part, write_parts, write_renderer_exr
from rendspace_photo.budget import memory_limit
from rendspace_photo.errors import FormatError, InputError, NonFiniteError
from rendspace_photo.ingest import ingest, ingest_to_file, plan_from_args
from rendspace_photo.ingest import spool as spool_mod
from rendspace_photo.ingest.layers import (LayerRef, apply_matrix, layer_placement,
                                           read_layer, read_layer_rows)
from rendspace_photo.io.store import load_space, save_space
from tests.helpers import traced_peak

H, W = 200, 96
MiB = 1 << 20
XYZ_E = (1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1 / 3, 1 / 3)   # chromaticities of XYZ, white E


def _scene(d, rng):
    """Every kind of frame the in-place reader places: returns the ingest's arguments."""
    def img(h=H, w=W, c=3, lo=0.05, hi=2.0):
        return rng.uniform(lo, hi, (h, w, c)).astype(np.float32)

    groups = write_renderer_exr("blender", d / "render.exr", rng=rng, height=H, width=W,
                                groups=("Key", "Fill", "Rim", "Kick"))
    assert len(groups) == 4
    write_parts(d / "crop.exr", [Part(list("RGB"), img(57, 40), origin=(13, 37),
                                      display=(W, H))])            # off the 16-row chunk grid
    write_parts(d / "over.exr", [Part(list("RGB"), img(H + 9, W + 4), origin=(-2, -5),
                                      display=(W, H))])            # overscan: cropped
    write_parts(d / "xyz.exr", [Part(list("RGB"), img())], attributes={"chromaticities": XYZ_E})
    write_parts(d / "lum.exr", [Part(["Y"], img(c=1))])
    write_exr(d / "half.exr", img(), pixel="half")
    write_exr(d / "amb.exr", img(lo=0.0, hi=0.3))
    return [str(d / "render.exr"), f"crop={d / 'crop.exr'}", f"over={d / 'over.exr'}",
            f"xyz={d / 'xyz.exr'}", f"lum={d / 'lum.exr'}", f"half={d / 'half.exr'}",
            f"amb={d / 'amb.exr'}"]


@pytest.fixture(scope="module")
def scene(tmp_path_factory):
    d = tmp_path_factory.mktemp("inplace")
    return d, _scene(d, np.random.default_rng(11))


def _same(a, b):
    sa, sb = load_space(a, lazy=False), load_space(b, lazy=False)
    assert sa.names == sb.names and sa.metadata() == sb.metadata()
    assert np.array_equal(sa.images, sb.images)
    assert np.array_equal(sa.derived["gram"]["matrix"][0], sb.derived["gram"]["matrix"][0])
    return sa


@pytest.mark.parametrize("budget", [8 * MiB, 64 * MiB])
def test_in_place_writes_what_the_spool_and_the_memory_path_write(scene, tmp_path, budget):
    d, args = scene
    kw = dict(ambient=["amb"], subtract_ambient=True)
    with memory_limit(budget):
        _, rin = ingest_to_file(plan_from_args(args, **kw), tmp_path / "in.exr")
        _, rsp = ingest_to_file(plan_from_args(args, **kw), tmp_path / "sp.exr", in_place=False)
    assert rin["memory"]["spool"] == "in place" and rsp["memory"]["spool"] != "in place"
    if budget == 8 * MiB:
        assert rin["memory"]["rows"] < H                 # several blocks
    space = _same(tmp_path / "in.exr", tmp_path / "sp.exr")
    assert space.n_lights == 10
    for a, b in zip(rin["lights"], rsp["lights"]):       # the same reports, light by light
        a, b = dict(a), dict(b)
        sa, sb = a.pop("ambient_subtracted", None), b.pop("ambient_subtracted", None)
        assert a == b
        if sa is not None:                               # float64 sums in another block order
            assert sa["negative_fraction"] == sb["negative_fraction"]
            assert sa["negative_energy_ratio"] == pytest.approx(sb["negative_energy_ratio"],
                                                                rel=1e-9)
    mem, _ = ingest(plan_from_args(args, **kw))
    save_space(mem, tmp_path / "mem.exr")
    _same(tmp_path / "in.exr", tmp_path / "mem.exr")
    crop = space.images[space.names.index("crop")]
    amb = space.images[space.names.index("amb")]         # subtracted from every light
    np.testing.assert_array_equal(crop[:37], -amb[:37])
    np.testing.assert_array_equal(crop[94:], -amb[94:])
    assert np.all(crop[37:94, 13:53] != -amb[37:94, 13:53])
    assert [p["light"] for p in rin["canvas"]["placed"]] == ["crop", "over"]


def test_rows_of_a_layer_are_the_rows_of_the_whole_layer(scene):
    d, _ = scene
    cases = [("crop.exr", LayerRef("beauty", 0, ("R", "G", "B"), "beauty")),
             ("over.exr", LayerRef("beauty", 0, ("R", "G", "B"), "beauty")),
             ("xyz.exr", LayerRef("beauty", 0, ("R", "G", "B"), "beauty")),
             ("lum.exr", LayerRef("beauty", 0, ("Y",), "beauty"))]
    for name, ref in cases:
        whole, info = read_layer(d / name, ref)
        pl, pinfo = layer_placement(d / name, ref)
        assert pinfo == info
        for y0, y1 in [(0, H), (0, 1), (36, 38), (37, 94), (93, 95), (150, H), (5, 133)]:
            got = read_layer_rows(pl, y0, y1)
            assert got.shape == (y1 - y0, W, 3)
            np.testing.assert_array_equal(got, whole[y0:y1], err_msg=f"{name} {y0}:{y1}")


def test_the_colour_matrix_is_per_pixel_and_exact_to_float32(rng):
    m = np.array([[3.24, -1.54, -0.50], [-0.97, 1.88, 0.04], [0.06, -0.20, 1.06]])
    data = rng.uniform(-1, 4, (33, 17, 3)).astype(np.float32)
    got = apply_matrix(data, m)
    want = data.astype(np.float64) @ m.astype(np.float32).astype(np.float64).T
    # three float32 products and two sums: within 4 ulps of the magnitude sum
    bound = 4 * np.finfo(np.float32).eps * (np.abs(data) @ np.abs(m).T)
    assert np.all(np.abs(got - want) <= bound)
    np.testing.assert_array_equal(apply_matrix(data[5:9], m), got[5:9])   # rows alone: same


def test_in_place_holds_no_frame_and_no_scratch_file(scene, tmp_path, monkeypatch):
    """A set almost three times the budget: the traced peak stays within the budget, and no
    spool (memory or scratch file) is made."""
    d, args = scene

    def no_spool(*a, **k):
        raise AssertionError("a spool was made")

    monkeypatch.setattr(spool_mod.FrameSpool, "__init__", no_spool)
    tall = (640, 64, 3)                                  # blocks of whole chunks, several
    write_exr(tmp_path / "tall.exr", np.random.default_rng(5).uniform(0, 1, tall), pixel="half")
    many = [f"l{k:02d}={tmp_path / 'tall.exr'}" for k in range(48)]
    budget = 8 * MiB
    assert len(many) * np.prod(tall) * 4 > 2.5 * budget
    with memory_limit(budget):
        (space, rep), peak = traced_peak(lambda: ingest_to_file(plan_from_args(many),
                                                                tmp_path / "s.exr"))
    assert rep["memory"]["spool"] == "in place" and 32 <= rep["memory"]["rows"] < tall[0]
    assert peak < budget + MiB, peak / MiB
    assert space.n_lights == 48 and not list(tmp_path.glob(".rs-*"))


def test_in_place_is_refused_where_a_frame_must_be_whole(scene, tmp_path):
    d, args = scene
    plan = plan_from_args(args[1:4], align="translation")
    with pytest.raises(InputError, match="read in place only"):
        ingest_to_file(plan, tmp_path / "s.exr", in_place=True)
    assert not (tmp_path / "s.exr").exists()


def test_a_truncated_frame_leaves_no_output(scene, tmp_path):
    """The header reads, the pixels do not: found in the write pass; nothing is left."""
    d, args = scene
    src = (d / "half.exr").read_bytes()
    bad = tmp_path / "bad.exr"
    bad.write_bytes(src[:len(src) * 2 // 3])
    out = tmp_path / "space.exr"
    with memory_limit(3 * MiB), pytest.raises(FormatError, match="bad.exr"):
        ingest_to_file(plan_from_args(args[1:3] + [f"bad={bad}"]), out)
    assert not out.exists() and not list(tmp_path.glob(".rs-*"))


def _exposed(path, img, t):
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(img.shape[1], img.shape[0], 3, oiio.HALF)
    for k, v in (("ExposureTime", t), ("FNumber", 8.0), ("Exif:PhotographicSensitivity", 100.0)):
        spec.attribute(k, float(v))
    out = oiio.ImageOutput.create(str(path))
    assert out.open(str(path), spec) and out.write_image(img)
    out.close()


def test_exposures_are_normalised_as_the_spool_path_does(tmp_path, rng):
    args = []
    for k, t in enumerate((1 / 60, 1 / 15, 1 / 250)):
        _exposed(tmp_path / f"e{k}.exr", rng.uniform(0, 3, (H, W, 3)).astype(np.float32), t)
        args.append(f"e{k}={tmp_path / f'e{k}.exr'}")
    with memory_limit(2 * MiB):
        _, rin = ingest_to_file(plan_from_args(args), tmp_path / "in.exr")
        _, rsp = ingest_to_file(plan_from_args(args), tmp_path / "sp.exr", in_place=False)
    scales = [li["files"][0]["scale"] for li in rin["lights"]]
    assert rin["memory"]["spool"] == "in place" and len(set(scales)) == 3
    assert rin["lights"] == rsp["lights"]
    _same(tmp_path / "in.exr", tmp_path / "sp.exr")


def test_every_lossless_compression_stores_the_same_space(scene, tmp_path, cli):
    """`--compression`: each is lossless (the same values as PIZ), is what the file says, and
    reads back through the lazy basis; zstd is refused on an OpenEXR older than 3.5; the CLI's
    choices are the writer's."""
    import OpenImageIO as oiio

    from rendspace_photo.cli.ingest import COMPRESSION_CHOICES
    from rendspace_photo.io import writer

    d, args = scene
    assert COMPRESSION_CHOICES == writer.COMPRESSIONS
    ref = None
    for comp in writer.COMPRESSIONS:
        if writer.openexr_version() < writer.NEEDS_OPENEXR.get(comp, ()):
            continue                     # an OpenImageIO built on an older OpenEXR
        out = tmp_path / f"{comp}.exr"
        res = cli("ingest", *args[1:4], "-o", out, "--compression", comp)
        assert res.code == 0, res.err
        inp = oiio.ImageInput.open(str(out))
        assert inp.spec().get_string_attribute("compression") == comp
        inp.close()
        lazy = load_space(out)
        rows = lazy.basis.read_rows(40, 90)
        space = load_space(out, lazy=False)
        np.testing.assert_array_equal(rows, space.images[:, 40:90])
        if ref is None:
            ref = space.images
        np.testing.assert_array_equal(space.images, ref)
    res = cli("ingest", *args[1:3], "-o", tmp_path / "x.exr", "--compression", "dwaa")
    assert res.code == 2 and "invalid choice" in res.err and not (tmp_path / "x.exr").exists()


def test_zstd_needs_openexr_3_5(scene, tmp_path, monkeypatch):
    from rendspace_photo.io import writer

    d, args = scene
    monkeypatch.setattr(writer, "openexr_version", lambda: (3, 4, 3))
    with pytest.raises(InputError, match=r"'zstd' needs OpenEXR 3\.5 or later; .* has 3\.4\.3"):
        ingest_to_file(plan_from_args(args[1:3]), tmp_path / "z.exr", compression="zstd")
    assert not list(tmp_path.iterdir())


def test_half_frames_pass_through_as_stored(tmp_path, rng):
    """Half frames that nothing rescales are read as float16 and written as they are: the same
    file as through float32 (half → float32 → half is exact), subnormals, the half maximum and
    negative values included; float storage or an ambient to subtract read float32."""
    args = []
    for k in range(3):
        img = rng.uniform(-0.5, 4, (H, W, 3)).astype(np.float32)
        img[0, :4, 0] = [6e-8, 3e-5, 65504.0, -0.0]
        write_exr(tmp_path / f"h{k}.exr", img, pixel="half")
        args.append(f"h{k}={tmp_path / f'h{k}.exr'}")
    with memory_limit(2 * MiB):
        _, rin = ingest_to_file(plan_from_args(args), tmp_path / "in.exr")
        _, rsp = ingest_to_file(plan_from_args(args), tmp_path / "sp.exr", in_place=False)
        _, rfl = ingest_to_file(plan_from_args(args), tmp_path / "fl.exr", storage="float")
        _, ram = ingest_to_file(plan_from_args(args, ambient=["h0"], subtract_ambient=True),
                                tmp_path / "am.exr")
    assert rin["memory"]["read_as"] == "float16" and rin["memory"]["rows"] < H
    assert rfl["memory"]["read_as"] == ram["memory"]["read_as"] == "float32"
    drop = {"path"}
    assert ({k: v for k, v in rin["write"].items() if k not in drop}
            == {k: v for k, v in rsp["write"].items() if k not in drop})
    assert rin["lights"] == rsp["lights"]
    space = _same(tmp_path / "in.exr", tmp_path / "sp.exr")
    assert space.images[:, 0, 2, 0].tolist() == [65504.0] * 3
    np.testing.assert_array_equal(load_space(tmp_path / "fl.exr", lazy=False).images,
                                  space.images)


def test_non_finite_half_frames_are_refused_or_counted(tmp_path, rng):
    """NaN and ±Inf stored in a half frame read as float16: refused with nothing written, or
    replaced by 0 and counted, as the float32 path does."""
    img = rng.uniform(0, 1, (H, W, 3)).astype(np.float32)
    img[H - 1, 3, 0], img[7, 9, 2], img[50, 0, 1] = np.nan, np.inf, -np.inf
    write_exr(tmp_path / "bad.exr", img, pixel="half")
    write_exr(tmp_path / "ok.exr", rng.uniform(0, 1, (H, W, 3)), pixel="half")
    inf = rng.uniform(0, 1, (H, W, 3)).astype(np.float32)
    inf[5, 5, 1] = np.inf
    write_exr(tmp_path / "inf.exr", inf, pixel="half")
    args = [f"ok={tmp_path / 'ok.exr'}", f"bad={tmp_path / 'bad.exr'}"]
    out = tmp_path / "s.exr"
    with memory_limit(2 * MiB), pytest.raises(NonFiniteError, match=r"3 NaN/Inf .*bad: 3"):
        ingest_to_file(plan_from_args(args), out)
    with memory_limit(2 * MiB), pytest.raises(NonFiniteError, match=r"1 NaN/Inf .*inf: 1"):
        ingest_to_file(plan_from_args(args[:1] + [f"inf={tmp_path / 'inf.exr'}"]), out)
    assert not out.exists() and not list(tmp_path.glob(".rs-*"))
    with memory_limit(2 * MiB):
        sp, rep = ingest_to_file(plan_from_args(args), out, allow_nonfinite=True)
        _, ref = ingest_to_file(plan_from_args(args), tmp_path / "r.exr", allow_nonfinite=True,
                                in_place=False)
    assert rep["memory"]["read_as"] == "float16" and rep["write"]["nonfinite_replaced"] == 3
    assert ref["write"]["nonfinite_replaced"] == 3
    got = load_space(out, lazy=False).images
    assert got[1, H - 1, 3, 0] == got[1, 7, 9, 2] == got[1, 50, 0, 1] == 0
    np.testing.assert_array_equal(got, load_space(tmp_path / "r.exr", lazy=False).images)


def test_a_budget_too_small_is_refused_before_any_pixel(scene, tmp_path, monkeypatch):
    """The budget is checked from the headers: one clear error, nothing read or written. By
    default the spool's plan is the last word (it holds less for a part of many channels);
    asked to read in place, the error names what that holds."""
    from rendspace_photo.ingest import decode as decode_mod
    from rendspace_photo.ingest import inplace

    d, args = scene
    monkeypatch.setattr(inplace.FrameFiles, "block", lambda *a, **k: pytest.fail("read"))
    monkeypatch.setattr(decode_mod, "read_light", lambda *a, **k: pytest.fail("decoded"))
    with memory_limit(1 << 20), pytest.raises(InputError, match="the frames held"):
        ingest_to_file(plan_from_args(args), tmp_path / "s.exr")
    with memory_limit(1 << 20), pytest.raises(InputError) as err:
        ingest_to_file(plan_from_args(args), tmp_path / "s.exr", in_place=True)
    msg = str(err.value)
    assert "memory budget is 1.0 MiB" in msg and "reads in flight" in msg
    assert "fewer lights" in msg and "half size" not in msg
    assert not list(tmp_path.iterdir())


def test_tiled_frames_and_wide_parts_go_through_the_spool(tmp_path, rng):
    """A tiled frame cannot be read by scanlines; a part of many channels would need more for
    its reads in flight than the spool's frames: both take the spool by default, and give the
    in-memory ingest's space."""
    import OpenImageIO as oiio

    img = rng.uniform(0, 1, (H, W, 3)).astype(np.float32)
    spec = oiio.ImageSpec(W, H, 3, oiio.FLOAT)
    spec.tile_width = spec.tile_height = 64
    out = oiio.ImageOutput.create(str(tmp_path / "tiled.exr"))
    assert out.open(str(tmp_path / "tiled.exr"), spec) and out.write_image(img)
    out.close()
    write_exr(tmp_path / "plain.exr", rng.uniform(0, 1, (H, W, 3)))
    chans = ["Key.R", "Key.G", "Key.B"] + [f"Z{k:02d}" for k in range(40)]
    write_parts(tmp_path / "wide.exr", [Part(chans, rng.uniform(0, 1, (H, W, 43))
                                              .astype(np.float32))])
    cases = [([f"t={tmp_path / 'tiled.exr'}", f"p={tmp_path / 'plain.exr'}"], 64 * MiB),
             ([str(tmp_path / "wide.exr"), f"p={tmp_path / 'plain.exr'}"], 3 * MiB)]
    for k, (args, budget) in enumerate(cases):
        with memory_limit(budget):
            _, rep = ingest_to_file(plan_from_args(args), tmp_path / f"s{k}.exr")
            with pytest.raises(InputError):
                ingest_to_file(plan_from_args(args), tmp_path / f"x{k}.exr", in_place=True)
        assert rep["memory"]["spool"] in ("memory", "file")
        mem, _ = ingest(plan_from_args(args))
        save_space(mem, tmp_path / f"m{k}.exr")
        _same(tmp_path / f"s{k}.exr", tmp_path / f"m{k}.exr")
    assert not list(tmp_path.glob("x*.exr"))


def test_a_frame_changed_after_its_header_was_read_is_refused(tmp_path, rng):
    from rendspace_photo.ingest.inplace import scan
    from rendspace_photo.ingest.prepare import prepare

    for k in range(2):
        write_exr(tmp_path / f"f{k}.exr", rng.uniform(0, 1, (H, W, 3)))
    dec = scan(prepare(plan_from_args([f"f{k}={tmp_path / f'f{k}.exr'}" for k in range(2)])),
               secs={"decode": 0.0})
    write_parts(tmp_path / "f1.exr", [Part(list("RGB"), rng.uniform(0, 1, (H - 8, W, 3))
                                           .astype(np.float32), origin=(0, 8),
                                           display=(W, H))])
    with pytest.raises(FormatError, match="f1.exr.* changed since its header was read"):
        dec.spool.block(0, 64)
