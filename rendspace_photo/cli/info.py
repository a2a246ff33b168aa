"""The ``info`` command: lights, size, energy, rank and condition of a space."""
from __future__ import annotations

from .common import emit

__all__ = ["add_parser", "run"]


def run(args) -> int:
    from ..analysis import space_report
    from ..io.store import load_space

    space = load_space(args.space, allow_nonfinite=True)
    rep = space_report(space)
    rep["path"] = str(args.space)
    lines = [f"{args.space}: {rep['n_lights']} lights, {rep['width']}×{rep['height']} px, "
             f"bands {','.join(rep['bands'])}, {rep['colour_space']} (linear), {rep['storage']}"]
    lines.append(f"{'light':<16} {'kind':<8} {'energy':>7} {'max':>10}  mean per band")
    for li in rep["lights"]:
        mean = ", ".join(f"{x:.4g}" for x in li["mean"])
        flag = "  DEAD" if li["dead"] else ""
        lines.append(f"{li['name']:<16} {li['kind']:<8} {100 * li['energy_share']:6.1f}% "
                     f"{li['max']:10.4g}  {mean}{flag}")
    lines.append(f"rank {rep['rank']} of {rep['n_lights']}, condition number "
                 f"{rep['condition']:.3g} (column-scaled)")
    if rep["dead"]:
        lines.append(f"dead (all ~0): {', '.join(rep['dead'])}")
    for d in rep["near_duplicates"]:
        lines.append(f"near-duplicate: {d['a']} ~ {d['b']} (cosine {d['cosine']:.6f})")
    emit(args, rep, "\n".join(lines))
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``info`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("info", parents=parents, help="describe a rendering space",
                       description="Lights, size, bands, energy, dead and duplicate lights, rank.")
    s.add_argument("space", metavar="SPACE.exr")
    s.set_defaults(func=run)
