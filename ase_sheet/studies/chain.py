"""Running a series: each point relaxed by continuation from its neighbour, stored as
it goes.

Each point starts from its neighbour's relaxed state (same scene, new parameters),
which is what makes a sweep cheap: Newton needs a handful of iterations per point
instead of the hundreds of a cold start.  Once the parent has a relaxed neighbour on
its far side, the start is the secant predictor x_p + r (x_p - x_q) (r: ratio of the
parameter steps in log), which roughly halves the Newton iterations (measured on the
crescent at side 60: 21 -> 10 for an h step, 28 -> 11 for an S step).  A series
starts from a stored seed state (another series' point) or, without one, from a cold
start; the chain runs outward from the point nearest the seed
(:func:`~.series.run_order`).  A step that fails (not converged, or the scene's check
fails: the sheet left its supports or its branch) is retried without the predictor,
then split in two with the midpoint relaxed first (geometric midpoints for the scene's
``log_parameters``).  Points already stored are skipped (their states still seed the
next point), so an interrupted series resumes.
"""

from __future__ import annotations

import math
import sys
import time
import warnings

import numpy as np
from ase import Atoms

from ..compat import row_scene
from ..relaxation import ConvergenceWarning, relax
from ..scenes import scene_class, scene_of
from ..scenes.continuation import continued
from ..scenes.multilevel import cold_relax
from ..scenes.target import hold, secant_slope
from .series import Hold, Series, coordinates, run_order


def _params(atoms: Atoms) -> dict:
    return scene_of(atoms).todict()


def _relax(atoms: Atoms, fmax: float, options: dict, certify: bool = True):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # recorded in the row
        result = relax(atoms, fmax=fmax, log=None, certify=certify)
    return result, scene_of(atoms).check(atoms, **options)


def advance(
    previous: Atoms,
    target: dict,
    fmax: float,
    start: np.ndarray | None = None,
    depth: int = 4,
    log=None,
    options: dict | None = None,
    certify: bool = True,
) -> tuple[Atoms, dict]:
    """Relax ``previous``'s scene moved to the parameters ``target``, starting from
    ``start`` positions (default: ``previous``'s).  A failed step (not converged, or
    the scene's check fails; ``options`` go to the check) is retried from
    ``previous``, then split at its midpoint, up to ``depth`` times.  Returns the new
    atoms and the relax record (``substeps``: relaxations used; ``failure`` if it
    failed).  ``certify``: give the state reached its verdict (off where a search
    relaxes it again: :func:`_solve`)."""
    t0 = time.perf_counter()
    options = dict(options or {})
    subs = 0
    scene0 = scene_of(previous)
    scene1 = scene0.replace(**{k: float(v) for k, v in target.items()})
    for pos in ([start] if start is not None else []) + [previous.positions]:
        atoms = continued(scene1, previous, pos)
        result, check = _relax(atoms, fmax, options, certify)
        subs += 1
        if result.converged and check.ok:
            rec = dict(result.todict(), substeps=subs, wall_time=time.perf_counter() - t0)
            rec["predictor"] = pos is start
            return atoms, rec
    why = result.message if check.ok else check.message
    if depth == 0:
        rec = dict(result.todict(), substeps=subs, failure=why)
        return atoms, rec
    a = scene0.todict()
    logs = scene0.log_parameters
    mid = {k: (math.sqrt(a[k] * v) if k in logs else 0.5 * (a[k] + v))
           for k, v in target.items()}
    if log:
        log.write(f"  step failed ({why}); splitting at "
                  + " ".join(f"{k}={v:.4g}" for k, v in mid.items()) + "\n")
    half, r1 = advance(previous, mid, fmax, depth=depth - 1, log=log, options=options,
                       certify=False)  # a midpoint is a start, not a result
    if "failure" in r1:
        return half, r1
    atoms, r2 = advance(half, target, fmax, depth=depth - 1, log=log, options=options,
                        certify=certify)
    r2["substeps"] += subs + r1["substeps"]
    r2["wall_time"] = time.perf_counter() - t0
    return atoms, r2


def _cold(series: Series, target: dict) -> tuple[Atoms, dict]:
    """A cold start (:func:`~ase_sheet.scenes.multilevel.cold_relax`: from the scene's
    coarser levels where it offers them, else, or when the state reached that way fails
    the scene's check, from its default start)."""
    t0 = time.perf_counter()
    scene = scene_class(series.scene).create(**series.fixed, **target)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # recorded in the row
        atoms, result, check, coarse, _ = cold_relax(
            scene, fmax=series.fmax, log=None, check_options=series.analysis)
    rec = dict(result.todict(), substeps=1, wall_time=time.perf_counter() - t0,
               coarse_levels=coarse)
    if not (result.converged and (check.ok or check.branch)):
        rec["failure"] = result.message if check.ok or check.branch else check.message
    return atoms, rec


def _solve(series: Series, atoms: Atoms, slope: float | None) -> tuple[dict, list[dict]]:
    """Hold the series' quantity in place, from a relaxed state of the same point."""
    t0 = time.perf_counter()
    h = _held(series)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        tol = h.tol if h.tol is not None else scene_class(series.scene).targets[h.quantity].tol
        _, history = hold(atoms, h.quantity, h.value, tol, fmax=series.fmax,
                          slope=slope, options=series.analysis)
    result, check = _relax(atoms, series.fmax, series.analysis)  # already there
    rec = dict(result.todict(), wall_time=time.perf_counter() - t0, substeps=len(history))
    if not check.ok:
        rec["failure"] = check.message
    return rec, history


def _slope(series: Series, history: list[dict]) -> float | None:
    quantity = _held(series).quantity
    return secant_slope(history, quantity, scene_class(series.scene).targets[quantity])


def _held(series: Series) -> Hold:
    """The series' held quantity (ValueError for a series that holds none)."""
    held = series.held
    if held is None:
        raise ValueError(f"series {series.name!r} holds no quantity")
    return held


def _extrapolate(series, i: int, j: int, k: int):
    """Step ratio for predicting point i from points j (neighbour) and k (next one)."""
    ci, cj, ck = (coordinates(series, series.points[n]) for n in (i, j, k))
    d1, d0 = ci - cj, cj - ck
    return float(d1 @ d0 / (d0 @ d0)) if d0 @ d0 > 0 else 0.0


def run_series(series: Series, store, log=sys.stdout) -> list[int]:
    """Relax, measure and store every point not yet stored; returns the row ids in
    point order.  Raises RuntimeError if a point cannot be reached (the points before
    it stay stored)."""
    chain = _Chain(series, store, log)
    order = run_order(series, chain.seed_point)
    ids: dict[int, int] = {}
    for n_done, (i, parent) in enumerate(order, start=1):
        row = store.find(series.name, i)
        if row is not None:
            ids[i] = chain.resume(i, row)
            if log:
                log.write(f"[{series.name}] point {i} stored already ({n_done}/{len(order)})\n")
            continue
        ids[i] = chain.step(i, parent, n_done, len(order))
    return [ids[i] for i in range(len(series.points))]


class _Chain:
    """One series' run: the states reached, the derived parameter's reference value and
    the held quantity's last secant slope."""

    def __init__(self, series: Series, store, log):
        self.series, self.store, self.log = series, store, log
        self.seed_atoms = self.seed_point = None
        seed_history: list[dict] = []
        if series.seed is not None:
            row = store.find(*series.seed)
            if row is None:
                raise RuntimeError(f"series {series.name!r}: seed {series.seed} is not stored")
            self.seed_atoms = store.atoms(row)
            self.seed_point = _params(self.seed_atoms)
            seed_history = store.search(row)
        self.t0 = time.perf_counter()
        self.states: dict[int, Atoms] = {}
        d = series.derived
        ref = series.reference_value
        if ref == "seed":
            if self.seed_point is None or d is None:
                raise ValueError(f"series {series.name!r}: its rule starts from the seed's "
                                 "value and it has no seed")
            ref = self.seed_point[d]
        self.ref_value: float | None = None if ref is None else float(ref)
        # the held quantity's d transform / d log(parameter): the seed's last search
        self.slope = _slope(series, seed_history) if series.held else None

    def resume(self, i: int, row) -> int:
        """A stored point: its state seeds the next, checked to be this series' own."""
        series, d = self.series, self.series.derived
        self.states[i] = self.store.atoms(row)
        if self.ref_value is None and d is not None and i == series.reference_index():
            self.ref_value = float(self.store.parameters(row)[d])
        _check_stored(series, row, series.points[i], self.ref_value)
        return row.id

    def step(self, i: int, parent: int | None, n_done: int, total: int) -> int:
        """Reach point ``i`` from ``parent`` (None: the seed or a cold start), store it."""
        series, log = self.series, self.log
        point = series.points[i]
        prev = self.states[parent] if parent is not None else self.seed_atoms
        if log:
            src = f"point {parent}" if parent is not None else (
                f"seed {series.seed[0]}#{series.seed[1]}" if series.seed else "a cold start")
            log.write(f"[{series.name}] point {i} ({_fmt(point)}) from {src} ...\n")
            log.flush()
        atoms, rec, history = self._reach(i, parent, prev)
        if "failure" in rec:
            raise RuntimeError(
                f"series {series.name!r}: point {i} {point} not reached: {rec['failure']}")
        rec["continued_from"] = (
            [series.name, parent] if parent is not None else
            (list(series.seed) if series.seed else "cold start"))
        measurements = scene_of(atoms).measure(atoms, **series.analysis)
        row_id = self.store.save(atoms, series.name, i, measurements, rec, history,
                                 series.mode)
        self.states[i] = atoms
        _report(log, series, i, atoms, measurements, rec, n_done, total, self.t0)
        return row_id

    def _predictor(self, i: int, parent: int | None):
        """(start positions or None, step ratio r or None, the point beyond the parent):
        the secant through the parent and the point beyond it, on the far side."""
        if parent is None or 2 * parent - i not in self.states:
            return None, None, None
        grand = 2 * parent - i
        r = _extrapolate(self.series, i, parent, grand)
        x1, x0 = self.states[parent].positions, self.states[grand].positions
        return x1 + r * (x1 - x0), r, grand

    def _reach(self, i: int, parent: int | None, prev: Atoms | None):
        """The point's state, its record and the held quantity's trials: the derive
        mode's value of the derived parameter, then held if the mode holds."""
        series, log, ref = self.series, self.log, self.ref_value
        d, point = series.derived, series.points[i]
        predicted, r, grand = self._predictor(i, parent)
        history: list[dict] = []
        if d is None:
            atoms, rec = _reach(series, prev, dict(point), predicted, log)
        elif ref is None:  # the reference point: solve value_ref from the seed
            guess = dict(point) if prev is None else dict(point, **{d: _params(prev)[d]})
            atoms, rec = _reach(series, prev, guess, predicted, log, certify=False)
            if "failure" not in rec:
                rec, history = _solve(series, atoms, None)
                self.slope = _slope(series, history)
            self.ref_value = float(_params(atoms)[d])
        elif series.mode == "rule":
            target = dict(point, **{d: series.rule_value(point, ref)})
            atoms, rec = _reach(series, prev, target, predicted, log)
        else:
            val = series.rule_value(point, ref)
            if grand is not None and parent is not None:  # the log value along the chain
                la1 = math.log(_params(self.states[parent])[d])
                la0 = math.log(_params(self.states[grand])[d])
                val = math.exp(la1 + r * (la1 - la0))
            elif prev is not None:  # the parent's (or seed's) value, moved by the rule
                q = _params(prev)
                val = q[d] * series.rule_value(point, 1) / series.rule_value(q, 1)
            atoms, rec = _reach(series, prev, dict(point, **{d: val}), predicted, log,
                                certify=False)  # _solve's last relaxation certifies
            if "failure" not in rec:
                t_reach = rec["wall_time"]
                rec, history = _solve(series, atoms, self.slope)
                rec["wall_time"] += t_reach
                self.slope = _slope(series, history) or self.slope
        return atoms, rec, history


def _fmt(p: dict) -> str:
    return ", ".join(f"{k}={v:.4g}" for k, v in p.items())


def _check_stored(series: Series, row, point: dict, ref_value: float | None) -> None:
    """A stored point must be the one this series would compute: resuming a store made
    with other settings (a changed grid, rule or tolerance) would otherwise mix two
    studies without a word."""
    rec = row_scene(row)
    from_store, params = rec["name"], rec["parameters"]
    why = None
    d = series.derived
    if from_store != series.scene:
        why = f"it is a {from_store} state"
    elif not all(math.isclose(params[k], v, rel_tol=1e-9) for k, v in point.items()):
        why = "it is " + _fmt({k: params[k] for k in point})
    elif series.mode == "rule" and ref_value is not None and not math.isclose(
            params[d], series.rule_value(point, ref_value), rel_tol=1e-9):
        why = (f"its {d}={params[d]:.6g}, the rule gives "
               f"{series.rule_value(point, ref_value):.6g}")
    elif series.mode == "hold" and not (abs(row.get((h := _held(series)).quantity, math.nan)
                                            - h.value) <= h.tol):
        why = f"its {h.quantity} {row.get(h.quantity)} is not within {h.tol} of {h.value}"
    elif series.seed is None and any(params.get(k) != v for k, v in series.fixed.items()):
        why = "its fixed parameters are " + ", ".join(
            f"{k}={params.get(k)}" for k in series.fixed)
    if why:
        raise RuntimeError(
            f"series {series.name!r}: the stored point {row.index} is not this series' "
            f"point {point} ({why}); use a new store (--db) for a different study"
        )


def _reach(series, prev, target, predicted, log, certify: bool = True):
    if prev is None:
        return _cold(series, target)
    return advance(prev, target, series.fmax, start=predicted, log=log,
                   options=series.analysis, certify=certify)


def _report(log, series, i, atoms, measurements, rec, n_done, total, t0) -> None:
    if not log:
        return
    scene = scene_of(atoms)
    p = {k: getattr(scene, k) for k in series.swept + ([series.derived] if series.derived
                                                        else [])}
    said = scene.headline(measurements)
    log.write(
        f"[{series.name}] {n_done}/{total} {_fmt(p)}: {said + ', ' if said else ''}"
        f"{'converged' if rec['converged'] else 'NOT converged'}, "
        f"{rec['wall_time']:.1f} s (elapsed {time.perf_counter() - t0:.0f} s)\n"
    )
    log.flush()
