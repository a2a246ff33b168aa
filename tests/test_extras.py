"""The base install: the library and the CLI work without the renderer and plotting extras."""
import json
import subprocess
import sys
from importlib.metadata import requires

import numpy as np
import pytest

from rendspace_photo.extras import RENDERER_MODULES

#: Run before the code under test: every module of the extras fails to import.
BLOCK = f"""
import importlib.abc, sys
class _NoExtras(importlib.abc.MetaPathFinder):
    def find_spec(self, name, path, target=None):
        if name.split(".")[0] in {sorted(RENDERER_MODULES)!r}:
            raise ModuleNotFoundError(f"No module named {{name!r}}", name=name)
sys.meta_path.insert(0, _NoExtras())
for m in list(sys.modules):
    if m.split(".")[0] in {sorted(RENDERER_MODULES)!r}:
        del sys.modules[m]
"""


def _run(code, *args):
    return subprocess.run([sys.executable, "-c", BLOCK + code, *map(str, args)],
                          capture_output=True, text=True, timeout=300)


def test_base_requirements_name_no_renderer_or_plotting():
    base = [r for r in requires("rendspace_photo") if "extra ==" not in r]
    names = {r.split(";")[0].split("[")[0].split("<")[0].split(">")[0].split("=")[0].strip()
             for r in base}
    assert not names & {"pyrender", "trimesh", "PyOpenGL", "matplotlib"}, names
    assert {"llvmlite", "pandas", "numba"} <= names        # imported, so declared


@pytest.mark.slow
def test_cli_works_without_the_extras(tmp_path):
    from rendspace_photo import RenderingSpace, save_space

    save_space(RenderingSpace(np.random.default_rng(1).random((2, 8, 8, 3)).astype(np.float32),
                              ["a", "b"]), tmp_path / "s.exr")
    cli = "import sys; from rendspace_photo.cli import main; sys.exit(main(sys.argv[1:]))"
    for argv in (["info", tmp_path / "s.exr"],
                 ["relight", tmp_path / "s.exr", "--set", "a=3200K", "-o", tmp_path / "o.png"],
                 ["sun", "--lat", "48", "--lon", "2", "--time", "2026-06-21T12:00:00Z"]):
        r = _run(cli, *argv)
        assert r.returncode == 0, (argv, r.stderr)
        assert "warning" not in r.stderr.lower(), r.stderr     # colour's matplotlib notice
    r = _run(cli, "demo", "-o", tmp_path / "d")
    assert r.returncode == 1 and r.stderr.startswith("error: ")
    assert "rendspace_photo[demo]" in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "d").exists()


@pytest.mark.slow
def test_bench_says_which_entries_need_the_extra():
    r = _run("import json, sys; from rendspace_photo.bench import run_bench\n"
             "res = run_bench(quick=True, only=['sun', 'dome'])\n"
             "print(json.dumps([[x['bench'], x['case'], x.get('note', '')] for x in res['rows']]))")
    assert r.returncode == 0, r.stderr
    rows = json.loads(r.stdout.strip().splitlines()[-1])
    assert any(b == "sun" and c != "skipped" for b, c, _ in rows)      # analytic: no renderer
    skipped = [n for b, c, n in rows if b == "dome"]
    assert len(skipped) == 1 and "rendspace_photo[demo]" in skipped[0]
