"""Property-based fuzzing of the mixer: its command line and every POST endpoint.

The contract: ``rendspace mix`` with bad arguments is one ``error:`` line and exit 2 before any
server starts; every request gets 200 or a 4xx with a JSON ``error`` (never a 5xx), a refusal
writes nothing, the space is never changed, and the server keeps serving.
"""
from __future__ import annotations

import json

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.helpers import assert_clean_error, sha, snapshot
from tests.helpers import request

FUZZ = settings(max_examples=60, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
NAMES = ["key", "fill", "rim", "lamp", "ambient"]
NUM = st.one_of(st.floats(allow_nan=False, allow_infinity=False),
                st.sampled_from([0, 1, -1, 2.5, 1e39, 1e308, -1e308, 1e-320]), st.integers(-10, 10))
JUNK = st.one_of(st.none(), st.booleans(), st.text(max_size=5), st.lists(NUM, max_size=4),
                 st.dictionaries(st.text(max_size=4), NUM, max_size=2))
WEIGHT = st.one_of(
    NUM, st.lists(NUM, min_size=3, max_size=3), JUNK,
    st.fixed_dictionaries({}, optional={"kelvin": NUM, "intensity": NUM, "ev": NUM,
                                        "illuminant": st.sampled_from(["D65", "A", "Z9"]),
                                        "matrix": st.lists(st.lists(NUM, min_size=3,
                                                                    max_size=3), max_size=3)}))
LOOK = st.fixed_dictionaries(
    {"weights": st.one_of(st.dictionaries(st.sampled_from(NAMES + ["nope", ""]), WEIGHT,
                                          max_size=4), JUNK)},
    optional={"exposure": st.one_of(NUM, JUNK), "only": st.one_of(
        st.lists(st.sampled_from(NAMES + ["x"]), max_size=3), JUNK)})
REGION = st.one_of(st.none(), st.lists(st.integers(-5, 300), min_size=4, max_size=4), JUNK)
NAME = st.sampled_from(["a.json", "a.exr", "a.png", "sub/a.json", "../a.json", "/tmp/a.exr",
                        "", "a", "a.txt", "room.exr", "x" * 300 + ".json", "a.tif", ".",
                        "nope/a.exr"])


@pytest.fixture(scope="module")
def served(plain_space_file, tmp_path_factory):
    from tests.mix.conftest import Served
    from rendspace_photo.mix import open_session

    out = tmp_path_factory.mktemp("fuzz_mix")
    s = Served(open_session(plain_space_file, folder=out))
    yield s
    s.close()


def _check(served, path, body, *, raw=None):
    before_space = sha(served.session.path)
    before = snapshot(served.session.folder)
    st_, _, resp = request(served.url, "POST", path, body, raw=raw)
    assert st_ == 200 or 400 <= st_ < 500, (path, body, st_, resp[:200])
    if st_ != 200:
        assert "error" in json.loads(resp)
        assert snapshot(served.session.folder) == before, (path, body)
    assert sha(served.session.path) == before_space
    assert request(served.url, "GET", "/api/space")[0] == 200      # still serving
    return st_


@FUZZ
@given(look=LOOK, level=st.one_of(st.integers(-1, 4), JUNK), region=REGION,
       view=st.sampled_from(["mix", "as-shot", "x"]), display=st.sampled_from(
           ["srgb", "display-p3", "p3", 1]), fmt=st.sampled_from(["rgba8", "f32", "png"]))
def test_fuzz_frames(served, look, level, region, view, display, fmt):
    body = dict(look, level=level, view=view, display=display, format=fmt)
    if region is not None:
        body["region"] = region
    _check(served, "/api/frame", body)
    _check(served, "/api/resolve", look)


@FUZZ
@given(look=LOOK, name=NAME, overwrite=st.one_of(st.booleans(), JUNK),
       endpoint=st.sampled_from(["/api/save", "/api/export"]), half=st.one_of(st.booleans(), JUNK))
def test_fuzz_files(served, look, name, overwrite, endpoint, half):
    body = {"look": look, "name": name, "overwrite": overwrite}
    if endpoint == "/api/export":
        body["half"] = half
    code = _check(served, endpoint, body)
    if code == 200:
        assert not name.startswith(("/", ".."))


@FUZZ
@given(body=st.one_of(JUNK, st.fixed_dictionaries({}, optional={
    "time": st.sampled_from(["2026-06-21T12:00:00Z", "noon", "2026-06-21T12:00", 5]),
    "latitude": NUM, "longitude": NUM, "direction": st.one_of(st.lists(NUM, max_size=4), JUNK),
    "cloudiness": st.one_of(NUM, JUNK), "order": st.one_of(NUM, JUNK),
    "sky": st.sampled_from(["clear", "overcast", "cie:7", "cie:99", 3])})),
    raw=st.one_of(st.none(), st.binary(max_size=40), st.sampled_from(
        [b"{", b"NaN", b'{"text": 1}', b'{"weights": {"key": Infinity}}', b"\x00"])))
def test_fuzz_other_endpoints(served, body, raw):
    _check(served, "/api/daylight", body)
    _check(served, "/api/open", {"text": json.dumps(body)})
    if raw is not None:
        _check(served, "/api/frame", None, raw=raw)


@settings(FUZZ, max_examples=40)
@given(argv=st.lists(st.sampled_from([
    "--port=-1", "--port=65536", "--port=x", "--host=999.1.1.1", "--host=", "--look=/nope.json",
    "--dir=/nonexistent", "--lat=91", "--lat=10", "--lon=500", "--elevation=nan", "--bogus",
    "--look", "--port"]), min_size=1, max_size=3),
       space=st.sampled_from(["space", "missing", "garbage", "dir"]))
def test_fuzz_mix_arguments_are_refused_before_serving(cli, plain_space_file, tmp_path, argv,
                                                       space):
    paths = {"space": plain_space_file, "missing": tmp_path / "missing.exr",
             "garbage": tmp_path / "g.exr", "dir": tmp_path}
    (tmp_path / "g.exr").write_bytes(b"not an exr")
    assert_clean_error(cli("mix", paths[space], "--no-browser", *argv))
