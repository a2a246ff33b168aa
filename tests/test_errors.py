"""Library errors name the library's parameters; the command line names its options."""
from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

import rendspace_photo
from rendspace_photo.errors import InputError, OutputExistsError, param, render

PACKAGE = Path(rendspace_photo.__file__).parent
# the command line, the bench and the demo speak in options; everything else is library
FRONT_ENDS = ("cli", "demo.py", "bench", "_fixtures")
OPTION = re.compile(r"(?<![\w-])--[a-z][a-z-]+")


def test_param_reads_as_the_parameter_and_renders_as_an_option():
    exc = InputError(f"{param('count')} 3 is too many; use {param('storage', 'float')} or "
                     f"{param('force', True)}")
    assert str(exc) == "count 3 is too many; use storage='float' or force=True"
    names = {"count": "--count", "storage": "--float", "force": "--force"}
    assert exc.message(lambda n, v: names[n]) == "--count 3 is too many; use --float or --force"
    assert exc.message(lambda n, v: None) == str(exc)      # unknown: the library's spelling
    assert render("plain text") == "plain text"


def _raised_strings(tree):
    for node in ast.walk(tree):
        call = node.exc if isinstance(node, ast.Raise) else node
        if not isinstance(call, ast.Call):
            continue
        f = call.func
        name = f.attr if isinstance(f, ast.Attribute) else getattr(f, "id", "")
        if not (isinstance(node, ast.Raise) or name == "warn"):
            continue
        pieces = [sub.value for arg in call.args for sub in ast.walk(arg)
                  if isinstance(sub, ast.Constant) and isinstance(sub.value, str)]
        if pieces:   # the message's literal text, its f-string pieces joined
            yield call.lineno, "".join(pieces)


def test_library_messages_name_no_command_line_option():
    found = []
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(PACKAGE)
        if rel.parts[0] in FRONT_ENDS:
            continue
        for line, text in _raised_strings(ast.parse(path.read_text(), str(path))):
            # "see 'rendspace ingest --sun'" or "oiiotool … --flatten" is another command's option
            if not any(c in text for c in ("rendspace ", "oiiotool")) and OPTION.search(text):
                found.append(f"{rel}:{line}: {text!r}")
    assert not found, "library errors that name options (use errors.param):\n" + "\n".join(found)


def test_library_error_names_the_parameter(tmp_path):
    from rendspace_photo.io.atomic import check_output

    out = tmp_path / "x.png"
    out.write_bytes(b"")
    with pytest.raises(OutputExistsError) as info:
        check_output(out)
    assert "force=True" in str(info.value) and "--force" not in str(info.value)


def test_the_command_line_names_its_options(cli, tmp_path):
    res = cli("plan", "--lat", "45", "--lon", "7", "--date", "2026-06-21", "--utc-offset",
              "+02:00", "--order", "2", "--count", "3")
    assert res.code == 2
    assert "--count is 3" in res.err and "lower --order or raise --count" in res.err
    res = cli("plan", "--lat", "45", "--lon", "7", "--date", "2026-06-21", "--until",
              "2026-06-01", "--utc-offset", "+02:00")
    assert res.code == 2 and "--until 2026-06-01 is before --date 2026-06-21" in res.err
    res = cli("sun", "--lat", "45", "--lon", "7", "--time", "2026-06-21T12:00:00+02:00",
              "--delta-t", "1e9")
    assert res.code == 2 and "--delta-t" in res.err and "delta_t" not in res.err


def test_warnings_read_as_text_and_are_collected_in_order():
    from rendspace_photo.errors import collect_warnings, warn

    with collect_warnings() as said:
        warn(f"give {param('camera_matrix')} to decode in a working space")
        warn("second")
    assert said == ["give camera_matrix to decode in a working space", "second"]
