"""Start states of the crescent scene: the symmetry-breaking developable cone, and
the paper's dents (paper Sec. III)."""

from __future__ import annotations

import numpy as np

from .measure import PUSH


def cone_guess(
    positions: np.ndarray,
    scene,
    slope: float = 0.15,
    core: float = 3.0,
    dent: float = 0.5,
    width: float = 4.0,
) -> np.ndarray:
    """z of a developable-cone start with its apex at the origin, plus local dents.

    z = rho(r) [f0 + f1 cos(theta) + f3 cos(3 theta)], rho = sqrt(r^2 + core^2) - core,
    with f0 = -2 f3 (2 f0^2 = 8 f3^2: the curve on the unit sphere keeps length 2 pi to
    second order, so the cone is developable) and f1 = 0.  f0 != 0 breaks the
    (x, y, z) -> (-x, y, -z) symmetry of the forcing that a start of dents alone has
    (and every gradient method keeps); the dents, Gaussian bumps of ``width`` (a), put
    each centre at ``dent`` (a) on the side its force needs.  Lengths in lattice units.
    """
    x, y = positions[:, 0], positions[:, 1]
    r = np.hypot(x, y)
    th = np.arctan2(y, x)
    f3 = slope / 3.0
    rho = np.sqrt(r * r + core * core) - core
    cone = rho * (-2.0 * f3 + f3 * np.cos(3 * th))
    z = cone.copy()
    for c, push in zip(scene.centers(), PUSH, strict=True):
        d2 = (x - c[0]) ** 2 + (y - c[1]) ** 2
        near = np.exp(-d2 / (2.0 * width**2))
        zc = cone[np.argmin(d2)]
        z += near * (push * dent - zc)
    return z


def dents(positions: np.ndarray, scene) -> np.ndarray:
    """z of the paper's start: only the nodes within 2.5 a of a centre moved, by 1 a to
    the side its force needs.  It keeps the forcing's symmetry and so relaxes to the
    symmetric, crescent-free state (kept for tests)."""
    z = positions[:, 2].copy()
    for c, push in zip(scene.centers(), PUSH, strict=True):
        near = np.hypot(positions[:, 0] - c[0], positions[:, 1] - c[1]) < 2.5
        z[near] = push * 1.0
    return z
