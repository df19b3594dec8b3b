"""A series of crescent scenes relaxed by continuation and stored as it goes.

Each point starts from its neighbour's relaxed state (same side, new h / S / A), which
is what makes a sweep cheap: Newton needs a handful of iterations per point instead of
the hundreds of a cold start.  Once the parent has a relaxed neighbour on its far
side, the start is the secant predictor x_p + r (x_p - x_q) (r: ratio of the parameter
steps), which
roughly halves the Newton iterations (measured at side 60: 21 -> 10 for an h step,
28 -> 11 for an S step).  A series starts from a stored seed state (another series'
point) or, without one, from a cold start; the chain runs outward from the point
nearest the seed.  A step that fails (not converged, the crescent lost, or no sharp
tip left) is retried without the predictor, then split in two with the midpoint
relaxed first.  Points
already stored are skipped (their states still seed the next point), so an
interrupted series resumes.

A series has one ``mode`` (paper Secs. IV.B-C, run "both ways"):

* ``"rule"``: A from the paper's amplitude rules, A = A_ref (h / h_ref)^2 (S_ref / S);
* ``"beta"``: A solved at every point so that beta = ``Series.beta`` (``find_amplitude``),
  starting from A extrapolated along the chain.

``amplitude=None`` solves A_ref at the reference point (which must be a grid point)
for ``beta``, in either mode.
"""

from __future__ import annotations

import math
import sys
import time
import warnings
from dataclasses import asdict, dataclass, field

import numpy as np
from ase import Atoms

from ..analysis.crescent import check_crescent, has_sharp_tip
from ..analysis.report import analyze
from ..relaxation import ConvergenceWarning, relax
from ..scenes import crescent
from ..scenes.crescent import find_amplitude, scaled_amplitude, set_scene

MODES = ("rule", "beta")


@dataclass
class Series:
    """A named sweep on one side: ``points`` are dicts with thickness and separation (a).

    ``mode``: "rule" or "beta" (see the module docstring).  ``amplitude``: A at
    ``reference`` (dict with thickness, separation); None solves it there for ``beta``;
    "seed" takes the seed state's A (a seed stored at the reference point).
    ``beta``, ``beta_tol`` (rad): the fixed deformation angle and its tolerance.
    ``seed``: (series, index) of a stored state to start from; None = cold start, with
    ``span`` (the outer centres' distance from the symmetry line, see ``crescent``;
    a continued state keeps its seed's).
    """

    name: str
    side: int
    points: list = field(default_factory=list)
    mode: str = "rule"
    amplitude: float | str | None = 1.0
    reference: dict = field(default_factory=lambda: {"thickness": 0.102, "separation": 30.0})
    beta: float | None = None
    beta_tol: float = 0.003
    seed: tuple | None = None
    fmax: float = 1e-9
    analysis: dict = field(default_factory=dict)  # options for analyze()
    span: float | None = None  # a cold start's outer-centre distance (crescent())

    def __post_init__(self):
        if not self.points:
            raise ValueError(f"series {self.name!r} has no points")
        for p in self.points:
            if not (p.get("thickness", 0) > 0 and p.get("separation", 0) > 0):
                raise ValueError(f"series {self.name!r}: bad point {p!r}")
        if self.mode not in MODES:
            raise ValueError(f"series {self.name!r}: mode must be one of {MODES}")
        if self.mode == "beta" and self.beta is None:
            raise ValueError(f"series {self.name!r}: mode 'beta' needs a beta")
        if self.beta is not None and not (0 < self.beta < math.pi):
            raise ValueError(f"series {self.name!r}: beta must lie in (0, pi)")
        if self.amplitude is None:
            if self.beta is None:
                raise ValueError(f"series {self.name!r}: amplitude=None needs a beta to solve")
            if self.reference_index() is None:
                raise ValueError(
                    f"series {self.name!r}: amplitude=None needs the reference point "
                    f"{self.reference} among the points"
                )
        elif self.amplitude == "seed":
            if self.seed is None:
                raise ValueError(f"series {self.name!r}: amplitude='seed' needs a seed")
        elif not (isinstance(self.amplitude, (int, float)) and self.amplitude > 0):
            raise ValueError(f"series {self.name!r}: amplitude must be > 0, None or 'seed'")
        if self.seed is not None:
            self.seed = (str(self.seed[0]), int(self.seed[1]))

    def reference_index(self) -> int | None:
        for i, p in enumerate(self.points):
            if math.isclose(p["thickness"], self.reference["thickness"]) and math.isclose(
                p["separation"], self.reference["separation"]
            ):
                return i
        return None

    def rule_amplitude(self, point: dict, a_ref: float) -> float:
        """The paper's rules (Sec. IV.B: A ~ h^2; Sec. IV.C: A ~ 1/S)."""
        r = self.reference
        return a_ref * (point["thickness"] / r["thickness"]) ** 2 * (
            r["separation"] / point["separation"]
        )

    def todict(self) -> dict:
        return asdict(self)


def _coords(p: dict) -> np.ndarray:
    return np.array([math.log(p["thickness"]), math.log(p["separation"])])


def run_order(series: Series, seed_point: dict | None) -> list[tuple[int, int | None]]:
    """(index, index it continues from) in run order: outward from the point nearest
    the seed (the reference point when A_ref is solved; point 0 from a cold start)."""
    n = len(series.points)
    if series.amplitude is None:
        start = series.reference_index()
    elif seed_point is None:
        start = 0
    else:
        c = _coords(seed_point)
        start = min(range(n), key=lambda i: float(np.abs(_coords(series.points[i]) - c).sum()))
    order = [(start, None)]
    order += [(i, i - 1) for i in range(start + 1, n)]
    order += [(i, i + 1) for i in range(start - 1, -1, -1)]
    return order


def _params(atoms: Atoms) -> dict:
    s = atoms.info["crescent"]
    return {"thickness": s["thickness"], "separation": s["separation"], "amplitude": s["amplitude"]}


def _relax(atoms: Atoms, fmax: float):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # recorded in the row
        result = relax(atoms, fmax=fmax, quiet=True)
    return result, check_crescent(atoms)


def advance(
    previous: Atoms,
    target: dict,
    fmax: float,
    start: np.ndarray | None = None,
    depth: int = 4,
    log=None,
    tip_margin: float | None = 4.0,
) -> tuple[Atoms, dict]:
    """Relax ``target`` (thickness, separation, amplitude) starting from ``start``
    positions (default: ``previous``'s).  A failed step is retried from ``previous``,
    then split at its (log-)midpoint, up to ``depth`` times.  A step fails if it does
    not converge, loses the potentials (``check_crescent``) or, unless ``tip_margin``
    is None, ends without a sharp tip (``has_sharp_tip`` with that dent margin, a): a
    predictor can throw the sheet onto a tipless branch.  Returns the new atoms and
    the relax record (``substeps``: relaxations used; ``failure`` if it failed)."""
    t0 = time.perf_counter()
    subs = 0
    for pos in ([start] if start is not None else []) + [previous.positions]:
        atoms = previous.copy()
        atoms.info = {k: v for k, v in previous.info.items() if k != "relaxation"}
        atoms.positions = pos
        set_scene(atoms, target["thickness"], target["separation"], target["amplitude"])
        result, check = _relax(atoms, fmax)
        subs += 1
        tipless = (result.converged and check.found and tip_margin is not None
                   and not has_sharp_tip(atoms, exclude=tip_margin))
        if result.converged and check.found and not tipless:
            rec = dict(result.todict(), substeps=subs, wall_time=time.perf_counter() - t0)
            rec["predictor"] = pos is start
            return atoms, rec
    why = ("no sharp tip: the sheet left the crescent branch" if tipless
           else check.message if not check.found else result.message)
    if depth == 0:
        rec = dict(result.todict(), substeps=subs, failure=why)
        return atoms, rec
    a = _params(previous)
    mid = {
        "thickness": math.sqrt(a["thickness"] * target["thickness"]),
        "separation": 0.5 * (a["separation"] + target["separation"]),
        "amplitude": math.sqrt(a["amplitude"] * target["amplitude"]),
    }
    if log:
        log.write(
            f"  step failed ({why}); splitting at h={mid['thickness']:.4g} "
            f"S={mid['separation']:.4g} A={mid['amplitude']:.4g}\n"
        )
    half, r1 = advance(previous, mid, fmax, depth=depth - 1, log=log, tip_margin=tip_margin)
    if "failure" in r1:
        return half, r1
    atoms, r2 = advance(half, target, fmax, depth=depth - 1, log=log, tip_margin=tip_margin)
    r2["substeps"] += subs + r1["substeps"]
    r2["wall_time"] = time.perf_counter() - t0
    return atoms, r2


def _cold(series: Series, target: dict) -> tuple[Atoms, dict]:
    t0 = time.perf_counter()
    atoms = crescent(
        side=series.side,
        thickness=target["thickness"],
        separation=target["separation"],
        amplitude=target["amplitude"],
        span=series.span,
    )
    result, check = _relax(atoms, series.fmax)
    rec = dict(result.todict(), substeps=1, wall_time=time.perf_counter() - t0)
    if not (result.converged and check.found):
        rec["failure"] = check.message if not check.found else result.message
    return atoms, rec


def _solve_beta(series: Series, atoms: Atoms, slope: float | None) -> tuple[dict, list[dict]]:
    """Solve A for ``series.beta`` in place, from a relaxed state of the same point."""
    t0 = time.perf_counter()
    opts = {k: v for k, v in series.analysis.items() if k in ("tip_margin", "dent_margin")}
    kw = {} if slope is None else {"exponent": slope}
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        _, history = find_amplitude(
            atoms, series.beta, tol=series.beta_tol, fmax=series.fmax, beta_options=opts, **kw
        )
    result, check = _relax(atoms, series.fmax)  # already there: a single evaluation
    rec = dict(result.todict(), wall_time=time.perf_counter() - t0, substeps=len(history))
    if not check.found:
        rec["failure"] = check.message
    return rec, history


def _secant_slope(history: list[dict]) -> float | None:
    """d log(pi - beta) / d log A from the last two trials (None if undefined)."""
    history = [t for t in history if t.get("beta") is not None]  # tipless trials: no beta
    if len(history) < 2:
        return None
    h0, h1 = history[-2], history[-1]
    dx = math.log(h1["amplitude"] / h0["amplitude"])
    dy = math.log((math.pi - h1["beta"]) / (math.pi - h0["beta"]))
    return dy / dx if dx != 0 and dy / dx > 1e-3 else None


def _extrapolate(series, i: int, j: int, k: int):
    """Step ratio for predicting point i from points j (neighbour) and k (next one)."""
    ci, cj, ck = (_coords(series.points[n]) for n in (i, j, k))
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
        seed_history = row.data.get("amplitude_search") or []
    t0 = time.perf_counter()
    states: dict[int, Atoms] = {}
    a_ref = seed_point["amplitude"] if series.amplitude == "seed" else series.amplitude
    # d log(pi - beta) / d log A: the seed's last amplitude search, if it had one
    slope = _secant_slope(seed_history)
    total = len(series.points)
    order = run_order(series, seed_point)
    ids: dict[int, int] = {}
    for n_done, (i, parent) in enumerate(order, start=1):
        point = series.points[i]
        row = store.find(series.name, i)
        if row is not None:
            ids[i] = row.id
            states[i] = store.atoms(row)
            if a_ref is None and i == series.reference_index():
                a_ref = float(row.amplitude)
            _check_stored(series, row, point, a_ref)
            if log:
                log.write(f"[{series.name}] point {i} stored already ({n_done}/{total})\n")
            continue
        prev = states[parent] if parent is not None else seed_atoms
        if log:
            src = f"point {parent}" if parent is not None else (
                f"seed {series.seed[0]}#{series.seed[1]}" if series.seed else "a cold start")
            log.write(f"[{series.name}] point {i} (h={point['thickness']:.4g}, "
                      f"S={point['separation']:.4g}) from {src} ...\n")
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
        if a_ref is None:  # the reference point: solve A_ref for beta from the seed
            amp = _params(prev)["amplitude"] if prev else scaled_amplitude(**point)
            guess = dict(point, amplitude=amp)
            atoms, rec = _reach(series, prev, guess, predicted, log)
            if "failure" not in rec:
                rec, history = _solve_beta(series, atoms, None)
                slope = _secant_slope(history)
            a_ref = float(atoms.info["crescent"]["amplitude"])
        elif series.mode == "rule":
            target = dict(point, amplitude=series.rule_amplitude(point, a_ref))
            atoms, rec = _reach(series, prev, target, predicted, log)
        else:
            amp = series.rule_amplitude(point, a_ref)
            if grand is not None:  # extrapolate log A along the chain as well
                la1 = math.log(states[parent].info["crescent"]["amplitude"])
                la0 = math.log(states[grand].info["crescent"]["amplitude"])
                amp = math.exp(la1 + r * (la1 - la0))
            elif prev is not None:  # the parent's (or seed's) A, moved by the rule
                q = _params(prev)
                amp = q["amplitude"] * series.rule_amplitude(point, 1) / series.rule_amplitude(
                    q, 1
                )
            atoms, rec = _reach(series, prev, dict(point, amplitude=amp), predicted, log)
            if "failure" not in rec:
                t_reach = rec["wall_time"]
                rec, history = _solve_beta(series, atoms, slope)
                rec["wall_time"] += t_reach
                slope = _secant_slope(history) or slope
        if "failure" in rec:
            raise RuntimeError(
                f"series {series.name!r}: point {i} {point} not reached: {rec['failure']}"
            )
        rec["continued_from"] = (
            [series.name, parent] if parent is not None else
            (list(series.seed) if series.seed else "cold start")
        )
        measurements = analyze(atoms, **series.analysis)
        ids[i] = store.save(atoms, series.name, i, measurements, rec, history, series.mode)
        states[i] = atoms
        _report(log, series, i, measurements, rec, n_done, total, t0)
    return [ids[i] for i in range(total)]


def _check_stored(series: Series, row, point: dict, a_ref: float | None) -> None:
    """A stored point must be the one this series would compute: resuming a store made
    with other settings (a changed grid, rule or beta tolerance) would otherwise mix
    two studies without a word."""
    why = None
    if not (math.isclose(row.thickness, point["thickness"], rel_tol=1e-9)
            and math.isclose(row.separation, point["separation"], rel_tol=1e-9)):
        why = f"it is h={row.thickness:g}, S={row.separation:g}"
    elif series.mode == "rule" and a_ref is not None and not math.isclose(
            row.amplitude, series.rule_amplitude(point, a_ref), rel_tol=1e-9):
        why = (f"its A={row.amplitude:.6g}, the rule gives "
               f"{series.rule_amplitude(point, a_ref):.6g}")
    elif series.mode == "beta" and not (
            abs(row.get("beta", math.nan) - series.beta) <= series.beta_tol):
        why = f"its beta {row.get('beta')} is not within {series.beta_tol} of {series.beta}"
    elif series.seed is None and row.data["measurements"]["scene"].get("span") != series.span:
        why = f"its centres' span is {row.data['measurements']['scene'].get('span')}"
    if why:
        raise RuntimeError(
            f"series {series.name!r}: the stored point {row.index} is not this series' "
            f"point {point} ({why}); use a new store (--db) for a different study"
        )


def _reach(series, prev, target, predicted, log):
    if prev is None:
        return _cold(series, target)
    return advance(prev, target, series.fmax, start=predicted, log=log,
                   tip_margin=series.analysis.get("dent_margin", 4.0))


def _report(log, series, i, measurements, rec, n_done, total, t0) -> None:
    if not log:
        return
    p = measurements["scene"]
    b = measurements.get("beta", {}).get("beta", float("nan"))
    w = measurements.get("width", {}).get("width", float("nan"))
    log.write(
        f"[{series.name}] {n_done}/{total} h={p['thickness']:.4g} S={p['separation']:.4g} "
        f"A={p['amplitude']:.4g}: beta {b:.4f}, width {w:.3f} a, "
        f"{'converged' if rec['converged'] else 'NOT converged'}, "
        f"{rec['wall_time']:.1f} s (elapsed {time.perf_counter() - t0:.0f} s)\n"
    )
    log.flush()
