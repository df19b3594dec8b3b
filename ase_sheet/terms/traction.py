"""A traction on the rim: force per length along the rest boundary's outward normal.

A zigzag lattice rim is no line, and how a load is spread over it matters (radial
per-node forces against forces along each boundary edge's normal moved an annulus's
wrinkling onset by 7.5 %).  Here the load is the continuum's: each boundary edge of
the flat rest sheet carries ``traction`` times its length along its outward normal,
half to each of its ends (the consistent nodal load of a uniform edge traction on
linear elements), and the forces stay as they are while the sheet moves (a dead load).
Tested against Lamé's annulus (``tests/test_traction.py``).
"""

from __future__ import annotations

import numpy as np
from ase import Atoms

from ..mesh.lattice import Topology
from .base import ExternalTerm, _real, node_indices, pack_array, unpack_array


class RimTraction(ExternalTerm):
    """Dead forces ``forces`` (M, 3) (k a units: force) on the rim nodes ``nodes``
    (M,): U = -sum_i f_i . r_i.  Build it with :meth:`on`."""

    def __init__(self, nodes, forces):
        self._n = node_indices(nodes)
        f = (unpack_array(forces) if isinstance(forces, dict)
             else np.array(forces, dtype=float)).reshape(-1, 3)
        if len(f) != len(self._n) or not np.all(np.isfinite(f)):
            raise ValueError(f"forces must be one finite (3,) force per node "
                             f"({len(self._n)}), got shape {f.shape}")
        f.flags.writeable = False
        self._f = f

    @classmethod
    def on(cls, atoms: Atoms, traction: float, where=None) -> RimTraction:
        """``traction`` (force per rest length, k a / a; > 0 pulls outward) on the
        boundary edges of ``atoms`` as they are (flat, at rest, triangles
        counter-clockwise from +z); ``where``: None for the whole boundary, or a
        function of the positions (N, 3) -> (N,) bool choosing the edges with both
        ends selected (``lambda p: np.hypot(p[:, 0], p[:, 1]) > 20``: an annulus's
        outer rim)."""
        t = _real("traction", traction)
        tri = Topology.from_atoms(atoms).triangles
        directed = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
        _, inverse, count = np.unique(np.sort(directed, axis=1), axis=0,
                                      return_inverse=True, return_counts=True)
        edges = directed[count[inverse.ravel()] == 1]  # the interior on each edge's left
        p = atoms.get_positions()
        if where is not None:
            chosen = np.asarray(where(p), dtype=bool)
            if chosen.shape != (len(atoms),):
                raise ValueError(f"where must give one bool per node ({len(atoms)})")
            edges = edges[chosen[edges].all(axis=1)]
        if len(edges) == 0:
            raise ValueError("no boundary edge is chosen: no rim to load")
        d = p[edges[:, 1]] - p[edges[:, 0]]
        # the edge turned clockwise: outward, as long as the edge
        outward = np.stack([d[:, 1], -d[:, 0], np.zeros(len(d))], axis=1)
        f = np.zeros_like(p)
        for end in (0, 1):
            np.add.at(f, edges[:, end], 0.5 * t * outward)
        nodes = np.unique(edges)
        return cls(nodes, f[nodes])

    nodes = property(lambda self: self._n.copy(), doc="(M,) the loaded rim nodes")
    forces = property(lambda self: self._f, doc="(M, 3) the force on each")

    def check_nodes(self, n_nodes: int) -> None:
        if self._n.min() < 0 or self._n.max() >= n_nodes:
            raise ValueError(f"RimTraction's nodes are not all on a sheet of {n_nodes} nodes")

    def energy_forces(self, pos_t, forces_t, node_energies):
        forces_t[:, self._n] += self._f.T
        e = -np.einsum("ij,ji->i", self._f, pos_t[:, self._n])
        if node_energies is not None:
            np.add.at(node_energies, self._n, e)
        return float(e.sum())

    def hessian_blocks(self, positions, blocks):
        pass  # linear in the positions

    def todict(self):
        return self.term_dict(nodes=self._n.tolist(), forces=pack_array(self._f.ravel()))
