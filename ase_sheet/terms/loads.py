"""Loads and ties: a force on chosen nodes, the same force on every node, a dead
pressure on the rest area, springs between chosen node pairs."""

from __future__ import annotations

import numpy as np

from ..mesh.refinement import area_weights
from .base import (
    ExternalTerm,
    _checked_positive,
    _checked_vector,
    node_block_triplets,
    node_indices,
    pack_array,
    unpack_array,
)


class PointForce(ExternalTerm):
    """A dead force ``force`` (3,) on each of ``nodes`` (an index or a list): U = -force .
    sum_n r_n (a point load on a plate: one node; energy / length)."""

    def __init__(self, nodes, force):
        self._n = node_indices(nodes)
        if self._n.ndim != 1 or len(self._n) == 0:
            raise ValueError(f"nodes must be an index or a list of indices, got {nodes!r}")
        self._f = _checked_vector("force", force)

    nodes = property(lambda self: self._n.copy(), doc="indices of the loaded nodes")
    force = property(lambda self: self._f, doc="(3,) force on each")

    def check_nodes(self, n_nodes: int) -> None:
        if self._n.min() < 0 or self._n.max() >= n_nodes:
            raise ValueError(f"nodes {self._n.tolist()} are not all on a sheet of "
                             f"{n_nodes} nodes")

    def energy_forces(self, pos_t, forces_t, node_energies):
        e = -(self._f @ pos_t[:, self._n])
        np.add.at(forces_t, (slice(None), self._n), self._f[:, None])
        if node_energies is not None:
            np.add.at(node_energies, self._n, e)
        return float(e.sum())

    def hessian_blocks(self, positions, blocks):
        pass  # linear in the positions

    def todict(self):
        return self.term_dict(nodes=self._n.tolist(), force=self._f.tolist())


class BodyForce(ExternalTerm):
    """The same force ``force`` (3,) on every node (gravity, a uniform pressure on a
    nearly flat sheet): U = -force . sum_i r_i; energy / length."""

    def __init__(self, force):
        self._f = _checked_vector("force", force)

    force = property(lambda self: self._f, doc="(3,) force per node")
    _weights: np.ndarray | None = None  # (N,) per-node multiples of the force; None: 1

    def energy_forces(self, pos_t, forces_t, node_energies):
        w = self._weights
        forces_t += self._f[:, None] if w is None else self._f[:, None] * w[None, :]
        e = -(self._f @ pos_t) if w is None else -(self._f @ pos_t) * w
        if node_energies is not None:
            node_energies += e
        return float(e.sum())

    def hessian_blocks(self, positions, blocks):
        pass  # linear in the positions

    def todict(self):
        return self.term_dict(force=self._f.tolist())


class DeadPressure(BodyForce):
    """A dead load per rest area: the force ``traction`` (3,) (energy / length^3, e.g.
    (0, 0, -q) for a pressure q pushing down) on each unit of the flat sheet's area,
    whatever the sheet does; node i carries ``areas[i]`` (N,) of it (a third of each
    rest triangle it is a corner of): a BodyForce weighted by area.
    U = -traction . sum_i areas_i r_i.  The load of plate theory (Timoshenko &
    Woinowsky-Krieger, Ch. 13); the calculator's ``pressure`` is a follower load
    instead (normal to the deformed sheet).  Build it on the flat sheet with
    :meth:`on`."""

    def __init__(self, traction, areas):
        self._f = _checked_vector("traction", traction)
        a = unpack_array(areas)
        if a.ndim != 1 or len(a) == 0 or not np.all(np.isfinite(a)) or np.any(a < 0):
            raise ValueError("areas must be one finite area >= 0 per node")
        a.flags.writeable = False
        self._weights = a

    @classmethod
    def on(cls, atoms, traction) -> DeadPressure:
        """The load ``traction`` (3,) per area of ``atoms`` as they are (flat, at rest)."""
        return cls(traction, area_weights(atoms) * np.sqrt(3.0) / 2.0)

    traction = property(lambda self: self._f, doc="(3,) force per rest area")
    areas = property(lambda self: self._weights, doc="(N,) each node's rest area")
    # BodyForce's force is per node; here it differs from node to node
    force = property(lambda self: self._weights[:, None] * self._f[None, :],
                     doc="(N, 3) the force on each node")

    def check_nodes(self, n_nodes: int) -> None:
        held = 0 if self._weights is None else len(self._weights)
        if held != n_nodes:
            raise ValueError(f"DeadPressure has areas for {held} nodes, the sheet has "
                             f"{n_nodes}")

    def todict(self):
        return self.term_dict(traction=self._f.tolist(), areas=pack_array(self._weights))


class PairSpring(ExternalTerm):
    """Harmonic springs between chosen node pairs: U = stiffness/2 sum_p (|r_j - r_i| -
    rest_p)^2 over ``pairs`` (P, 2), with ``rest`` scalar or (P,) (length units).  A
    tether, a soft join of two cut edges, or a pull between two clamps; it couples the
    nodes of each pair (:meth:`hessian_couplings`).  Its net force on the sheet is
    zero: it is internal."""

    couples_distant = True  # any two nodes; the pairs are fixed, so is the pattern

    def __init__(self, pairs, rest, stiffness: float = 1.0):
        self._p = np.asarray(pairs, dtype=np.int64).reshape(-1, 2)
        if len(self._p) == 0 or np.any(self._p < 0) or np.any(self._p[:, 0] == self._p[:, 1]):
            raise ValueError("pairs must be (P, 2) node indices >= 0, two different nodes each")
        self._L = np.broadcast_to(np.asarray(rest, dtype=float), (len(self._p),)).copy()
        if not np.all(np.isfinite(self._L)) or np.any(self._L < 0):
            raise ValueError(f"rest must be finite lengths >= 0, got {rest!r}")
        self._k = _checked_positive("stiffness", stiffness)

    pairs = property(lambda self: self._p.copy(), doc="(P, 2) node pairs")

    def check_nodes(self, n_nodes: int) -> None:
        if self._p.max() >= n_nodes:
            raise ValueError(f"PairSpring joins node {int(self._p.max())}, beyond this sheet's "
                             f"{n_nodes} nodes")

    def _stretch(self, pos):
        d = pos[self._p[:, 1]] - pos[self._p[:, 0]]
        L = np.maximum(np.linalg.norm(d, axis=1), 1e-300)
        return d, L, L - self._L

    def energy_forces(self, pos_t, forces_t, node_energies):
        d, L, x = self._stretch(pos_t.T)
        f = (self._k * x / L)[:, None] * d  # on node i; minus that on node j
        np.add.at(forces_t.T, self._p[:, 0], f)
        np.add.at(forces_t.T, self._p[:, 1], -f)
        e = 0.5 * self._k * x * x
        if node_energies is not None:
            np.add.at(node_energies, self._p[:, 0], 0.5 * e)
            np.add.at(node_energies, self._p[:, 1], 0.5 * e)
        return float(e.sum())

    def _blocks(self, positions):
        d, L, x = self._stretch(positions)
        u = d / L[:, None]
        uu = u[:, :, None] * u[:, None, :]
        return self._k * (uu + (x / L)[:, None, None] * (np.eye(3) - uu))

    def hessian_blocks(self, positions, blocks):
        K = self._blocks(positions)
        np.add.at(blocks, self._p[:, 0], K)
        np.add.at(blocks, self._p[:, 1], K)

    def hessian_couplings(self, positions):
        K = self._blocks(positions)
        i, j = self._p[:, 0], self._p[:, 1]
        r1, c1, v1 = node_block_triplets(i, j, -K)
        r2, c2, v2 = node_block_triplets(j, i, -K)
        return np.concatenate([r1, r2]), np.concatenate([c1, c2]), np.concatenate([v1, v2])

    def todict(self):
        return self.term_dict(pairs=self._p.tolist(), rest=self._L.tolist(),
                              stiffness=self._k)
