"""The demo writes real images and its relit result matches the single-pass render."""
import json

import numpy as np
import pytest

from rendspace_photo.demo import DEMO_LOOKS, run_demo
from rendspace_photo.errors import InputError


def test_demo_writes_everything(tmp_path):
    import OpenImageIO as oiio

    res = run_demo(tmp_path / "d", width=64, height=48)
    files = res["files"]
    for key in ["space", "contact_sheet", "as_shot_exr", *DEMO_LOOKS]:
        assert (tmp_path / "d").joinpath(files[key].split("/")[-1]).is_file()
    sheet = oiio.ImageInput.open(files["contact_sheet"])
    assert sheet.spec().nchannels == 3 and sheet.spec().width > 5 * 64
    px = sheet.read_image()
    sheet.close()
    assert np.ptp(px) > 0.5                       # an image, not a blank
    assert res["check"]["max_rel_error"] < 2 ** -11 * 4   # relit from the half-stored space
    look = json.loads((tmp_path / "d" / "looks" / "coloured.json").read_text())
    assert look["weights"] == DEMO_LOOKS["coloured"]
    # The photographer's path: RAW captures, a manifest, the real ingest.
    cap = res["check"]["captured"]
    assert (tmp_path / "d" / "captures" / "key_2.dng").is_file()
    assert (tmp_path / "d" / "captured_space.exr").is_file()
    assert abs(cap["median_signed_rel_error"]) < 0.01      # no bias: exposures, WB, merge
    assert cap["median_rel_error"] < 0.05                  # shot noise of 64×48 frames
    assert cap["key_bracket_clipped_fraction"] > 0.01 and cap["key_unrecovered_fraction"] == 0


def test_demo_refuses_to_overwrite(tmp_path):
    run_demo(tmp_path / "d", width=32, height=24)
    with pytest.raises(InputError, match="--force"):
        run_demo(tmp_path / "d", width=32, height=24)
    run_demo(tmp_path / "d", width=32, height=24, force=True)
