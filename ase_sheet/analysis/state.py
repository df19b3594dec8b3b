"""Loading a stored sheet state for measurement: any scene, any mesh.

Reads an Atoms or a ``.traj`` (path and frame).  The calculator is rebuilt from the
parameters stored with the state, so energies and exact constrained forces are
recomputed rather than trusted from the file.
"""

from __future__ import annotations

import json

import numpy as np
from ase import Atoms

from ..calculator import SheetCalculator
from ..constraints import restore
from ..convergence import convergence_of
from ..io import read_row
from ..mesh.lattice import INFO_KEY, Topology
from ..mesh.refinement import triangle_sides
from ..terms import PACKED_PER_NODE, check_packed
from .curvature import triangle_curvatures


class StateError(ValueError):
    """A file or frame that holds no usable sheet state (the message names it)."""


def load_state(source, frame: int = -1) -> Atoms:
    """Atoms with a live SheetCalculator (and their MirrorSymmetry restored) from an
    Atoms, a .traj path or an ``ase.db`` row written by :func:`ase_sheet.io.write_row`.

    Raises :class:`StateError` naming the file and frame for a file ASE cannot read
    (truncated, corrupted, not a trajectory), a frame that is not an ase_sheet sheet,
    or positions that are non-finite or absurd (a corrupted frame can decode to ~1e306).
    """
    if isinstance(source, Atoms):
        where = "this state"
        atoms = source.copy()
        params = source.calc.parameters if source.calc is not None else None
    elif hasattr(source, "toatoms") and hasattr(source, "calculator_parameters"):
        where = f"db row {getattr(source, 'id', '?')}"
        try:
            atoms = read_row(source)
        except ValueError as exc:
            raise StateError(f"{where}: {exc}") from exc
        params = source.get("calculator_parameters")
    else:
        import ase.io

        where = f"{source}, frame {frame}"
        try:
            atoms = ase.io.read(str(source), index=frame)
        except Exception as exc:  # ASE raises many types for a damaged file
            frames = _frames(source)
            if frames is not None and not -frames <= frame < frames:
                raise StateError(f"{source} has no frame {frame}: it holds {frames} "
                                 f"(0 to {frames - 1}, or -1 for the last)") from None
            raise StateError(
                f"cannot read {where}: {type(exc).__name__}: {exc} "
                "(truncated, corrupted or not a trajectory)"
            ) from exc
        if isinstance(atoms, list):
            raise StateError(f"{where}: one frame is needed, not a slice")
        params = atoms.calc.parameters if atoms.calc is not None else None
    try:
        restore(atoms)  # the constraints a frame keeps for ASE without ase_sheet
    except ValueError as exc:
        raise StateError(f"{where}: {exc}") from exc
    if INFO_KEY not in atoms.info:
        raise StateError(f"{where} is not an ase_sheet sheet (no '{INFO_KEY}' topology "
                         "in atoms.info)")
    if not params or not ({"J", "thickness"} & set(params)):
        raise StateError(f"{where}: no SheetCalculator parameters with this state: "
                         "cannot rebuild the energy (a text format such as extxyz keeps "
                         "positions only, and rounds them: read the state from the .traj or "
                         "store it came from, or set atoms.calc = SheetCalculator(...) "
                         "yourself)")
    pos = atoms.positions
    if not np.all(np.isfinite(pos)):
        bad = np.flatnonzero(~np.isfinite(pos).all(axis=1))
        raise StateError(f"{where}: positions are NaN or inf at nodes {bad[:10].tolist()}")
    try:
        topo = Topology.from_atoms(atoms)
    except (ValueError, KeyError, TypeError, IndexError) as exc:  # a damaged record
        raise StateError(f"{where}: its sheet topology record is damaged: {exc}") from exc
    with np.errstate(over="ignore", invalid="ignore"):
        length = np.linalg.norm(pos[topo.bonds[:, 1]] - pos[topo.bonds[:, 0]], axis=1)
    worst = float(np.max(length / topo.rest_lengths))
    if not worst < 1e6:
        raise StateError(f"{where}: a bond is {worst:.3g} times its rest length: the frame "
                         "is corrupted (or the state exploded)")
    try:
        check_packed(params, PACKED_PER_NODE * len(atoms), where)
        atoms.calc = SheetCalculator.from_parameters(params)
        atoms.calc.bind(atoms)  # calc.topology is there at once
    except (TypeError, ValueError) as exc:
        raise StateError(f"{where}: its calculator parameters are not usable: {exc}") from exc
    return atoms


def _frames(path) -> int | None:
    """How many frames the .traj at ``path`` holds (None where that cannot be told)."""
    from ase.io.trajectory import Trajectory

    try:
        with Trajectory(str(path)) as traj:
            return len(traj)
    except Exception:  # not a readable .traj: the caller says so
        return None


def to_json(result: dict) -> str:
    return json.dumps({k: v for k, v in result.items() if not k.startswith("_")}, indent=2)


def state_summary(atoms: Atoms, scene: dict | None = None) -> dict:
    """The measurements every state has, whatever its scene: convergence (fmax and net
    force against their targets), the energy and its split (k a^2), the relaxation
    record, and how many triangles curve beyond the lattice (radius of curvature below
    their own spacing: flag ``lattice_continuum`` False); JSON-ready."""
    conv = convergence_of(atoms)
    curv = triangle_curvatures(atoms)
    sides, _ = triangle_sides(atoms.calc.topology)  # bound to atoms: convergence_of ran it
    beyond = curv.beyond_lattice(sides.max(axis=1))  # each triangle's own spacing
    largest = np.nanmax(np.maximum(np.abs(curv.k1), np.abs(curv.k2))) if curv.valid.any() \
        else float("nan")
    return {
        "units": {"length": "a", "energy": "k a^2"},
        "scene": dict(scene or {}),
        "state": {
            "fmax": conv["fmax"], "net_force": conv["net_force"],
            "target_fmax": conv["target_fmax"], "target_net": conv["target_net"],
            "energy": float(atoms.get_potential_energy()),
            "energy_split": atoms.calc.get_energy_split(atoms),
            "relaxation": atoms.info.get("relaxation"),
        },
        "curvature": {"max_abs": float(largest), "beyond_lattice": int(beyond.sum())},
        "flags": {"converged": conv["converged"], "converged_note": conv["note"],
                  "lattice_continuum": bool(not beyond.any())},
    }
