"""Fields on any sheet, and their export for ParaView (VTK / XDMF through meshio).

Per node (point data): stretching, bending and external energy (k a^2) and their
densities per area (k; the node's area is a third of its triangles' rest areas), and
the displacement from the rest state where the sheet has one.  Per triangle (cell
data): mean and Gaussian curvature and the principal curvatures (1/a, 1/a^2) from
:func:`~.curvature.triangle_curvatures` (NaN on the boundary).  Works from the
topology alone: any mesh, not only hexagons.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ase import Atoms

from ..lattice import Topology
from .curvature import triangle_curvatures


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
    data (N,), cell data (T,), keyed as written to VTK."""
    parts = atoms.calc.get_node_energies(atoms)
    area = node_areas(atoms)
    point = {}
    for name, e in parts.items():
        point[f"{name}_energy"] = e
        point[f"{name}_density"] = e / area
    k = triangle_curvatures(atoms)
    cell = {"mean_curvature": 0.5 * (k.k1 + k.k2), "gaussian_curvature": k.k1 * k.k2,
            "k1": k.k1, "k2": k.k2}
    return point, cell


def write_fields(path: str | Path, atoms: Atoms) -> Path:
    """Write the sheet and its fields (:func:`sheet_fields`) for ParaView; the format
    follows the suffix (``.vtu``, ``.vtk``, ``.xdmf``, any meshio writes).  Needs meshio
    (``pip install 'ase_sheet[export]'``)."""
    try:
        import meshio
    except ImportError as exc:
        raise ImportError("exporting fields needs meshio: pip install 'ase_sheet[export]'"
                          ) from exc
    point, cell = sheet_fields(atoms)
    topo = Topology.from_atoms(atoms)
    mesh = meshio.Mesh(atoms.get_positions(), [("triangle", topo.triangles)],
                       point_data=point, cell_data={k: [v] for k, v in cell.items()})
    path = Path(path)
    mesh.write(path)
    return path
