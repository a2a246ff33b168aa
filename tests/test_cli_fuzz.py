"""Property-based fuzzing of every ``rendspace`` command against the error contract (issue 12).

Hypothesis generates malformed (and some valid) arguments, image files, look JSONs, manifests and
FIT.json files; every run goes through :func:`rendspace_photo.cli.main` in-process and must keep
the contract:

* exit 0, or exit 2 with exactly one ``error: …`` line on stderr (never a traceback, never an
  ``internal error``, never exit 1 for what a user typed);
* on an error nothing is created or changed in the output directory;
* the inputs are byte-identical afterwards, whatever the outcome;
* an accepted run writes only finite results (EXR pixels, strict JSON).

The examples are bounded and derandomised (``derandomize=True``): CI runs the same cases in well
under a minute. :data:`RUNS` counts the generated cases per command (printed with ``-s``).
"""
from __future__ import annotations

import json
import shutil
import tempfile
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from tests.helpers import read_pixels, snapshot, write_exr

H, W = 6, 8
NAMES = ("key", "fill", "amb")
RUNS: Counter = Counter()
ACCEPTED: Counter = Counter()

FUZZ = settings(max_examples=80, derandomize=True, deadline=None, database=None,
                suppress_health_check=[HealthCheck.function_scoped_fixture,
                                       HealthCheck.too_slow])
FEW = settings(FUZZ, max_examples=25)


# --- shared inputs (built once; every run checks they stay byte-identical) --------------------
@pytest.fixture(scope="module")
def inputs(tmp_path_factory):
    """A small float space, its frames, a valid target, a valid look and a real FIT.json."""
    from rendspace_photo import RenderingSpace, save_space
    from rendspace_photo.cli import main

    d = tmp_path_factory.mktemp("fuzz_in")
    rng = np.random.default_rng(7)
    imgs = rng.uniform(0.05, 2.0, (3, H, W, 3)).astype(np.float32)
    for n, img in zip(NAMES, imgs):
        write_exr(d / f"{n}.exr", img)
    save_space(RenderingSpace(imgs, list(NAMES)), d / "space.exr", storage="float")
    write_exr(d / "target.exr", imgs.sum(axis=0) * 0.7)
    (d / "look.json").write_text(json.dumps({"weights": {"key": 2.0, "fill": "3200K"}}))
    (d / "garbage.exr").write_bytes(b"\x76\x2f\x31\x01" + bytes(range(256)) * 3)
    (d / "empty.exr").write_bytes(b"")
    data = (d / "key.exr").read_bytes()
    (d / "truncated.exr").write_bytes(data[: len(data) // 2])
    (d / "adir").mkdir()
    assert main(["fit", str(d / "space.exr"), str(d / "target.exr"), "-o",
                 str(d / "FIT.json")]) == 0
    return d


@pytest.fixture
def run(inputs, capsys):
    """Run one argv in a fresh output directory and check the contract; returns (code, out)."""
    from rendspace_photo.cli import main

    def go(command, argv_of):
        out_dir = Path(tempfile.mkdtemp(dir=inputs.parent, prefix="fuzz_out"))
        try:
            argv = [str(a) for a in argv_of(out_dir)]
            before_in, before_out = snapshot(inputs), snapshot(out_dir)
            capsys.readouterr()
            try:
                code = main(argv)
            except SystemExit as exc:   # --help / --version: argparse prints and exits 0
                code = exc.code
                assert code == 0, (argv, code)
            out, err = capsys.readouterr()
            RUNS[command] += 1
            ACCEPTED[command] += code == 0
            _check(code, out, err, argv)
            assert snapshot(inputs) == before_in, ("an input changed", argv)
            if code != 0:
                assert snapshot(out_dir) == before_out, ("written on error", argv, err)
            else:
                _check_outputs(out_dir, argv)
            return code, out
        finally:
            shutil.rmtree(out_dir, ignore_errors=True)
    return go


def _check(code, out, err, argv):
    assert "Traceback" not in err and "internal error" not in err, (argv, err)
    if code == 0:
        return
    lines = [ln for ln in err.splitlines() if ln.strip()]
    assert code == 2, (argv, code, err)
    assert len(lines) == 1 and lines[0].startswith("error: "), (argv, err)


def _check_outputs(out_dir, argv):
    for p in Path(out_dir).rglob("*"):
        assert ".partial" not in p.name, (argv, p)
        if p.suffix == ".exr":
            assert np.all(np.isfinite(read_pixels(p)[0])), ("non-finite output", argv)
        elif p.suffix == ".json":
            text = p.read_text()
            assert "NaN" not in text and "Infinity" not in text, argv
            json.loads(text)


# --- value strategies -------------------------------------------------------------------------
#: Numbers as a user might mistype them, plus real floats and integers.
NUMBER = st.one_of(
    st.floats(-3, 3).map(repr), st.sampled_from(["0.5", "1", "2", "-1"]),
    st.sampled_from(["nan", "inf", "-inf", "1e309", "-1e309", "1e39", "1e308", "-1e9", "1e9",
                     "0", "-0", "1e-320", "abc", "", " ", "1,2", "0x10", "1e", "--", "+"]),
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-10**12, 10**12).map(str),
    st.text(alphabet="0123456789.eE+-,*kKvV ", max_size=8))
WEIGHT = st.one_of(NUMBER, st.sampled_from(["3200K", "-1ev", "+1ev", "D65", "nan", "0,0,0",
                                            "1,2", "1,2,3,4", "1e39,0,0", "3200K*1e308",
                                            "1*nan", "**", "K", "1e6K", "-5K", "ev"]))
LIGHT = st.sampled_from(list(NAMES) * 3 + ["", " ", "nope", "key ", "a,b", "a=b", "KEY", ","])
PATH_KIND = st.sampled_from(["space"] * 4 + ["target"] * 2
                            + ["space", "target", "garbage", "empty", "truncated", "adir",
                               "missing", "look", "FIT"])
ISO = st.sampled_from(["2026-06-21T12:00:00Z", "2026-06-21T12:00:00+02:00", "2026-06-21T12:00",
                       "2026-13-01T00:00:00Z", "noon", "", "2026-06-21T25:00:00Z",
                       "9999-12-31T23:59:59+14:00", "0001-01-01T00:00:00Z"])
DATE = st.sampled_from(["2026-06-21", "2026-06-22", "2026-02-30", "x", "", "2026-06-20",
                        "2026-12-21"])


def _input(inputs, kind) -> Path:
    return {"space": inputs / "space.exr", "target": inputs / "target.exr",
            "garbage": inputs / "garbage.exr", "empty": inputs / "empty.exr",
            "truncated": inputs / "truncated.exr", "adir": inputs / "adir",
            "missing": inputs / "missing.exr", "look": inputs / "look.json",
            "FIT": inputs / "FIT.json"}[kind]


def _opts(draw_pairs):
    """Flatten [(flag, value or None)] to argv, the ``--flag=value`` form (negative values)."""
    argv = []
    for flag, value in draw_pairs:
        argv.append(flag if value is None else f"{flag}={value}")
    return argv


OUT_NAME = st.sampled_from(["o.exr"] * 4
                           + ["o.png", "o.exr", "o.png", "o.tif", "o.jpg", "o.txt", "o",
                              "sub/o.exr", "n" * 251 + ".exr", "n" * 256 + ".exr", ".", "o.EXR"])


# --- relight ----------------------------------------------------------------------------------
@FUZZ
@given(space=PATH_KIND, out=OUT_NAME,
       sets=st.lists(st.tuples(LIGHT, WEIGHT), max_size=3),
       only=st.none() | st.lists(LIGHT, max_size=3).map(",".join),
       exposure=st.none() | NUMBER, look=st.none() | PATH_KIND,
       flags=st.lists(st.sampled_from(["--half", "--force", "--json", "--display=srgb",
                                       "--display=display-p3"]), max_size=2, unique=True))
def test_fuzz_relight(run, inputs, space, out, sets, only, exposure, look, flags):
    def argv(d):
        a = ["relight", _input(inputs, space), "-o", d / out, *flags]
        a += [f"--set={n}={v}" for n, v in sets]
        a += _opts([("--only", only)] if only is not None else [])
        a += _opts([("--exposure", exposure)] if exposure is not None else [])
        a += ["--look", _input(inputs, look)] if look is not None else []
        return a
    run("relight", argv)


@FUZZ
@given(sets=st.dictionaries(st.sampled_from(NAMES), st.one_of(
           st.floats(-1e3, 1e3).map(repr), st.floats(1000, 20000).map(lambda k: f"{k:.0f}K"),
           st.floats(-8, 8).map(lambda e: f"{e:+.3f}ev")), max_size=3),
       exposure=st.floats(-10, 10), out=st.sampled_from(["o.exr", "o.png", "o.tif"]))
def test_fuzz_relight_valid_is_accepted_and_finite(run, inputs, sets, exposure, out):
    def argv(d):
        return ["relight", inputs / "space.exr", "-o", d / out, f"--exposure={exposure!r}",
                *[f"--set={n}={v}" for n, v in sets.items()]]
    code, _ = run("relight-valid", argv)
    assert code == 0


@FUZZ
@given(mode=st.sampled_from(["scalar", "rgb", "matrix"]), nonneg=st.booleans(),
       ridge=st.floats(0, 1), image=st.sampled_from([None, "f.exr", "f.png"]),
       residual=st.sampled_from([None, "r.exr", "r.tif"]))
def test_fuzz_fit_valid_is_accepted_and_finite(run, inputs, mode, nonneg, ridge, image,
                                              residual):
    def argv(d):
        a = ["fit", inputs / "space.exr", inputs / "target.exr", "-o", d / "f.json",
             f"--mode={mode}", f"--ridge={ridge!r}"] + (["--nonneg"] if nonneg else [])
        a += [f"--image={d / image}"] if image else []
        a += [f"--residual={d / residual}"] if residual else []
        return a
    code, _ = run("fit-valid", argv)
    assert code == 0


# --- look files and FIT.json -------------------------------------------------------------------
JSON_SCALAR = st.one_of(st.none(), st.booleans(), st.integers(-10**40, 10**40),
                        st.floats(allow_nan=False, allow_infinity=False), st.text(max_size=6))
JSON = st.recursive(JSON_SCALAR, lambda c: st.lists(c, max_size=4)
                    | st.dictionaries(st.text(max_size=6), c, max_size=4), max_leaves=12)
WEIGHT_OBJ = st.one_of(
    JSON, st.floats(allow_nan=False, allow_infinity=False), st.lists(JSON_SCALAR, max_size=4),
    st.dictionaries(st.sampled_from(["scale", "rgb", "kelvin", "illuminant", "matrix",
                                     "intensity", "ev", "bogus"]), JSON, max_size=3))
LOOK = st.one_of(
    JSON,
    st.fixed_dictionaries({"weights": st.dictionaries(LIGHT, WEIGHT_OBJ, max_size=3)},
                          optional={"exposure": JSON, "only": JSON,
                                    "output_matrix": JSON, "output_colour_space": JSON}))


@FUZZ
@given(look=LOOK, raw=st.booleans(), tail=st.binary(max_size=8))
def test_fuzz_look_files(run, inputs, look, raw, tail):
    def argv(d):
        p = d.parent / f"{d.name}.look.json"   # an input: outside the output directory
        text = json.dumps(look, allow_nan=False).encode()
        p.write_bytes(text + tail if raw else text)
        return ["relight", inputs / "space.exr", "--look", p, "-o", d / "o.exr"]
    run("look", argv)


FIT_MUTATION = st.sampled_from(["drop", "null", "string", "huge", "nan_text", "list", "nest"])


@FUZZ
@given(mutations=st.lists(st.tuples(FIT_MUTATION, st.integers(0, 50)), min_size=1, max_size=3))
def test_fuzz_fit_json_as_look(run, inputs, mutations):
    """A FIT.json edited by hand: relight --look must refuse it cleanly or render finitely."""
    fit = json.loads((inputs / "FIT.json").read_text())

    def argv(d):
        obj = json.loads(json.dumps(fit))
        for kind, k in mutations:
            keys = list(obj["weights"]) if isinstance(obj.get("weights"), dict) else []
            target, key = (obj["weights"], keys[k % len(keys)]) if keys and k % 2 else \
                (obj, list(obj)[k % len(obj)] if obj else None)
            if key is None:
                continue
            if kind == "drop":
                target.pop(key, None)
            else:
                target[key] = {"null": None, "string": "x", "huge": 1e308, "list": [1, 2],
                               "nest": {"weights": {}}, "nan_text": "nan"}[kind]
        p = d.parent / f"{d.name}.FIT.json"
        p.write_text(json.dumps(obj))
        return ["relight", inputs / "space.exr", "--look", p, "-o", d / "o.exr"]
    run("FIT.json", argv)


# --- ingest and manifests ----------------------------------------------------------------------
@FUZZ
@given(files=st.lists(st.tuples(st.none() | LIGHT, PATH_KIND | st.just("frame")), max_size=4),
       out=OUT_NAME, opts=st.lists(st.sampled_from(
           [("--ambient", "amb"), ("--ambient", "nope"), ("--sun", "key=0,0,1"),
            ("--sun", "key=nan,0,1"), ("--sun", "x"), ("--white-balance", "1,nan,1"),
            ("--white-balance", "camera"), ("--colour-space", "bogus"),
            ("--align-threshold", "nan"), ("--align", "auto"), ("--sky-patches", "reinhart:0"),
            ("--reference", "nope"), ("--float", None), ("--allow-nonfinite", None),
            ("--response", "look"), ("--half-size", None)]), max_size=3, unique=True))
def test_fuzz_ingest_args(run, inputs, files, out, opts):
    def argv(d):
        a = ["ingest", "-o", d / out]
        for name, kind in files:
            p = inputs / "key.exr" if kind == "frame" else _input(inputs, kind)
            a.append(p if name is None else f"{name}={p}")
        for flag, v in opts:
            a.append(flag if v is None
                     else f"{flag}={_input(inputs, 'look') if v == 'look' else v}")
        return a
    run("ingest", argv)


TOML_VALUE = st.one_of(
    st.sampled_from(['"key"', '"a=b"', '"a,b"', '""', '" x"', "1", "nan", "inf", "true", "[]",
                     '["key.exr"]', '["key.exr", "key.exr"]', '["missing.exr"]', '["adir"]',
                     '["garbage.exr"]', '"light"', '"ambient"', '"sun"', '"bogus"',
                     "{ time = 0.01 }", "{ time = -1 }", "{ direction = [0, 0, 0] }",
                     '{ time = "2026-06-21T12:00:00" }', "{ direction = [nan, 0, 1] }"]),
    st.text(alphabet='abc"=[],{} .01', max_size=10))
LIGHT_KEY = st.sampled_from(["name", "files", "file", "role", "exposure", "sun", "layer",
                             "bogus"])


@FUZZ
@given(lights=st.lists(st.dictionaries(LIGHT_KEY, TOML_VALUE, max_size=5), max_size=3),
       space_opts=st.dictionaries(st.sampled_from(["align", "colour_space", "white_balance",
                                                   "reference", "flicker", "bogus"]),
                                  TOML_VALUE, max_size=2),
       raw=st.none() | st.binary(max_size=40))
def test_fuzz_manifest(run, inputs, lights, space_opts, raw):
    def argv(d):
        m = inputs / f"{d.name}.toml"   # relative files resolve against the inputs folder
        if raw is not None:
            m.write_bytes(raw)
        else:
            text = "".join(f"{k} = {v}\n" for k, v in space_opts.items())
            text = ("[space]\n" + text if text else "")
            for li in lights:
                text += "[[light]]\n" + "".join(f"{k} = {v}\n" for k, v in li.items())
            m.write_text(text)
        return ["ingest", "--manifest", m, "-o", d / "s.exr"]
    try:
        run("manifest", argv)
    finally:
        for m in inputs.glob("fuzz_out*.toml"):
            m.unlink()


# --- info, fit ----------------------------------------------------------------------------------
@FUZZ
@given(space=PATH_KIND, flags=st.lists(st.sampled_from(["--json", "--debug=no", "--bogus"]),
                                       max_size=1))
def test_fuzz_info(run, inputs, space, flags):
    run("info", lambda d: ["info", _input(inputs, space), *flags])


@FUZZ
@given(space=PATH_KIND, target=PATH_KIND,
       out=st.sampled_from(["f.json"] * 5 + ["f.json", "f.exr", "sub/f.json",
                                             "f", ".", "n" * 260 + ".json"]),
       opts=st.lists(st.tuples(st.sampled_from(
           ["--mode", "--bounds", "--ridge", "--mask", "--robust", "--image", "--residual",
            "--cloudiness", "--frame-step", "--max-frames", "--order", "--lat", "--date"]),
           NUMBER | st.sampled_from(["rgb", "matrix", "huber", "0,1", "1,0", "fit", "f.exr",
                                     "f.json", "o.png", "2026-06-21"])),
           max_size=3, unique_by=lambda t: t[0]),
       flags=st.lists(st.sampled_from(["--nonneg", "--sun", "--force", "--json"]), max_size=2,
                      unique=True))
def test_fuzz_fit(run, inputs, space, target, out, opts, flags):
    def argv(d):
        a = ["fit", _input(inputs, space), _input(inputs, target), "-o", d / out, *flags]
        for flag, v in opts:
            if flag in ("--image", "--residual") and v in ("f.exr", "f.json", "o.png"):
                v = d / v
            if flag == "--mask":
                v = _input(inputs, "garbage" if v == "0" else "target")
            a.append(f"{flag}={v}")
        return a
    run("fit", argv)


# --- sun, plan, daylight --------------------------------------------------------------------------
@FUZZ
@given(lat=NUMBER, lon=NUMBER, times=st.lists(ISO, min_size=1, max_size=2),
       opts=st.lists(st.tuples(st.sampled_from(["--elevation", "--pressure", "--temperature",
                                                "--delta-t"]), NUMBER), max_size=3,
                     unique_by=lambda t: t[0]))
def test_fuzz_sun(run, lat, lon, times, opts):
    def argv(d):
        return ["sun", f"--lat={lat}", f"--lon={lon}", *[f"--time={t}" for t in times],
                *_opts(opts), "--json"]
    code, out = run("sun", argv)
    if code == 0:
        pos = json.loads(out)
        for p in pos.get("positions", [pos]):
            assert 0 <= p["zenith"] <= 180 and 0 <= p["azimuth"] <= 360, p
            assert np.isclose(np.linalg.norm(p["direction"]), 1.0), p


@FEW
@given(lat=st.sampled_from(["48", "-33.9", "89.9", "nan", "91", "abc", "0"]),
       date=DATE, until=st.none() | DATE,
       zone=st.sampled_from([("--utc-offset", "+02:00"), ("--utc-offset", "+25:00"),
                             ("--tz", "Europe/Paris"), ("--tz", "Mars/Olympus"), None]),
       opts=st.lists(st.tuples(st.sampled_from(["--order", "--count", "--min-altitude",
                                                "--step", "--elevation", "--sky"]),
                               st.sampled_from(["nan", "-1", "0", "1", "2", "9", "1e9", "inf",
                                                "20", "30", "x", "overcast", "cie:16"])),
                     max_size=3, unique_by=lambda t: t[0]))
def test_fuzz_plan(run, lat, date, until, zone, opts):
    def argv(d):
        a = ["plan", f"--lat={lat}", "--lon=2", f"--date={date}", *_opts(opts)]
        a += [f"--until={until}"] if until is not None else []
        a += [f"{zone[0]}={zone[1]}"] if zone else []
        return a
    run("plan", argv)


@FUZZ
@given(space=PATH_KIND, out=OUT_NAME,
       sun=st.one_of(
           st.tuples(NUMBER, NUMBER, NUMBER).map(lambda v: [f"--direction={','.join(v)}"]),
           st.tuples(NUMBER, NUMBER).map(lambda z: [f"--zenith={z[0]}", f"--azimuth={z[1]}"]),
           ISO.map(lambda t: [f"--time={t}", "--lat=48", "--lon=2"]),
           st.just([])),
       frames=st.none() | st.tuples(ISO, ISO, st.sampled_from(["30", "0", "-5", "1h", "x",
                                                                "nan", "1e-9"])),
       opts=st.lists(st.tuples(st.sampled_from(["--cloudiness", "--sun-irradiance", "--fps",
                                                "--order", "--exposure", "--sky"]), NUMBER),
                     max_size=2, unique_by=lambda t: t[0]))
def test_fuzz_daylight(run, inputs, space, out, sun, frames, opts):
    def argv(d):
        a = ["daylight", _input(inputs, space), "-o", d / out, *sun, *_opts(opts)]
        if frames is not None:
            a += ["--frames", *frames, "--lat=48", "--lon=2"]
        return a
    run("daylight", argv)


# --- bench and demo: only inputs they must refuse (valid ones run for minutes) ------------------
BAD_SIZE = st.sampled_from(["nan", "inf", "-inf", "0", "-1", "1e9", "x", "", "1e309"])


@FUZZ
@given(flag=st.sampled_from(["--lights", "--megapixels", "--repeats"]), value=BAD_SIZE)
def test_fuzz_bench_refuses(run, flag, value):
    code, _ = run("bench", lambda d: ["bench", "--quick", f"{flag}={value}"])
    assert code == 2


@FUZZ
@given(flag=st.sampled_from(["--width", "--height"]), value=BAD_SIZE | st.sampled_from(
    ["15", "4097", "1.5"]), out=st.sampled_from(["demo", "sub/demo"]))
def test_fuzz_demo_refuses(run, flag, value, out):
    code, _ = run("demo", lambda d: ["demo", "-o", d / out, f"{flag}={value}"])
    assert code == 2


# --- arbitrary argument lists -----------------------------------------------------------------
WORD = st.one_of(st.sampled_from(["ingest", "info", "relight", "fit", "sun", "daylight", "plan",
                                  "demo", "bench", "-o", "--set", "--only", "--json", "--force",
                                  "--", "-", "=", "--lat", "--time", "--help=x"]),
                 NUMBER, st.text(max_size=6))


@FUZZ
@given(words=st.lists(WORD, max_size=6))
def test_fuzz_any_argv(run, words):
    """Whatever the words, the contract holds (``demo``/``bench`` with valid sizes excepted)."""
    if any(w in ("demo", "bench") for w in words):
        words = [*words, "--width=0", "--lights=0"]
    run("argv", lambda d: words)


def test_fuzz_report(capsys):
    """Print how many generated cases ran per command (``pytest -s``); runs last in the file."""
    with capsys.disabled():
        print(f"\nCLI fuzz: {sum(RUNS.values())} generated cases, {sum(ACCEPTED.values())} "
              f"accepted ({', '.join(f'{k} {v}/{ACCEPTED[k]}' for k, v in sorted(RUNS.items()))})")
