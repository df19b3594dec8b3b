"""Continuum moduli of the Seung–Nelson triangular spring lattice (paper Sec. III).

For springs k on bonds of length a and hinges J(1 - n1.n2), in the limit of small
strain and radii of curvature >> a (Seung & Nelson, Phys. Rev. A 38, 1005 (1988)):

    kappa = sqrt(3) J / 2,  Y_2D = 2 k / sqrt(3),  nu = 1/3,  h = a sqrt(8 J / k).

The Gaussian modulus of this lattice is kappa_G = -(4/3) kappa (a sphere of radius R
costs (2 kappa + kappa_G)/R^2 = J/(sqrt(3) R^2) per area), not the plate value
-(1 - nu) kappa = -(2/3) kappa.  Units: lattice units unless a and k are given.
"""

from __future__ import annotations

import math

#: The in-plane Poisson ratio (stretching).
POISSON_RATIO = 1.0 / 3.0

#: The bending Poisson ratio nu_b, from kappa_G = -(1 - nu_b) kappa: -1/3 for this lattice,
#: not the in-plane 1/3 (a narrow strip bends with kappa (1 - nu_b^2) = 8/9 kappa:
#: docs/guide/modes.md's buckling table).
BENDING_POISSON_RATIO = -1.0 / 3.0


def bending_modulus(J: float) -> float:
    """kappa = sqrt(3) J / 2 (energy)."""
    return math.sqrt(3.0) * J / 2.0


def gaussian_modulus(J: float) -> float:
    """kappa_G = -(4/3) kappa = -2 J / sqrt(3) (energy) for this lattice."""
    return -4.0 / 3.0 * bending_modulus(J)


def young_modulus_2d(k: float) -> float:
    """Y_2D = 2 k / sqrt(3) (energy / area, lattice spacing independent)."""
    return 2.0 * k / math.sqrt(3.0)


def thickness_from_J(J: float, k: float = 1.0, a: float = 1.0) -> float:
    """h = a sqrt(8 J / k) (length)."""
    return a * math.sqrt(8.0 * J / k)


def J_from_thickness(h: float, k: float = 1.0, a: float = 1.0) -> float:
    """J = k h^2 / (8 a^2) (energy); the inverse of :func:`thickness_from_J`."""
    return k * h * h / (8.0 * a * a)
