"""Regenerate the pictures and the benchmark table of the documentation.

Run from the repository root::

    .venv/bin/python docs/make_figures.py                      # full bench (16 lights × 4 MP)
    .venv/bin/python docs/make_figures.py --quick              # quick bench (8 lights × 0.25 MP)
    .venv/bin/rendspace bench --json > /tmp/bench.json
    .venv/bin/python docs/make_figures.py --bench-json /tmp/bench.json

It writes

* ``docs/images/contact_sheet.png``, ``as_shot.png``, ``coloured.png`` — from ``rendspace demo``
  run into a temporary directory (a file over 500 KB is shrunk with OpenCV);
* ``docs/images/bench_relight.png`` — throughput and error of every relight method;
* ``docs/images/bench_relight.json`` — the bench result the figure and table were made from;
* ``docs/bench_table.md`` — the table, also inserted into ``docs/benchmarks.md`` between
  ``<!-- bench-table:start -->`` and ``<!-- bench-table:end -->``.

Nothing here types a number in: every value in the figure and the table comes from the bench
result.
"""
from __future__ import annotations

import argparse
import datetime as _dt
import json
import platform
import shutil
import sys
import tempfile
from pathlib import Path

DOCS = Path(__file__).resolve().parent
IMAGES = DOCS / "images"
BENCH_MD = DOCS / "benchmarks.md"
TABLE_MD = DOCS / "bench_table.md"
START, END = "<!-- bench-table:start -->", "<!-- bench-table:end -->"
MAX_BYTES = 500_000
DEMO_PICTURES = ("contact_sheet.png", "as_shot.png", "coloured.png")


# --- (a) demo pictures ----------------------------------------------------------------------
def _shrink_png(path: Path, max_bytes: int = MAX_BYTES) -> None:
    """Downscale a PNG (OpenCV, area filter) until it is at most ``max_bytes``."""
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    scale = 1.0
    while path.stat().st_size > max_bytes and scale > 0.2:
        scale *= 0.85
        h, w = img.shape[:2]
        small = cv2.resize(img, (max(1, int(w * scale)), max(1, int(h * scale))),
                           interpolation=cv2.INTER_AREA)
        cv2.imwrite(str(path), small, [cv2.IMWRITE_PNG_COMPRESSION, 9])


def demo_pictures() -> dict:
    """Run the demo in a temporary directory and copy its pictures into docs/images/."""
    from rendspace_photo.demo import run_demo

    IMAGES.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="rendspace-docs-") as tmp:
        result = run_demo(Path(tmp) / "demo", progress=lambda m: print(m, file=sys.stderr))
        for name in DEMO_PICTURES:
            dst = IMAGES / name
            shutil.copyfile(Path(tmp) / "demo" / name, dst)
            if dst.stat().st_size > MAX_BYTES:
                _shrink_png(dst)
            print(f"wrote {dst.relative_to(DOCS.parent)} ({dst.stat().st_size} bytes)",
                  file=sys.stderr)
    return result


# --- (b) bench figure -----------------------------------------------------------------------
def _groups(rows):
    """Relight rows grouped by (storage, case) in bench order, read-bound rows left out."""
    groups: dict = {}
    for r in rows:
        if r.get("bench") != "relight" or r["case"].startswith("read bound"):
            continue
        groups.setdefault((r["storage"], r["case"]), []).append(r)
    return groups


def bench_figure(result: dict, path: Path) -> None:
    """Throughput per method with the read bound, and max relative error, per (storage, case)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    rows = result["rows"]
    groups = _groups(rows)
    methods = list(dict.fromkeys(r["method"] for g in groups.values() for r in g))
    cmap = plt.get_cmap("tab10")
    colour = {m: cmap(i % 10) for i, m in enumerate(methods)}
    storage_colour = {"float32": "black", "half": "tab:red"}

    width = 0.8
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(13, 9), sharex=True)
    xticks, xlabels = [], []
    x0 = 0.0
    bound_labelled = set()
    for (storage, case), g in groups.items():
        k = len(g)
        bw = width / k
        xs = x0 + (np.arange(k) - (k - 1) / 2) * bw
        for x, r in zip(xs, g):
            ax1.bar(x, r["gb_per_s"], bw * 0.9, color=colour[r["method"]])
            if r.get("max_rel_error") is not None:
                ax2.bar(x, r["max_rel_error"], bw * 0.9, color=colour[r["method"]])
            if r.get("error_vs_float32_source") is not None:
                ax2.plot(x, r["error_vs_float32_source"], marker="v", color="tab:red",
                         markersize=7, linestyle="none")
        # the read bound of this group, recovered from any row: bound GB/s = GB/s / fraction
        r0 = g[0]
        bound = r0["gb_per_s"] / r0["fraction_of_bound"]
        lab = f"read bound ({storage})"
        ax1.hlines(bound, x0 - width / 2 - 0.05, x0 + width / 2 + 0.05,
                   colors=storage_colour.get(storage, "grey"), linestyles="--", linewidth=1.5,
                   label=lab if lab not in bound_labelled else None)
        bound_labelled.add(lab)
        xticks.append(x0)
        xlabels.append(f"{case}\n{storage}")
        x0 += 1.0

    cfg = result["config"]
    ax1.set_yscale("log")
    ax1.set_ylabel("throughput of basis bytes read [GB/s]")
    ax1.set_title(f"rendspace bench: relight, {cfg['lights']} lights × {cfg['megapixels']:g} MP, "
                  f"best of {cfg['repeats']} ({result['machine'].get('cpus')} CPUs)")
    ax1.grid(axis="y", which="both", alpha=0.3)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colour[m]) for m in methods]
    leg1 = ax1.legend(handles, methods, fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0),
                      title="method")
    ax1.add_artist(leg1)
    ax1.legend(fontsize=8, loc="lower left", bbox_to_anchor=(1.01, 0.0))

    n = cfg["lights"]
    ax2.axhline(n * 2.0 ** -24, color="grey", linestyle=":", linewidth=1.2,
                label=f"N·2⁻²⁴ (N = {n})")
    ax2.axhline(2.0 ** -11, color="tab:red", linestyle=":", linewidth=1.2,
                label="2⁻¹¹ (half rounding)")
    ax2.plot([], [], marker="v", color="tab:red", linestyle="none",
             label="half: error vs float32 source")
    ax2.set_yscale("log")
    ax2.set_ylabel("max |out − ref| / max |ref|")
    ax2.grid(axis="y", which="both", alpha=0.3)
    ax2.legend(fontsize=8, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    ax2.set_xticks(xticks)
    ax2.set_xticklabels(xlabels, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    print(f"wrote {path.relative_to(DOCS.parent)}", file=sys.stderr)


# --- (c) bench table ------------------------------------------------------------------------
def _f(v, spec: str) -> str:
    return "—" if v is None else format(v, spec)


def bench_table(result: dict, *, source: str) -> str:
    """Markdown table of every bench row, with the configuration and the machine."""
    cfg, mach = result["config"], result["machine"]
    out = [f"Source: {source}.", "",
           f"Configuration: {cfg['lights']} lights × {cfg['megapixels']:g} MP, best of "
           f"{cfg['repeats']} runs after one warm-up, quick={cfg['quick']}, seed {cfg['seed']}.",
           "",
           "| case | storage | method | seconds [s] | GB/s | fraction of bound | max rel error "
           "| vs float32 source |",
           "|---|---|---|---:|---:|---:|---:|---:|"]
    for r in result["rows"]:
        out.append(
            f"| {r['case']} | {r.get('storage', '')} | {r['method']} | {_f(r.get('seconds'), '.3g')} "
            f"| {_f(r.get('gb_per_s'), '.3g')} | {_f(r.get('fraction_of_bound'), '.2g')} "
            f"| {_f(r.get('max_rel_error'), '.2e')} | {_f(r.get('error_vs_float32_source'), '.2e')} |")
    notes = list(dict.fromkeys(r["note"] for r in result["rows"] if r.get("note")))
    if notes:
        out.append("")
        out += [f"Note: {n}." if not n.endswith(".") else f"Note: {n}" for n in notes]
    out += ["", "Machine (from the bench result):", ""]
    for key in ("python", "numpy", "numba", "cpus", "numba_threads", "processor",
                "OPENBLAS_CORETYPE"):
        if key in mach:
            out.append(f"- {key}: {mach[key] if mach[key] not in ('', None) else '—'}")
    for b in mach.get("blas", []) or []:
        out.append("- thread pool: " + ", ".join(f"{k} {v}" for k, v in b.items()
                                                 if v is not None))
    if mach.get("cpu_model"):
        out.append(f"- CPU model (/proc/cpuinfo): {mach['cpu_model']}")
    return "\n".join(out) + "\n"


def insert_table(table: str, path: Path = BENCH_MD) -> None:
    text = path.read_text(encoding="utf-8")
    if START not in text or END not in text or text.index(START) > text.index(END):
        raise SystemExit(f"error: {path} lacks the markers {START} … {END}")
    head, rest = text.split(START, 1)
    _, tail = rest.split(END, 1)
    path.write_text(f"{head}{START}\n{table}{END}{tail}", encoding="utf-8")
    print(f"updated {path.relative_to(DOCS.parent)}", file=sys.stderr)


def _cpu_model() -> str | None:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or None


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--bench-json", metavar="FILE",
                    help="a result of 'rendspace bench --json' (default: run the bench here)")
    ap.add_argument("--quick", action="store_true",
                    help="run the quick bench (ignored with --bench-json)")
    ap.add_argument("--skip-demo", action="store_true", help="keep the demo pictures as they are")
    args = ap.parse_args(argv)

    if not args.skip_demo:
        demo_pictures()

    if args.bench_json:
        result = json.loads(Path(args.bench_json).read_text(encoding="utf-8"))
        # a result this script saved says how it was made; one from 'rendspace bench --json' not
        source = result.get("source") or \
            f"`rendspace bench --json` result `{Path(args.bench_json).name}`"
    else:
        from rendspace_photo.bench import run_bench

        print("running the bench (quick)…" if args.quick else "running the full bench…",
              file=sys.stderr)
        result = run_bench(quick=args.quick, progress=lambda m: print(m, file=sys.stderr))
        result["machine"]["cpu_model"] = _cpu_model()
        day = _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d")
        source = (f"`rendspace_photo.bench.run_bench(quick={args.quick})` run by "
                  f"`docs/make_figures.py` on {day} (UTC)")
    result["source"] = source
    IMAGES.mkdir(parents=True, exist_ok=True)
    (IMAGES / "bench_relight.json").write_text(json.dumps(result, indent=1) + "\n",
                                               encoding="utf-8")
    bench_figure(result, IMAGES / "bench_relight.png")
    table = bench_table(result, source=source)
    TABLE_MD.write_text("<!-- written by docs/make_figures.py; do not edit -->\n\n" + table,
                        encoding="utf-8")
    print(f"wrote {TABLE_MD.relative_to(DOCS.parent)}", file=sys.stderr)
    insert_table(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
