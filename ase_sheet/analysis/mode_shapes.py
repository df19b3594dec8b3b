"""The mode shapes of a verdict (:func:`ase_sheet.modes.lowest_modes`) as files: a
``.traj`` of the state displaced along each mode, for ASE's GUI or any reader, and a
VTK/XDMF file of the state with one displacement field per mode, for ParaView."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from ase import Atoms

from ..constraints import portable
from ..mesh.lattice import Topology
from ..outputs import check_output, replacing
from .fields import EXPORT_SUFFIXES, write_mesh

#: How far a ``.traj`` frame moves the state along its mode: the largest node by this (a).
AMPLITUDE = 0.5


def write_mode_shapes(path, atoms: Atoms, verdict, overwrite: bool = False) -> Path:
    """Write ``verdict.modes`` ((m, N, 3), unit norm) of the state ``atoms``: a
    ``.traj`` (frame 0 the state, frame i + 1 the state moved along mode i so that its
    largest node moves :data:`AMPLITUDE` a; ``info["eigenvalue"]`` in k) or a VTK/XDMF
    file (point data ``mode_i``, ``info``-free; needs meshio).  Through a temporary
    file; an existing file is refused unless ``overwrite``."""
    modes = getattr(verdict, "modes", None)
    if modes is None or len(modes) == 0:
        raise ValueError("this verdict holds no mode shapes")
    suffix = Path(path).suffix.lower()
    path = check_output(path, overwrite, suffixes=(".traj", *EXPORT_SUFFIXES))
    if suffix == ".traj":
        from ase.io.trajectory import Trajectory

        with replacing(path, overwrite) as tmp, Trajectory(str(tmp), "w") as traj:
            frame = atoms.copy()
            frame.calc = None
            traj.write(portable(frame))
            for i, (mode, value) in enumerate(zip(modes, verdict.lowest, strict=False)):
                frame = atoms.copy()
                frame.calc = None
                frame.positions = atoms.positions + AMPLITUDE * mode / np.abs(mode).max()
                frame.info.update(mode=i, eigenvalue=float(value))
                traj.write(portable(frame))
        return tmp.written
    import meshio

    topo = Topology.from_atoms(atoms)
    point = {f"mode_{i}": np.asarray(m) for i, m in enumerate(modes)}
    mesh = meshio.Mesh(atoms.get_positions(), [("triangle", topo.triangles)],
                       point_data=point)
    return write_mesh(path, mesh, overwrite)
