"""The results store: one ase.db row per relaxed state, so a study resumes.

Rows carry the atoms (with their constraints and, in ``data``, the sheet topology and
the scene record), key-value pairs for ``ase db study.db`` listings (series, index,
scene, its numeric parameters, what the scene's ``record`` adds (the crescent: beta,
width, Rc1..3), energies, converged, method, wall time, code version) and the full
measurement dict in ``data``.  A store is an SQLite file (the default) or a PostgreSQL
server (:mod:`.server`: safe for a study's concurrent writers).
"""

from __future__ import annotations

import math
import sqlite3
from pathlib import Path
from typing import Any

import numpy as np
from ase import Atoms

from .. import __version__
from ..calculator import SheetCalculator
from ..compat import row_scene, row_search
from ..io import read_row, write_row
from ..scenes import scene_class, scene_of
from ..terms import PACKED_PER_NODE, check_packed
from .server import ServerStoreError, check_server, connect_server

#: The metadata key of the study a store belongs to (:meth:`StudyStore.claim`).
LABEL = "ase_sheet_study"

#: Seconds a store's first read waits for another process's lock before it is refused.
LOCK_WAIT = 5.0


class StoreError(ValueError):
    """A store that cannot be used here (missing, not a database, locked, another
    study's); the message names it."""


def check_store(url: str, create: bool = True, folder=None) -> None:
    """Refuse a store before ASE touches it (:class:`StoreError`): a local path in a
    missing folder (``folder``: one that will be made first, accepted), a directory,
    a suffix other than .db (ASE's JSON database has no locking), a file that is not
    SQLite or not an ase.db store, a lock held elsewhere; a missing store unless
    ``create``; a server that is not PostgreSQL or does not answer."""
    if "://" in url:
        try:
            check_server(url).close()
        except ServerStoreError as exc:
            raise StoreError(str(exc)) from None
        return
    path = Path(url)
    if path.suffix == ".json":  # ASE's JSON database: rewritten whole by every writer
        raise StoreError(f"{url}: a study store is an SQLite file (.db) or a server URL; "
                         "ASE's JSON database has no locking for a study's workers, "
                         "which write at once")
    if path.suffix != ".db":
        raise StoreError(f"{url}: a store is an ase.db file ending in .db (SQLite), or a "
                         "server URL")
    if path.is_dir():
        raise StoreError(f"{url} is a directory, not a store")
    if not path.exists():
        if not create:
            raise StoreError(f"no such store: {url}")
        made = folder is not None and path.parent.resolve() == Path(folder).resolve()
        if not path.parent.is_dir() and not made:
            raise StoreError(f"{url}: its folder {path.parent} does not exist")
        return
    if path.stat().st_size == 0:
        if not create:  # ASE would make it a store: a reader must not write
            raise StoreError(f"{url} is an empty file, not a store")
        return
    if path.suffix == ".db":
        with open(path, "rb") as fd:
            if fd.read(16) != b"SQLite format 3\x00":
                raise StoreError(f"{url} is not an SQLite database (an ase.db store)")
        try:  # ASE would wait 20 s for a lock and then raise: ask once, shortly
            con = sqlite3.connect(path.resolve().as_uri() + "?mode=ro", uri=True,
                                  timeout=LOCK_WAIT)
            try:
                tables = {r[0] for r in con.execute(
                    "SELECT name FROM sqlite_master WHERE type = 'table'")}
            finally:
                con.close()
            if tables and "systems" not in tables:  # ASE would add its tables to it
                raise StoreError(f"{url} is an SQLite database but not an ase.db store "
                                 f"(tables {sorted(tables)[:5]}): it is left untouched")
        except sqlite3.OperationalError as exc:
            raise StoreError(f"{url} cannot be read ({exc}): another process holds it "
                             "(a study still running on it?)") from None
        except sqlite3.DatabaseError as exc:
            raise StoreError(f"{url} is not a usable SQLite database ({exc})") from None


def check_row(row, url: str = "the store"):
    """``row`` if it is a usable stored state: finite positions and stored energies;
    else :class:`StoreError` naming it and how to have it recomputed.  A damaged row is
    never read as a finished (or converged) point."""
    point = f"{row.get('series', '?')}#{row.get('index', '?')}"
    bad = []
    for key in ("energy_total", "energy"):  # the study's and the calculator's, if stored
        value = row.get(key)
        if value is not None and not (isinstance(value, (int, float)) and math.isfinite(value)):
            bad.append(f"{key} {value!r}")
    if not np.all(np.isfinite(row.positions)):
        bad.append("non-finite positions")
    if bad:
        raise StoreError(f"{url}: row {row.id} (point {point}) holds {' and '.join(bad)}: "
                         f"the row is damaged; delete it (ase db {url} id={row.id} "
                         "--delete) and the study recomputes it")
    return row


class StudyStore:
    """An ase.db connection keyed by (series, index).  ``create``: a local store that
    does not exist yet is made (else :class:`StoreError`)."""

    def __init__(self, url: str = "study.db", create: bool = True):
        from ase.db import connect

        self.url = str(url)
        if "://" in self.url:  # connect_server checks the server itself: one connection
            try:
                self.db = connect_server(self.url)
            except ServerStoreError as exc:
                raise StoreError(str(exc)) from None
        else:
            check_store(self.url, create)
            # No ASE lock file: SQLite locks the database itself (ASE waits up to 20 s
            # for it), and ASE's lock file outlives a writer that is killed (SIGKILL of a
            # study mid-write) and then blocks every later run forever.
            self.db = connect(self.url, use_lock_file=False)

    def label(self) -> dict | None:
        """The study this store belongs to (:meth:`claim`), or None if unmarked."""
        return self.db.metadata.get(LABEL)

    def claim(self, label: dict) -> None:
        """Mark the store as the study ``label`` describes (JSON-ready: its name and
        what makes two runs the same study), or refuse (:class:`StoreError`) if it is
        marked as another's."""
        theirs = self.label()
        if theirs is None:
            self.db.metadata = {**self.db.metadata, LABEL: dict(label)}
        elif theirs != label:
            raise StoreError(f"{self.url} belongs to the study {theirs}, not {label}: "
                             "use a new store (--db or --out) for this one")

    def find(self, series: str, index: int):
        """The stored row of a point, or None (:func:`check_row`: a damaged row is
        refused)."""
        rows = list(self.db.select(series=series, index=int(index)))
        if len(rows) > 1:
            raise RuntimeError(f"{self.url}: point {series}#{index} is stored {len(rows)} times")
        return check_row(rows[0], self.url) if rows else None

    def rows(self, series: str | None = None, checked: bool = True) -> list:
        """The stored rows (of one series), sorted by (series, index); each one passes
        :func:`check_row` unless ``checked`` is False (a comparison reads them as
        they are)."""
        sel = {} if series is None else {"series": series}
        rows = sorted(self.db.select(**sel), key=lambda r: (r.series, r.index))
        return [check_row(r, self.url) for r in rows] if checked else rows

    def save(
        self,
        atoms: Atoms,
        series: str,
        index: int,
        measurements: dict,
        relax: dict,
        search: list | None = None,
        mode: str = "rule",
    ) -> int:
        """Store a relaxed point (refuses a duplicate: a point is computed once).
        ``search``: the trials of a held quantity (:func:`~ase_sheet.scenes.hold`)."""
        if self.find(series, index) is not None:
            raise RuntimeError(f"{self.url}: point {series}#{index} is already stored")
        scene = scene_of(atoms)
        kvp: dict[str, Any] = {
            "series": series,
            "index": int(index),
            "mode": mode,
            "scene": scene.name,
        }
        # the scene's numeric parameters, for listings (``ase db study.db side=60``)
        for k, v in scene.todict().items():
            if isinstance(v, (int, float)) and not isinstance(v, bool) and k not in kvp:
                kvp[k] = int(v) if isinstance(v, int) else float(v)
        kvp.update({
            "energy_total": float(relax["energy"]),
            "converged": bool(relax["converged"]),
            "method": relax["method"],
            "wall_time": float(relax["wall_time"]),
            "fmax_reached": float(relax["fmax"]),
            "code_version": __version__,
        })
        verdict = relax.get("verdict")
        if verdict:  # what the state is: a minimum, a saddle, undetermined
            kvp["verdict"] = verdict["kind"]
            if verdict["lowest"]:
                kvp["lowest_eigenvalue"] = float(verdict["lowest"][0])
        kvp.update(scene.record(measurements))
        clean = {k: v for k, v in measurements.items() if not k.startswith("_")}
        rec = atoms.info["scene"]
        data = {"measurements": clean, "relax": relax, "search": search or [],
                "scene": {**rec, "parameters": scene.todict()}}
        return write_row(self.db, atoms, data=data, **kvp)

    @staticmethod
    def parameters(row) -> dict:
        """The scene parameters of a stored state."""
        return row_scene(row)["parameters"]

    @staticmethod
    def search(row) -> list[dict]:
        """The held quantity's trials of a stored point ([] if none)."""
        return row_search(row)

    def atoms(self, row) -> Atoms:
        """The stored state with its calculator and scene record rebuilt (ready to
        continue from)."""
        atoms = read_row(row)
        check_packed(row.calculator_parameters, PACKED_PER_NODE * len(atoms),
                     f"{self.url}: row {row.id}")
        atoms.calc = SheetCalculator.from_parameters(row.calculator_parameters)
        rec = row_scene(row)
        cls = scene_class(rec["name"], rec["module"])
        cls.from_dict(rec["parameters"]).write_info(atoms)
        atoms.info["relaxation"] = dict(row.data["relax"])
        return atoms


class StoreSnapshot:
    """Every row of a store read in one query, with the :class:`StudyStore` lookups
    (``rows``, ``find``, ``atoms``) answered from memory: a report reads the store once
    instead of once per series, point and figure."""

    def __init__(self, store: StudyStore):
        self.url = store.url
        self._store = store
        self._rows = store.rows()
        self._by_key = {(r.series, r.index): r for r in self._rows}

    def rows(self, series: str | None = None) -> list:
        return [r for r in self._rows if series is None or r.series == series]

    def find(self, series: str, index: int):
        return self._by_key.get((series, int(index)))

    def atoms(self, row) -> Atoms:
        return self._store.atoms(row)
