"""The TOML manifest: what it accepts, its defaults, and every refusal naming the key."""
from __future__ import annotations

from datetime import datetime

import pytest

from rendspace_photo.errors import FormatError, InputError
from rendspace_photo.ingest import load_manifest


@pytest.fixture
def folder(tmp_path):
    for n in ("a.dng", "b.dng", "c.jpg", "amb.dng"):
        (tmp_path / n).write_bytes(b"placeholder")   # validation only checks that files exist
    return tmp_path


def _write(folder, text):
    p = folder / "m.toml"
    p.write_text(text)
    return p


def test_full_manifest_is_read_with_paths_relative_to_it(folder):
    p = _write(folder, """
[space]
reference = "b"
colour_space = "acescg"
white_balance = [2.0, 1.0, 1.5]
align = "translation"
align_threshold_px = 0.2
flicker = true
half_size = true
[site]
latitude = 48.85
longitude = 2.35
elevation = 35
[[light]]
name = "a"
files = ["a.dng", "b.dng"]
exposure = [{ iso = 100 }, { time = 0.01, f_number = 8.0, iso = 200 }]
[[light]]
name = "b"
file = "c.jpg"
exposure = { scale = 0.5 }
[[light]]
name = "amb"
files = ["amb.dng"]
role = "ambient"
[[light]]
name = "sun"
files = ["a.dng"]
sun = { time = 2026-06-21T09:00:00+02:00 }
""")
    plan = load_manifest(p)
    assert [li.name for li in plan.lights] == ["a", "b", "amb", "sun"]
    assert plan.lights[0].files == [folder / "a.dng", folder / "b.dng"]
    assert plan.lights[0].exposures == [{"iso": 100}, {"time": 0.01, "f_number": 8.0, "iso": 200}]
    assert plan.lights[1].files == [folder / "c.jpg"] and plan.lights[1].exposures == [
        {"scale": 0.5}]
    assert [li.role for li in plan.lights] == ["light", "light", "ambient", "sun"]
    assert isinstance(plan.lights[3].sun["time"], datetime)   # a TOML datetime, zone kept
    assert plan.subtract_ambient                               # default with an ambient light
    assert plan.white_balance == (2.0, 1.0, 1.5) and plan.colour_space == "acescg"
    assert (plan.align, plan.align_threshold_px, plan.flicker, plan.half_size) == (
        "translation", 0.2, True, True)
    assert plan.site["elevation"] == 35 and plan.reference_name == "b"


def test_defaults(folder):
    plan = load_manifest(_write(folder, '[[light]]\nname = "a"\nfiles = ["a.dng"]\n'))
    assert (plan.align, plan.white_balance, plan.colour_space) == ("auto", "daylight",
                                                                   "linear-srgb")
    assert not plan.subtract_ambient and plan.reference_name == "a" and plan.site is None


@pytest.mark.parametrize("text, fragment", [
    ('[[light]]\nname = "a"\nfiles = ["a.dng"]\ncolour = "red"\n', "unknown key(s) colour"),
    ('[extra]\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n', "unknown key(s) extra in the top"),
    ('[site]\nlatitude = 1\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n', "[site] needs longitude"),
    ('[site]\nlatitude = "n"\nlongitude = 2\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n',
     "[site] latitude has the wrong type"),
    ('[[light]]\nfiles = ["a.dng"]\n', "has no name"),
    ('[[light]]\nname = "a"\n', "has no files"),
    ('[[light]]\nname = "a"\nfile = "a.dng"\nfiles = ["b.dng"]\n', "both file and files"),
    ('[[light]]\nname = "a"\nfiles = ["a.dng", "b.dng"]\nexposure = [{ iso = 1 }]\n',
     "1 exposure tables for 2 files"),
    ('[[light]]\nname = "a"\nfiles = ["a.dng"]\nexposure = 5\n', "exposure must be a table"),
    ('[[light]]\nname = "a"\nfiles = ["a.dng"]\nsun = { time = 1, direction = [0, 0, 1] }\n',
     "exactly one of time, direction"),
    ('[[light]]\nname = "a"\nfiles = ["a.dng"]\nsun = { when = 1 }\n', "unknown key(s) when"),
    ('[[light]]\nname = "a"\nfiles = ["a.dng"]\nrole = "light"\nsun = { direction = [0, 0, 1] }\n',
     "has a sun entry but role 'light'"),
    ('[space]\nreference = "z"\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n', "reference 'z'"),
    ('[space]\nalign = "wobble"\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n', "wobble"),
    ('[space]\nflicker = "yes"\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n',
     "flicker has the wrong type"),
    ('[space]\nwhite_balance = [1, 2]\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n',
     "white_balance must be"),
    ('[space]\nwhite_balance = 5\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n',
     "white_balance must be"),
    ('[space]\nwhite_balance = "tungsten"\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n',
     "white_balance must be"),
    ('[[light]]\nname = "a"\nfiles = ["a.dng"]\nsun = { direction = "up" }\n',
     "sun direction must be three numbers"),
    ('[[light]]\nname = "a"\nfiles = ["a.dng"]\nsun = { direction = [0, 0, "a"] }\n',
     "sun direction must be three numbers"),
    ('[[light]]\nname = "a"\nfiles = ["a.dng"]\nsun = { time = 12 }\n', "sun time must be"),
    ('[space]\nresponse = "nope.json"\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n',
     "response file"),
    ('[space]\nsubtract_ambient = true\n[[light]]\nname = "a"\nfiles = ["a.dng"]\n',
     "needs a light with role"),
    ('[[light]]\nname = "a"\nfiles = ["a.dng"]\nlayer = "Key"\n', "no layer 'Key'"),
    ("", "no [[light]] entries"),
])
def test_refusals_name_the_key(folder, text, fragment):
    with pytest.raises(InputError) as exc:
        load_manifest(_write(folder, text))
    assert fragment in str(exc.value)


def test_unreadable_manifests_are_format_errors(folder):
    with pytest.raises(FormatError, match="no such file"):
        load_manifest(folder / "nope.toml")
    with pytest.raises(FormatError, match="not valid TOML"):
        load_manifest(_write(folder, "[[light]\n"))
    (folder / "bin.toml").write_bytes(b"\xff\xfe\x00")
    with pytest.raises(FormatError, match="not valid TOML"):
        load_manifest(folder / "bin.toml")
