"""The package's import structure: layers only import downwards, and nothing imports in a circle.

Layers, lowest first (docs/architecture.md): the base modules; io; relight; daylight and
inverse; ingest; mix; the applications (the CLI, the demo, the bench, the synthetic ground
truths in ``_fixtures``, the package's own ``__init__``). Every import statement counts, the
lazy ones inside functions too.
"""
from __future__ import annotations

import ast
import collections
from pathlib import Path

import rendspace_photo

ROOT = Path(rendspace_photo.__file__).parent
LAYER = {"errors": 0, "extras": 0, "halfbits": 0, "directions": 0, "space": 0,
         "colourspaces": 0, "display": 0, "analysis": 0, "gram": 0, "colour_data": 0,
         "_numba_cache": 0, "_lazy": 0, "budget": 0, "blocks": 0, "io": 1, "relight": 2,
         "daylight": 3, "inverse": 3, "ingest": 4, "mix": 5, "cli": 6,
         "demo": 6, "bench": 6, "warmup": 6, "_fixtures": 6, "__init__": 6}
#: Upward imports that remain, each with why; the list may only shrink (the test says when).
KNOWN_UPWARD: set = set()


def _module(path: Path) -> tuple[str, bool]:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    pkg = parts[-1] == "__init__"
    return ".".join(parts[:-1] if pkg else parts), pkg


def _exists(name: str) -> bool:
    p = ROOT.parent.joinpath(*name.split("."))
    return p.with_suffix(".py").exists() or (p / "__init__.py").exists()


def _resolve(name: str) -> str:
    while not _exists(name):           # `from . import __version__`: the module it is in
        name = name.rsplit(".", 1)[0]
    return name


def _edges():
    """(importer, imported module, at module level?) for every import of the package."""
    out = set()
    for path in ROOT.rglob("*.py"):
        mod, pkg = _module(path)
        here = mod if pkg else mod.rsplit(".", 1)[0]
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.ImportFrom):
                if node.level:
                    base = here.split(".")[: len(here.split(".")) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                names = ([target] if node.module else
                         [f"{target}.{a.name}" for a in node.names])
            elif isinstance(node, ast.Import):
                names = [a.name for a in node.names]
            else:
                continue
            for t in names:
                if t.split(".")[0] == "rendspace_photo":
                    out.add((mod, _resolve(t), node.col_offset == 0))
    return out


def _layer(mod: str) -> int:
    parts = mod.split(".")
    return LAYER["__init__" if len(parts) == 1 else parts[1]]


def test_every_module_has_a_layer():
    mods = {_module(p)[0] for p in ROOT.rglob("*.py")}
    for m in mods:
        _layer(m)                        # a KeyError names a module the layers do not place


def test_imports_go_downwards():
    up = {(a, b) for a, b, _ in _edges() if _layer(b) > _layer(a)}
    assert up <= KNOWN_UPWARD, f"new upward imports: {sorted(up - KNOWN_UPWARD)}"
    assert up == KNOWN_UPWARD, f"fixed, remove from KNOWN_UPWARD: {sorted(KNOWN_UPWARD - up)}"


def test_no_import_cycles_at_module_level():
    graph = collections.defaultdict(set)
    for a, b, top_level in _edges():
        if top_level and a != b and not a.startswith(b + "."):   # a package's own __init__
            graph[a].add(b)
    state, cycles = {}, []

    def visit(u, stack):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph[u]):
            if state.get(v) == 1:
                cycles.append(stack[stack.index(v):] + [v])
            elif not state.get(v):
                visit(v, stack)
        stack.pop()
        state[u] = 2

    for u in sorted(graph):
        if not state.get(u):
            visit(u, [])
    assert not cycles, cycles


def test_commands_share_only_cli_common():
    """A command module (``cli/<command>.py``) imports the library and ``cli.common``, never
    another command; only ``cli.main`` (the parser) gathers them."""
    shared = {"rendspace_photo.cli", "rendspace_photo.cli.common"}
    commands = {_module(p)[0] for p in (ROOT / "cli").glob("*.py")} - shared - {
        "rendspace_photo.cli.main", "rendspace_photo.cli.__main__"}
    assert {"rendspace_photo.cli.fit", "rendspace_photo.cli.relight"} <= commands
    crossed = sorted((a, b) for a, b, _ in _edges() if a in commands
                     and b.startswith("rendspace_photo.cli") and b not in shared - {
                         "rendspace_photo.cli"})
    assert not crossed, crossed
