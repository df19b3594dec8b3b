"""The Seung–Nelson continuum on a red-green graded sheet.

On the equilateral lattice the spring and hinge constants do not depend on the spacing
(Y2D = 2k/sqrt3, nu = 1/3, kappa = sqrt3 J / 2; Seung & Nelson 1988), so the red
triangles of every level keep k and J.  The green (closure) triangles of
:func:`~ase_sheet.mesh.refinement.refine` are 30-60-90 halves of a lattice triangle, and
springs on them are not that continuum (a uniform strain leaves forces at the
transition).  Here:

* **Membrane.** A spring network's energy splits into triangles: each triangle owns
  half of each of its sides' springs, A_T psi(F) with, for the equilateral lattice,

      psi(F) = (k / sqrt3) sum_{d = 0, 60, 120 deg} (|F u_d| - 1)^2        (1)

  (F the triangle's deformation gradient, u_d the lattice directions; a red triangle's
  three half-springs are exactly A_T psi(F)).  A green triangle gets (1) itself, with
  the directions of the lattice triangle it halves; its sides lose the half-springs it
  would have owned.  Every triangle then has the same energy density (1), so a uniform
  strain F of any size leaves the interior at rest to round-off and stores the energy
  of the uniform lattice (the patch test; ``examples/graded_continuum.py``).
* **Bending.** Hinge weights of discrete shells (Grinspun et al. 2003),
  J_e = J (sqrt3 / 2) |e|^2 / (A_1 + A_2) for rest edge length |e| and the rest areas
  of the hinge's two triangles: 1 on an equilateral pair of any size.

Everything is computed from the topology's rest lengths (lattice units).  A sheet is
graded when its descriptor says ``"closure": "red-green"`` (set by ``refine``).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass

import numpy as np

from ..kernels.membrane import membrane_energy_forces, membrane_hessian
from ..mesh.lattice import Topology, bond_indices, per_topology
from ..mesh.refinement import SHAPE_TOL, closure_triangles, is_graded, triangle_sides
from .base import BondedTerm, Bonding
from .pattern import block_slots

_SQRT3 = np.sqrt(3.0)


@dataclass(frozen=True, eq=False)
class GradedModuli:
    """What a calculator needs on a graded sheet, from the rest lengths.

    Attributes
    ----------
    bond_share
        (B,) the fraction of k each bond keeps (1, 1/2 beside one green
        triangle, 0 between two).
    triangles
        (G, 3) the green triangles' nodes.
    coefficients
        (G, 3, 3) c[g, d, i] = grad N_i . u_d: F u_d = sum_i c[g, d, i] r_i.
    areas
        (G,) their rest areas (a^2).
    hinge_weight
        (H,) J_e / J, the discrete-shells weight.
    """

    bond_share: np.ndarray
    triangles: np.ndarray
    coefficients: np.ndarray
    areas: np.ndarray
    hinge_weight: np.ndarray


def _heron(s: np.ndarray) -> np.ndarray:
    a, b, c = np.sort(s, axis=1)[:, ::-1].T  # a >= b >= c: Kahan's stable form
    return 0.25 * np.sqrt((a + (b + c)) * (c - (a - b)) * (c + (a - b)) * (a + (b - c)))


def graded_moduli(topo: Topology) -> GradedModuli:
    """The membrane and hinge treatment of a graded sheet (module docstring).

    Raises ValueError for a triangle that is neither equilateral nor a 30-60-90 half of
    one (not a red-green mesh)."""
    sides, side_bond = triangle_sides(topo)
    green = closure_triangles(topo)
    s = sides[green]
    # a green triangle (u, m, w) halves lattice triangle (u, v, w) at m, the midpoint
    # of uv: |um| = L/2 (lattice direction), |mw| = L sqrt3/2, |wu| = L (lattice direction)
    srt = np.sort(s, axis=1)
    L = srt[:, 2]
    ok = (np.abs(srt[:, 0] - 0.5 * L) <= SHAPE_TOL * L) & (
        np.abs(srt[:, 1] - 0.5 * _SQRT3 * L) <= SHAPE_TOL * L)
    if not ok.all():
        t = int(green[np.flatnonzero(~ok)[0]])
        raise ValueError(
            f"triangle {t} has rest sides {sides[t].round(6).tolist()}: a graded sheet's "
            "triangles are equilateral or 30-60-90 halves of one (red-green refinement)")
    tri = topo.triangles[green]
    # node opposite each side (ab, bc, ca) is c, a, b
    opposite = np.stack([tri[:, 2], tri[:, 0], tri[:, 1]], axis=1)
    order = np.argsort(s, axis=1)
    rows = np.arange(len(green))
    u = opposite[rows, order[:, 1]]  # opposite the median: the 60-degree corner
    m = opposite[rows, order[:, 2]]  # opposite the longest side: the right angle
    w = opposite[rows, order[:, 0]]  # opposite the half side: the 30-degree corner
    # rest coordinates: u (0, 0), m (L/2, 0), w (L/2, L sqrt3/2); lattice directions
    # 0, 60, 120 degrees in that frame (a reflected frame gives the same three lines)
    X = np.zeros((len(green), 3, 2))
    X[:, 1, 0] = 0.5 * L
    X[:, 2, 0] = 0.5 * L
    X[:, 2, 1] = 0.5 * _SQRT3 * L
    D = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0]], axis=2)  # (G, 2, 2) columns
    Dinv = np.linalg.inv(D)
    grad = np.empty((len(green), 3, 2))  # grad N_i in the rest frame
    grad[:, 1] = Dinv[:, 0, :]
    grad[:, 2] = Dinv[:, 1, :]
    grad[:, 0] = -grad[:, 1] - grad[:, 2]
    dirs = np.array([[1.0, 0.0], [0.5, 0.5 * _SQRT3], [-0.5, 0.5 * _SQRT3]])
    coef = np.einsum("dk,gik->gdi", dirs, grad)
    share = np.ones(topo.n_bonds)
    np.subtract.at(share, side_bond[green].ravel(), 0.5)
    areas = _heron(sides)
    ht = topo.hinge_triangles
    hb = bond_indices(topo.bonds, topo.n_nodes, topo.hinges[:, 0], topo.hinges[:, 1])
    hinge_weight = 0.5 * _SQRT3 * topo.rest_lengths[hb] ** 2 / (areas[ht[:, 0]] + areas[ht[:, 1]])
    return GradedModuli(
        bond_share=share,
        triangles=np.ascontiguousarray(np.stack([u, m, w], axis=1), dtype=np.int64),
        coefficients=np.ascontiguousarray(coef),
        areas=areas[green],
        hinge_weight=hinge_weight,
    )


_GRADED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_SLOTS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def _graded_of(topo: Topology) -> GradedModuli:
    """graded_moduli(topo), once per topology."""
    return per_topology(_GRADED, topo, graded_moduli)


class ClosureMembrane(BondedTerm):
    """A graded sheet's continuum: bond shares of k and discrete-shells hinge weights
    for every term (``prepare``), the lattice's membrane (1) on the closure triangles."""

    energies = ("stretching",)

    def __init__(self, bonding: Bonding, gm: GradedModuli):
        self.gm = gm
        self.k = float(bonding.lattice_k[0])
        self.topology = bonding.topology

    @classmethod
    def prepare(cls, bonding: Bonding) -> None:
        topo = bonding.topology
        if not is_graded(topo):
            return
        if bonding.lattice_k.size != 1:
            raise ValueError("on a graded sheet k is one number (the lattice's spring "
                             "constant): the closure triangles' membrane is built from it")
        if bonding.parameters.get("rest_lengths") is not None:
            raise ValueError("a graded sheet's membrane is built from its flat rest "
                             "lengths: rest_lengths cannot be replaced on it")
        gm = _graded_of(topo)
        bonding.k = bonding.lattice_k[0] * gm.bond_share
        if bonding.J.size == 1:
            bonding.J = bonding.J[0] * gm.hinge_weight
        bonding.J_flat = bonding.J
        bonding.rescaled = True

    @classmethod
    def build(cls, bonding: Bonding) -> ClosureMembrane | None:
        if not is_graded(bonding.topology):
            return None
        gm = _graded_of(bonding.topology)
        return cls(bonding, gm) if len(gm.triangles) else None

    def energy_forces(self, pos, forces, parts, want):
        gm = self.gm
        return (membrane_energy_forces(pos, gm.triangles, gm.coefficients, gm.areas,
                                       self.k, forces, parts[0], want),)

    def hessian_values(self, pos, pattern, data):
        gm = self.gm
        membrane_hessian(pos, gm.triangles, gm.coefficients, gm.areas, self.k,
                         self._slots(pattern), data)

    def _slots(self, pattern) -> np.ndarray:
        """(9 G, 9) Hessian slots of the closure triangles' node-pair blocks, once per
        topology."""
        slots = _SLOTS.get(self.topology)
        if slots is None:
            tri = self.gm.triangles
            slots = _SLOTS[self.topology] = block_slots(
                pattern, np.repeat(tri, 3, axis=1).ravel(), np.tile(tri, (1, 3)).ravel())
        return slots
