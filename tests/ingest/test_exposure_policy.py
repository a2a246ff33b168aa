"""Exposure metadata of a set (issue 11): placeholders are missing values, a field known for
some frames and missing for others is refused by name, a set without exposure data ingests as
equal exposures with a warning, a lone frame needs none."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.errors import InputError, RendspaceWarning
from rendspace_photo.ingest import ingest, plan_from_args
from rendspace_photo.ingest.metadata import read_metadata, resolve_exposures
from rendspace_photo.ingest.raw import raw_metadata
from rendspace_photo._fixtures.dng import write_dng
from tests.helpers import assert_clean_error, assert_untouched, snapshot
from rendspace_photo.errors import collect_warnings

H, W = 32, 48   # LibRaw refuses smaller DNGs
FLAT = np.full((H, W, 3), 0.2)


@pytest.mark.parametrize("values,placeholders", [
    ({"ExposureTime": 0, "FNumber": 0}, {"exposure_time": 0.0, "f_number": 0.0}),
    ({"ExposureTime": -0.5}, {"exposure_time": -0.5}),
    ({"ExposureTime": 1e6, "FNumber": 0.1}, {"exposure_time": 1e6, "f_number": 0.1}),
    ({"ISOSpeedRatings": 0}, {"iso": 0.0}),
])
def test_placeholder_exif_values_are_missing_not_1s_f1(tmp_path, values, placeholders):
    p = tmp_path / "a.dng"
    write_dng(p, FLAT, time=1 / 60, noise=False, exif_values=values)
    meta = read_metadata(p, raw_meta=raw_metadata(p))
    for k, v in placeholders.items():
        assert meta[k] is None
        assert meta["placeholders"][k] == pytest.approx(v)
    assert set(meta["placeholders"]) == set(placeholders)


def test_a_libraw_value_derived_from_a_placeholder_tag_is_not_taken(tmp_path):
    # LibRaw turns APEX zeros into 1 s and f/1.0; the file's own ExposureTime/FNumber say 0.
    p = tmp_path / "a.dng"
    write_dng(p, FLAT, time=1 / 60, noise=False, exif_values={"ExposureTime": 0, "FNumber": 0})
    meta = read_metadata(p, raw_meta={"exposure_time": 1.0, "f_number": 1.0, "iso": 200.0})
    assert meta["exposure_time"] is None and meta["f_number"] is None and meta["iso"] == 200.0
    # and an implausible LibRaw value is refused like a tag
    meta = read_metadata(tmp_path / "a.dng", raw_meta={"iso": 1e9})
    assert meta["iso"] is None and meta["placeholders"]["iso"] == 1e9


def test_a_set_mixing_known_and_missing_exposures_names_both_groups(tmp_path, cli):
    write_dng(tmp_path / "key.dng", FLAT, time=1 / 60, noise=False)
    write_dng(tmp_path / "fill.dng", FLAT, time=1 / 30, noise=False)
    write_dng(tmp_path / "rim.dng", FLAT, time=1 / 30, noise=False,
              exif_values={"ExposureTime": 0, "FNumber": 0})
    before = snapshot(tmp_path)
    res = cli("ingest", tmp_path / "key.dng", tmp_path / "fill.dng", tmp_path / "rim.dng",
              "-o", tmp_path / "s.exr")
    assert_clean_error(res, contains="ExposureTime is known for 2 of 3 frames (key.dng, "
                       "fill.dng) but missing for 1 (rim.dng) (placeholders, taken as missing: "
                       "rim.dng: ExposureTime 0.0, rim.dng: FNumber 0.0)")
    assert_untouched(tmp_path, before)


def test_a_set_without_exposure_data_ingests_as_equal_exposures_with_a_warning(tmp_path):
    none = {"ExposureTime": None, "FNumber": None, "ISOSpeedRatings": None}
    write_dng(tmp_path / "a.dng", FLAT, time=1 / 60, noise=False, exif_values=none)
    write_dng(tmp_path / "b.dng", FLAT, time=1 / 15, noise=False, exif_values=none)
    plan = plan_from_args([str(tmp_path / "a.dng"), str(tmp_path / "b.dng")])
    with pytest.warns(RendspaceWarning, match="no frame has exposure data .*: the 2 frames are "
                      "ingested as equal exposures"):
        space, rep = ingest(plan)
    assert [f["scale"] for e in rep["lights"] for f in e["files"]] == [1.0, 1.0]
    assert rep["reference_exposure"] is None
    # b had 4× the light: kept as read, not normalised (the warning says so)
    ratio = float(np.median(space.images[1] / space.images[0]))
    assert ratio == pytest.approx(4.0, rel=2e-3)   # 16-bit rounding of LibRaw's output


def test_iso_missing_in_every_frame_is_assumed_equal_and_times_still_normalise(tmp_path):
    write_dng(tmp_path / "a.dng", FLAT, time=1 / 60, noise=False, iso_tag=False)
    write_dng(tmp_path / "b.dng", FLAT, time=1 / 15, noise=False, iso_tag=False)
    with collect_warnings() as said:
        space, rep = ingest(plan_from_args([str(tmp_path / "a.dng"), str(tmp_path / "b.dng")]))
    assert any("ISO missing in every frame" in m and "assumed equal for all 2 frames" in m
               for m in said), said
    exps = [f["exposure"] for e in rep["lights"] for f in e["files"]]
    assert all(e["assumed"] == ["iso"] for e in exps)
    assert rep["lights"][1]["files"][0]["scale"] == pytest.approx(0.25)
    np.testing.assert_allclose(space.images[1], space.images[0], rtol=2e-3)


@pytest.mark.parametrize("ext", [".dng", ".png"])
def test_a_lone_frame_without_iso_ingests_from_the_command_line(tmp_path, cli, ext):
    p = tmp_path / f"a{ext}"
    if ext == ".dng":
        write_dng(p, FLAT, time=1 / 60, noise=False, iso_tag=False)
    else:
        import cv2

        cv2.imwrite(str(p), np.full((H, W, 3), 128, np.uint8))
    res = cli("ingest", p, "-o", tmp_path / "s.exr", "--json")
    assert res.code == 0, res.err
    assert "warning" not in res.err
    assert json.loads(res.out)["lights"] == ["a"]


def test_a_bracket_without_exposure_data_is_refused(tmp_path):
    none = {"ExposureTime": None, "FNumber": None, "ISOSpeedRatings": None}
    for n in ("a", "b"):
        write_dng(tmp_path / f"{n}.dng", FLAT, time=1 / 60, noise=False, exif_values=none)
    with pytest.raises(InputError, match="a bracket needs the exposure of each frame"):
        ingest(plan_from_args([f"k={tmp_path / 'a.dng'}", f"k={tmp_path / 'b.dng'}"]))


def test_manifest_scales_next_to_frames_without_data_are_refused():
    frames = [("a", "a.png", {}, {"scale": 2.0}), ("b", "b.png", {}, None)]
    with pytest.raises(InputError, match="manifest exposure scale but b.png no exposure data"):
        resolve_exposures(frames)
