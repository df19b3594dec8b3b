"""Sheet topology: nodes, bonds, oriented triangles and hinges as plain integer arrays.

A sheet is an :class:`ase.Atoms` (one atom per lattice node) plus a :class:`Topology`
derived once from its triangles.  The topology travels with the Atoms as a small,
JSON-encodable descriptor in ``atoms.info[INFO_KEY]`` so that a sheet read back from a
``.traj`` (or from ``ase.db`` through :mod:`ase_sheet.io`) in a fresh process can be
rebuilt with :meth:`Topology.from_atoms`:

* hexagonal sheets store ``{"lattice": "hexagonal", "side": s, "spacing": a}`` (a few
  bytes per trajectory frame; the arrays are regenerated deterministically);
* any other triangulation stores its triangles (``T x 3`` int32) and its rest lengths
  (one number if all bonds are equal, else ``B`` floats) in every frame: the price of
  an arbitrary mesh.  ASE encodes ``info`` as JSON per frame, so for long runs write
  frames at an interval (``opt.attach(traj.write, interval=...)``).

Nothing here goes into ``calc.todict()``: ASE writes that into every frame and db row.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
from ase import Atoms

from ..budget import hexagon_nodes, require_build
from .triangulation import checked_triangles, connectivity, orient

INFO_KEY = "ase_sheet"
_SQRT3 = np.sqrt(3.0)


@dataclass(frozen=True, eq=False)
class Topology:
    """Connectivity of a triangulated sheet (all arrays int64 unless noted).

    Attributes
    ----------
    n_nodes
        The number of lattice nodes N.
    triangles
        (T, 3) node indices, consistently oriented (counter-clockwise seen from +z for
        a flat sheet built here).
    bonds
        (B, 2) unique edges, ``i < j``.
    hinges
        (H, 4) ``(i, j, k, l)``: shared edge ``(i, j)``, wing ``k`` of triangle
        ``(i, j, k)`` and wing ``l`` of triangle ``(j, i, l)``; both keep the mesh's
        orientation, so flat neighbours have parallel normals.
    hinge_triangles
        (H, 2) the two triangle indices of each hinge.
    triangle_bonds
        (T, 3) bond index of sides (ab, ac, bc) of triangle (a, b, c) if the triangle
        owns that bond (each bond has exactly one owner), else -1.
    rest_lengths
        (B,) float, unstretched bond lengths (the flat lengths).
    descriptor
        What is stored in ``atoms.info`` to rebuild this topology.
    """

    n_nodes: int
    triangles: np.ndarray
    bonds: np.ndarray
    hinges: np.ndarray
    hinge_triangles: np.ndarray
    triangle_bonds: np.ndarray
    rest_lengths: np.ndarray
    descriptor: dict = field(repr=False)

    @property
    def n_bonds(self) -> int:
        return len(self.bonds)

    @property
    def n_hinges(self) -> int:
        return len(self.hinges)

    @classmethod
    def from_atoms(cls, atoms: Atoms) -> Topology:
        """Rebuild the topology from the descriptor in ``atoms.info``.

        Raises ``ValueError`` if the Atoms carry no sheet descriptor or it does not
        match the number of atoms.
        """
        desc = atoms.info.get(INFO_KEY)
        if desc is None:
            raise ValueError(
                f"these Atoms carry no sheet topology (atoms.info[{INFO_KEY!r}] is missing); "
                "build them with ase_sheet.hexagonal_sheet / sheet_from_triangles, or read "
                "ase.db rows with ase_sheet.io.read_row, which restores it"
            )
        n = _descriptor_nodes(desc)  # before building: a damaged record may name a huge one
        if n != len(atoms):
            raise ValueError(f"sheet topology has {n} nodes but the Atoms have {len(atoms)}")
        topo = topology_from_descriptor(desc)
        if topo.n_nodes != len(atoms):
            raise ValueError(
                f"sheet topology has {topo.n_nodes} nodes but the Atoms have {len(atoms)}"
            )
        return topo


_CACHE: dict[tuple, Topology] = {}


def _descriptor_nodes(desc) -> int:
    """The node count a descriptor claims, checked for form (ValueError naming what
    is wrong): a hexagon's side and spacing, a triangulation's count and triangles."""
    if not isinstance(desc, dict):
        raise ValueError(f"the sheet topology record is not a dict: {type(desc).__name__}")
    kind = desc.get("lattice")
    if kind == "hexagonal":
        side, spacing = desc.get("side"), desc.get("spacing")
        if isinstance(side, bool) or not isinstance(side, (int, np.integer)) or side < 1:
            raise ValueError(f"the hexagonal topology record's side is not a positive "
                             f"integer: {side!r}")
        if isinstance(spacing, bool) or not isinstance(spacing, (int, float, np.number)) \
                or not (np.isfinite(spacing) and spacing > 0):
            raise ValueError(f"the hexagonal topology record's spacing is not a positive "
                             f"number: {spacing!r}")
        return hexagon_nodes(int(side))
    if kind == "triangles":
        n = desc.get("n_nodes")
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 3:
            raise ValueError(f"the topology record's n_nodes is not an integer >= 3: {n!r}")
        tri = np.asarray(desc.get("triangles"))
        if tri.ndim != 2 or tri.shape[1] != 3 or tri.dtype.kind not in "iu":
            raise ValueError(f"the topology record's triangles are not (T, 3) integers "
                             f"(shape {tri.shape}, dtype {tri.dtype})")
        return int(n)
    raise ValueError(f"unknown sheet lattice descriptor {kind!r}")


def topology_from_descriptor(desc: dict) -> Topology:
    """Build (or fetch from a per-process cache) the Topology a descriptor names."""
    kind = desc.get("lattice")
    if kind == "hexagonal":
        key = ("hexagonal", int(desc["side"]), float(desc["spacing"]))
        topo = _CACHE.get(key)
        if topo is None:
            pos, tri = _hexagonal_nodes(key[1], key[2])
            topo = build_topology(pos, tri, descriptor=dict(desc))
            _CACHE[key] = topo
        return topo
    if kind == "triangles":
        tri = np.asarray(desc["triangles"], dtype=np.int64)
        n = int(desc["n_nodes"])
        rest = desc["rest_lengths"]
        return build_topology(None, tri, n_nodes=n, rest_lengths=rest, descriptor=dict(desc))
    raise ValueError(f"unknown sheet lattice descriptor {kind!r}")


def rest_positions(desc: dict) -> np.ndarray:
    """Flat rest-state positions (N, 3) of a hexagonal sheet descriptor (cached), or of
    a general sheet whose descriptor keeps them (``"flat"`` (N, 2): refined sheets)."""
    if desc.get("lattice") == "triangles" and "flat" in desc:
        flat = np.asarray(desc["flat"], dtype=float)
        out = np.zeros((len(flat), 3))
        out[:, :2] = flat
        return out
    if desc.get("lattice") != "hexagonal":
        raise ValueError("rest positions are kept for hexagonal and refined sheets only")
    key = ("flat", int(desc["side"]), float(desc["spacing"]))
    if key not in _FLAT:
        pos, _ = _hexagonal_nodes(key[1], key[2])
        pos.flags.writeable = False
        _FLAT[key] = pos
    return _FLAT[key]


_FLAT: dict[tuple, np.ndarray] = {}


def bond_indices(bonds: np.ndarray, n_nodes: int, i, j) -> np.ndarray:
    """Index into ``bonds`` (B, 2), rows ``i < j``, of the bond joining each node pair
    (i, j) (any order; arrays of one shape).  Every pair must be a bond."""
    key = bonds[:, 0] * n_nodes + bonds[:, 1]
    order = np.argsort(key)
    i, j = np.asarray(i, dtype=np.int64), np.asarray(j, dtype=np.int64)
    want = np.minimum(i, j) * n_nodes + np.maximum(i, j)
    at = order[np.minimum(np.searchsorted(key[order], want), len(key) - 1)]
    if (key[at] != want).any():
        raise ValueError("bond_indices: a node pair is not a bond")
    return at


def _hexagonal_nodes(side: int, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, 3) and triangles (T, 3) of a hexagon on a triangular lattice.

    Node (i, j) sits at i*a1 + j*a2 with a1 = (a, 0), a2 = (a/2, a*sqrt(3)/2) and
    |i|, |j|, |i + j| <= side; nodes are ordered row by row (j, then i).
    """
    require_build(hexagon_nodes(side), f"a hexagonal sheet of side {side}")
    s = side
    ij = np.array([(i, j) for j in range(-s, s + 1) for i in range(-s, s + 1)
                   if abs(i + j) <= s], dtype=np.int64)
    index = {(int(i), int(j)): n for n, (i, j) in enumerate(ij)}
    pos = np.zeros((len(ij), 3))
    pos[:, 0] = spacing * (ij[:, 0] + 0.5 * ij[:, 1])
    pos[:, 1] = spacing * (0.5 * _SQRT3) * ij[:, 1]
    pos[np.abs(pos) < 1e-12 * spacing] = 0.0
    tris = []
    for (i, j), n in index.items():
        r, u, ul = index.get((i + 1, j)), index.get((i, j + 1)), index.get((i - 1, j + 1))
        if r is not None and u is not None:
            tris.append((n, r, u))  # "up" triangle, counter-clockwise from +z
        if u is not None and ul is not None:
            tris.append((n, u, ul))  # "down" triangle with its lower vertex at n
    return pos, np.array(tris, dtype=np.int64)


def lattice_box(half_x: float, half_y: float, spacing: float = 1.0
                ) -> tuple[np.ndarray, np.ndarray]:
    """Positions (N, 3) and triangles (T, 3) of the lattice nodes with |x| <= half_x and
    |y| <= half_y (a, to 1e-9 spacings) and the triangles among them, built at the box's
    own size: the nodes, their order and the triangles are those of the same box cut
    from a :func:`hexagonal_sheet` (row by row, j then i), without the hexagon, whose
    side is the box's diagonal (a strip 400 a long took 14.5 s and 0.85 GiB so)."""
    tol = 1e-9 * spacing
    rise = 0.5 * _SQRT3
    top = int(math.floor((half_y + tol) / (spacing * rise))) + 1
    j = np.arange(-top, top + 1)
    j = j[np.abs(spacing * rise * j) <= half_y + tol]
    lo = np.ceil(-half_x / spacing - 0.5 * j).astype(np.int64) - 1  # a node either side
    hi = np.floor(half_x / spacing - 0.5 * j).astype(np.int64) + 1
    count = hi - lo + 1
    require_build(float(count.sum()), f"a lattice box of {2 * half_x:g} x {2 * half_y:g}")
    jj = np.repeat(j, count)
    ii = np.repeat(lo, count) + (np.arange(count.sum()) - np.repeat(np.cumsum(count) - count,
                                                                    count))
    pos = np.zeros((len(ii), 3))
    pos[:, 0] = spacing * (ii + 0.5 * jj)
    pos[:, 1] = spacing * rise * jj
    pos[np.abs(pos) < 1e-12 * spacing] = 0.0
    keep = (np.abs(pos[:, 0]) <= half_x + tol) & (np.abs(pos[:, 1]) <= half_y + tol)
    ii, jj, pos = ii[keep], jj[keep], pos[keep]
    # each row's nodes are one run of i: node (i, j) is first[j] + i - imin[j]
    rows, first, per_row = np.unique(jj, return_index=True, return_counts=True)
    imin = ii[first]

    def index(i, jr):
        r = np.searchsorted(rows, jr)
        ok = (r < len(rows))
        r = np.minimum(r, len(rows) - 1)
        ok &= rows[r] == jr
        k = i - imin[r]
        ok &= (k >= 0) & (k < per_row[r])
        return np.where(ok, first[r] + k, -1)

    n = np.arange(len(ii))
    r, u, ul = index(ii + 1, jj), index(ii, jj + 1), index(ii - 1, jj + 1)
    up = np.stack([n, r, u], axis=1)  # "up" triangle, counter-clockwise from +z
    down = np.stack([n, u, ul], axis=1)  # "down" triangle with its lower vertex at n
    both = np.stack([up, down], axis=1).reshape(-1, 3)  # per node: up, then down
    tri = both[(both >= 0).all(axis=1)]
    return pos, tri


def hexagonal_sheet(side: int, spacing: float = 1.0) -> Atoms:
    """A flat regular hexagon of ``side`` lattice spacings, bonds along x.

    Centre node at the origin, corners at (+-side*a, 0, 0) and
    (+-side*a/2, +-side*a*sqrt(3)/2, 0); 3*side*(side+1) + 1 nodes, with a row of
    nodes on y = 0.  Units: lengths in ``spacing`` (lattice units a = 1 by default).
    """
    if int(side) != side or side < 1:
        raise ValueError(f"side must be a positive integer, got {side!r}")
    if not (np.isfinite(spacing) and spacing > 0):
        raise ValueError(f"spacing must be a positive number, got {spacing!r}")
    desc = {"lattice": "hexagonal", "side": int(side), "spacing": float(spacing)}
    topo = topology_from_descriptor(desc)
    return _make_atoms(rest_positions(desc).copy(), topo)


def sheet_from_triangles(positions, triangles, rest_lengths=None) -> Atoms:
    """A sheet from any triangulation: positions (N, 3) and triangles (T, 3) node indices.

    Without ``rest_lengths`` the given positions are the rest state: bond rest lengths
    are their lengths here; with it (one number, or one per bond in the order of
    ``Topology.bonds``) the positions are only the start, e.g. a sheet whose rest state
    cannot lie flat (a cone, a joined wedge).  Triangles are re-oriented consistently
    (the first keeps its order).  Raises ``ValueError`` for missing nodes, degenerate or
    zero-area triangles, non-finite positions, edges shared by more than two triangles,
    or a non-orientable mesh.
    """
    pos = np.array(positions, dtype=float)
    if pos.ndim != 2 or pos.shape[1] != 3:
        raise ValueError(f"positions must have shape (N, 3), got {pos.shape}")
    topo = build_topology(pos, np.asarray(triangles), rest_lengths=rest_lengths)
    rest = topo.rest_lengths
    uniform = np.ptp(rest) <= 1e-12 * rest.mean()
    desc = {
        "lattice": "triangles",
        "n_nodes": topo.n_nodes,
        "triangles": topo.triangles.astype(np.int32),
        # a scalar when all bonds are equal: trajectories re-encode info every frame
        "rest_lengths": float(rest.mean()) if uniform else rest,
    }
    object.__setattr__(topo, "descriptor", desc)
    return _make_atoms(pos, topo)


def _make_atoms(pos: np.ndarray, topo: Topology) -> Atoms:
    # Hydrogen is arbitrary: lattice nodes have unit mass in lattice units.
    atoms = Atoms(numbers=np.ones(len(pos), dtype=int), positions=pos, pbc=False)
    atoms.set_masses(np.ones(len(pos)))
    atoms.info[INFO_KEY] = topo.descriptor
    return atoms


def build_topology(
    positions: np.ndarray | None,
    triangles: np.ndarray,
    *,
    n_nodes: int | None = None,
    rest_lengths: np.ndarray | None = None,
    descriptor: dict | None = None,
) -> Topology:
    """Derive bonds, oriented triangles and hinges from triangles (vectorised, once).

    Either ``positions`` (rest state; gives N and the rest lengths) or both ``n_nodes``
    and ``rest_lengths`` (one number for all bonds, or one per bond) must be given.
    """
    if positions is not None:
        n = len(positions)
    elif n_nodes is not None:
        n = int(n_nodes)
    else:
        raise ValueError("give positions, or n_nodes and rest_lengths")
    tri = orient(checked_triangles(triangles, n, positions), n)
    bonds, hinges, hinge_tris, tri_bonds = connectivity(tri, n)
    if rest_lengths is None:
        pos = np.asarray(positions, dtype=float)
        rest = np.linalg.norm(pos[bonds[:, 1]] - pos[bonds[:, 0]], axis=1)
    elif np.ndim(rest_lengths) == 0:
        rest = np.full(len(bonds), float(rest_lengths))
    else:
        rest = np.asarray(rest_lengths, dtype=float)
        if rest.shape != (len(bonds),):
            raise ValueError(f"rest_lengths must have shape ({len(bonds)},), got {rest.shape}")
    return Topology(n_nodes=n, triangles=tri, bonds=bonds, hinges=hinges,
                    hinge_triangles=hinge_tris, triangle_bonds=tri_bonds, rest_lengths=rest,
                    descriptor=descriptor if descriptor is not None else {})


def same_sheet(desc: dict | None, ref: dict) -> bool:
    """True when descriptor ``desc`` names the same sheet as ``ref`` (cheap: the
    hexagonal lattice by its side and spacing, a general sheet by its triangles)."""
    if desc is None:
        return False
    if desc is ref:
        return True
    if desc.get("lattice") != ref.get("lattice"):
        return False
    if desc.get("lattice") == "hexagonal":
        return desc["side"] == ref["side"] and desc["spacing"] == ref["spacing"]
    return np.array_equal(desc["triangles"], ref["triangles"])


def per_topology(cache, topo: Topology, build):
    """``build(topo)`` once per topology: kept in ``cache`` (a WeakKeyDictionary) while
    the topology lives (a study builds a calculator per point on one sheet)."""
    value = cache.get(topo)
    if value is None:
        value = cache[topo] = build(topo)
    return value
