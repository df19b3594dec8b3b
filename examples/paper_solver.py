"""Does the paper's own minimiser, stopped where its ftol stops it, explain its exponents?
(issue 16, first pass)

    python examples/paper_solver.py [--budget 120] [--out paper_solver.db]
    python examples/paper_solver.py --solver scipy --start dents [--out ...]
    python examples/paper_solver.py --side 20 --ref-amplitude 0.003 --budget 5 --points 2

The paper's rule-mode sweeps (A ~ h^2 at S = side/2; A ~ 1/S at h = 0.127 a, S from
the study's grid scaled to the side), each point from our cone start minimised by
:class:`~ase_sheet.recipes_cg.RecipesCG` (Numerical Recipes' frprmn) in one long run
of at most ``--budget`` seconds; the state at which each ftol of 1e-4 ... 1e-12 would
have stopped is kept, measured as the study does (width, beta) and compared with the
Newton minimum reached from the last kept state (fmax 1e-9).  ``--solver scipy`` runs
ASE's SciPyFminCG (scipy's fmin_cg, Polak-Ribiere with a Wolfe line search) instead and
keeps the state where each gtol (largest force component, k a) of 1e-3 ... 1e-9 would
have stopped it.  ``--start dents`` starts from the paper's dents (which alone keep the
forcing's symmetry) with the symmetry broken by a tenth of our cone start, the kind of
nudge a start by hand gives.  Prints, per ftol, the
width exponents (95 % t intervals) beside the converged ones and the paper's, and the
states' errors.  Results go to ``--out`` point by point (a rerun resumes): an ase.db
with every kept state as a row (``Store``), or a JSON list of the measurements.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import ase.db
import numpy as np

from ase_sheet.io import read_row, write_row
from ase_sheet.outputs import save_figure, write_text
from ase_sheet.recipes_cg import RecipesCG
from ase_sheet.relaxation import ConvergenceWarning, relax
from ase_sheet.scenes import CrescentScene, cold_relax, crescent, scene_of
from ase_sheet.scenes.base import scene_class
from ase_sheet.scenes.crescent import analyze, set_scene
from ase_sheet.scenes.crescent.start import cone_guess
from ase_sheet.studies.fit import loglog_fit
from ase_sheet.studies.paper.study import SEPARATIONS, THICKNESSES

FTOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12)
GTOLS = (1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9)
DENT_TILT = 0.1  # the cone start's share in the dents start
#: iteration budgets: the state after this many CG iterations (a run stopped by count)
ITERATIONS = (500, 1000, 2000, 4000, 8000, 16000)
PAPER = {"h": 0.475, "S": 0.609}  # the paper's width exponents for these two sweeps


def points(side: int, ref_amplitude: float, n: int) -> list[dict]:
    """The two rule-mode sweeps (the paper's amplitude rules, Secs. IV.B-C)."""
    f = side / 60
    pts = [{"sweep": "h", "h": h, "S": 30.0 * f,
            "A": ref_amplitude * (h / 0.102) ** 2} for h in THICKNESSES[:n]]
    pts += [{"sweep": "S", "h": 0.127, "S": S * f,
             "A": ref_amplitude * (0.127 / 0.102) ** 2 * 30.0 / S} for S in SEPARATIONS[:n]]
    return pts


def measure(atoms) -> dict:
    m = analyze(atoms)
    ok = "width" in m and m["flags"]["crescent_found"]
    return {"energy": m["state"]["energy"], "fmax": m["state"]["fmax"],
            "net_force": m["state"]["net_force"], "width": m["width"]["width"] if ok else None,
            "beta": m["beta"]["beta"] if ok else None,
            "sharp_tip": bool(m["flags"].get("sharp_tip")) if ok else False}


def start_state(p: dict, side: int, start: str, positions: np.ndarray | None = None):
    """The point's sheet from our cone start, from the paper's dents nudged off the
    symmetric branch by DENT_TILT of the cone start, or (``"neighbour"``) at
    ``positions``, its sweep neighbour's minimum (:func:`neighbour_starts`)."""
    atoms = crescent(side=side, thickness=p["h"], separation=p["S"], amplitude=p["A"],
                     start="dents" if start == "dents" else "cone")
    if start == "dents":
        scene = scene_of(atoms)
        pos = atoms.positions
        pos[:, 2] += DENT_TILT * cone_guess(pos, scene)
        atoms.set_positions(pos, apply_constraint=False)
    elif start == "neighbour":
        if positions is None or positions.shape != atoms.positions.shape:
            raise ValueError("start 'neighbour' needs the neighbour's positions, "
                             f"{atoms.positions.shape}")
        atoms.set_positions(positions, apply_constraint=False)
    return atoms


def _key(p: dict) -> tuple:
    return (p["sweep"], p["h"], p["S"])


def neighbour_starts(pts: list[dict], side: int, log=print) -> dict:
    """For ``--start neighbour``: per point (by sweep, h, S), the start, the minimum
    of its sweep neighbour (the point before it; the first point's, the second's),
    and the point's own minimum.  The minima come by continuation, as a sweep by hand
    would have them: the sweep's first point cold (multilevel, Newton to fmax 1e-9),
    each next by Newton from the one before with the scene moved to it."""
    out = {}
    for sweep in ("h", "S"):
        chain = [p for p in pts if p["sweep"] == sweep]
        minima, atoms = [], None
        for p in chain:
            t = time.perf_counter()
            if atoms is None:
                scene = CrescentScene.create(side=side, thickness=p["h"], separation=p["S"],
                                             amplitude=p["A"])
                atoms, result, *_ = cold_relax(scene, fmax=1e-9, log=None)
            else:
                set_scene(atoms, thickness=p["h"], separation=p["S"], amplitude=p["A"])
                result = relax(atoms, fmax=1e-9, log=None, prelude=None)
            if not result.converged:  # a start must be a minimum, or the sweep says why not
                raise RuntimeError(f"continuation {sweep}: h {p['h']:g} S {p['S']:g} did not "
                                   f"converge ({result.status}: {result.message})")
            m = {**measure(atoms), "converged": result.converged}
            minima.append((atoms.positions.copy(), m))
            log(f"  continuation {sweep}: h {p['h']:.4g} S {p['S']:.4g}: E {m['energy']:.10e}, "
                f"width {m['width'] if m['width'] is None else round(m['width'], 3)}, "
                f"{result.status} in {time.perf_counter() - t:.0f} s")
        for k, p in enumerate(chain):
            j = k - 1 if k else min(1, len(chain) - 1)
            out[_key(p)] = {"positions": minima[j][0], "continuation": minima[k][1],
                            "from": {"h": chain[j]["h"], "S": chain[j]["S"]}}
    return out


def _keep_recipes(atoms, budget, iterations, t0):
    """One long RecipesCG run; (kept states by ftol, wall)."""
    opt = RecipesCG(atoms, ftol=min(FTOLS), logfile=None)
    kept = {}
    for _ in opt.irun(fmax=0, steps=10**7):
        if opt.history:
            crit = opt.history[-1]["criterion"]
            n = len(opt.history)
            for ftol in FTOLS:
                if ftol not in kept and crit <= ftol:
                    kept[ftol] = (atoms.positions.copy(), time.perf_counter() - t0,
                                  opt.history[-1]["evaluations"], n)
            if n in ITERATIONS:
                kept[f"it{n}"] = (atoms.positions.copy(), time.perf_counter() - t0,
                                  opt.history[-1]["evaluations"], n)
        if opt.ftol_met or time.perf_counter() - t0 > budget or (
                iterations is not None and len(opt.history) >= iterations):
            break
    return kept


class _Stop(Exception):
    pass


def _keep_scipy(atoms, budget, iterations, t0):
    """One long SciPyFminCG run (gtol below the smallest kept); (kept states by gtol)."""
    from ase.optimize.sciopt import SciPyFminCG

    opt = SciPyFminCG(atoms, logfile=None)
    kept, calls = {}, [0]

    def observe():
        calls[0] += 1
        g = float(np.abs(atoms.get_forces()).max())  # fmin_cg's inf-norm of the gradient
        for gtol in GTOLS:
            if gtol not in kept and g <= gtol:
                kept[gtol] = (atoms.positions.copy(), time.perf_counter() - t0,
                              atoms.calc.n_evaluations, calls[0])
        if len(kept) == len(GTOLS) or time.perf_counter() - t0 > budget or (
                iterations is not None and calls[0] >= iterations):
            raise _Stop

    opt.attach(observe)
    try:
        opt.run(fmax=min(GTOLS) * 0.1, steps=10**7)
    except _Stop:
        pass
    except Exception as exc:  # fmin_cg gives up on precision loss: that is its stop
        print(f"  scipy stopped: {type(exc).__name__}: {exc}", flush=True)
    return kept


def run_point(p: dict, side: int, budget: float, iterations: int | None = None,
              solver: str = "recipes", start: str = "cone",
              neighbour: dict | None = None) -> dict:
    """One long run of the paper's minimiser (or scipy's CG) from ``start`` (at most
    ``budget`` s and, if given, ``iterations`` iterations); the states where each
    tolerance stops.  ``neighbour``: this point's entry of :func:`neighbour_starts`."""
    from threadpoolctl import threadpool_limits

    warnings.simplefilter("ignore", ConvergenceWarning)
    with threadpool_limits(limits=1):
        atoms = start_state(p, side, start,
                            None if neighbour is None else neighbour["positions"])
        t0 = time.perf_counter()
        keep = _keep_recipes if solver == "recipes" else _keep_scipy
        kept = keep(atoms, budget, iterations, t0)
        wall = time.perf_counter() - t0
        states, positions = {}, {}
        for tol, (pos, t, evals, its) in kept.items():
            atoms.positions = pos
            key = tol if isinstance(tol, str) else f"{tol:g}"
            states[key] = {**measure(atoms), "wall": t, "evaluations": evals,
                           "iterations": its}
            positions[key] = pos
        # the converged reference: Newton from the last CG state
        ref = relax(atoms, fmax=1e-9, log=None)
        positions["newton"] = atoms.positions.copy()
        out = {**p, "solver": solver, "start": start, "cg_wall": wall, "states": states,
               "newton": {**measure(atoms), "converged": ref.converged},
               "_positions": positions}
        if neighbour is not None:  # where it started, and the continuation's minimum
            out["start_from"] = neighbour["from"]
            out["continuation"] = neighbour["continuation"]
        return out


#: ase.db reserves "energy", "fmax" and element symbols ("S") as keys: stored as these
_TO_DB = {"energy": "e_state", "fmax": "force_max", "h": "thickness", "S": "separation",
          "A": "amplitude"}
_FROM_DB = {v: k for k, v in _TO_DB.items()}


class Store:
    """The results in an ase.db (``--out *.db``): one row per kept state (and one per
    Newton reference, ``stop="newton"``), keyed by sweep, h, S, solver, start and stop,
    with the measurements as key-value pairs and the positions and topology as the
    row's state (``ase_sheet.io.read_row``); or, for ``--out *.json``, the measurements
    alone in one JSON list (the form of docs/results/paper_solver/)."""

    def __init__(self, path: Path, side: int):
        self.path, self.side = path, side
        self.db = None
        if path.suffix == ".db":
            self.db = ase.db.connect(str(path))

    def results(self) -> list[dict]:
        if self.db is None:
            return json.loads(self.path.read_text()) if self.path.exists() else []
        points: dict = {}
        for row in self.db.select():
            kv = {_FROM_DB.get(k, k): v for k, v in row.key_value_pairs.items()}
            kv["stop"] = kv["stop"].removeprefix("tol ")
            key = (kv["sweep"], kv["h"], kv["S"])
            r = points.setdefault(key, {"sweep": kv["sweep"], "h": kv["h"], "S": kv["S"],
                                        "A": kv["A"], "solver": kv["solver"],
                                        "start": kv["start"], "states": {}})
            m = {k: kv.get(k) for k in ("energy", "fmax", "net_force", "width", "beta")}
            m["sharp_tip"] = bool(kv.get("sharp_tip", False))
            if kv["stop"] == "newton":
                r["newton"] = {**m, "converged": bool(kv["converged"])}
                r["cg_wall"] = kv["cg_wall"]
                if "cont_energy" in kv:
                    r["continuation"] = {"energy": kv["cont_energy"],
                                         "width": kv.get("cont_width")}
                    r["start_from"] = {"h": kv["from_h"], "S": kv["from_S"]}
            else:
                r["states"][kv["stop"]] = {**m, "wall": kv["wall"],
                                           "evaluations": kv["evaluations"],
                                           "iterations": kv["iterations"]}
        # a point counts once its Newton reference is stored (written with its states)
        return [r for r in points.values() if "newton" in r]

    def add(self, r: dict, done: list[dict]) -> None:
        positions = r.pop("_positions", {})
        done.append(r)
        if self.db is None:
            write_text(self.path, json.dumps(done, indent=1))
            return
        atoms = crescent(side=self.side, thickness=r["h"], separation=r["S"],
                         amplitude=r["A"])  # the scene and topology; positions below
        scene = scene_of(atoms)
        data = {"scene": {**atoms.info["scene"], "parameters": scene.todict()}}
        atoms.calc = None
        common = {k: r[k] for k in ("sweep", "h", "S", "A", "solver", "start")}
        with self.db:  # one transaction: a point is stored whole or not at all
            for stop, m in [*r["states"].items(), ("newton", r["newton"])]:
                atoms.positions = positions[stop]
                kv = {k: v for k, v in m.items() if v is not None}
                kv["sharp_tip"] = bool(kv.get("sharp_tip", False))
                if stop == "newton":
                    kv["converged"] = bool(kv["converged"])
                    kv["cg_wall"] = r["cg_wall"]
                    if "continuation" in r:  # a neighbour start's branch check
                        c = r["continuation"]
                        kv["cont_energy"] = c["energy"]
                        if c["width"] is not None:
                            kv["cont_width"] = c["width"]
                        kv["from_h"], kv["from_S"] = r["start_from"]["h"], r["start_from"]["S"]
                kv = {_TO_DB.get(k, k): v for k, v in {**common, **kv}.items()}
                # a stop like "1e-05" would read back as a number: stored as "tol 1e-05"
                write_row(self.db, atoms, data=data,
                          stop=stop if stop[0].isalpha() else f"tol {stop}", **kv)

    @staticmethod
    def state(row):
        """A stored state with its scene and calculator, ready to measure or relax."""
        atoms = read_row(row)
        rec = row.data["scene"]
        scene = scene_class(rec["name"], rec.get("module")).from_dict(rec["parameters"])
        scene.write_info(atoms)
        scene.apply(atoms)
        return atoms


def report(results: list[dict], tols=FTOLS, name: str = "ftol", iterations=()) -> str:
    lines = [f"{name:>7} {'sweep':>5} {'n':>2} {'width slope [95 % CI]':>24} "
             f"{'paper':>6} {'max |dE/E|':>10} {'max |dw/w|':>10} {'max net F':>9} "
             f"{'CG s':>6} {'no tip':>7}"]
    for ftol in [*(f"{f:g}" for f in tols), *(f"it{n}" for n in iterations), "newton"]:
        for sweep in ("h", "S"):
            rows = [r for r in results if r["sweep"] == sweep]
            got = [r["newton"] if ftol == "newton" else r["states"].get(ftol) for r in rows]
            missing = sum(g is None for g in got)
            if not rows or (missing and len(rows) - missing < 3):
                lines.append(f"{ftol:>7} {sweep:>5}  (not reached at {missing} of "
                             f"{len(rows)} points within the budget)")
                continue
            if missing:  # the slope of the points that reached the stop, labelled so
                lines.append(f"{ftol:>7} {sweep:>5}  (not reached at {missing} of "
                             f"{len(rows)} points; the {len(rows) - missing} that did:)")
                rows = [r for r, g in zip(rows, got, strict=True) if g is not None]
                got = [g for g in got if g is not None]
            if any(g["width"] is None for g in got):
                lines.append(f"{ftol:>7} {sweep:>5}  (no crescent at "
                             f"{sum(g['width'] is None for g in got)} of {len(rows)} points)")
                continue
            tipless = sum(not g["sharp_tip"] for g in got)
            if len(rows) < 2:
                lines.append(f"{ftol:>7} {sweep:>5}  (one point: no slope)")
                continue
            x = [r["h"] if sweep == "h" else r["S"] for r in rows]
            fit = loglog_fit(x, [g["width"] for g in got])
            lo, hi = fit["slope_ci"]
            pairs = list(zip(got, rows, strict=True))
            de = max(abs(g["energy"] / r["newton"]["energy"] - 1) for g, r in pairs)
            dw = max(abs(g["width"] / r["newton"]["width"] - 1) for g, r in pairs)
            nf = max(g["net_force"] for g in got)
            wall = max(g.get("wall", 0.0) for g in got)
            ci = f"{fit['slope']:.3f} [{lo:.3f}, {hi:.3f}]" if fit["dof"] else f"{fit['slope']:.3f}"
            lines.append(f"{ftol:>7} {sweep:>5} {len(rows):>2} {ci:>24} {PAPER[sweep]:>6} "
                         f"{de:>10.1e} {dw:>10.1e} {nf:>9.1e} {wall:>6.0f} {tipless:>7}")
            if missing:  # the same points' minima, for comparison
                fn = loglog_fit(x, [r["newton"]["width"] for r in rows])
                lo, hi = fn["slope_ci"]
                ci = f"{fn['slope']:.3f} [{lo:.3f}, {hi:.3f}]"
                lines.append(f"{'':>7} {'':>5} {len(rows):>2} {ci:>24}   (their Newton minima)")
    return "\n".join(lines)


def per_point(results: list[dict], tols, iterations=()) -> str:
    """Each point's stopped states against its minimum: energy above it, width and
    beta (the state and the minimum), iterations."""
    lines = [f"{'stop':>7} {'sweep':>5} {'h':>7} {'S':>6} {'E/E_min - 1':>12} "
             f"{'width':>8} {'minimum':>8} {'beta':>6} {'minimum':>7} {'iterations':>10}"]
    for stop in [*(f"{f:g}" for f in tols), *(f"it{n}" for n in iterations)]:
        for r in results:
            g, n = r["states"].get(stop), r["newton"]
            if g is None:
                continue
            w = f"{g['width']:8.3f}" if g["width"] is not None else f"{'-':>8}"
            b = f"{g['beta']:6.3f}" if g["beta"] is not None else f"{'-':>6}"
            lines.append(f"{stop:>7} {r['sweep']:>5} {r['h']:7.4f} {r['S']:6.2f} "
                         f"{g['energy'] / n['energy'] - 1:+12.3e} {w} {n['width']:8.3f} "
                         f"{b} {n['beta']:7.3f} {g['iterations']:>10}")
    return "\n".join(lines)


def slopes(results: list[dict], tols, iterations=()) -> list[dict]:
    """Per tolerance and sweep: the width slope with its CI and the longest CG wall
    time to reach it (None where a point did not reach it or has no crescent)."""
    out = []
    for tol in [*(f"{t:g}" for t in tols), *(f"it{n}" for n in iterations), "newton"]:
        for sweep in ("h", "S"):
            rows = [r for r in results if r["sweep"] == sweep]
            got = [r["newton"] if tol == "newton" else r["states"].get(tol) for r in rows]
            if len(rows) < 3 or any(g is None or g["width"] is None for g in got):
                continue
            fit = loglog_fit([r["h"] if sweep == "h" else r["S"] for r in rows],
                             [g["width"] for g in got])
            out.append({"tol": tol, "sweep": sweep, "slope": fit["slope"],
                        "ci": list(fit["slope_ci"]),
                        "wall": max(g.get("wall", 0.0) for g in got) if tol != "newton"
                        else max(r["cg_wall"] for r in rows)})
    return out


def figure(results: list[dict], tols, name: str, path: Path, iterations=()) -> None:
    """Width exponents against the tolerance and against CG wall time, beside the
    converged (Newton) ones and the paper's."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = slopes(results, tols, iterations)
    has_data: set = set()
    fig, axs = plt.subplots(1, 3 if iterations else 2, figsize=(17 if iterations else 12, 4.4))
    for sweep, colour in (("h", "C0"), ("S", "C1")):
        pts = [r for r in rows if r["sweep"] == sweep and r["tol"] != "newton"]
        conv = [r for r in rows if r["sweep"] == sweep and r["tol"] == "newton"]
        by_tol = [r for r in pts if not r["tol"].startswith("it")]
        by_it = [r for r in pts if r["tol"].startswith("it")]
        for ax, xkey in zip(axs, ("tol", "wall", "it"), strict=False):
            sel = by_it if xkey == "it" else by_tol
            x = [int(r["tol"][2:]) if xkey == "it" else float(r["tol"]) if xkey == "tol"
                 else r["wall"] for r in sel]
            pts_ax = sel
            if sel:
                has_data.add(xkey)
            y = [r["slope"] for r in pts_ax]
            err = [[r["slope"] - r["ci"][0] for r in pts_ax],
                   [r["ci"][1] - r["slope"] for r in pts_ax]]
            ax.errorbar(x, y, yerr=err, fmt="o-", color=colour, capsize=3,
                        label=f"width vs {sweep}: stopped at {name}")
            if conv:
                ax.axhline(conv[0]["slope"], color=colour, ls=":",
                           label=f"converged (Newton) {conv[0]['slope']:.3f}")
            ax.axhline(PAPER[sweep], color=colour, ls="--", label=f"paper {PAPER[sweep]}")
    labels = [f"{name} (the stop)", "CG wall time to reach it, slowest point (s)",
              "CG iterations (a run stopped by count)"]
    for i, ax in enumerate(axs):
        ax.set_xlabel(labels[i])
        if ("tol", "wall", "it")[i] in has_data:  # log axes only where there are slopes
            ax.set_xscale("log")
            if i == 0:
                ax.invert_xaxis()
        else:
            ax.text(0.5, 0.5, "no sweep reached this at every point", ha="center",
                    transform=ax.transAxes)
    for ax in axs:
        ax.set_ylabel("width exponent [95 % CI]")
    axs[1].legend(fontsize=7)
    fig.suptitle("width exponents of the states each stop would have given")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--ref-amplitude", type=float, default=1.0, help="A at h 0.102, S side/2")
    ap.add_argument("--budget", type=float, default=120.0, help="s of CG per point")
    ap.add_argument("--iterations", type=int, default=None,
                    help="CG iterations per point at most (a budget that does not depend "
                    "on the machine's load)")
    ap.add_argument("--points", type=int, default=6, help="points per sweep")
    ap.add_argument("--sweeps", nargs="+", choices=("h", "S"), default=["h", "S"],
                    help="which rule-mode sweeps to run")
    ap.add_argument("--workers", type=int, default=2, help="processes (0: this one)")
    ap.add_argument("--out", default="paper_solver.db",
                    help="the store: .db (states and measurements; resumable) or .json")
    ap.add_argument("--solver", choices=("recipes", "scipy"), default="recipes",
                    help="Numerical Recipes' frprmn (the paper's) or scipy's fmin_cg")
    ap.add_argument("--start", choices=("cone", "dents", "neighbour"), default="cone",
                    help="cone: ours; dents: the paper's, nudged; neighbour: the minimum "
                    "of the point before in the sweep (continuation, one branch)")
    ap.add_argument("--figure", default=None, help="PNG of the exponents (when every "
                    "point is stored)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.suffix not in (".db", ".json"):
        print(f"--out {out}: give a .db (the states and their measurements) or a .json "
              "(the measurements alone)", file=sys.stderr)
        return 2
    store = Store(out, args.side)
    done = store.results()
    other = {(r.get("solver", "recipes"), r.get("start", "cone")) for r in done} - {
        (args.solver, args.start)}
    if other:
        print(f"{out} holds runs of {sorted(other)}, not --solver {args.solver} --start "
              f"{args.start}: give another --out", file=sys.stderr)
        return 2
    key = {(r["sweep"], r["h"], r["S"]) for r in done}
    todo = [p for p in points(args.side, args.ref_amplitude, args.points)
            if (p["sweep"], p["h"], p["S"]) not in key and p["sweep"] in args.sweeps]
    print(f"{len(todo)} points to run ({len(done)} stored), {args.budget:g} s of CG each",
          flush=True)
    t0 = time.perf_counter()
    starts = {}
    if args.start == "neighbour" and todo:
        print("the sweeps' minima by continuation (the starts):", flush=True)
        starts = neighbour_starts([p for p in points(args.side, args.ref_amplitude,
                                                     args.points)
                                   if p["sweep"] in {q["sweep"] for q in todo}], args.side,
                                  log=lambda s: print(s, flush=True))

    def finished():
        jobs = [(p, args.side, args.budget, args.iterations, args.solver, args.start,
                 starts.get(_key(p))) for p in todo]
        if args.workers == 0:
            yield from (run_point(*job) for job in jobs)
            return
        with ProcessPoolExecutor(max_workers=args.workers) as ex:
            futures = [ex.submit(run_point, *job) for job in jobs]
            yield from (f.result() for f in futures)

    for r in finished():
        store.add(r, done)
        branch = ""
        if "continuation" in r:
            branch = (f"; Newton from the last state vs the continuation minimum: dE/E "
                      f"{r['newton']['energy'] / r['continuation']['energy'] - 1:+.1e}")
        print(f"  {r['sweep']}: h {r['h']:.4g} S {r['S']:.4g}: ftol reached "
              f"{', '.join(r['states']) or 'none'} in {r['cg_wall']:.0f} s "
              f"(elapsed {time.perf_counter() - t0:.0f} s){branch}", flush=True)
    done.sort(key=lambda r: (r["sweep"], r["h"], r["S"]))
    tols, name = (FTOLS, "ftol") if args.solver == "recipes" else (GTOLS, "gtol")
    its = ITERATIONS if args.solver == "recipes" else ()
    print(report(done, tols, name, its))
    print("\nPer point:\n" + per_point(done, tols, its))
    if args.figure:
        figure(done, tols, name, Path(args.figure), its)
        print(f"wrote {args.figure}")
    return 0 if all(math.isfinite(r["newton"]["energy"]) for r in done) else 1


if __name__ == "__main__":
    sys.exit(main())
