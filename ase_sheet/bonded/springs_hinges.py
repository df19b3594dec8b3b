"""Springs on every bond and dihedral bending on every hinge, fused in one kernel.

E = sum_bonds (k/2)(|r_i - r_j| - l_ij)^2 + sum_hinges J (1 - n1.n2) (Seung & Nelson,
Phys. Rev. A 38, 1005 (1988); paper Sec. III): the lattice's own energy and the fast
default, one term owning two energy names.
"""

from __future__ import annotations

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
