"""Sky luminance models factored as ``L(u; s) = L1(s) · L2(u) · L3(u·s)`` (paper §6.1–6.5).

* ``overcast`` — paper eq. 5 (Moon & Spencer): ``L(u) = (1 + 2 u_z) / 3``, sun-independent;
* ``clear`` — paper eq. 6, the CIE clear sky: gradation ``φ(u_z) = 1 − exp(−0.32 / u_z)``,
  indicatrix ``f(χ) = 0.91 + 10 exp(−3χ) + 0.45 cos²χ``, normalised by ``φ(1) f(Z_s)``;
* ``cie:1`` … ``cie:15`` — the CIE standard general skies (ISO 15469:2004 / CIE S 011/E:2003):
  ``φ(Z) = 1 + a exp(b / cos Z)``, ``f(χ) = 1 + c (exp(dχ) − exp(dπ/2)) + e cos²χ``; the paper's
  clear sky is type 12 (a = −1, b = −0.32, c = 10, d = −3, e = 0.45).

Every model gives luminance relative to the zenith (``L(zenith) = 1`` for CIE skies): ``L1(s)``
is the sun-dependent normalisation ``1 / (φ(0) f(Z_s))``, ``L2(u) = φ(Z_u)`` the gradation,
``L3(u·s) = f(χ)`` the indicatrix, with ``χ = arccos(u·s)`` guarded against rounding past ±1.
Below the horizon (``u_z ≤ 0``) the sky is zero.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import InputError

__all__ = ["SkyModel", "CIE_SKIES", "get_sky", "SKY_NAMES"]

# (gradation group a, b; indicatrix group c, d, e) of the 15 CIE standard general skies
_GRADATION = {1: (4.0, -0.70), 2: (1.1, -0.80), 3: (0.0, -1.00), 4: (-1.0, -0.55),
              5: (-1.0, -0.32), 6: (-1.0, -0.15)}
_INDICATRIX = {1: (0.0, -1.0, 0.0), 2: (2.0, -1.5, 0.15), 3: (5.0, -2.5, 0.30),
               4: (10.0, -3.0, 0.45), 5: (16.0, -3.0, 0.30), 6: (24.0, -2.8, 0.15)}
_TYPES = {1: (1, 1), 2: (1, 2), 3: (2, 1), 4: (2, 2), 5: (3, 1), 6: (3, 2), 7: (3, 3),
          8: (3, 4), 9: (4, 2), 10: (4, 3), 11: (4, 4), 12: (5, 4), 13: (5, 5), 14: (6, 5),
          15: (6, 6)}
#: Type number → (a, b, c, d, e).
CIE_SKIES = {t: _GRADATION[g] + _INDICATRIX[i] for t, (g, i) in _TYPES.items()}


def _unit(v) -> np.ndarray:
    v = np.asarray(v, dtype=np.float64)
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


@dataclass(frozen=True)
class SkyModel:
    """A sky of the CIE general form (or the sun-independent overcast of paper eq. 5).

    Parameters
    ----------
    name : str
    a, b, c, d, e : float
        CIE parameters; ignored when ``overcast_eq5`` is set.
    overcast_eq5 : bool
        Paper eq. 5 instead of the CIE form.
    """

    name: str
    a: float = 0.0
    b: float = -1.0
    c: float = 0.0
    d: float = -1.0
    e: float = 0.0
    overcast_eq5: bool = False

    @property
    def sun_dependent(self) -> bool:
        return not self.overcast_eq5 and (self.c != 0 or self.e != 0)

    def gradation(self, uz) -> np.ndarray:
        """``L2(u) = φ(Z)`` for ``u_z = cos Z`` (0 below the horizon)."""
        uz = np.asarray(uz, dtype=np.float64)
        if self.overcast_eq5:
            return np.where(uz > 0, (1.0 + 2.0 * uz) / 3.0, 0.0)
        with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
            phi = 1.0 + self.a * np.exp(self.b / uz)
        return np.where(uz > 0, np.where(np.isfinite(phi), phi, 1.0), 0.0)

    def indicatrix(self, cos_chi) -> np.ndarray:
        """``L3 = f(χ)`` of ``cos χ = u·s`` (values past ±1 from rounding are clipped)."""
        cc = np.clip(np.asarray(cos_chi, dtype=np.float64), -1.0, 1.0)
        if self.overcast_eq5:
            return np.ones_like(cc)
        chi = np.arccos(cc)
        return 1.0 + self.c * (np.exp(self.d * chi) - np.exp(self.d * np.pi / 2)) + self.e * cc ** 2

    def l1(self, s) -> np.ndarray:
        """``L1(s) = 1 / (φ(0) f(Z_s))``: luminance relative to the zenith (paper eq. 6)."""
        s = _unit(s)
        if self.overcast_eq5:
            return np.ones(s.shape[:-1])
        phi0 = 1.0 + self.a * np.exp(self.b)
        return 1.0 / (phi0 * self.indicatrix(s[..., 2]))

    def radiance(self, u, s) -> np.ndarray:
        """Relative luminance of sky direction(s) ``u`` (…, 3) for sun direction ``s`` (3,)."""
        u = _unit(u)
        s = _unit(s)
        return self.l1(s) * self.gradation(u[..., 2]) * self.indicatrix(u @ s)


#: Names accepted by :func:`get_sky`.
SKY_NAMES = ("clear", "overcast") + tuple(f"cie:{t}" for t in CIE_SKIES)


def get_sky(name: str) -> SkyModel:
    """The sky model called ``name`` (``clear``, ``overcast`` or ``cie:1`` … ``cie:15``)."""
    key = str(name).strip().lower()
    if key == "overcast":
        return SkyModel("overcast", overcast_eq5=True)
    if key == "clear":
        return SkyModel("clear", *CIE_SKIES[12])
    if key.startswith("cie:"):
        try:
            t = int(key[4:])
        except ValueError:
            t = -1
        if t in CIE_SKIES:
            return SkyModel(f"cie:{t}", *CIE_SKIES[t])
    raise InputError(f"unknown sky {name!r}; valid: clear, overcast, cie:1 … cie:15")
