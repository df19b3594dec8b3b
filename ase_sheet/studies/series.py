"""A series of scenes relaxed by continuation along any float parameters, stored as it
goes.

Each point starts from its neighbour's relaxed state (same scene, new parameters),
which is what makes a sweep cheap: Newton needs a handful of iterations per point
instead of the hundreds of a cold start.  Once the parent has a relaxed neighbour on
its far side, the start is the secant predictor x_p + r (x_p - x_q) (r: ratio of the
parameter steps in log), which roughly halves the Newton iterations (measured on the
crescent at side 60: 21 -> 10 for an h step, 28 -> 11 for an S step).  A series
starts from a stored seed state (another series' point) or, without one, from a cold
start; the chain runs outward from the point nearest the seed.  A step that fails
(not converged, or the scene's check fails: the sheet left its supports or its
branch) is retried without the predictor, then split in two with the midpoint relaxed
first (geometric midpoints for the scene's ``log_parameters``).  Points already
stored are skipped (their states still seed the next point), so an interrupted series
resumes.

Two optional ways to set one more parameter (the "derived" one) at every point:

* ``rule``: a power law in the swept parameters, value = value_ref prod (p/p_ref)^e
  (e.g. the crescent's A = A_ref (h / h_ref)^2 (S_ref / S), paper Secs. IV.B-C);
* ``hold``: a measured quantity held at a value by adjusting it
  (:func:`ase_sheet.scenes.target.hold`), starting from the value extrapolated along
  the chain (e.g. the crescent's A solved so that beta = 2.74).

``value=None`` solves value_ref at the reference point (which must be a grid point)
for the held quantity; ``"seed"`` takes the seed state's.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np
from ase import Atoms

from ..compat import row_scene
from ..convergence import DEFAULT_FMAX
from ..relaxation import ConvergenceWarning, relax
from ..scenes import scene_class, scene_of
from ..scenes.multilevel import cold_relax
from ..scenes.target import hold, secant_slope


@dataclass
class Series:
    """A named sweep of one scene: ``points`` are dicts of the swept parameters.

    ``scene``: a registered scene's name; ``fixed``: parameters of every cold start
    (e.g. the side; a continued state keeps its seed's).  ``rule``: exponents of a
    power law for the derived parameter ``derived`` (``{"thickness": 2,
    "separation": -1}``), about ``reference`` (dict of swept parameters), where it is
    ``value``.  ``hold``: ``{"quantity": "beta", "value": 2.74, "tol": 0.001}`` solves
    ``derived`` (the Target's parameter) at every point, or only at the reference
    point (``hold_every=False``: value=None solved there, the rule elsewhere).
    ``seed``: (series, index) of a stored state to start from; None = cold start.
    ``analysis``: options for the scene's ``measure``, ``check`` and held ``quantity``.
    """

    name: str
    points: list = field(default_factory=list)
    scene: str = "crescent"
    fixed: dict = field(default_factory=dict)
    derived: str | None = None
    rule: dict | None = None
    value: float | str | None = None
    reference: dict = field(default_factory=dict)
    hold: dict | None = None
    hold_every: bool = True
    seed: tuple | None = None
    fmax: float = DEFAULT_FMAX
    analysis: dict = field(default_factory=dict)

    def __post_init__(self):
        where = f"series {self.name!r}"
        if not self.points:
            raise ValueError(f"{where} has no points")
        cls = scene_class(self.scene)
        names = set(cls.parameters())
        keys = list(self.points[0])
        both = sorted(set(keys) & set(self.fixed))
        if both:
            raise ValueError(f"{where}: {both} are both swept and fixed")
        for p in self.points:
            if list(p) != keys:
                raise ValueError(f"{where}: every point needs the keys {keys}, got {p!r}")
            for k, v in p.items():
                if k not in names:
                    raise ValueError(f"{where}: {k!r} is not a parameter of {self.scene}")
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                    raise ValueError(f"{where}: bad point {p!r}")
            try:  # the scene's own bounds and cross-checks, before anything runs
                cls.create(**self.fixed, **p)
            except ValueError as exc:
                raise ValueError(f"{where}: bad point {p!r}: {exc}") from exc
        if self.hold is not None:
            q = self.hold.get("quantity")
            spec = cls.targets.get(q)
            if spec is None:
                raise ValueError(f"{where}: {self.scene} cannot hold {q!r} (targets: "
                                 f"{', '.join(cls.targets) or 'none'})")
            if not isinstance(self.hold.get("value"), (int, float)):
                raise ValueError(f"{where}: hold needs a value")
            self.hold.setdefault("tol", spec.tol)
            if self.derived is None:
                self.derived = spec.parameter
            elif self.derived != spec.parameter:
                raise ValueError(f"{where}: {q} is held by {spec.parameter}, not {self.derived}")
        if self.rule is not None:
            if self.derived is None:
                raise ValueError(f"{where}: a rule needs the parameter it derives")
            bad = [k for k in self.rule if k not in keys or k not in self.reference]
            if bad:
                raise ValueError(f"{where}: rule terms {bad} need swept and reference values")
        if self.derived is not None and self.hold is None and self.rule is None:
            raise ValueError(f"{where}: {self.derived} needs a rule or a held quantity")
        if self.hold is not None and not self.hold_every and (
                self.value is not None or self.rule is None):
            raise ValueError(f"{where}: holding at the reference only needs value=None "
                             "and a rule for the other points")
        if self.derived is not None and self.derived in keys:
            raise ValueError(f"{where}: {self.derived} is both swept and derived")
        if self.value is None:
            if self.hold is None:
                if self.derived is not None:
                    raise ValueError(f"{where}: value=None needs a held quantity to solve")
            elif self.reference_index() is None:
                raise ValueError(f"{where}: value=None needs the reference point "
                                 f"{self.reference} among the points")
        elif self.value == "seed":
            if self.seed is None:
                raise ValueError(f"{where}: value='seed' needs a seed")
        elif not (isinstance(self.value, (int, float)) and self.value > 0):
            raise ValueError(f"{where}: value must be > 0, None or 'seed'")
        if self.seed is not None:
            self.seed = (str(self.seed[0]), int(self.seed[1]))

    @property
    def mode(self) -> str:
        """"hold" (a quantity held), "rule" (a derived parameter) or "grid"."""
        if self.hold and self.hold_every:
            return "hold"
        return "rule" if self.rule is not None else "grid"

    @property
    def swept(self) -> list[str]:
        return list(self.points[0])

    def reference_index(self) -> int | None:
        for i, p in enumerate(self.points):
            if all(k in self.reference and math.isclose(v, self.reference[k])
                   for k, v in p.items()):
                return i
        return None

    def rule_value(self, point: dict, ref_value: float) -> float:
        """``ref_value`` times prod (p / p_ref)^e over the rule's terms."""
        v = ref_value
        for k, e in (self.rule or {}).items():
            r = point[k] / self.reference[k] if e > 0 else self.reference[k] / point[k]
            v = v * (r if abs(e) == 1 else r ** abs(e))
        return v

    def todict(self) -> dict:
        return asdict(self)


def _coords(series: Series, p: dict) -> np.ndarray:
    """A point's place along the series: log of each swept parameter (they are
    scales), or the value itself for a parameter that is not positive everywhere."""
    return np.array([math.log(p[k]) if series_positive(series, k) else float(p[k])
                     for k in series.swept])


def series_positive(series: Series, key: str) -> bool:
    return all(pt[key] > 0 for pt in series.points)


def run_order(series: Series, seed_point: dict | None) -> list[tuple[int, int | None]]:
    """(index, index it continues from) in run order: outward from the point nearest
    the seed (the reference point when value_ref is solved; point 0 from a cold start)."""
    n = len(series.points)
    if series.value is None and series.hold is not None:
        start = series.reference_index()
    elif seed_point is None:
        start = 0
    else:
        c = _coords(series, seed_point)
        start = min(range(n), key=lambda i: float(
            np.abs(_coords(series, series.points[i]) - c).sum()))
    order = [(start, None)]
    order += [(i, i - 1) for i in range(start + 1, n)]
    order += [(i, i + 1) for i in range(start - 1, -1, -1)]
    return order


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
    for pos in ([start] if start is not None else []) + [previous.positions]:
        atoms = previous.copy()
        atoms.info = {k: v for k, v in previous.info.items() if k != "relaxation"}
        atoms.positions = pos
        scene0.replace(**{k: float(v) for k, v in target.items()}).apply(atoms)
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
    h = series.hold
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        _, history = hold(atoms, h["quantity"], h["value"], h["tol"], fmax=series.fmax,
                          slope=slope, options=series.analysis)
    result, check = _relax(atoms, series.fmax, series.analysis)  # already there
    rec = dict(result.todict(), wall_time=time.perf_counter() - t0, substeps=len(history))
    if not check.ok:
        rec["failure"] = check.message
    return rec, history


def _slope(series: Series, history: list[dict]) -> float | None:
    spec = scene_class(series.scene).targets[series.hold["quantity"]]
    return secant_slope(history, series.hold["quantity"], spec)


def _extrapolate(series, i: int, j: int, k: int):
    """Step ratio for predicting point i from points j (neighbour) and k (next one)."""
    ci, cj, ck = (_coords(series, series.points[n]) for n in (i, j, k))
    d1, d0 = ci - cj, cj - ck
    return float(d1 @ d0 / (d0 @ d0)) if d0 @ d0 > 0 else 0.0


def run_series(series: Series, store, log=sys.stdout) -> list[int]:
    """Relax, measure and store every point not yet stored; returns the row ids in
    point order.  Raises RuntimeError if a point cannot be reached (the points before
    it stay stored)."""
    seed_atoms = seed_point = None
    seed_history: list[dict] = []
    if series.seed is not None:
        row = store.find(*series.seed)
        if row is None:
            raise RuntimeError(f"series {series.name!r}: seed {series.seed} is not stored")
        seed_atoms = store.atoms(row)
        seed_point = _params(seed_atoms)
        seed_history = store.search(row)
    t0 = time.perf_counter()
    states: dict[int, Atoms] = {}
    d = series.derived
    ref_value = seed_point[d] if series.value == "seed" else series.value
    # the held quantity's d transform / d log(parameter): the seed's last search
    slope = _slope(series, seed_history) if series.hold else None
    total = len(series.points)
    order = run_order(series, seed_point)
    ids: dict[int, int] = {}
    for n_done, (i, parent) in enumerate(order, start=1):
        point = series.points[i]
        row = store.find(series.name, i)
        if row is not None:
            ids[i] = row.id
            states[i] = store.atoms(row)
            if ref_value is None and d is not None and i == series.reference_index():
                ref_value = float(store.parameters(row)[d])
            _check_stored(series, row, point, ref_value)
            if log:
                log.write(f"[{series.name}] point {i} stored already ({n_done}/{total})\n")
            continue
        prev = states[parent] if parent is not None else seed_atoms
        if log:
            src = f"point {parent}" if parent is not None else (
                f"seed {series.seed[0]}#{series.seed[1]}" if series.seed else "a cold start")
            log.write(f"[{series.name}] point {i} ({_fmt(point)}) from {src} ...\n")
            log.flush()
        # the point beyond the parent, on the far side: the secant through the two
        grand = None if parent is None else 2 * parent - i
        if grand is not None and grand not in states:
            grand = None
        predicted = r = None
        if grand is not None:
            r = _extrapolate(series, i, parent, grand)
            x1, x0 = states[parent].positions, states[grand].positions
            predicted = x1 + r * (x1 - x0)
        history: list[dict] = []
        if d is None:
            atoms, rec = _reach(series, prev, dict(point), predicted, log)
        elif ref_value is None:  # the reference point: solve value_ref from the seed
            guess = dict(point) if prev is None else dict(point, **{d: _params(prev)[d]})
            atoms, rec = _reach(series, prev, guess, predicted, log, certify=False)
            if "failure" not in rec:
                rec, history = _solve(series, atoms, None)
                slope = _slope(series, history)
            ref_value = float(_params(atoms)[d])
        elif series.mode == "rule":
            target = dict(point, **{d: series.rule_value(point, ref_value)})
            atoms, rec = _reach(series, prev, target, predicted, log)
        else:
            val = series.rule_value(point, ref_value)
            if grand is not None:  # extrapolate log value along the chain as well
                la1 = math.log(_params(states[parent])[d])
                la0 = math.log(_params(states[grand])[d])
                val = math.exp(la1 + r * (la1 - la0))
            elif prev is not None:  # the parent's (or seed's) value, moved by the rule
                q = _params(prev)
                val = q[d] * series.rule_value(point, 1) / series.rule_value(q, 1)
            atoms, rec = _reach(series, prev, dict(point, **{d: val}), predicted, log,
                                certify=False)  # _solve's last relaxation certifies
            if "failure" not in rec:
                t_reach = rec["wall_time"]
                rec, history = _solve(series, atoms, slope)
                rec["wall_time"] += t_reach
                slope = _slope(series, history) or slope
        if "failure" in rec:
            raise RuntimeError(
                f"series {series.name!r}: point {i} {point} not reached: {rec['failure']}"
            )
        rec["continued_from"] = (
            [series.name, parent] if parent is not None else
            (list(series.seed) if series.seed else "cold start")
        )
        measurements = scene_of(atoms).measure(atoms, **series.analysis)
        ids[i] = store.save(atoms, series.name, i, measurements, rec, history, series.mode)
        states[i] = atoms
        _report(log, series, i, atoms, measurements, rec, n_done, total, t0)
    return [ids[i] for i in range(total)]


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
    elif series.mode == "hold" and not (abs(row.get(series.hold["quantity"], math.nan)
                                  - series.hold["value"]) <= series.hold["tol"]):
        q = series.hold["quantity"]
        why = f"its {q} {row.get(q)} is not within {series.hold['tol']} of {series.hold['value']}"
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
