"""The bonded-term seam: energies of the sheet's own bonds, hinges and triangles.

A bonded term is a :class:`BondedTerm` subclass.  It declares the calculator
parameters it owns (``parameters``, with their defaults) and the names of its
energies in the calculator's split (``energies``); it is built once per sheet and
parameter set from a :class:`Bonding` and then evaluated on raw arrays.  The calculator
loops over the terms a registry (:mod:`ase_sheet.bonded.registry`) lists and knows
none of them: a new bending discretisation is one module and one registration line.

Binding runs in two passes over the registry, in its order: ``prepare`` (a term may
rescale the lattice's constants for the others, as a graded sheet's closure does, or
take part of them, as rest angles do), then ``build`` (None: the term is not used on
this sheet with these parameters, and costs nothing).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np

from ..mesh.lattice import Topology

#: Stands in for a per-node energy array when none is wanted.
EMPTY = np.zeros(0)


@dataclass(eq=False)
class Bonding:
    """What bonded terms bind to: one sheet and the calculator's parameters.

    Attributes
    ----------
    k
        (1,) or (B,) spring constants of the bonds (energy / a^2).
    J
        (1,) or (H,) hinge constants (energy units).
    J_flat
        the hinge constants of the flat kernel, J unless a term takes part of them.
    rest_lengths
        (B,) rest lengths (a).
    lattice_k
        the spring constant(s) as given, (1,) or (B,).
    rescaled
        True once a term has made k and J local to the mesh's geometry (then
        J = k h^2 / 8 need not hold on equal rest lengths).
    """

    topology: Topology
    parameters: Mapping[str, Any]
    k: np.ndarray
    J: np.ndarray
    J_flat: np.ndarray
    rest_lengths: np.ndarray
    lattice_k: np.ndarray
    rescaled: bool = False


class BondedTerm(ABC):
    """One energy of the sheet's own elements; lattice units (lengths a, energies k a^2).

    ``energy_forces(pos, forces, parts, want)`` adds -dE/dr into ``forces`` (N, 3) and,
    if ``want``, each node's share of each energy into ``parts`` (one (N,) array per
    name in ``energies``); it returns the energies, one per name.  ``hessian_values(pos,
    pattern, data)`` adds d2E/dr dr into the ``data`` of the sheet's fixed Hessian
    pattern (:mod:`ase_sheet.bonded.pattern`): a term couples only nodes that share a
    bond or a hinge.
    """

    #: Names of the energies this term adds to, in the calculator's split.
    energies: ClassVar[tuple[str, ...]] = ()
    #: Calculator parameters this term owns, with their defaults.
    parameters: ClassVar[dict[str, Any]] = {}

    @classmethod
    def validate(cls, parameters: Mapping[str, Any]) -> None:
        """Raise ValueError for a bad value of one of this term's parameters."""
        return None

    @classmethod
    def prepare(cls, bonding: Bonding) -> None:
        """Change ``bonding`` before any term is built (default: nothing)."""
        return None

    @classmethod
    @abstractmethod
    def build(cls, bonding: Bonding) -> BondedTerm | None:
        """The bound term, or None where it does not act."""

    @abstractmethod
    def energy_forces(self, pos: np.ndarray, forces: np.ndarray,
                      parts: tuple[np.ndarray, ...], want: bool) -> tuple[float, ...]:
        """Energies (one per name); forces and per-node parts added in place."""

    @abstractmethod
    def hessian_values(self, pos: np.ndarray, pattern, data: np.ndarray) -> None:
        """Add this term's Hessian into ``data`` (the pattern's nnz,)."""
