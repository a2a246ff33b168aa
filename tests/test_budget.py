"""The memory budget: parsing, precedence (context, environment, default) and the refusal."""
from __future__ import annotations

import pytest

from rendspace_photo.budget import (ENV_VAR, MIN_BUDGET, current_budget, default_budget,
                                    memory_limit, parse_memory, require)
from rendspace_photo.errors import InputError
from rendspace_photo.io.store import save_space


@pytest.mark.parametrize("text,value", [("2G", 2 << 30), ("512M", 512 << 20), ("512m", 512 << 20),
                                        ("1.5GiB", 3 << 29), ("4096K", 4 << 20),
                                        ("2097152", 2 << 20), (3 << 20, 3 << 20)])
def test_parse_memory(text, value):
    assert parse_memory(text) == value


@pytest.mark.parametrize("text", ["", "lots", "2X", "-1G", "1e9", "G", "100K", True])
def test_parse_memory_refuses(text):
    with pytest.raises(InputError):
        parse_memory(text)


def test_precedence(monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)
    assert current_budget() == default_budget() >= MIN_BUDGET
    monkeypatch.setenv(ENV_VAR, "64M")
    assert current_budget() == 64 << 20
    with memory_limit("8M"):
        assert current_budget() == 8 << 20
        with memory_limit(None):
            assert current_budget() == 8 << 20
    assert current_budget() == 64 << 20
    monkeypatch.setenv(ENV_VAR, "nonsense")
    with pytest.raises(InputError, match=ENV_VAR):
        current_budget()


def test_require_says_what_would_fit():
    assert require("job", 3 << 20, 1 << 20, budget=8 << 20) == 5 << 20
    with pytest.raises(InputError, match=r"needs at least 9\.0 MiB.*memory 9M.*fewer lights"):
        require("job", 8 << 20, 1 << 20, budget=8 << 20, advice="fewer lights")


@pytest.fixture
def space_file(tmp_path):
    import numpy as np

    from rendspace_photo import RenderingSpace

    p = tmp_path / "s.exr"
    save_space(RenderingSpace(np.full((2, 400, 600, 3), 0.25, np.float32), ["a", "b"]), p)
    return p


@pytest.mark.parametrize("args,env,match", [
    (["--memory", "1M"], None, r"relight of 2 lights × 600×400 px needs at least .*--memory 4M"),
    (["--memory", "lots"], None, "memory size 'lots' not understood"),
    ([], "nonsense", f"{ENV_VAR}: memory size"),
])
def test_cli_refuses_before_work(space_file, tmp_path, capsys, monkeypatch, args, env, match):
    """One ``error:`` line, exit 2, no output file when the job cannot fit or the size is bad."""
    import re

    from rendspace_photo.cli import main

    if env is not None:
        monkeypatch.setenv(ENV_VAR, env)
    out = tmp_path / "o.exr"
    assert main(["relight", str(space_file), "-o", str(out), *args]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and re.search(match, err[0])
    assert not out.exists() and sorted(p.name for p in tmp_path.iterdir()) == ["s.exr"]


def test_cli_runs_within_a_budget(space_file, tmp_path):
    from rendspace_photo.cli import main

    assert main(["relight", str(space_file), "-o", str(tmp_path / "o.exr"), "--memory", "4M"]) == 0
    assert (tmp_path / "o.exr").exists()
