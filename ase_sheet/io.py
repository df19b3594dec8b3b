"""Saving sheets: ase.db rows that keep the topology, and an OBJ export.

``ase.db`` stores neither ``atoms.info`` nor custom arrays, so :func:`write_row` puts the
sheet descriptor into the row's ``data`` and :func:`read_row` restores it; a
MirrorSymmetry goes into ``data`` too (:func:`~ase_sheet.constraints.portable`), so that
``ase db`` and ASE without ase_sheet read every row.
"""

from __future__ import annotations

from typing import Any

from ase import Atoms

from .constraints import PORTABLE_KEY, portable, restore
from .mesh.lattice import INFO_KEY, Topology


def write_row(db, atoms: Atoms, data: dict | None = None, **key_value_pairs: Any) -> int:
    """``db.write`` that keeps the sheet topology; returns the row id."""
    if INFO_KEY not in atoms.info:
        raise ValueError("these Atoms carry no sheet topology to store")
    data = dict(data or {})
    data[INFO_KEY] = atoms.info[INFO_KEY]
    plain = portable(atoms)
    if PORTABLE_KEY in plain.info:
        data[PORTABLE_KEY] = plain.info[PORTABLE_KEY]
    return db.write(plain, data=data, **key_value_pairs)


def read_row(row) -> Atoms:
    """Atoms (with constraints and the sheet topology) from a db row."""
    atoms = row.toatoms()
    desc = row.get("data", {}).get(INFO_KEY)
    if desc is None:
        raise ValueError(
            f"db row {row.id} has no sheet topology in its data; "
            "write rows with ase_sheet.io.write_row"
        )
    atoms.info[INFO_KEY] = desc
    return restore(atoms, row.get("data", {}).get(PORTABLE_KEY))


def write_sheet_obj(fd, atoms: Atoms) -> None:
    """Write nodes and triangles as Wavefront OBJ (1-based face indices)."""
    topo = Topology.from_atoms(atoms)
    fd.write(f"# ase_sheet: {len(atoms)} nodes, {len(topo.triangles)} triangles\n")
    for x, y, z in atoms.positions:
        fd.write(f"v {x:.10g} {y:.10g} {z:.10g}\n")
    for a, b, c in topo.triangles + 1:
        fd.write(f"f {a} {b} {c}\n")
