"""Do the fixed-beta width exponents depend on the lattice spacing, or on the sheet size?

    python examples/slope_checks.py lattice [--side 60] [--db slope_checks.db]
    python examples/slope_checks.py size [--side 60] [--large 90] [--db slope_checks.db]
    python examples/slope_checks.py size --side 20 --large 24 --separation 10 \
        --amplitude 0.003 --beta 2.62 --thicknesses 0.095 0.102 --db tiny.db   # seconds

The scaling study finds width ~ h^0.9-1.0 at fixed beta where the paper has h^0.475
(docs/results/paper_study.md).  Both checks relax the medium-deformation thickness sweep
(beta = 2.743, S = 30, h = 0.0803, 0.102, 0.1295; every point's A solved for beta
within 0.001 rad, by continuation from the reference point) on the study's sheet
(side 60) and on a second one, and compare width / h point by point and the slopes:

* ``lattice``: half the spacing (side 120, h and S doubled in its lattice units); the
  fine sweep starts from the coarse reference state scaled by two (``similar_scene``)
  with its amplitude solved for the same beta.  ~6 minutes on one core.
* ``size``: the same spacing on a larger sheet (``--large`` side, the boundary
  farther from the crescent) with the six centres where they are on the study's
  sheet (``span``; the paper's placement would move the outer ones out with the
  side), from its own cold start.  ~8 minutes on one core at side 90, ~15 at 120.

States go to ``--db`` (shared by both checks; a rerun resumes).  Prints width / h per
point, the slopes with 95 % intervals and how converged each state is.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np

from ase_sheet.studies.chain import run_series
from ase_sheet.studies.fit import loglog_fit
from ase_sheet.studies.paper.study import crescent_series
from ase_sheet.studies.store import StudyStore

BETA = 2.743
THICKNESSES = (0.0803, 0.102, 0.1295)  # the study's grid around the reference h


def fine_seed(store: StudyStore, coarse_seed, side: int, margin: float,
              beta: float = BETA) -> None:
    """The reference scene on the halved lattice, beta matched, stored as fine/seed#0."""
    from ase_sheet.relaxation import ConvergenceWarning, relax
    from ase_sheet.scenes.crescent import analyze, find_amplitude, similar_scene

    t0 = time.perf_counter()
    atoms = similar_scene(store.atoms(coarse_seed), 2)
    opts = {"tip_margin": margin, "dent_margin": margin}
    print(f"fine reference (side {2 * side}) from the coarse state scaled by two ...",
          flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # recorded in the row
        _, history = find_amplitude(atoms, beta, tol=0.001, fmax=1e-9, log=sys.stdout,
                                    beta_options=opts)
        result = relax(atoms, fmax=1e-9, log=None)  # already there: one evaluation
    rec = dict(result.todict(), wall_time=time.perf_counter() - t0, substeps=len(history))
    store.save(atoms, "fine/seed", 0, analyze(atoms, **opts), rec, history, "hold")


def table(store: StudyStore, name: str, scale: float) -> dict:
    rows = store.rows(name)
    return {
        "h": np.array([r.thickness / scale for r in rows]),  # in units of the coarse a
        "w_h": np.array([r.width / r.thickness for r in rows]),
        "beta": np.array([r.beta for r in rows]),
        "fmax": np.array([r.fmax_reached for r in rows]),
        "converged": all(r.converged for r in rows),
        "tip": np.array([bool(r.data["measurements"]["flags"].get("sharp_tip"))
                         for r in rows]),
        "wall": sum(r.wall_time for r in rows),
    }


def sweep(store: StudyStore, name: str, side: int, scale: float, margin: float,
          seed: tuple, S: float = 30.0, beta: float = BETA,
          thicknesses: tuple = THICKNESSES) -> None:
    """The fixed-beta sweep on ``side`` (h, S times ``scale``) from ``seed``."""
    ref = {"thickness": 0.102 * scale, "separation": S * scale}
    pts = [{"thickness": h * scale, "separation": S * scale} for h in thicknesses]
    s = crescent_series(name, side, pts, "beta", "seed", ref, beta=beta, beta_tol=0.001,
                        seed=seed, analysis={"tip_margin": margin * scale,
                                             "dent_margin": margin * scale})
    run_series(s, store)  # the reference point (the seed's) is solved for beta first


def cold_seed(store: StudyStore, name: str, side: int, margin: float,
              span: float | None = None, S: float = 30.0, amplitude: float = 1.0) -> tuple:
    """The reference scene relaxed from its cold start on ``side``, stored as name#0."""
    ref = {"thickness": 0.102, "separation": S}
    opts = {"tip_margin": margin, "dent_margin": margin}
    run_series(crescent_series(name, side, [ref], "rule", amplitude, ref, analysis=opts,
                               span=span), store)
    return (name, 0)


def report(store: StudyStore, tabs: dict, beta: float = BETA, S: float = 30.0) -> bool:
    print(f"\nfixed beta {beta} (tol 0.001), S = {S:g} a; h in units of the study's a")
    print(f"{'sheet':>18} {'h':>7} {'beta':>7} {'width/h':>8} {'fmax':>8} sharp tip")
    for lab, t in tabs.items():
        for h, b, w, f, tip in zip(t["h"], t["beta"], t["w_h"], t["fmax"], t["tip"],
                                   strict=True):
            print(f"{lab:>18} {h:7.4f} {b:7.4f} {w:8.2f} {f:8.1e} {'yes' if tip else 'NO'}")
    print()
    slopes = []
    for lab, t in tabs.items():
        fit = loglog_fit(t["h"], t["w_h"] * t["h"])
        slopes.append(fit["slope"])
        lo, hi = fit["slope_ci"]
        ci = (f"[{lo:.3f}, {hi:.3f}] ({fit['dof']} dof)" if fit["dof"] >= 1
              else f"(n {fit['n']}: no interval)")
        print(f"width ~ h^s on {lab}: s = {fit['slope']:.3f} {ci} "
              f"(all converged: {t['converged']}, {t['wall']:.0f} core-s)")
    (a, b), (ta, tb) = slopes, tabs.values()
    change = ", ".join(f"{100 * (y / x - 1):+.1f} %" for x, y in zip(ta["w_h"], tb["w_h"],
                                                                      strict=True))
    print(f"width/h changes by {change}; the slope by {b - a:+.3f}")
    if not all(t["tip"].all() for t in tabs.values()):
        print("NOT a comparison of crescents: some states have no sharp tip (see the table)")
    return (all(t["converged"] and t["tip"].all() for t in tabs.values())
            and math.isfinite(b - a))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("check", choices=("lattice", "size"))
    ap.add_argument("--side", type=int, default=60, help="the study's side")
    ap.add_argument("--large", type=int, default=90, help="the larger sheet's side (size)")
    ap.add_argument("--db", default="slope_checks.db")
    ap.add_argument("--margin", type=float, default=4.0, help="tip/dent margins (study a)")
    ap.add_argument("--separation", type=float, default=30.0, help="S (study a)")
    ap.add_argument("--amplitude", type=float, default=1.0, help="the cold seed's A")
    ap.add_argument("--beta", type=float, default=BETA, help="the fixed beta (rad)")
    ap.add_argument("--thicknesses", type=float, nargs="+", default=list(THICKNESSES),
                    help="h of the sweep (study a); must include 0.102, the reference")
    args = ap.parse_args(argv)
    if 0.102 not in args.thicknesses:
        ap.error("--thicknesses must include the reference h = 0.102")
    side, m, S, beta = args.side, args.margin, args.separation, args.beta
    hs = tuple(args.thicknesses)
    store = StudyStore(args.db)
    seed = cold_seed(store, "base/seed", side, m, S=S, amplitude=args.amplitude)
    sweep(store, "base", side, 1.0, m, seed, S, beta, hs)
    tabs = {f"side {side}": table(store, "base", 1.0)}
    if args.check == "lattice":
        if store.find("fine/seed", 0) is None:
            fine_seed(store, store.find("base", hs.index(0.102)), side, 2 * m, beta)
        sweep(store, "fine", 2 * side, 2.0, m, ("fine/seed", 0), S, beta, hs)
        tabs[f"side {2 * side}, a/2"] = table(store, "fine", 2.0)
    else:
        if args.large <= side:
            ap.error("--large must exceed --side")
        name = f"large{args.large}_span"
        # the centres where they are on the study's sheet, not the paper's side*sqrt(3)/4
        seed = cold_seed(store, f"{name}/seed", args.large, m, span=side * math.sqrt(3) / 4,
                         S=S, amplitude=args.amplitude)
        sweep(store, name, args.large, 1.0, m, seed, S, beta, hs)
        tabs[f"side {args.large}"] = table(store, name, 1.0)
    return 0 if report(store, tabs, beta, S) else 1


if __name__ == "__main__":
    sys.exit(main())
