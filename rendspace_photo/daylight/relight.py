"""Daylight relighting from sun captures (paper eq. 11).

.. math::

    I(s) = L_1(s) \\sum_n \\alpha_n(s)\\, \\frac{I(s_n)}{L_1(s_n)}

The sun-dependent normalisation ``L1`` of the sky model is divided out of every capture before
interpolation and multiplied back for the requested sun: the daylight notes measured 8% image
error without it against 2% with it (order 2, 10 captures). Artificial lights of the same space
can be mixed in with ordinary module weights.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from .sky import get_sky
from .steer import design

__all__ = ["DaylightWeights", "daylight_weights", "SPAN_WARNING"]

#: Warn when the requested sun's basis vector lies this far (relative) outside the captures' span.
SPAN_WARNING = 1e-2


@dataclass(frozen=True)
class DaylightWeights:
    """Steering weights of the sun captures of a space for one sun direction."""

    weights: dict          # light name → scalar weight (sun lights only)
    direction: tuple
    outside_span: float
    design: dict
    sky: str
    warnings: tuple


def daylight_weights(space, direction, *, sky: str = "clear", order: int = 2,
                     basis: str = "sh") -> DaylightWeights:
    """Weights of the ``sun`` lights of ``space`` that steer them to sun ``direction``.

    Parameters
    ----------
    space : RenderingSpace
        Its ``kind='sun'`` lights carry their capture directions.
    direction : (3,) array_like
        Requested sun direction (scene frame, towards the sun; normalised here).
    sky : str, optional
        Sky model whose ``L1`` normalises the captures (see :func:`~.sky.get_sky`).
    order, basis : optional
        Steering order K and basis (``sh`` or ``monomial``).

    Returns
    -------
    DaylightWeights
        ``weights`` is a look-file mapping for :func:`rendspace_photo.relight`.
    """
    idx = [i for i, k in enumerate(space.kinds) if k == "sun"]
    if not idx:
        raise InputError("the space has no sun captures (lights of kind 'sun' with a direction)")
    caps = np.array([space.lights[i].direction for i in idx], dtype=np.float64)
    s = np.asarray(direction, dtype=np.float64)
    if s.shape != (3,) or not np.all(np.isfinite(s)) or not np.linalg.norm(s) > 0:
        raise InputError(f"sun direction must be a finite non-zero 3-vector, got {direction!r}")
    s = s / np.linalg.norm(s)
    model = get_sky(sky)
    d = design(caps, order=order, basis=basis)
    alpha = d.alpha(s)
    w = model.l1(s) * alpha / model.l1(caps)
    out = float(d.outside_span(s))
    warnings = []
    if not d.full_rank:
        warnings.append(f"the {len(idx)} sun captures span rank {d.rank} of the {d.needed} "
                        f"dimensions order {order} needs (e.g. all from one day)")
    if out > SPAN_WARNING:
        warnings.append(f"the requested sun lies {100 * out:.1f}% outside what the captures "
                        "span: the steered image is unreliable there")
    if s[2] <= 0:
        warnings.append("the requested sun is below the horizon")
    return DaylightWeights(weights={space.names[i]: float(w[k]) for k, i in enumerate(idx)},
                           direction=tuple(float(v) for v in s), outside_span=out,
                           design=d.to_json(), sky=model.name, warnings=tuple(warnings))
