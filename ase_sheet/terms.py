"""External terms acting on sheet nodes: the contract, the registry, and the terms.

A term is an :class:`ExternalTerm` subclass: its abstract methods ``energy_forces``,
``hessian_blocks`` and ``todict`` are all a user writes (with the term's own numba
kernels or plain NumPy); the calculator sums terms and computes each one's net force,
so a plane, a ring or an indenter is one more class here, or in the user's own module,
and no change to :mod:`ase_sheet.calculator`.  Terms are stored as ``todict()`` in
``.traj`` files and db rows and rebuilt by :func:`term_from_dict`: a term comes back
in a fresh process once its module is imported there or trusted
(:mod:`ase_sheet.trust`; a file alone never makes a module run).
"""

from __future__ import annotations

import base64
import numbers
import zlib
from abc import ABC, abstractmethod
from inspect import isabstract
from typing import Any

import numpy as np

from .kernels.potentials import (
    repulsive_energy_forces,
    repulsive_hessian_blocks,
    weighted_repulsive_energy_forces,
    weighted_repulsive_hessian_blocks,
)
from .trust import named_module

_REGISTRY: dict[tuple[str, str], type] = {}


def register_term(cls: type) -> type:
    """Class decorator: make ``cls`` rebuildable from its ``todict()`` even where its
    module cannot be imported by name (importable modules need no registration)."""
    _REGISTRY[(cls.__module__, cls.__name__)] = cls
    return cls


def term_from_dict(d: dict[str, Any]) -> ExternalTerm:
    """The term a ``todict()`` describes: ``{"name", "module", "kwargs"}`` (a
    description without "module", as stored before it existed, is looked up by name).
    The module is imported only as :mod:`ase_sheet.trust` allows: a file never
    chooses what code runs (:class:`~ase_sheet.trust.UntrustedModule` says how to
    allow one)."""
    if isinstance(d, ExternalTerm):
        return d
    if not isinstance(d, dict) or not isinstance(d.get("name"), str) \
            or not isinstance(d.get("kwargs"), dict):
        raise ValueError(f"not an ase_sheet term description: {d!r}")
    name, module = d["name"], d.get("module")
    cls = _REGISTRY.get((module, name)) if module else next(
        (c for (_, n), c in _REGISTRY.items() if n == name), None)
    if cls is None and module:
        cls = getattr(named_module(module, f"term {name!r}"), name, None)
        cls = _REGISTRY.get((module, name), cls)  # its import may have registered it
    if not (isinstance(cls, type) and issubclass(cls, ExternalTerm)) or isabstract(cls):
        raise ValueError(f"not an ase_sheet term description: {d!r}")
    try:
        return cls(**d["kwargs"])
    except TypeError as exc:  # arguments that do not fit the class
        raise ValueError(f"term {name!r}: its stored arguments do not fit: {exc}") from exc


class ExternalTerm(ABC):
    """An external field on the sheet's nodes (energy units; lengths in a).

    Write the three abstract methods.  ``energy_forces`` gets coordinates as rows,
    ``pos_t`` (3, N) (x, y, z), adds -dU/dr into rows ``forces_t`` (3, N) (contiguous
    rows vectorise) and, if ``node_energies`` is given, each node's energy into it (N,);
    it returns U.  ``hessian_blocks`` adds d2U/dr_i dr_i into ``blocks`` (N, 3, 3).
    ``todict`` returns ``self.term_dict(**kwargs)``: the keyword arguments that rebuild
    the term.  A term that couples nodes (U depends on r_i and r_j together) also
    overrides ``hessian_couplings``: its d2U/dr_i dr_j blocks for i != j as sparse
    triplets (rows, cols, values) indexing the (3N, 3N) Hessian (row 3i + c).  The
    calculator computes the term's net force on the sheet
    (``calc.get_term_forces()``); a term whose kernel already sums it may set
    ``provides_net_force = True`` and keep it in ``self.net_force`` (3,).
    """

    provides_net_force: bool = False

    @abstractmethod
    def energy_forces(
        self, pos_t: np.ndarray, forces_t: np.ndarray, node_energies: np.ndarray | None
    ) -> float:
        """Return U; add forces into ``forces_t`` (3, N), node energies into (N,)."""

    @abstractmethod
    def hessian_blocks(self, positions: np.ndarray, blocks: np.ndarray) -> None:
        """Add d2U/dr_i dr_i into ``blocks`` (N, 3, 3); ``positions`` (N, 3)."""

    @abstractmethod
    def todict(self) -> dict[str, Any]:
        """``self.term_dict(**kwargs)`` with the arguments that rebuild this term."""

    def check_nodes(self, n_nodes: int) -> None:
        """Raise ValueError if this term does not fit a sheet of ``n_nodes`` nodes (node
        indices beyond it, per-node arrays of another length); the calculator calls it
        when it meets a sheet.  Default: any sheet fits."""
        return None

    def hessian_couplings(self, positions: np.ndarray):
        """Off-diagonal node blocks d2U/dr_i dr_j (i != j) as (rows, cols, values) of
        the (3N, 3N) Hessian, or None (default: the term acts on each node alone)."""
        return None

    def term_dict(self, **kwargs) -> dict[str, Any]:
        """The stored form: class name, its module and JSON-ready ``kwargs``."""
        cls = type(self)
        return {"name": cls.__name__, "module": cls.__module__, "kwargs": kwargs}


#: Key of a packed array in a term's stored form (:func:`pack_array`).
PACKED = "float64_zlib_base64"


def pack_array(values: np.ndarray) -> dict[str, Any]:
    """A float array's JSON-ready stored form, bit-exact: its float64 bytes compressed
    (zlib) in base64.  A graded sheet's per-area weights take a few hundred distinct
    values, so they pack ~30x smaller than a list of numbers (each of a scene's six
    potentials stores its own)."""
    raw = np.ascontiguousarray(values, dtype="<f8").tobytes()
    return {PACKED: base64.b64encode(zlib.compress(raw, 6)).decode("ascii"),
            "size": int(np.size(values))}


def unpack_array(stored) -> np.ndarray:
    """The array :func:`pack_array` stored, or ``stored`` itself as floats (a list: the
    form written before packing existed)."""
    if isinstance(stored, dict) and PACKED in stored:
        out = np.frombuffer(zlib.decompress(base64.b64decode(stored[PACKED])), dtype="<f8")
        if out.size != stored.get("size", out.size):
            raise ValueError(f"a packed array of {stored['size']} numbers holds {out.size}")
        return out.astype(float)
    return np.array(stored, dtype=float)


@register_term
class RepulsivePotential(ExternalTerm):
    """U = amplitude * sum_i 1 / (|r_i - center|^8 + xi^8) over all nodes (paper Sec. III).

    ``center`` (3,) in lattice units; ``amplitude`` in energy * length^8 (k a^10 in
    lattice units); ``xi`` > 0 the range (length).  ``weights`` (N,), optional: node i's
    term times weights[i], e.g. :func:`~ase_sheet.refinement.area_weights` so that the
    potential acts per area on a graded sheet (None: every node 1, as on the paper's
    uniform lattice; stored packed, :func:`pack_array`).  Its kernel sums the net force
    itself (``provides_net_force``).
    """

    provides_net_force = True

    def __init__(self, center, amplitude: float, xi: float = 1.0, weights=None):
        c = np.array(center, dtype=float)
        if c.shape != (3,) or not np.all(np.isfinite(c)):
            raise ValueError(f"center must be 3 finite numbers, got {center!r}")
        amplitude, xi = _real("amplitude", amplitude), _real("xi", xi)
        if not (np.isfinite(amplitude) and amplitude >= 0):
            # A < 0 is an attractive well (nodes fall into it and pile up): not this term
            raise ValueError(f"amplitude must be finite and >= 0, got {amplitude!r}")
        if not (np.isfinite(xi) and xi > 0):
            raise ValueError(f"xi must be > 0, got {xi!r}")
        c.flags.writeable = False
        if weights is not None:
            w = unpack_array(weights)
            if w.ndim != 1 or not np.all(np.isfinite(w)) or (w < 0).any():
                raise ValueError("weights must be one finite number >= 0 per node")
            w.flags.writeable = False
            weights = w
        self._center = c
        self._amplitude = float(amplitude)
        self._xi = float(xi)
        self._weights = weights
        self.net_force = np.zeros(3)

    # Read-only: a calculator caches results, so a term changes only through
    # ``calc.set(potentials=...)``, which invalidates them.
    center = property(lambda self: self._center, doc="(3,) centre, length units")
    amplitude = property(lambda self: self._amplitude, doc="A, energy * length^8")
    xi = property(lambda self: self._xi, doc="range xi, length units")
    weights = property(lambda self: self._weights, doc="(N,) node weights, or None")

    def check_nodes(self, n_nodes: int) -> None:
        self._check_weights(n_nodes)

    def _check_weights(self, n: int) -> None:
        if self._weights is not None and len(self._weights) != n:
            raise ValueError(f"RepulsivePotential has {len(self._weights)} weights; the "
                             f"sheet has {n} nodes")

    def energy_forces(self, pos_t, forces_t, node_energies):
        want = node_energies is not None
        ne = node_energies if want else _EMPTY
        if self._weights is None:
            return repulsive_energy_forces(pos_t, self._center, self._amplitude, self._xi,
                                           forces_t, ne, want, self.net_force)
        self._check_weights(pos_t.shape[1])
        return weighted_repulsive_energy_forces(pos_t, self._center, self._amplitude,
                                                self._xi, self._weights, forces_t, ne, want,
                                                self.net_force)

    def hessian_blocks(self, positions, blocks):
        if self._weights is None:
            repulsive_hessian_blocks(positions, self.center, self.amplitude, self.xi, blocks)
            return
        self._check_weights(len(positions))
        weighted_repulsive_hessian_blocks(positions, self.center, self.amplitude, self.xi,
                                          self._weights, blocks)

    def todict(self):
        if self._weights is None:  # stored states of the uniform lattice stay as they were
            return self.term_dict(center=self.center.tolist(), amplitude=self.amplitude,
                                  xi=self.xi)
        return self.term_dict(center=self.center.tolist(), amplitude=self.amplitude,
                              xi=self.xi, weights=pack_array(self._weights))

    def __repr__(self) -> str:
        c = ", ".join(f"{x:g}" for x in self.center)
        return f"RepulsivePotential(center=({c}), amplitude={self.amplitude:g}, xi={self.xi:g})"


_EMPTY = np.zeros(0)


def _checked_vector(name: str, value, unit: bool = False) -> np.ndarray:
    v = np.array(value, dtype=float)
    if v.shape != (3,) or not np.all(np.isfinite(v)):
        raise ValueError(f"{name} must be 3 finite numbers, got {value!r}")
    if unit:
        norm = float(np.linalg.norm(v))
        if norm == 0:
            raise ValueError(f"{name} must not be zero")
        if abs(norm - 1.0) > 1e-15:  # a stored unit vector reads back bit for bit
            v = v / norm
    v.flags.writeable = False
    return v


def _real(name: str, value) -> float:
    """``value`` as a float if it is a real number (not a string, not a bool)."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise ValueError(f"{name} must be a number, got {value!r} ({type(value).__name__})")
    return float(value)


def _checked_positive(name: str, value) -> float:
    value = _real(name, value)
    if not (np.isfinite(value) and value > 0):
        raise ValueError(f"{name} must be > 0, got {value!r}")
    return value


class _Penalty(ExternalTerm):
    """One-sided harmonic contact: U = stiffness/2 * sum_i max(0, g_i)^2 for a gap
    function g (penetration depth, length units) of each node; subclasses give g, its
    gradient and its Hessian per node."""

    def __init__(self, stiffness: float):
        self._k = _checked_positive("stiffness", stiffness)

    stiffness = property(lambda self: self._k, doc="energy / length^2")

    def _gap(self, pos: np.ndarray):
        """(g (N,), dg/dr (N, 3)) for positions (N, 3)."""
        raise NotImplementedError

    def _gap_hessian(self, pos: np.ndarray, active: np.ndarray) -> np.ndarray:
        """d2g/dr2 (M, 3, 3) at the active nodes (zero for flat gaps)."""
        return np.zeros((int(active.sum()), 3, 3))

    def contact_forces(self, positions: np.ndarray) -> np.ndarray:
        """(N,) the magnitude of the contact force on each node (stiffness times the
        penetration; 0 where a node does not touch), force units."""
        g, _ = self._gap(np.asarray(positions, dtype=float))
        return self._k * np.maximum(g, 0.0)

    def energy_forces(self, pos_t, forces_t, node_energies):
        g, dg = self._gap(pos_t.T)
        on = g > 0
        gp = np.where(on, g, 0.0)
        forces_t -= (self._k * gp)[None, :] * dg.T
        e = 0.5 * self._k * gp * gp
        if node_energies is not None:
            node_energies += e
        return float(e.sum())

    def hessian_blocks(self, positions, blocks):
        g, dg = self._gap(positions)
        on = g > 0
        if not on.any():
            return
        d = dg[on]
        blocks[on] += self._k * (d[:, :, None] * d[:, None, :]
                                 + g[on, None, None] * self._gap_hessian(positions, on))


class PlaneWall(_Penalty):
    """A flat wall through ``point`` (3,) with unit ``normal`` (3,) pointing to the
    allowed side: nodes behind it are pushed out, U = stiffness/2 * sum max(0,
    -(r - point).n)^2 (stiffness in energy / length^2).  A floor or a clamping plane."""

    def __init__(self, point, normal, stiffness: float = 10.0):
        super().__init__(stiffness)
        self._p = _checked_vector("point", point)
        self._n = _checked_vector("normal", normal, unit=True)

    point = property(lambda self: self._p, doc="(3,) a point of the wall")
    normal = property(lambda self: self._n, doc="(3,) unit normal, to the allowed side")

    def _gap(self, pos):
        g = -(pos - self._p) @ self._n
        return g, np.broadcast_to(-self._n, pos.shape)

    def todict(self):
        return self.term_dict(point=self._p.tolist(), normal=self._n.tolist(),
                              stiffness=self._k)


class SphereIndenter(_Penalty):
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

    def _gap(self, pos):
        q = pos - self._c
        dist = np.linalg.norm(q, axis=1)
        safe = np.maximum(dist, 1e-300)
        return self._r - dist, -q / safe[:, None]

    def _gap_hessian(self, pos, active):
        q = pos[active] - self._c
        dist = np.linalg.norm(q, axis=1)
        u = q / dist[:, None]
        # d2(-|q|)/dq2 = -(I - u u^T) / |q|
        return -(np.eye(3) - u[:, :, None] * u[:, None, :]) / dist[:, None, None]

    def todict(self):
        return self.term_dict(center=self._c.tolist(), radius=self._r, stiffness=self._k)


class RingSupport(_Penalty):
    """A circular rim (``center`` (3,), ``radius`` in the plane normal to z, the
    support's edge a tube of radius ``tube``) that nodes rest on:
    U = stiffness/2 * sum max(0, tube - rho_i)^2 with rho the distance of a node from
    the circle.  The d-cone's support (a sheet pushed into a ring)."""

    def __init__(self, center, radius: float, tube: float = 0.5, stiffness: float = 10.0):
        super().__init__(stiffness)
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

    def _gap(self, pos):
        d, rho, _, _ = self._geometry(pos)
        return self._a - rho, -d / rho[:, None]

    def _gap_hessian(self, pos, active):
        d, rho, shat, rs = self._geometry(pos[active])
        dhat = d / rho[:, None]
        pxy = np.diag([1.0, 1.0, 0.0])
        # dd/dr = I - (R/|s|) (P_xy - s^ s^T); d2rho/dr2 = (dd/dr - d^ d^T) / rho
        dd = np.eye(3) - (self._R / rs)[:, None, None] * (
            pxy - shat[:, :, None] * shat[:, None, :])
        return -(dd - dhat[:, :, None] * dhat[:, None, :]) / rho[:, None, None]

    def todict(self):
        return self.term_dict(center=self._c.tolist(), radius=self._R, tube=self._a,
                              stiffness=self._k)


class BodyForce(ExternalTerm):
    """The same force ``force`` (3,) on every node (gravity, a uniform pressure on a
    nearly flat sheet): U = -force . sum_i r_i; energy / length."""

    def __init__(self, force):
        self._f = _checked_vector("force", force)

    force = property(lambda self: self._f, doc="(3,) force per node")

    def energy_forces(self, pos_t, forces_t, node_energies):
        forces_t += self._f[:, None]
        e = -(self._f @ pos_t)
        if node_energies is not None:
            node_energies += e
        return float(e.sum())

    def hessian_blocks(self, positions, blocks):
        pass  # linear in the positions

    def todict(self):
        return self.term_dict(force=self._f.tolist())


def node_block_triplets(a: np.ndarray, b: np.ndarray, blocks: np.ndarray):
    """(rows, cols, values) placing ``blocks`` (M, 3, 3) at node pairs (a[m], b[m]) of a
    (3N, 3N) matrix (row 3 a + c, column 3 b + d)."""
    a, b = np.asarray(a, dtype=np.int64), np.asarray(b, dtype=np.int64)
    c = np.arange(3)
    rows = (3 * a[:, None, None] + c[None, :, None]) + 0 * c[None, None, :]
    cols = (3 * b[:, None, None] + c[None, None, :]) + 0 * c[None, :, None]
    return rows.ravel(), cols.ravel(), np.asarray(blocks, dtype=float).ravel()


@register_term
class PairSpring(ExternalTerm):
    """Harmonic springs between chosen node pairs: U = stiffness/2 sum_p (|r_j - r_i| -
    rest_p)^2 over ``pairs`` (P, 2), with ``rest`` scalar or (P,) (length units).  A
    tether, a soft join of two cut edges, or a pull between two clamps; it couples the
    nodes of each pair (:meth:`hessian_couplings`).  Its net force on the sheet is
    zero: it is internal."""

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
