"""A series of crescent scenes relaxed by continuation and stored as it goes.

Each point starts from its neighbour's relaxed state (same side, new h / S / A), which
is what makes a sweep cheap: Newton needs a handful of iterations per point instead
of the hundreds of a cold start.  Points already in the store are skipped (their
states still seed the next point), so an interrupted series resumes.
"""

from __future__ import annotations

import sys
import time
import warnings
from dataclasses import dataclass, field

from ase import Atoms


@dataclass
class Series:
    """A named list of points (dicts with thickness, separation, amplitude) on one side."""

    name: str
    side: int
    points: list = field(default_factory=list)
    fmax: float = 1e-9
    analysis: dict = field(default_factory=dict)  # options for analyze()


def _scene(side: int, point: dict, previous: Atoms | None) -> Atoms:
    from ..scenes import crescent

    atoms = crescent(
        side=side,
        thickness=point["thickness"],
        separation=point["separation"],
        amplitude=point["amplitude"],
    )
    if previous is not None:
        atoms.positions = previous.positions  # continuation
    return atoms


def run_series(series: Series, store, log=sys.stdout, quiet: bool = True) -> list[int]:
    """Relax, measure and store every point not yet stored; returns the row ids."""
    from ..analysis.report import analyze
    from ..relaxation import ConvergenceWarning, relax

    ids = []
    previous = None
    t0 = time.perf_counter()
    for i, point in enumerate(series.points):
        row = store.find(series.name, i)
        if row is not None:
            previous = store.atoms(row)
            ids.append(row.id)
            if log:
                log.write(f"[{series.name}] {i + 1}/{len(series.points)} stored already\n")
            continue
        atoms = _scene(series.side, point, previous)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)  # recorded in the row
            result = relax(atoms, fmax=series.fmax, quiet=quiet)
        measurements = analyze(atoms, **series.analysis)
        ids.append(store.save(atoms, series.name, i, measurements, result.todict()))
        previous = atoms
        if log:
            done = i + 1
            el = time.perf_counter() - t0
            b = measurements.get("beta", {}).get("beta", float("nan"))
            log.write(
                f"[{series.name}] {done}/{len(series.points)} h={point['thickness']:g} "
                f"S={point['separation']:g} A={point['amplitude']:.4g}: beta {b:.4f}, "
                f"{'converged' if result.converged else 'NOT converged'}, "
                f"{result.wall_time:.1f} s (elapsed {el:.0f} s)\n"
            )
            log.flush()
    return ids
