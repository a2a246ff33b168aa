"""docs/make_figures.py's tables: every row of a bench result is in them, nothing typed in."""
import importlib.util
from pathlib import Path

DOCS = Path(__file__).resolve().parents[1] / "docs"


def _module():
    spec = importlib.util.spec_from_file_location("make_figures", DOCS / "make_figures.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


def test_every_row_of_every_entry_is_in_the_tables():
    mf = _module()
    rows = [
        {"bench": "relight", "case": "scalar", "storage": "half", "method": "kernel",
         "seconds": 0.01, "gb_per_s": 20.0, "fraction_of_bound": 0.9, "max_rel_error": 1e-7},
        {"bench": "startup", "case": "--help", "method": "rendspace", "seconds": 0.21,
         "ratio_to_python": 3.5, "note": "the CLI imports no library"},
        {"bench": "startup", "case": "info", "method": "rendspace", "seconds": 0.43,
         "modules": ["numpy"], "ok": True},
        {"bench": "scale", "case": "64×24MP", "storage": "half", "method": "relight",
         "seconds": 303.0, "peak_rss_mib": 2297, "budget_mib": 2198.4},
    ]
    result = {"config": {"lights": 16, "megapixels": 4.0, "repeats": 5, "quick": False,
                         "seed": 1},
              "machine": {"python": "3.12", "cpus": 2}, "rows": rows,
              "warnings": {"scale": ["over budget by 4 %"], "startup": []}}
    text = mf.bench_table(result, source="test")
    assert "`bench startup` rows:" in text and "`bench scale` rows:" in text
    # the startup table: its scalar keys are columns, the list is not; a bool reads yes/no
    startup = text.split("`bench startup` rows:")[1].split("`bench scale`")[0]
    head = next(line for line in startup.splitlines() if line.startswith("| case"))
    assert head == "| case | method | seconds | ratio_to_python | ok |"
    assert "| --help | rendspace | 0.21 | 3.5 | — |" in startup
    assert "| info | rendspace | 0.43 | — | yes |" in startup
    assert "Note: the CLI imports no library." in startup
    scale = text.split("`bench scale` rows:")[1]
    assert "| 64×24MP | half | relight | 303 | 2297 | 2198 |" in scale
    assert "- `scale`: over budget by 4 %" in text and "- `startup`:" not in text
    assert "| scalar | half | kernel | 0.01 | 20 | 0.9 | 1.00e-07 | — |" in text
