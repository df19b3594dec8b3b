"""Does the paper's own minimiser, stopped where its ftol stops it, explain its exponents?
(issue 16, first pass)

    python examples/paper_solver.py [--budget 120] [--out paper_solver.json]
    python examples/paper_solver.py --side 20 --ref-amplitude 0.003 --budget 5 --points 2

The paper's rule-mode sweeps (A ~ h^2 at S = side/2; A ~ 1/S at h = 0.127 a, S from
the study's grid scaled to the side), each point from our cone start minimised by
:class:`~ase_sheet.recipes_cg.RecipesCG` (Numerical Recipes' frprmn) in one long run
of at most ``--budget`` seconds; the state at which each ftol of 1e-4 ... 1e-12 would
have stopped is kept, measured as the study does (width, beta) and compared with the
Newton minimum reached from the last kept state (fmax 1e-9).  Prints, per ftol, the
width exponents (95 % t intervals) beside the converged ones and the paper's, and the
states' errors.  Results go to ``--out`` point by point (a rerun resumes).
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

from ase_sheet.recipes_cg import RecipesCG
from ase_sheet.relaxation import ConvergenceWarning, relax
from ase_sheet.scenes import crescent
from ase_sheet.scenes.crescent import analyze
from ase_sheet.studies.fit import loglog_fit
from ase_sheet.studies.paper import SEPARATIONS, THICKNESSES

FTOLS = (1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12)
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


def run_point(p: dict, side: int, budget: float, iterations: int | None = None) -> dict:
    """One long RecipesCG run from the cone start (at most ``budget`` s and, if given,
    ``iterations`` CG iterations); the states where each ftol stops."""
    from threadpoolctl import threadpool_limits

    warnings.simplefilter("ignore", ConvergenceWarning)
    with threadpool_limits(limits=1):
        atoms = crescent(side=side, thickness=p["h"], separation=p["S"], amplitude=p["A"])
        opt = RecipesCG(atoms, ftol=min(FTOLS), logfile=None)
        kept, t0 = {}, time.perf_counter()
        for _ in opt.irun(fmax=0, steps=10**7):
            if opt.history:
                crit = opt.history[-1]["criterion"]
                for ftol in FTOLS:
                    if ftol not in kept and crit <= ftol:
                        kept[ftol] = (atoms.positions.copy(), time.perf_counter() - t0,
                                      opt.history[-1]["evaluations"], len(opt.history))
            if opt.ftol_met or time.perf_counter() - t0 > budget or (
                    iterations is not None and len(opt.history) >= iterations):
                break
        wall = time.perf_counter() - t0
        states = {}
        for ftol, (pos, t, evals, its) in kept.items():
            atoms.positions = pos
            states[f"{ftol:g}"] = {**measure(atoms), "wall": t, "evaluations": evals,
                                   "iterations": its}
        # the converged reference: Newton from the last CG state
        ref = relax(atoms, fmax=1e-9, quiet=True)
        return {**p, "cg_wall": wall, "states": states,
                "newton": {**measure(atoms), "converged": ref.converged}}


def report(results: list[dict]) -> str:
    lines = [f"{'ftol':>7} {'sweep':>5} {'n':>2} {'width slope [95 % CI]':>24} "
             f"{'paper':>6} {'max |dE/E|':>10} {'max |dw/w|':>10} {'max net F':>9} "
             f"{'CG s':>6} {'no tip':>7}"]
    for ftol in [*(f"{f:g}" for f in FTOLS), "newton"]:
        for sweep in ("h", "S"):
            rows = [r for r in results if r["sweep"] == sweep]
            got = [r["newton"] if ftol == "newton" else r["states"].get(ftol) for r in rows]
            if not rows or any(g is None or g["width"] is None for g in got):
                missing = sum(g is None for g in got)
                lines.append(f"{ftol:>7} {sweep:>5}  (not reached at {missing} of "
                             f"{len(rows)} points within the budget)")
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
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--ref-amplitude", type=float, default=1.0, help="A at h 0.102, S side/2")
    ap.add_argument("--budget", type=float, default=120.0, help="s of CG per point")
    ap.add_argument("--iterations", type=int, default=None,
                    help="CG iterations per point at most (a budget that does not depend "
                    "on the machine's load)")
    ap.add_argument("--points", type=int, default=6, help="points per sweep")
    ap.add_argument("--workers", type=int, default=2, help="processes (0: this one)")
    ap.add_argument("--out", default="paper_solver.json")
    args = ap.parse_args(argv)
    out = Path(args.out)
    done = json.loads(out.read_text()) if out.exists() else []
    key = {(r["sweep"], r["h"], r["S"]) for r in done}
    todo = [p for p in points(args.side, args.ref_amplitude, args.points)
            if (p["sweep"], p["h"], p["S"]) not in key]
    print(f"{len(todo)} points to run ({len(done)} stored), {args.budget:g} s of CG each",
          flush=True)
    t0 = time.perf_counter()
    def finished():
        if args.workers == 0:
            yield from (run_point(p, args.side, args.budget, args.iterations) for p in todo)
            return
        with ProcessPoolExecutor(max_workers=args.workers) as ex:
            futures = [ex.submit(run_point, p, args.side, args.budget, args.iterations)
                       for p in todo]
            yield from (f.result() for f in futures)

    for r in finished():
        done.append(r)
        out.write_text(json.dumps(done, indent=1))
        print(f"  {r['sweep']}: h {r['h']:.4g} S {r['S']:.4g}: ftol reached "
              f"{', '.join(r['states']) or 'none'} in {r['cg_wall']:.0f} s "
              f"(elapsed {time.perf_counter() - t0:.0f} s)", flush=True)
    done.sort(key=lambda r: (r["sweep"], r["h"], r["S"]))
    print(report(done))
    return 0 if all(math.isfinite(r["newton"]["energy"]) for r in done) else 1


if __name__ == "__main__":
    sys.exit(main())
