"""File stems with dots (``cat.0.png``, ``render.0001.exr``) name lights validly (issue 11)."""
from __future__ import annotations

import json

import numpy as np
import pytest

from rendspace_photo.ingest import parse_light_args
from rendspace_photo.ingest.pipeline import light_name_of
from tests.helpers import assert_clean_error, assert_untouched, snapshot, write_exr


@pytest.mark.parametrize("stem,name", [("cat.0", "cat_0"), ("render.0001", "render_0001"),
                                       ("a,b=c", "a_b_c"), ("key", "key"), ("...", "___")])
def test_light_name_of_a_stem(stem, name):
    assert light_name_of(stem) == name


def test_dotted_stems_ingest_and_say_which_name_they_got(tmp_path, cli, rng):
    a = write_exr(tmp_path / "render.0001.exr", rng.uniform(0, 1, (8, 8, 3)))
    b = write_exr(tmp_path / "cat.0.exr", rng.uniform(0, 1, (8, 8, 3)))
    res = cli("ingest", a, b, "-o", tmp_path / "s.exr", "--json")
    assert res.code == 0, res.err
    assert json.loads(res.out)["lights"] == ["render_0001", "cat_0"]
    assert "warning: light 'render_0001' named from the file stem 'render.0001'" in res.err
    assert "warning: light 'cat_0' named from the file stem 'cat.0'" in res.err
    assert parse_light_args([str(a)]) == [("render_0001", str(a))]


def test_a_derived_name_that_clashes_is_refused(tmp_path, cli, rng):
    a = write_exr(tmp_path / "a.b.exr", np.ones((8, 8, 3), np.float32))
    b = write_exr(tmp_path / "a_b.exr", np.ones((8, 8, 3), np.float32))
    before = snapshot(tmp_path)
    assert_clean_error(cli("ingest", a, b, "-o", tmp_path / "s.exr"),
                       contains="duplicate light name(s) a_b")
    assert_untouched(tmp_path, before)
