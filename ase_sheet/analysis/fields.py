"""Fields on any sheet, their sums in bands, profiles along a line, and their export
for ParaView (VTK / XDMF through meshio).

Per node (point data): stretching, bending and external energy (k a^2) and their
densities per area (k; the node's area is a third of its triangles' rest areas), and
the displacement from the flat rest state where the sheet keeps it (hexagonal and
refined sheets).  Per triangle (cell data): mean and Gaussian curvature and the
principal curvatures (1/a, 1/a^2) from :func:`~.curvature.triangle_curvatures` (NaN on
the boundary), the strain, stress (force per rest length, k) and bending
moments (k a) of :func:`~.strain.triangle_fields`.  Works from the topology alone: any
mesh, not only hexagons.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ase import Atoms

from ..mesh.lattice import Topology, rest_positions
from ..outputs import check_output, replacing
from .curvature import triangle_curvatures
from .strain import triangle_fields


def node_areas(atoms: Atoms) -> np.ndarray:
    """(N,) a third of the rest area of each node's triangles (a^2): rest lengths, by
    Heron's formula, so a stretched state keeps its reference areas."""
    topo = Topology.from_atoms(atoms)
    n = topo.n_nodes
    rest = np.broadcast_to(topo.rest_lengths, (topo.n_bonds,))
    code = topo.bonds[:, 0] * n + topo.bonds[:, 1]  # bonds are (i < j)
    order = np.argsort(code)
    tri = topo.triangles
    sides = np.empty((len(tri), 3))
    for s_, (p, q) in enumerate(((0, 1), (0, 2), (1, 2))):
        lo, hi = np.minimum(tri[:, p], tri[:, q]), np.maximum(tri[:, p], tri[:, q])
        sides[:, s_] = rest[order[np.searchsorted(code[order], lo * n + hi)]]
    s = sides.sum(axis=1) / 2
    area = np.sqrt(np.maximum(s * (s - sides[:, 0]) * (s - sides[:, 1]) * (s - sides[:, 2]),
                              0.0))
    out = np.zeros(len(atoms))
    np.add.at(out, tri.ravel(), np.repeat(area / 3, 3))
    return out


def sheet_fields(atoms: Atoms) -> tuple[dict, dict]:
    """(point data, cell data) of a sheet with a SheetCalculator: dicts of arrays, point
    data (N,) (energies, densities, and the displacement (N, 3) from the flat rest state
    where the sheet keeps it), cell data (T,) (curvatures; strain, stress and bending
    moments: their components in the rest frame, principal values largest first, the
    largest stress's direction: :mod:`.strain`), keyed as written to VTK."""
    parts = atoms.calc.get_node_energies(atoms)
    area = node_areas(atoms)
    point = {}
    for name, e in parts.items():
        point[f"{name}_energy"] = e
        point[f"{name}_density"] = e / area
    desc = atoms.info.get("ase_sheet", {})
    try:  # from the flat rest state, where the sheet keeps it
        point["displacement"] = atoms.positions - rest_positions(desc)
    except ValueError:
        pass
    k = triangle_curvatures(atoms)
    cell = {"mean_curvature": 0.5 * (k.k1 + k.k2), "gaussian_curvature": k.k1 * k.k2,
            "k1": k.k1, "k2": k.k2}
    try:
        f = triangle_fields(atoms)
    except ValueError:  # k or J per bond or hinge: no one continuum to take stress from
        return point, cell
    for name, t in (("strain", f.strain), ("stress", f.stress), ("moment", f.moments)):
        cell[f"{name}_xx"], cell[f"{name}_yy"], cell[f"{name}_xy"] = (
            t[:, 0, 0], t[:, 1, 1], t[:, 0, 1])
    for name, v in (("strain", f.strain_principal), ("stress", f.stress_principal),
                    ("moment", f.moment_principal)):
        cell[f"{name}_1"], cell[f"{name}_2"] = v[:, 1], v[:, 0]  # largest first
    cell["stress_angle"] = f.stress_angle
    return point, cell


#: Formats the export writes: those that keep point and cell data (meshio's readers
#: for VTK and XDMF; XDMF inline, so that the file is one file).
EXPORT_SUFFIXES = (".vtu", ".vtk", ".xdmf", ".xmf")


def write_fields(path: str | Path, atoms: Atoms, overwrite: bool = False) -> Path:
    """Write the sheet and its fields (:func:`sheet_fields`) for ParaView; the format
    follows the suffix (:data:`EXPORT_SUFFIXES`).  Written through a temporary file; an
    existing file is refused (:class:`~ase_sheet.outputs.OutputError`) unless
    ``overwrite``.  Needs meshio (``pip install 'ase_sheet[export]'``)."""
    path = check_output(path, overwrite, suffixes=EXPORT_SUFFIXES)
    try:
        import meshio
    except ImportError as exc:
        raise ImportError("exporting fields needs meshio: pip install 'ase_sheet[export]'"
                          ) from exc
    point, cell = sheet_fields(atoms)
    topo = Topology.from_atoms(atoms)
    mesh = meshio.Mesh(atoms.get_positions(), [("triangle", topo.triangles)],
                       point_data=point, cell_data={k: [v] for k, v in cell.items()})
    return write_mesh(path, mesh, overwrite)


def write_mesh(path: Path, mesh, overwrite: bool = True) -> Path:
    """``mesh.write(path)`` (a meshio Mesh) through a temporary file; XDMF inline, so
    that the file is one file (its HDF5 companion would be named after the temporary
    file)."""
    options = {"data_format": "XML"} if path.suffix.lower() in (".xdmf", ".xmf") else {}
    with replacing(path, overwrite) as tmp:
        mesh.write(tmp, **options)
    return tmp.written


def band_energies(atoms: Atoms, coordinate: np.ndarray, edges: np.ndarray) -> dict:
    """Per-node energies summed in bands of a per-node ``coordinate`` (N,) (a distance
    from a ridge, a radius, ...): ``edges`` (B + 1,) increasing; returns
    {"stretching", "bending", "potential"} each (B,) in energy units, plus "nodes" (B,)
    counts.  Nodes outside the edges are left out."""
    coordinate = np.asarray(coordinate, dtype=float)
    edges = np.asarray(edges, dtype=float)
    if coordinate.shape != (len(atoms),):
        raise ValueError(f"coordinate must have shape ({len(atoms)},), got {coordinate.shape}")
    if edges.ndim != 1 or len(edges) < 2 or np.any(np.diff(edges) <= 0):
        raise ValueError("edges must be an increasing 1-d array of at least two values")
    parts = atoms.calc.get_node_energies(atoms)
    band = np.searchsorted(edges, coordinate, side="right") - 1
    inside = (band >= 0) & (band < len(edges) - 1) | (coordinate == edges[-1])
    band = np.minimum(band, len(edges) - 2)
    out = {k: np.bincount(band[inside], weights=v[inside], minlength=len(edges) - 1)
           for k, v in parts.items()}
    out["nodes"] = np.bincount(band[inside], minlength=len(edges) - 1)
    return out


def line_profile(atoms: Atoms, values: np.ndarray, start, end, width: float = 0.5):
    """``values`` (N,) at the nodes within ``width`` (a) of the segment start -> end in
    the sheet's xy plane, as (s, values) sorted by the distance s (a) along the segment
    from ``start``.  Positions are the current ones, projected on xy."""
    values = np.asarray(values)
    p0, p1 = np.asarray(start, float)[:2], np.asarray(end, float)[:2]
    d = p1 - p0
    length = float(np.linalg.norm(d))
    if length == 0 or not width > 0:
        raise ValueError("the segment needs two distinct ends and a width > 0")
    t = d / length
    rel = atoms.positions[:, :2] - p0
    s = rel @ t
    off = np.abs(rel @ np.array([-t[1], t[0]]))
    near = (off <= width) & (s >= 0) & (s <= length)
    order = np.argsort(s[near])
    return s[near][order], values[near][order]


def peak_position(x: np.ndarray, y: np.ndarray) -> float:
    """Where a profile sampled at three points (x ascending, any spacing) peaks: x of
    the vertex of the parabola through them, the middle x where they do not curve
    downwards."""
    (x0, x1, x2), (y0, y1, y2) = x, y
    num = (x1 - x0) ** 2 * (y1 - y2) - (x1 - x2) ** 2 * (y1 - y0)
    den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0)
    if not den > 0:  # (y1 - y2)/(x2 - x1) + (y1 - y0)/(x1 - x0) > 0: a maximum
        return float(x1)
    return float(x1 - 0.5 * num / den)
