"""Plan sun captures: when to photograph a scene so that daylight steers well (paper §6.6).

Steering (eq. 11–12, :mod:`.steer`) interpolates the images of ``n`` captures in the space of
polynomials of degree ≤ K in the sun direction. Where the captures are taken decides how well:

* **Reachable directions.** The sun of one day moves on a cone about the celestial pole; the
  order-2 design of any number of same-day captures has rank 5 of 9. One day of captures steers
  within that day only. A date range spreads the directions (a year at mid latitudes reaches
  rank 9 at order 2).
* **Targets.** The sun directions to steer *to* are those of the same date range (every
  ``step`` minutes with the sun above ``min_altitude``). They span a subspace of the
  polynomial space (rank 5 for one day at order 2); captures must span that subspace, not more.
* **Criterion.** For a target ``t`` the steering weights ``α(t)`` (normalised captures) have
  the *Lebesgue function* ``Λ(t) = Σ_n |α_n(t)|``. It bounds both errors that matter: the
  interpolation error is at most ``(1 + Λ(t))`` times the best approximation of the sky by the
  order-K space (Lebesgue's lemma), and photographic noise is amplified by
  ``‖α(t)‖₂ ≤ Λ(t)``. The plan minimises ``max_t Λ(t)`` over the targets — model-independent,
  so it does not trust the CIE sky to be the real one.
* **Search.** Candidates and targets are thinned to well-spread subsets in direction space
  (farthest-point sampling, 400 and 300; the uniform-in-time times join the candidates). Two
  starts — a greedy D-optimal selection in the target subspace (maximum determinant of the
  information matrix, a rank-one update per pick) and the uniform-in-time spread — are improved
  by exchange passes that replace one capture at a time by the candidate that lowers
  ``max_t Λ(t)`` most, until no exchange helps (every replacement of a position is evaluated in
  one batch); the better result is kept, so the plan's ``max Λ`` is never worse than the
  uniform spread's on the thinned targets.

Reported (:class:`CapturePlan`): times (ISO, zone-aware), zenith, azimuth, directions, the
design's rank, needed dimensions and condition number, the target rank, ``max Λ`` and the
worst/median noise gain ``‖α(t)‖₂``, the worst span residual at the targets, and the *sky error*:
the relative RMS error over the upper hemisphere of the steered sky illuminant
``Σ_n w_n(t) L(u; s_n)`` against the true ``L(u; t)`` of the sky model, worst and median over
the targets — a scene-independent upper estimate (images integrate the sky against a smooth
transport and err less: measured in ``rendspace bench``). The same figures for captures spread
uniformly in time over the daylight hours are given as ``baseline``.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from datetime import date as _date
from datetime import datetime, timedelta, timezone, tzinfo

import numpy as np

from ..errors import InputError
from .patches import fibonacci_hemisphere
from .sky import get_sky
from .steer import RANK_RTOL, basis_functions, design
from .sun import Site, sun_position

__all__ = ["CapturePlan", "plan_captures", "candidate_times", "select_captures",
           "steering_quality", "uniform_in_time", "parse_date", "parse_zone",
           "MAX_DAYS", "POOL_SIZE", "TARGET_SIZE"]

#: Longest date range [days] a plan takes.
MAX_DAYS = 3 * 366
#: Candidates and targets are thinned to this many well-spread directions.
POOL_SIZE = 400
TARGET_SIZE = 300
_SKY_POINTS = 1024
_MAX_PASSES = 8


# --- inputs ---------------------------------------------------------------------------------
def parse_date(text, what: str = "--date") -> _date:
    """A calendar date ``YYYY-MM-DD``."""
    if isinstance(text, _date) and not isinstance(text, datetime):
        return text
    try:
        return _date.fromisoformat(str(text).strip())
    except ValueError:
        raise InputError(f"{what}: cannot read date {text!r}; expected YYYY-MM-DD") from None


def parse_zone(*, utc_offset=None, tz=None) -> tzinfo:
    """The zone of the plan: a fixed ``±HH:MM`` offset or an IANA name (``Europe/Paris``)."""
    if (utc_offset is None) == (tz is None):
        raise InputError("give the zone of the dates: one of --utc-offset ±HH:MM or --tz NAME "
                         "(naive times are ambiguous)")
    if tz is not None:
        from zoneinfo import ZoneInfo, ZoneInfoNotFoundError

        try:
            return ZoneInfo(str(tz))
        except (ZoneInfoNotFoundError, ValueError):
            raise InputError(f"unknown time zone {tz!r} (an IANA name such as Europe/Paris)"
                             ) from None
    text = str(utc_offset).strip()
    if text.upper() == "Z":
        return timezone.utc
    try:
        off = datetime.fromisoformat(f"2000-01-01T00:00:00{text}").utcoffset()
    except ValueError:
        off = None
    if off is None:
        raise InputError(f"cannot read UTC offset {utc_offset!r}; expected ±HH:MM such as +02:00")
    return timezone(off)


def candidate_times(site: Site, start, end=None, *, zone: tzinfo, step_minutes: float = 10.0,
                    min_altitude: float = 5.0):
    """Times every ``step_minutes`` from ``start`` 00:00 to ``end`` 24:00 (local) with the sun
    at least ``min_altitude`` [°] above the horizon, and their sun positions.

    Returns
    -------
    times : list of datetime
        Zone-aware.
    positions : SunPosition
    """
    d0 = parse_date(start, "--date")
    d1 = d0 if end is None else parse_date(end, "--until")
    if d1 < d0:
        raise InputError(f"--until {d1.isoformat()} is before --date {d0.isoformat()}")
    n_days = (d1 - d0).days + 1
    if n_days > MAX_DAYS:
        raise InputError(f"the date range has {n_days} days; at most {MAX_DAYS}")
    if not (isinstance(step_minutes, (int, float)) and 0.5 <= step_minutes <= 240):
        raise InputError(f"--step must be between 0.5 and 240 minutes, got {step_minutes!r}")
    if not (isinstance(min_altitude, (int, float)) and -1.0 <= min_altitude < 90.0):
        raise InputError(f"--min-altitude must be in [-1, 90) degrees, got {min_altitude!r}")
    per_day = int(np.floor(24 * 60 / step_minutes))
    times = []
    for k in range(n_days):
        day = d0 + timedelta(days=k)
        t0 = datetime(day.year, day.month, day.day, tzinfo=zone)
        times += [t0 + timedelta(minutes=step_minutes * i) for i in range(per_day)]
    pos = sun_position(times, site)
    up = 90.0 - pos.zenith >= min_altitude
    if not up.any():
        span = d0.isoformat() if d1 == d0 else f"{d0.isoformat()} … {d1.isoformat()}"
        raise InputError(f"the sun never rises {min_altitude:g}° above the horizon on {span} at "
                         f"latitude {site.latitude:g}° (polar night?)")
    keep = np.flatnonzero(up)
    from .sun import SunPosition

    sub = SunPosition(times=tuple(pos.times[i] for i in keep), zenith=pos.zenith[keep],
                      azimuth=pos.azimuth[keep], zenith_geometric=pos.zenith_geometric[keep],
                      direction=pos.direction[keep])
    return [times[i] for i in keep], sub


# --- selection ------------------------------------------------------------------------------
def _spread(directions, n: int, start: int = 0) -> np.ndarray:
    """Indices of ``n`` well-spread directions (greedy farthest-point sampling)."""
    D = np.asarray(directions, dtype=np.float64)
    if len(D) <= n:
        return np.arange(len(D))
    idx = [start]
    dist = 1.0 - D @ D[start]
    for _ in range(n - 1):
        j = int(np.argmax(dist))
        idx.append(j)
        dist = np.minimum(dist, 1.0 - D @ D[j])
    return np.array(idx)


def _target_frame(targets, order, rtol=RANK_RTOL):
    """Orthonormal basis (n_basis, r) of the span of the targets' SH vectors."""
    V = basis_functions(targets, order=order, basis="sh")
    _, S, Vt = np.linalg.svd(V, full_matrices=False)
    r = int(np.count_nonzero(S > S[0] * rtol))
    return Vt[:r].T


def _lebesgue_many(Xsets, XtT):
    """max_t Σ|α(t)| for a batch of capture sets Xsets (B, n, r) in target coordinates.

    ``XtT`` (r, T) holds the targets as columns. A set spans the target subspace when its
    condition number is below ``1 / RANK_RTOL`` (the rank rule of :func:`.steer.design`); then
    ``α(t)ᵀ = X (XᵀX)⁻¹ x_t`` — the pseudo-inverse, from the normal equations: their condition
    is at most ``RANK_RTOL⁻²`` = 10⁶, so float64 keeps about 10 digits (the exchange picks the
    same sets as with ``pinv``), and a batched eigvalsh + solve is about 4× faster than ``pinv``
    and a second batched SVD. A set that does not span gets ``inf``.
    """
    XT = np.swapaxes(Xsets, 1, 2)                            # (B, r, n)
    G = XT @ Xsets                                           # (B, r, r) Gram matrices
    ev = np.linalg.eigvalsh(G)                               # ascending: σ² of the set
    ok = ev[:, 0] >= RANK_RTOL ** 2 * ev[:, -1]
    G[~ok] = np.eye(G.shape[1])                              # placeholders, reported as inf
    A = np.swapaxes(np.linalg.solve(G, XT), 1, 2) @ XtT      # (B, n, T): α_n(t)
    lam = np.abs(A[:, 0])
    for k in range(1, A.shape[1]):                           # Σ_n |α_n(t)| without a temporary
        lam += np.abs(A[:, k])
    lam = lam.max(axis=1)
    lam[~ok] = np.inf
    return lam


def select_captures(candidates, targets, *, count: int, order: int = 2, starts=(),
                    max_passes: int = _MAX_PASSES) -> np.ndarray:
    """Indices of ``count`` candidates that steer best to ``targets`` (minimax Lebesgue).

    Parameters
    ----------
    candidates : (C, 3) array_like
        Sun directions that can be captured.
    targets : (T, 3) array_like
        Sun directions to steer to.
    count : int
        Captures to choose, ≥ (K+1)² (what :func:`.steer.design` needs).
    order : int
        Steering order K.
    starts : sequence of (count,) index arrays, optional
        Further starting sets for the exchange besides the greedy D-optimal one (the best
        result is kept).

    Returns
    -------
    (count,) ndarray of int
    """
    C = np.asarray(candidates, dtype=np.float64)
    Tg = np.asarray(targets, dtype=np.float64)
    needed = (order + 1) ** 2
    if count < needed:
        raise InputError(f"order {order} needs at least {needed} captures; --count is {count}")
    if count > len(C):
        raise InputError(f"--count {count} is more than the {len(C)} candidate times")
    Q = _target_frame(Tg, order)
    Xc = basis_functions(C, order=order, basis="sh") @ Q         # (C, r)
    XtT = np.ascontiguousarray((basis_functions(Tg, order=order, basis="sh") @ Q).T)
    r = Q.shape[1]
    # greedy D-optimal start: maximise det(ε I + Σ x xᵀ) one rank-one update at a time
    S = []
    Minv = np.eye(r) / 1e-6
    taken = np.zeros(len(C), bool)
    for _ in range(count):
        gain = np.einsum("ci,ij,cj->c", Xc, Minv, Xc)
        gain[taken] = -np.inf
        j = int(np.argmax(gain))
        S.append(j)
        taken[j] = True
        x = Minv @ Xc[j]
        Minv = Minv - np.outer(x, x) / (1.0 + Xc[j] @ x)
    result, result_lam = None, np.inf
    for start in [S] + [list(map(int, s)) for s in starts]:
        S, lam = _exchange(Xc, XtT, list(start), max_passes)
        if lam < result_lam:
            result, result_lam = S, lam
    return np.array(result)


def _exchange(Xc, XtT, S, max_passes):
    """Exchange passes from the set ``S``: (improved set, its max Lebesgue)."""
    count = len(S)
    taken = np.zeros(len(Xc), bool)
    taken[S] = True
    best = float(_lebesgue_many(Xc[S][None], XtT)[0])
    free = np.flatnonzero(~taken)
    for _ in range(max_passes):
        improved = False
        for i in range(count):
            sets = np.repeat(Xc[S][None], len(free), axis=0)
            sets[:, i] = Xc[free]
            lam = _lebesgue_many(sets, XtT)
            k = int(np.argmin(lam))
            if lam[k] < best * (1 - 1e-9):
                old = S[i]
                S[i] = int(free[k])
                free[k] = old
                best = float(lam[k])
                improved = True
        if not improved:
            break
    return S, best


def uniform_in_time(n_candidates: int, count: int) -> np.ndarray:
    """Indices of ``count`` candidates spread evenly over the ``n_candidates`` daylight times."""
    if count > n_candidates:
        raise InputError(f"--count {count} is more than the {n_candidates} candidate times")
    return np.unique(np.linspace(0, n_candidates - 1, count).round().astype(int))


def steering_quality(captures, targets, *, order: int = 2, sky="clear", basis: str = "sh") -> dict:
    """How well ``captures`` steer to ``targets``: design, Lebesgue, noise gain, span, sky error.

    Returns
    -------
    dict
        ``design`` (:meth:`.steer.SteeringDesign.to_json`), ``lebesgue_max``,
        ``noise_gain_max``/``noise_gain_median`` (``‖α(t)‖₂``), ``outside_span_max``,
        ``sky_error_worst``/``sky_error_median`` (relative RMS error of the steered sky
        illuminant over the upper hemisphere).
    """
    model = get_sky(sky) if isinstance(sky, str) else sky
    caps = np.asarray(captures, dtype=np.float64)
    Tg = np.asarray(targets, dtype=np.float64)
    d = design(caps, order=order, basis=basis)
    A = d.alpha(Tg)                                              # normalised captures
    u = fibonacci_hemisphere(_SKY_POINTS)
    L2 = model.gradation(u[:, 2])
    Ec = L2[None] * model.indicatrix(caps @ u.T)                 # L2 L3 = L / L1
    Et = L2[None] * model.indicatrix(Tg @ u.T)
    err = np.linalg.norm(A @ Ec - Et, axis=1) / np.linalg.norm(Et, axis=1)
    gain = np.linalg.norm(A, axis=1)
    return {"design": d.to_json(), "lebesgue_max": float(np.abs(A).sum(axis=1).max()),
            "noise_gain_max": float(gain.max()), "noise_gain_median": float(np.median(gain)),
            "outside_span_max": float(d.outside_span(Tg).max()),
            "sky_error_worst": float(err.max()), "sky_error_median": float(np.median(err))}


# --- the plan -------------------------------------------------------------------------------
@dataclass
class CapturePlan:
    """Capture times and what to expect from them."""

    times: list                 # ISO 8601 with offset
    zenith: np.ndarray          # [°]
    azimuth: np.ndarray         # [°] clockwise from north
    direction: np.ndarray       # (n, 3)
    quality: dict               # steering_quality of the plan at the targets
    baseline: dict              # the same for captures uniform in time
    target_rank: int
    candidates: int
    targets: int
    order: int
    site: dict
    dates: tuple
    warnings: list = field(default_factory=list)

    def to_json(self) -> dict:
        return {"site": self.site, "dates": list(self.dates), "order": self.order,
                "count": len(self.times), "candidates": self.candidates,
                "targets": self.targets, "target_rank": self.target_rank,
                "captures": [{"time": t, "zenith": float(z), "azimuth": float(a),
                              "elevation": float(90 - z), "direction": [float(v) for v in d]}
                             for t, z, a, d in zip(self.times, self.zenith, self.azimuth,
                                                   self.direction)],
                **self.quality, "baseline_uniform_time": self.baseline,
                "warnings": self.warnings}


def plan_captures(site: Site, date, *, until=None, zone: tzinfo, order: int = 2,
                  count: int | None = None, min_altitude: float = 5.0,
                  step_minutes: float = 10.0, sky="clear") -> CapturePlan:
    """Choose ``count`` capture times on ``date`` … ``until`` that steer best to every sun of
    the range.

    Parameters
    ----------
    site : Site
    date, until : str or datetime.date
        First and last day (local); ``until`` defaults to ``date``.
    zone : tzinfo
        Zone of the dates and of the printed times (:func:`parse_zone`).
    order : int
        Steering order K.
    count : int, optional
        Captures; default ``(K+1)² + 1`` (10 at order 2, the paper's number).
    min_altitude : float
        [°] sun elevation below which no capture or target is taken.
    step_minutes : float
        Time grid of candidates and targets.
    sky : str
        Sky model of the sky-error estimate.

    Returns
    -------
    CapturePlan
    """
    if isinstance(order, bool) or not isinstance(order, (int, np.integer)) or not 0 <= order <= 8:
        raise InputError(f"--order must be an integer in 0 … 8, got {order!r}")
    needed = (order + 1) ** 2
    count = needed + 1 if count is None else count
    if isinstance(count, bool) or not isinstance(count, (int, np.integer)) or count < 1:
        raise InputError(f"--count must be a positive integer, got {count!r}")
    if count < needed:
        raise InputError(f"order {order} needs at least {needed} captures; --count is {count} "
                         f"(lower --order or raise --count)")
    times, pos = candidate_times(site, date, until, zone=zone, step_minutes=step_minutes,
                                 min_altitude=min_altitude)
    D = pos.direction
    if count > len(D):
        raise InputError(f"--count {count} is more than the {len(D)} daylight times on the grid "
                         f"(use a finer --step)")
    uni = uniform_in_time(len(D), count)
    pool = np.unique(np.concatenate([_spread(D, POOL_SIZE), uni]))
    tgt = _spread(D, TARGET_SIZE, start=len(D) // 2)
    start = np.searchsorted(pool, uni) if len(uni) == count else None
    chosen = np.sort(pool[select_captures(D[pool], D[tgt], count=count, order=order,
                                          starts=() if start is None else (start,))])
    quality = steering_quality(D[chosen], D[tgt], order=order, sky=sky)
    try:
        baseline = steering_quality(D[uni], D[tgt], order=order, sky=sky)
    except InputError as exc:  # e.g. duplicate directions on a coarse grid
        baseline = {"error": str(exc)}
    r = _target_frame(D[tgt], order).shape[1]
    warnings = []
    if r < needed:
        warnings.append(f"the sun directions of these dates span rank {r} of the {needed} "
                        f"dimensions order {order} needs: the captures steer to these dates "
                        "only (add dates to steer to other seasons)")
    if quality["outside_span_max"] > 1e-2:
        warnings.append(f"some target suns lie {100 * quality['outside_span_max']:.1f}% outside "
                        "what the planned captures span")
    d1 = parse_date(date) if until is None else parse_date(until, "--until")
    return CapturePlan(times=[times[i].isoformat() for i in chosen], zenith=pos.zenith[chosen],
                       azimuth=pos.azimuth[chosen], direction=D[chosen], quality=quality,
                       baseline=baseline, target_rank=r, candidates=len(D), targets=len(tgt),
                       order=int(order), site={"latitude": site.latitude,
                                               "longitude": site.longitude,
                                               "elevation": site.elevation},
                       dates=(parse_date(date).isoformat(), d1.isoformat()), warnings=warnings)
