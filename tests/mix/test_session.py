"""The mixer's library side: looks, frames, daylight weights and files, without HTTP."""
import json

import numpy as np
import pytest

from rendspace_photo.errors import InputError, OutputExistsError, WeightError
from rendspace_photo.mix import open_session
from rendspace_photo.mix.session import PathOutsideError
from tests.helpers import read_pixels, sha

LOOK = {"weights": {"key": {"kelvin": 3200, "intensity": 1.7}, "fill": [0.5, 0.4, 0.3],
                    "rim": -0.25, "lamp": 0.0}, "exposure": -0.5}


@pytest.fixture
def session(plain_space_file, tmp_path):
    return open_session(plain_space_file, folder=tmp_path)


def test_initial_look_names_every_light(session, plain_space_file, tmp_path):
    assert session.initial == {"weights": {n: 1.0 for n in session.space.names}, "exposure": 0.0}
    lp = tmp_path / "l.json"
    lp.write_text(json.dumps({"weights": {"key": 2.0}, "only": ["key", "fill"], "exposure": 1}))
    s = open_session(plain_space_file, look_path=lp, folder=tmp_path)
    assert s.initial["weights"] == {"key": 2.0, "fill": 1.0, "rim": 0.0, "lamp": 0.0,
                                    "ambient": 0.0}
    assert s.initial["exposure"] == 1


@pytest.mark.parametrize("look,needle", [
    ({"weights": {"nope": 1}}, "unknown light"),
    ({"weights": {"key": float("nan")}}, "finite"),
    ({"weights": {"key": 1e39}}, "float32"),
    ({"weights": {"key": 1e30}, "exposure": 64}, "float32"),
    ({"weights": {"key": "bright"}}, "key"),
    ({"weights": [1, 2]}, "weights"),
    ({"exposure": 1}, "weights"),
    ({"weights": {}, "exposure": 65}, "64"),
    ({"weights": {"key": {"kelvin": 100}}}, "1000"),
])
def test_bad_looks_are_refused_before_work(session, look, needle):
    with pytest.raises(WeightError, match=needle):
        session.frame(dict(look, level=0))


@pytest.mark.parametrize("extra,needle", [
    ({"level": 7}, "level"), ({"region": [0, 0, 1000, 10]}, "outside"),
    ({"view": "after"}, "view"), ({"display": "rec2020"}, "display"), ({"format": "png"}, "format"),
])
def test_bad_frame_requests_are_refused(session, extra, needle):
    with pytest.raises(InputError, match=needle):
        session.frame(dict(LOOK, **extra))


def test_frame_reports_clipping_and_shares(session):
    data, info = session.frame(dict(LOOK, level=1))
    h, w = session.pyramid.shapes[1]
    assert len(data) == h * w * 4
    assert 0 <= info["clipped"] <= 1
    shares = np.array(info["shares"])
    assert shares.shape == (5,) and abs(shares.sum() - 1) < 1e-9
    assert shares[3] == 0 and shares[2] < 0
    hot, info2 = session.frame(dict(LOOK, exposure=8, level=1))
    assert info2["over"] > info["over"]
    _, info3 = session.frame({"weights": {"rim": -1.0}, "only": ["rim"], "level": 1})
    assert info3["under"] > 0.01 and info3["over"] == 0    # removing light: below zero


def test_export_equals_relight_cli_and_saved_look_reproduces_it(session, plain_space_file,
                                                                tmp_path, cli):
    rep = session.export({"name": "page.exr", "look": LOOK})
    assert rep["path"] == str(tmp_path / "page.exr")
    saved = session.save({"name": "page.json", "look": LOOK})
    assert json.loads((tmp_path / "page.json").read_text()) == LOOK
    res = cli("relight", plain_space_file, "--look", saved["path"], "-o", tmp_path / "cli.exr")
    assert res.code == 0, res.err
    a, _ = read_pixels(tmp_path / "page.exr")
    b, _ = read_pixels(tmp_path / "cli.exr")
    assert a.dtype == np.float32
    np.testing.assert_array_equal(a, b)
    rep = session.export({"name": "page.png", "look": LOOK, "display": "display-p3"})
    assert rep["display"] == "display-p3"


def test_files_stay_in_the_folder_and_are_never_overwritten_silently(session, tmp_path,
                                                                     plain_space_file):
    session.save({"name": "a.json", "look": LOOK})
    before = sha(tmp_path / "a.json")
    with pytest.raises(OutputExistsError):
        session.save({"name": "a.json", "look": {"weights": {}}})
    assert sha(tmp_path / "a.json") == before
    session.save({"name": "a.json", "look": {"weights": {}}, "overwrite": True})
    assert json.loads((tmp_path / "a.json").read_text()) == {"weights": {}}
    for name in ("../x.json", "/etc/x.json", str(tmp_path.parent / "x.json")):
        with pytest.raises(PathOutsideError):
            session.save({"name": name, "look": LOOK})
    (tmp_path / "sub").mkdir()
    session.save({"name": "sub/b.json", "look": LOOK})
    for req, needle in [({"name": "x.txt"}, "end in"), ({"name": "nope/x.json"}, "does not"),
                        ({"name": ""}, "name"), ({"name": "sub"}, "end in"),
                        ({"name": "a.json", "overwrite": "yes"}, "overwrite")]:
        with pytest.raises(InputError, match=needle):
            session.save(dict(req, look=LOOK))
    session.export({"name": "e.exr", "look": LOOK})
    with pytest.raises(OutputExistsError):
        session.export({"name": "e.exr", "look": LOOK})
    with pytest.raises(InputError, match="half"):
        session.export({"name": "e.png", "look": LOOK, "half": True})
    with pytest.raises(InputError, match="unknown light"):
        session.export({"name": "f.exr", "look": {"weights": {"x": 1}}})
    assert not (tmp_path / "f.exr").exists()
    assert not [p for p in tmp_path.rglob("*") if ".partial" in p.name]


def test_export_refuses_the_space_itself(plain_space_file):
    s = open_session(plain_space_file, folder=plain_space_file.parent)
    before = sha(plain_space_file)
    with pytest.raises(InputError, match="space itself"):
        s.export({"name": plain_space_file.name, "look": LOOK, "overwrite": True})
    assert sha(plain_space_file) == before


def test_open_look_text(session):
    out = session.open_look({"text": json.dumps({"weights": {"key": 2}, "residual": 0.1})})
    assert out["weights"]["key"] == 2 and out["weights"]["fill"] == 1.0
    for text, needle in [("{", "JSON"), ('{"weights": {"key": NaN}}', "NaN"),
                         ('{"weights": {"key": 1, "key": 2}}', "duplicate"), ("[]", "object")]:
        with pytest.raises(InputError, match=needle):
            session.open_look({"text": text})


def test_daylight_weights_are_the_librarys(sun_space_file, tmp_path):
    from rendspace_photo.daylight import Site, daylight_weights, sun_position

    s = open_session(sun_space_file, folder=tmp_path)
    req = {"time": "2026-06-21T15:00:00+02:00", "latitude": 48.85, "longitude": 2.35,
           "cloudiness": 0.3, "sky": "clear", "order": 2}
    r = s.daylight(req)
    pos = sun_position([req["time"]], Site(latitude=48.85, longitude=2.35)).to_json()[0]
    dw = daylight_weights(s.space, pos["direction"], sky="clear", order=2, cloudiness=0.3)
    assert r["weights"] == dw.weights and "lamp" not in r["weights"]
    night = s.daylight(dict(req, time="2026-06-21T02:00:00+02:00"))
    assert set(night["weights"].values()) == {0.0} and night["warnings"]
    for bad, needle in [({"cloudiness": 2}, "cloudiness"), ({"order": 0}, "order"),
                        ({"latitude": 95}, "latitude"), ({"time": "noon"}, "time"),
                        ({"time": "2026-06-21T15:00:00"}, "offset"), ({"sky": "cie:99"}, "sky"),
                        ({"direction": [0, 0]}, "direction")]:
        with pytest.raises(InputError, match=needle):
            s.daylight(dict(req, **bad))


def test_sky_patch_weights_are_the_daylight_coefficients(patch_space_file, tmp_path):
    from rendspace_photo.daylight.coefficients import coefficient_matrix

    s = open_session(patch_space_file, folder=tmp_path)
    d = [0.3, -0.4, 0.8]
    r = s.daylight({"direction": d, "sky": "cie:7", "sun_irradiance": 2.0})
    u = np.asarray(d) / np.linalg.norm(d)
    W = coefficient_matrix(s.space, "cie:7", [u], sun_irradiance=2.0)[0]
    assert r["weights"] == {n: float(W[i]) for i, n in enumerate(s.space.names)}
    with pytest.raises(InputError, match="sun_irradiance"):
        s.daylight({"direction": d, "sun_irradiance": -1})


def test_site_comes_from_the_ingest_manifest(tmp_path):
    from rendspace_photo import LightInfo, RenderingSpace
    from rendspace_photo.mix.session import MixSession

    site = {"latitude": 52.5, "longitude": 13.4, "elevation": 34.0}
    sp = RenderingSpace(np.ones((1, 8, 8, 3), np.float32), ["s0"],
                        lights=[LightInfo(kind="sun", direction=(0.0, 0.0, 1.0))],
                        provenance={"site": site})
    assert MixSession(sp, path=tmp_path / "x.exr", folder=tmp_path).describe()[
        "daylight"]["site"] == site
    given = {"latitude": 1.0, "longitude": 2.0, "elevation": 0.0}
    assert MixSession(sp, path=tmp_path / "x.exr", folder=tmp_path, site=given).site == given


def test_plain_space_has_no_daylight(session):
    with pytest.raises(InputError, match="neither"):
        session.daylight({"direction": [0, 0, 1]})
