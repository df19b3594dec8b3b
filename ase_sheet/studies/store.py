"""The results store: one ase.db row per relaxed state, so a study resumes.

Rows carry the atoms (with their MirrorSymmetry constraint and, in ``data``, the sheet
topology), key-value pairs for ``ase db study.db`` listings (series, index, side,
thickness, separation, amplitude, beta, width, Rc1..3, energies, converged, method,
wall time, code version) and the full measurement dict in ``data``.  Any database
ASE supports works (a SQLite path by default, or a server URL).
"""

from __future__ import annotations

from typing import Any

from ase import Atoms

from .. import __version__
from ..calculator import SheetCalculator
from ..io import read_row, write_row


class StudyStore:
    """An ase.db connection keyed by (series, index)."""

    def __init__(self, url: str = "study.db"):
        from ase.db import connect

        self.url = str(url)
        # No ASE lock file for SQLite, which locks the database itself (ASE waits up to
        # 20 s for it): ASE's lock file outlives a writer that is killed (SIGKILL of a
        # study mid-write) and then blocks every later run forever.  A JSON store has
        # no locking of its own and keeps ASE's.
        sqlite = self.url.endswith(".db") and "://" not in self.url
        self.db = connect(self.url, use_lock_file=not sqlite)

    def find(self, series: str, index: int):
        """The stored row of a point, or None."""
        rows = list(self.db.select(series=series, index=int(index)))
        if len(rows) > 1:
            raise RuntimeError(f"{self.url}: point {series}#{index} is stored {len(rows)} times")
        return rows[0] if rows else None

    def rows(self, series: str | None = None) -> list:
        sel = {} if series is None else {"series": series}
        return sorted(self.db.select(**sel), key=lambda r: (r.series, r.index))

    def save(
        self,
        atoms: Atoms,
        series: str,
        index: int,
        measurements: dict,
        relax: dict,
        amplitude_search: list | None = None,
        mode: str = "rule",
    ) -> int:
        """Store a relaxed point (refuses a duplicate: a point is computed once).
        ``amplitude_search``: the find_amplitude trials of a fixed-beta point."""
        if self.find(series, index) is not None:
            raise RuntimeError(f"{self.url}: point {series}#{index} is already stored")
        scene = atoms.info["crescent"]
        kvp: dict[str, Any] = {
            "series": series,
            "index": int(index),
            "mode": mode,
            "side": int(scene["side"]),
            "thickness": float(scene["thickness"]),
            "separation": float(scene["separation"]),
            "amplitude": float(scene["amplitude"]),
            "energy_total": float(relax["energy"]),
            "converged": bool(relax["converged"]),
            "method": relax["method"],
            "wall_time": float(relax["wall_time"]),
            "fmax_reached": float(relax["fmax"]),
            "code_version": __version__,
            "crescent": bool(measurements["flags"]["crescent_found"]),
        }
        for k, v in measurements["state"]["energy_split"].items():
            kvp[f"E_{k}"] = float(v)
        if "beta" in measurements:
            kvp["beta"] = float(measurements["beta"]["beta"])
            kvp["width"] = float(measurements["width"]["width"])
            for j, v in enumerate(measurements["crescent_radius"].values()):
                kvp[f"Rc{j + 1}"] = float(v)
        clean = {k: v for k, v in measurements.items() if not k.startswith("_")}
        data = {"measurements": clean, "relax": relax, "amplitude_search": amplitude_search or []}
        return write_row(self.db, atoms, data=data, **kvp)

    def atoms(self, row) -> Atoms:
        """The stored state with its calculator rebuilt (ready to continue from)."""
        atoms = read_row(row)
        atoms.calc = SheetCalculator.from_parameters(row.calculator_parameters)
        atoms.info["crescent"] = dict(row.data["measurements"]["scene"])
        atoms.info["relaxation"] = dict(row.data["relax"])
        return atoms
