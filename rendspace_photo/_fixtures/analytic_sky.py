"""An analytic daylight scene: Lambertian points lit by a sky dome, images in closed form.

Each of ``n_px`` points has a random normal and a random visibility of each of ``n_dirs`` sky
directions (occluders); its radiance under a sky ``L(u; s)`` is the quadrature

.. math::  I_p(s) = \\sum_u L(u; s)\\, \\max(0, n_p \\cdot u)\\, V_p(u)\\, \\Delta\\omega

— linear in the sky, so any sky (and any sun) has an exact image: ground truth for steering and
sun recovery without a renderer.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from rendspace_photo.daylight.patches import fibonacci_hemisphere

__all__ = ["SkyScene", "make_sky_scene", "fibonacci_hemisphere"]



@dataclass(frozen=True)
class SkyScene:
    """Sky directions ``u`` (D, 3) and the light transport (P, D) of the scene's points."""

    u: np.ndarray
    transport: np.ndarray

    def image(self, sky_radiance: np.ndarray) -> np.ndarray:
        """Pixel values (P,) or (P, T) for sky radiance (D,) or (D, T)."""
        return self.transport @ sky_radiance

    def under(self, sky, suns) -> np.ndarray:
        """Images (T, P) under a :class:`~rendspace_photo.daylight.sky.SkyModel` for suns (T, 3)."""
        return np.stack([self.image(sky.radiance(self.u, s)) for s in np.atleast_2d(suns)])


def make_sky_scene(rng, *, n_px: int = 400, n_dirs: int = 1500,
                   occlusion: float = 0.3) -> SkyScene:
    """A random scene of ``n_px`` Lambertian points on a dome of ``n_dirs`` directions."""
    u = rng.normal(size=(n_dirs, 3))
    u[:, 2] = np.abs(u[:, 2])
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    normals = rng.normal(size=(n_px, 3))
    normals[:, 2] = np.abs(normals[:, 2])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    vis = rng.random((n_px, n_dirs)) > occlusion
    transport = np.clip(normals @ u.T, 0, None) * vis * (2 * np.pi / n_dirs)
    return SkyScene(u=u, transport=transport)
