"""Contact penalties: a wall, a spherical indenter, a ring and a line support
(stiffness/2 gap^2)."""

from __future__ import annotations

from abc import abstractmethod

import numpy as np

from .base import ExternalTerm, _checked_positive, _checked_vector, _checked_weights, pack_array


class ContactPenalty(ExternalTerm):
    """One-sided harmonic contact, the public base of every contact: U = stiffness/2 *
    sum_i w_i max(0, g_i)^2 for a gap function g (penetration depth, length units) of
    each node.  A contact of one's own writes :meth:`gap` (g and its gradient), where the
    gap is curved :meth:`gap_hessian`, and ``todict`` (:meth:`weighted_dict` keeps the
    weights); the energy, forces and exact Hessian blocks follow.  ``weights`` (N,),
    optional: w_i, e.g.
    :func:`~ase_sheet.mesh.refinement.area_weights` so that the contact acts per area
    on a graded sheet (None: 1 on every node, the uniform lattice's)."""

    def __init__(self, stiffness: float, weights=None):
        self._k = _checked_positive("stiffness", stiffness)
        self._w = _checked_weights(weights)

    stiffness = property(lambda self: self._k, doc="energy / length^2")
    weights = property(lambda self: self._w, doc="(N,) node weights, or None")

    def check_nodes(self, n_nodes: int) -> None:
        if self._w is not None and len(self._w) != n_nodes:
            raise ValueError(f"{type(self).__name__} has {len(self._w)} weights; the "
                             f"sheet has {n_nodes} nodes")

    def _stiffness(self, n: int):
        """The per-node stiffness: k, or k w (N,)."""
        if self._w is None:
            return self._k
        self.check_nodes(n)
        return self._k * self._w

    def weighted_dict(self, **fields) -> dict:
        """term_dict fields with the weights when there are any (stored states of the
        uniform lattice stay as they were)."""
        if self._w is not None:
            fields["weights"] = pack_array(self._w)
        return self.term_dict(**fields)

    @abstractmethod
    def gap(self, pos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(g (N,), dg/dr (N, 3)) for positions (N, 3): each node's penetration (> 0 in
        contact) and its gradient."""

    def gap_hessian(self, pos: np.ndarray, active: np.ndarray) -> np.ndarray:
        """d2g/dr2 (M, 3, 3) at the active nodes (zero for flat gaps)."""
        return np.zeros((int(active.sum()), 3, 3))

    def contact_forces(self, positions: np.ndarray) -> np.ndarray:
        """(N,) the magnitude of the contact force on each node (stiffness times the
        penetration; 0 where a node does not touch), force units."""
        g, _ = self.gap(np.asarray(positions, dtype=float))
        return self._stiffness(len(g)) * np.maximum(g, 0.0)

    def energy_forces(self, pos_t, forces_t, node_energies):
        g, dg = self.gap(pos_t.T)
        on = g > 0
        gp = np.where(on, g, 0.0)
        k = self._stiffness(len(g))
        forces_t -= (k * gp)[None, :] * dg.T
        e = 0.5 * k * gp * gp
        if node_energies is not None:
            node_energies += e
        return float(e.sum())

    def hessian_blocks(self, positions, blocks):
        g, dg = self.gap(positions)
        on = g > 0
        if not on.any():
            return
        d = dg[on]
        k = self._stiffness(len(g))
        k = k if np.ndim(k) == 0 else k[on, None, None]
        blocks[on] += k * (d[:, :, None] * d[:, None, :]
                           + g[on, None, None] * self.gap_hessian(positions, on))


class PlaneWall(ContactPenalty):
    """A flat wall through ``point`` (3,) with unit ``normal`` (3,) pointing to the
    allowed side: nodes behind it are pushed out, U = stiffness/2 * sum max(0,
    -(r - point).n)^2 (stiffness in energy / length^2).  A floor or a clamping plane."""

    def __init__(self, point, normal, stiffness: float = 10.0):
        super().__init__(stiffness)
        self._p = _checked_vector("point", point)
        self._n = _checked_vector("normal", normal, unit=True)

    point = property(lambda self: self._p, doc="(3,) a point of the wall")
    normal = property(lambda self: self._n, doc="(3,) unit normal, to the allowed side")

    def gap(self, pos):
        g = -(pos - self._p) @ self._n
        return g, np.broadcast_to(-self._n, pos.shape)

    def todict(self):
        return self.term_dict(point=self._p.tolist(), normal=self._n.tolist(),
                              stiffness=self._k)


class SphereIndenter(ContactPenalty):
    """A rigid sphere (``center`` (3,), ``radius``) that nodes cannot enter:
    U = stiffness/2 * sum max(0, radius - |r - center|)^2.  Displacement control: move
    ``center`` (``calc.set(potentials=...)``) and read the force it exerts on the
    sheet from ``calc.get_term_forces()`` (the sheet pushes back with minus that)."""

    def __init__(self, center, radius: float, stiffness: float = 10.0):
        super().__init__(stiffness)
        self._c = _checked_vector("center", center)
        self._r = _checked_positive("radius", radius)

    center = property(lambda self: self._c, doc="(3,) sphere centre, length units")
    radius = property(lambda self: self._r, doc="sphere radius, length units")

    def gap(self, pos):
        q = pos - self._c
        dist = np.linalg.norm(q, axis=1)
        safe = np.maximum(dist, 1e-300)
        return self._r - dist, -q / safe[:, None]

    def gap_hessian(self, pos, active):
        q = pos[active] - self._c
        dist = np.linalg.norm(q, axis=1)
        u = q / dist[:, None]
        # d2(-|q|)/dq2 = -(I - u u^T) / |q|
        return -(np.eye(3) - u[:, :, None] * u[:, None, :]) / dist[:, None, None]

    def todict(self):
        return self.term_dict(center=self._c.tolist(), radius=self._r, stiffness=self._k)


class RingSupport(ContactPenalty):
    """A circular rim (``center`` (3,), ``radius`` in the plane normal to z, the
    support's edge a tube of radius ``tube``) that nodes rest on:
    U = stiffness/2 * sum max(0, tube - rho_i)^2 with rho the distance of a node from
    the circle (times node weights w_i, when given: :class:`ContactPenalty`).  The d-cone's
    support (a sheet pushed into a ring)."""

    def __init__(self, center, radius: float, tube: float = 0.5, stiffness: float = 10.0,
                 weights=None):
        super().__init__(stiffness, weights)
        self._c = _checked_vector("center", center)
        self._R = _checked_positive("radius", radius)
        self._a = _checked_positive("tube", tube)

    center = property(lambda self: self._c, doc="(3,) ring centre, length units")
    radius = property(lambda self: self._R, doc="ring radius, length units")
    tube = property(lambda self: self._a, doc="radius of the rim's cross-section")

    def _geometry(self, pos):
        q = pos - self._c
        s = q.copy()
        s[:, 2] = 0.0
        rs = np.linalg.norm(s, axis=1)
        axis = rs < 1e-12 * self._R
        # on the axis every point of the circle is nearest: take any (the x one), so
        # that rho = sqrt(R^2 + z^2) and not |z| (the circle is not at its centre)
        shat = np.where(axis[:, None], np.array([1.0, 0.0, 0.0]),
                        s / np.where(axis, 1.0, rs)[:, None])
        rs = np.where(axis, 1e-300, rs)
        d = q - self._R * shat  # from the nearest point of the circle to the node
        rho = np.maximum(np.linalg.norm(d, axis=1), 1e-300)
        return d, rho, shat, rs

    def gap(self, pos):
        d, rho, _, _ = self._geometry(pos)
        return self._a - rho, -d / rho[:, None]

    def gap_hessian(self, pos, active):
        d, rho, shat, rs = self._geometry(pos[active])
        dhat = d / rho[:, None]
        pxy = np.diag([1.0, 1.0, 0.0])
        # dd/dr = I - (R/|s|) (P_xy - s^ s^T); d2rho/dr2 = (dd/dr - d^ d^T) / rho
        dd = np.eye(3) - (self._R / rs)[:, None, None] * (
            pxy - shat[:, :, None] * shat[:, None, :])
        return -(dd - dhat[:, :, None] * dhat[:, None, :]) / rho[:, None, None]

    def todict(self):
        return self.weighted_dict(center=self._c.tolist(), radius=self._R, tube=self._a,
                              stiffness=self._k)


class LineSupport(ContactPenalty):
    """A straight support edge (a knife edge, a roller) along unit ``direction`` (3,)
    through ``point`` (3,), its edge a cylinder of radius ``tube`` that nodes rest on:
    U = stiffness/2 * sum max(0, tube - rho_i)^2 with rho the distance of a node from
    the line.  A simple support on a line (docs/guide/boundary_conditions.md)."""

    def __init__(self, point, direction, tube: float = 0.5, stiffness: float = 10.0):
        super().__init__(stiffness)
        self._p = _checked_vector("point", point)
        self._d = _checked_vector("direction", direction, unit=True)
        self._a = _checked_positive("tube", tube)

    point = property(lambda self: self._p, doc="(3,) a point of the line, length units")
    direction = property(lambda self: self._d, doc="(3,) unit direction of the line")
    tube = property(lambda self: self._a, doc="radius of the edge's cross-section")

    def _geometry(self, pos):
        q = pos - self._p
        d = q - (q @ self._d)[:, None] * self._d  # from the line to the node
        rho = np.maximum(np.linalg.norm(d, axis=1), 1e-300)
        return d, rho

    def gap(self, pos):
        d, rho = self._geometry(pos)
        return self._a - rho, -d / rho[:, None]

    def gap_hessian(self, pos, active):
        d, rho = self._geometry(pos[active])
        n = d / rho[:, None]
        # d2rho/dr2 = (I - t t^T - n n^T) / rho, t the line's direction
        across = np.eye(3) - np.outer(self._d, self._d)
        return -(across[None] - n[:, :, None] * n[:, None, :]) / rho[:, None, None]

    def todict(self):
        return self.term_dict(point=self._p.tolist(), direction=self._d.tolist(),
                              tube=self._a, stiffness=self._k)
