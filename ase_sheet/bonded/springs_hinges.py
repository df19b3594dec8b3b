"""Springs on every bond and dihedral bending on every hinge, fused in one kernel.

E = sum_bonds (k/2)(|r_i - r_j| - l_ij)^2 + sum_hinges J (1 - n1.n2) (Seung & Nelson,
Phys. Rev. A 38, 1005 (1988); paper Sec. III): the lattice's own energy and the fast
default, one term owning two energy names.
"""

from __future__ import annotations

import math
import numbers

import numpy as np

from ..kernels.elastic import elastic_energy_forces
from ..kernels.hinges import hinge_hessian
from ..kernels.springs import spring_hessian
from .base import BondedTerm, Bonding


class SpringsAndHinges(BondedTerm):
    """The Seung–Nelson springs and flat hinges (``k``, ``J``, ``rest_lengths``)."""

    energies = ("stretching", "bending")

    def __init__(self, bonding: Bonding):
        topo = bonding.topology
        self.topology = topo
        self.k = bonding.k
        self.rest = bonding.rest_lengths
        self.J = bonding.J_flat
        self._normals = np.empty((len(topo.triangles), 4))
        self._gsum = np.empty((len(topo.triangles), 3))

    @classmethod
    def validate(cls, parameters):
        """k, J and thickness: finite, >= 0, exactly one of J and thickness."""
        p = parameters
        if (p.get("J") is None) == (p.get("thickness") is None):
            raise ValueError("give exactly one of J and thickness")
        k = _numbers("k", p["k"])
        if not np.all(np.isfinite(k)) or np.any(k < 0):
            raise ValueError(f"k must be finite and >= 0, got {p['k']!r}")
        if p.get("J") is not None:
            J = _numbers("J", p["J"])
            if not np.all(np.isfinite(J)) or np.any(J < 0):
                raise ValueError(f"J must be finite and >= 0, got {p['J']!r}")
        else:
            h = p["thickness"]
            if isinstance(h, bool) or not isinstance(h, numbers.Real) or not (
                    math.isfinite(h) and h > 0):
                raise ValueError(f"thickness must be a positive number (a), got {h!r}")
            if not np.all(k > 0):
                # J = k h^2 / 8 would silently be 0: a sheet with no bending stiffness
                raise ValueError("thickness needs k > 0 (J = k h^2 / 8); give J instead")

    @classmethod
    def build(cls, bonding: Bonding) -> SpringsAndHinges:
        return cls(bonding)

    def energy_forces(self, pos, forces, parts, want):
        topo = self.topology
        return elastic_energy_forces(
            pos, topo.triangles, topo.triangle_bonds, self.k, self.rest, topo.hinges,
            topo.hinge_triangles, self.J, self._normals, self._gsum, forces,
            parts[0], parts[1], want)

    def hessian_values(self, pos, pattern, data):
        topo = self.topology
        spring_hessian(pos, topo.bonds, self.k, self.rest, pattern.bond_slots, data)
        hinge_hessian(pos, topo.hinges, self.J, pattern.hinge_slots, data)


def _numbers(name: str, value) -> np.ndarray:
    """``value`` as a float array, or a ValueError that names the parameter."""
    if isinstance(value, str | bytes):
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}")
    try:
        return np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError):
        raise ValueError(f"{name} must be a number or an array of numbers, got {value!r}") from None
