"""Bending about rest dihedral angles: J (1 - cos(theta - theta0)) per hinge.

J (1 - cos(theta - theta0)) = J c0 (1 - cos theta) + J (1 - c0) - J s0 sin theta
(c0, s0 = cos, sin theta0; :mod:`ase_sheet.kernels.rest_hinges`): the first part is
the flat hinges' kernel with J c0, this term adds the rest.  Parameter ``rest_angles``
(H,) radians, signed as :func:`dihedral_angles`; None: flat.
"""

from __future__ import annotations

import numpy as np
from ase import Atoms

from ..kernels.rest_hinges import dihedral_angles as _dihedral_angles
from ..kernels.rest_hinges import rest_hinge_energy_forces, rest_hinge_hessian
from ..mesh.lattice import Topology
from .base import BondedTerm, Bonding


class RestAngles(BondedTerm):
    """The part of curved-at-rest bending that the flat hinges' kernel does not hold."""

    energies = ("bending",)
    parameters = {"rest_angles": None}

    def __init__(self, bonding: Bonding, theta0: np.ndarray):
        self.hinges = bonding.topology.hinges
        J = bonding.J
        self.J_sin = J * np.sin(theta0)
        self.J_offset = 2.0 * J * np.sin(0.5 * theta0) ** 2  # J (1 - c0) without cancellation

    @classmethod
    def validate(cls, parameters):
        ra = parameters.get("rest_angles")
        if ra is None:
            return
        try:
            theta0 = np.asarray(ra, dtype=float)
        except (TypeError, ValueError):
            theta0 = None
        if isinstance(ra, str | bytes) or theta0 is None or theta0.ndim != 1 \
                or not np.all(np.isfinite(theta0)):
            raise ValueError("rest_angles must be finite angles (radians), one per hinge")

    @classmethod
    def prepare(cls, bonding: Bonding) -> None:
        theta0 = cls._angles(bonding)
        if theta0 is not None:
            bonding.J_flat = bonding.J * np.cos(theta0)

    @classmethod
    def build(cls, bonding: Bonding) -> RestAngles | None:
        theta0 = cls._angles(bonding)
        return None if theta0 is None else cls(bonding, theta0)

    @staticmethod
    def _angles(bonding: Bonding) -> np.ndarray | None:
        ra = bonding.parameters.get("rest_angles")
        if ra is None:
            return None
        nh = bonding.topology.n_hinges
        if np.shape(ra) != (nh,):
            raise ValueError(f"rest_angles must have shape ({nh},), got {np.shape(ra)}")
        return np.asarray(ra, dtype=float)

    def energy_forces(self, pos, forces, parts, want):
        return (rest_hinge_energy_forces(pos, self.hinges, self.J_sin, self.J_offset,
                                         forces, parts[0], want),)

    def hessian_values(self, pos, pattern, data):
        rest_hinge_hessian(pos, self.hinges, self.J_sin, pattern.hinge_slots, data)


def dihedral_angles(atoms: Atoms) -> np.ndarray:
    """Signed dihedral angle (radians) of each hinge of a sheet, (H,): 0 where the two
    triangles are coplanar, the sign fixed by the hinge's orientation."""
    topo = Topology.from_atoms(atoms)
    pos = np.ascontiguousarray(atoms.positions, dtype=float)
    return _dihedral_angles(pos, topo.hinges)


def reference_shape(atoms: Atoms) -> dict[str, np.ndarray]:
    """``{"rest_lengths": (B,), "rest_angles": (H,)}`` that make the sheet's current
    shape the unstressed one: ``SheetCalculator(J=..., **reference_shape(curved))``."""
    topo = Topology.from_atoms(atoms)
    pos = np.ascontiguousarray(atoms.positions, dtype=float)
    lengths = np.linalg.norm(pos[topo.bonds[:, 1]] - pos[topo.bonds[:, 0]], axis=1)
    return {"rest_lengths": lengths, "rest_angles": _dihedral_angles(pos, topo.hinges)}
