"""The ``plan`` command: when to photograph sun captures."""
from __future__ import annotations

import sys
import time
from typing import Any

from .common import emit

__all__ = ["add_parser", "run"]


def run(args) -> int:
    """``plan``: capture times that steer best over a date range."""
    from ..daylight import Site
    from ..daylight.plan import parse_zone, plan_captures

    zone = parse_zone(utc_offset=args.utc_offset, tz=args.tz)
    site = Site(latitude=args.lat, longitude=args.lon, elevation=args.elevation)
    t0 = time.perf_counter()
    plan = plan_captures(site, args.date, until=args.until, zone=zone, order=args.order,
                         count=args.count, min_altitude=args.min_altitude,
                         step_minutes=args.step, sky=args.sky, method=args.method,
                         noise=args.noise, progress=args.progress.reporter(args.json))
    rep: dict[str, Any] = {**plan.to_json(), "seconds": time.perf_counter() - t0}
    for w in plan.warnings:
        print(f"warning: {w}", file=sys.stderr)
    q, b, dsg = plan.quality, plan.baseline, plan.quality["design"]
    lines = [f"{len(plan.times)} captures for order {plan.order} on {plan.dates[0]}"
             + (f" … {plan.dates[1]}" if plan.dates[1] != plan.dates[0] else "")
             + f" ({plan.candidates} daylight times, {plan.targets} target suns of rank "
             f"{plan.target_rank}):"]
    for c in rep["captures"]:
        d = ", ".join(f"{v:+.4f}" for v in c["direction"])
        lines.append(f"  {c['time']}  zenith {c['zenith']:6.2f}°  azimuth {c['azimuth']:6.2f}°  "
                     f"direction ({d})")
    lines.append(f"design rank {dsg['rank']}/{dsg['needed']}, condition {dsg['condition']:.3g}; "
                 f"at the targets: Lebesgue max {q['lebesgue_max']:.3g}, noise gain max "
                 f"{q['noise_gain_max']:.3g} (median {q['noise_gain_median']:.3g}), outside span "
                 f"max {q['outside_span_max']:.2e}, sky error worst "
                 f"{100 * q['sky_error_worst']:.1f}% "
                 f"(median {100 * q['sky_error_median']:.1f}%)")
    if "lebesgue_max" in b:
        lines.append(f"uniform in time instead: condition {b['design']['condition']:.3g}, "
                     f"Lebesgue max {b['lebesgue_max']:.3g}, noise gain max "
                     f"{b['noise_gain_max']:.3g}, sky error worst "
                     f"{100 * b['sky_error_worst']:.1f}% "
                     f"(median {100 * b['sky_error_median']:.1f}%)")
    e = plan.comparison
    if e:
        me, pp = e["sky_plan_sky_method"], e["paper_plan_paper_method"]
        what = "these captures" if plan.method == "paper" else "this plan"
        lines.append(f"expected image error (transport prior, p = {e['power']:g}, noise "
                     f"{100 * e['noise']:g}%): {what} steered by the sky method median "
                     f"{100 * me['median']:.2f}%, worst {100 * me['worst']:.2f}%; the paper's "
                     f"plan by eq. 11 median {100 * pp['median']:.2f}%, worst "
                     f"{100 * pp['worst']:.2f}% (×{e['ratio_median']:.2f} / "
                     f"×{e['ratio_worst']:.2f})")
    emit(args, rep, "\n".join(lines))
    return 0


def add_parser(sub, parents) -> None:
    """Add the ``plan`` sub-command to ``sub`` (an argparse sub-parser action)."""
    s = sub.add_parser("plan", parents=parents, help="when to photograph sun captures",
                       description="Choose capture times on a date (range) whose sun directions "
                       "steer best to every sun of the same dates (minimax Lebesgue constant of "
                       "the steering; NREL SPA via pvlib).")
    s.add_argument("--lat", type=float, required=True, help="latitude [°], north positive")
    s.add_argument("--lon", type=float, required=True, help="longitude [°], east positive")
    s.add_argument("--elevation", type=float, default=0.0, help="site elevation [m]")
    s.add_argument("--date", required=True, metavar="YYYY-MM-DD", help="first day (local)")
    s.add_argument("--until", metavar="YYYY-MM-DD", help="last day (default: --date)")
    s.add_argument("--utc-offset", metavar="±HH:MM", help="fixed zone of the dates and times")
    s.add_argument("--tz", metavar="NAME", help="IANA zone instead (Europe/Paris; follows DST)")
    s.add_argument("--order", type=int, default=2, help="steering order K")
    s.add_argument("--count", type=int, default=None, help="captures (default (K+1)² + 1)")
    s.add_argument("--min-altitude", type=float, default=5.0, metavar="DEG",
                   help="lowest sun elevation for captures and targets [°]")
    s.add_argument("--step", type=float, default=10.0, metavar="MIN",
                   help="time grid of candidates and targets [min]")
    s.add_argument("--sky", default="clear", help="sky model of the sky-error estimate")
    s.add_argument("--method", default="paper", choices=["paper", "sky"],
                   help="place the captures for eq. 11 (minimax Lebesgue, default) or for sky "
                   "steering (minimax expected error, from the paper's plan); both report the "
                   "expected error of either method")
    s.add_argument("--noise", type=float, default=0.005, metavar="SIGMA",
                   help="the captures' noise relative to their RMS, for the expected errors "
                   "(default 0.005)")
    s.set_defaults(func=run)
