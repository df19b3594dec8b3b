"""Does the fixed-beta width exponent depend on the lattice spacing?

    python examples/lattice_exponent.py [--side 60] [--db lattice_exponent.db]

The scaling study finds width ~ h^0.9-1.0 at fixed beta where the paper has h^0.475
(docs/paper_study.md).  Its lattice check (examples/lattice_spacing.py) compares one
state; this compares the slope.  The medium-deformation thickness sweep (beta =
2.743, S = 30, h = 0.0803, 0.102, 0.1295) is relaxed on the study's lattice (side 60)
and on one of half the spacing (side 120: h, S doubled in its lattice units).  The
fine sweep starts from the coarse reference state scaled by two (``similar_scene``),
its amplitude solved for the same beta, and continues from there like any series;
every point's A is solved for beta within 0.001 rad.  Both sweeps are stored in
``--db`` (a rerun resumes).  Prints width / h per point on both lattices, the slopes
with 95 % intervals and how converged each state is.  About 6 minutes (one core).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np

from ase_sheet.studies.fit import loglog_fit
from ase_sheet.studies.series import Series, run_series
from ase_sheet.studies.store import StudyStore

BETA = 2.743
THICKNESSES = (0.0803, 0.102, 0.1295)  # the study's grid around the reference h


def fine_seed(store: StudyStore, coarse_seed, side: int, margin: float) -> None:
    """The reference scene on the halved lattice, beta matched, stored as fine/seed#0."""
    from ase_sheet.analysis.report import analyze
    from ase_sheet.relaxation import ConvergenceWarning, relax
    from ase_sheet.scenes.crescent import find_amplitude, similar_scene

    t0 = time.perf_counter()
    atoms = similar_scene(store.atoms(coarse_seed), 2)
    opts = {"tip_margin": margin, "dent_margin": margin}
    print(f"fine reference (side {2 * side}) from the coarse state scaled by two ...",
          flush=True)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        _, history = find_amplitude(atoms, BETA, tol=0.001, fmax=1e-9, log=sys.stdout,
                                    beta_options=opts)
        result = relax(atoms, fmax=1e-9, quiet=True)  # already there: one evaluation
    rec = dict(result.todict(), wall_time=time.perf_counter() - t0, substeps=len(history))
    store.save(atoms, "fine/seed", 0, analyze(atoms, **opts), rec, history, "beta")


def table(store: StudyStore, name: str, scale: float) -> dict:
    rows = store.rows(name)
    return {
        "h": np.array([r.thickness / scale for r in rows]),  # in units of the coarse a
        "w_h": np.array([r.width / r.thickness for r in rows]),
        "beta": np.array([r.beta for r in rows]),
        "fmax": np.array([r.fmax_reached for r in rows]),
        "converged": all(r.converged for r in rows),
        "wall": sum(r.wall_time for r in rows),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=60, help="the coarse lattice's side")
    ap.add_argument("--db", default="lattice_exponent.db")
    ap.add_argument("--margin", type=float, default=4.0, help="tip/dent margins, coarse a")
    args = ap.parse_args(argv)
    side, m = args.side, args.margin
    store = StudyStore(args.db)
    ref = {"thickness": 0.102, "separation": side / 2}
    coarse_opts = {"tip_margin": m, "dent_margin": m}
    seed = Series("coarse/seed", side, [ref], "rule", 1.0, ref, analysis=coarse_opts)
    run_series(seed, store)
    pts = [{"thickness": h, "separation": side / 2} for h in THICKNESSES]
    coarse = Series("coarse", side, pts, "beta", "seed", ref, beta=BETA, beta_tol=0.001,
                    seed=("coarse/seed", 0), analysis=coarse_opts)
    # the coarse reference point is the seed itself: solve it for beta there first
    run_series(coarse, store)
    if store.find("fine/seed", 0) is None:
        fine_seed(store, store.find("coarse", THICKNESSES.index(0.102)), side, 2 * m)
    fref = {"thickness": 2 * ref["thickness"], "separation": 2 * ref["separation"]}
    fpts = [{"thickness": 2 * p["thickness"], "separation": 2 * p["separation"]} for p in pts]
    fine = Series("fine", 2 * side, fpts, "beta", "seed", fref, beta=BETA, beta_tol=0.001,
                  seed=("fine/seed", 0), analysis={"tip_margin": 2 * m, "dent_margin": 2 * m})
    run_series(fine, store)

    tabs = {f"a (side {side})": table(store, "coarse", 1.0),
            f"a/2 (side {2 * side})": table(store, "fine", 2.0)}
    print(f"\nfixed beta {BETA} (tol 0.001), S = {side / 2:g} a; h in units of the "
          "coarse a")
    print(f"{'lattice':>16} {'h':>7} {'beta':>7} {'width/h':>8} {'fmax':>8}")
    for lab, t in tabs.items():
        for h, b, w, f in zip(t["h"], t["beta"], t["w_h"], t["fmax"], strict=True):
            print(f"{lab:>16} {h:7.4f} {b:7.4f} {w:8.2f} {f:8.1e}")
    print()
    slopes = {}
    for lab, t in tabs.items():
        fit = loglog_fit(t["h"], t["w_h"] * t["h"])
        slopes[lab] = fit["slope"]
        lo, hi = fit["slope_ci"]
        print(f"width ~ h^s on {lab}: s = {fit['slope']:.3f} [{lo:.3f}, {hi:.3f}] "
              f"(all converged: {t['converged']}, {t['wall']:.0f} core-s)")
    (a, b) = slopes.values()
    print(f"halving a moves the slope by {b - a:+.3f}")
    return 0 if all(t["converged"] for t in tabs.values()) and math.isfinite(b - a) else 1


if __name__ == "__main__":
    sys.exit(main())
