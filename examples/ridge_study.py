"""The stretching ridge's sweeps (issue 13): the ridge scene across X/h, angle, size
and lattice spacing, stored and resumable, with fits and a figure.

    python examples/ridge_study.py [--out ridge_study] [--workers 2] [--small]

Series (lattice units, k = 1; the frame ``width`` = ``length`` = X):

* ``thickness``: X = 48, alpha = 1, h = 0.4 ... 0.00625 (X/h 120 ... 7680), continued
  from thick to thin;
* ``angle``: X = 48, h = 0.025, alpha = 0.25 ... 1.4, continued upwards;
* ``length24``, ``length48``, ``length96``: h = 0.025, alpha = 1, one cold start each
  (``length48`` is also the ``thickness`` point h = 0.025 reached by continuation:
  the two paths must give the same state);
* ``spacing``: X = 48, h = 0.025, alpha = 1 on a mesh of spacing 0.5 (4x the nodes).

Fits (log-log, 95 % t intervals; every point of a series, fixed before looking):
E/kappa against X/h (theory 1/3) and against alpha (7/3), the midpoint sag and ridge
radius against h (1/3) and against X (2/3).  Writes OUT/study.db, OUT/results.json,
OUT/report.md and OUT/ridge_study.png; ``--small`` runs a reduced set (CI).
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

from ase_sheet.outputs import save_figure
from ase_sheet.studies.fit import loglog_fit
from ase_sheet.studies.script import study_main
from ase_sheet.studies.series import Series
from ase_sheet.studies.store import StudyStore

THICKNESSES = (0.4, 0.2, 0.1, 0.05, 0.025, 0.0125, 0.00625)
ANGLES = (0.25, 0.35, 0.5, 0.7, 1.0, 1.4)
LENGTHS = (24, 48, 96)
THEORY = {"E_vs_X_over_h": 1 / 3, "E_vs_angle": 7 / 3, "sag_vs_h": 1 / 3,
          "radius_vs_h": 1 / 3, "sag_vs_X": 2 / 3, "radius_vs_X": 2 / 3}


def study(small: bool = False) -> list[Series]:
    X = 24.0 if small else 48.0
    frame = {"length": X, "width": X}
    hs = THICKNESSES[2:5] if small else THICKNESSES
    angles = ANGLES[2:5] if small else ANGLES
    lengths = LENGTHS[:2] if small else LENGTHS
    out = [
        Series("thickness", [{"thickness": h} for h in hs], scene="ridge",
               fixed={**frame, "angle": 1.0}),
        Series("angle", [{"angle": a} for a in angles], scene="ridge",
               fixed={**frame, "thickness": 0.025}),
        Series("spacing", [{"thickness": 0.025}] + ([] if small else [{"thickness": 0.00625}]),
               scene="ridge",
               fixed={**frame, "angle": 1.0, "spacing": 0.5}),
    ]
    out += [Series(f"length{L}", [{"thickness": 0.025}], scene="ridge",
                   fixed={"length": float(L), "width": float(L), "angle": 1.0})
            for L in lengths]
    return out


def _row(r) -> dict:
    m = r.data["measurements"]
    return {"length": r.length, "width": r.width, "angle": r.angle, "thickness": r.thickness,
            "spacing": r.spacing, "nodes": r.natoms, "energy": r.energy_total,
            **m["ridge"], "fmax": m["state"]["fmax"], "net_force": m["state"]["net_force"],
            "converged": bool(r.converged), "steps": r.data["relax"]["steps"],
            "wall": r.wall_time}


def _fit(x, y, theory) -> dict:
    f = loglog_fit(x, y)
    return {"slope": f["slope"], "ci": list(f["slope_ci"]), "n": f["n"], "theory": theory}


def analyse(url: str, series: list[Series]) -> dict:
    store = StudyStore(url)
    rows = {s.name: [_row(r) for r in store.rows(s.name)] for s in series}
    th, an = rows["thickness"], rows["angle"]
    lengths = sorted((r for name, rs in rows.items() if name.startswith("length") for r in rs),
                     key=lambda r: r["length"])
    fits = {
        "E_vs_X_over_h": _fit([r["X_over_h"] for r in th],
                              [r["energy_over_kappa"] for r in th], THEORY["E_vs_X_over_h"]),
        "E_middle_vs_X_over_h": _fit([r["X_over_h"] for r in th],
                                     [r["energy_middle_over_kappa"] for r in th],
                                     THEORY["E_vs_X_over_h"]),
        "sag_vs_h": _fit([r["thickness"] for r in th], [r["sag"] for r in th],
                         THEORY["sag_vs_h"]),
        "radius_vs_h": _fit([r["thickness"] for r in th], [r["radius_mid"] for r in th],
                            THEORY["radius_vs_h"]),
        "E_vs_angle": _fit([r["angle"] for r in an], [r["energy_over_kappa"] for r in an],
                           THEORY["E_vs_angle"]),
        "sag_vs_X": _fit([r["length"] for r in lengths], [r["sag"] for r in lengths],
                         THEORY["sag_vs_X"]),
        "radius_vs_X": _fit([r["length"] for r in lengths],
                            [r["radius_mid"] for r in lengths], THEORY["radius_vs_X"]),
    }
    # local slopes of E/kappa between neighbours: the approach to 1/3
    xs = np.log([r["X_over_h"] for r in th])
    es = np.log([r["energy_over_kappa"] for r in th])
    local = [{"X_over_h": float(np.exp(0.5 * (xs[i] + xs[i + 1]))),
              "slope": float((es[i + 1] - es[i]) / (xs[i + 1] - xs[i]))}
             for i in range(len(th) - 1)]
    same = [r for r in th if r["thickness"] == 0.025]
    cold = [r for r in lengths if r["length"] == th[0]["length"]] if th else []
    checks = {}
    if same and cold:
        checks["paths"] = {"continued": same[0]["energy"], "cold": cold[0]["energy"],
                           "relative": abs(same[0]["energy"] / cold[0]["energy"] - 1)}
    checks["spacing"] = []
    for fine in rows["spacing"]:
        coarse = [r for r in th if r["thickness"] == fine["thickness"]]
        if coarse:
            checks["spacing"].append({"thickness": fine["thickness"], **{
                k: {"a=1": coarse[0][k], "a=0.5": fine[k], "relative": fine[k] / coarse[0][k] - 1}
                for k in ("energy_over_kappa", "energy_middle_over_kappa",
                          "bending_over_stretching_middle", "sag", "radius_mid")}})
    every = [r for rs in rows.values() for r in rs]
    conv = {"n": len(every), "all_converged": all(r["converged"] for r in every),
            "max_fmax": max(r["fmax"] for r in every),
            "max_net_force": max(r["net_force"] for r in every)}
    return {"rows": rows, "fits": fits, "local_slopes": local, "checks": checks,
            "convergence": conv}


def report(res: dict) -> str:
    lines = ["# Ridge study (examples/ridge_study.py)", "",
             f"{res['convergence']['n']} states, all converged: "
             f"{res['convergence']['all_converged']} (max fmax "
             f"{res['convergence']['max_fmax']:.1e} k a, max net force "
             f"{res['convergence']['max_net_force']:.1e})", "",
             "| series | X | alpha | h | a | X/h | E/kappa | E_middle/kappa | B/S sheet | "
             "B/S middle | B/S midpoint | sag (a) | R_mid (a) | fmax | steps | s |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for name, rs in res["rows"].items():
        for r in rs:
            lines.append(
                f"| {name} | {r['length']:g} | {r['angle']:g} | {r['thickness']:g} | "
                f"{r['spacing']:g} | {r['X_over_h']:.4g} | {r['energy_over_kappa']:.4f} | "
                f"{r['energy_middle_over_kappa']:.4f} | "
                f"{r['bending_over_stretching']:.3f} | "
                f"{r['bending_over_stretching_middle']:.3f} | "
                f"{r['bending_over_stretching_midpoint']:.3f} | {r['sag']:.4f} | "
                f"{r['radius_mid']:.3f} | {r['fmax']:.0e} | {r['steps']} | {r['wall']:.1f} |")
    lines += ["", "| fit | slope [95 % CI] | n | theory |", "|---|---|---|---|"]
    for name, f in res["fits"].items():
        lo, hi = f["ci"]
        ci = f"[{lo:.3f}, {hi:.3f}]" if np.isfinite(lo) else "(2 points: no CI)"
        lines.append(f"| {name} | {f['slope']:.3f} {ci} | {f['n']} | {f['theory']:.3f} |")
    lines += ["", "Local slopes of E/kappa against X/h (neighbouring thicknesses):", ""]
    lines += [f"- X/h ~ {s['X_over_h']:.0f}: {s['slope']:.3f}" for s in res["local_slopes"]]
    if "paths" in res["checks"]:
        p = res["checks"]["paths"]
        lines += ["", f"Same point by two paths (continued in h vs cold): energies "
                  f"{p['continued']:.12e} and {p['cold']:.12e}, relative {p['relative']:.1e}."]
    for chk in res["checks"]["spacing"]:
        X = res["rows"]["spacing"][0]["length"]
        lines += ["", f"Lattice spacing halved (a = 0.5) at X = {X:g}, h = {chk['thickness']:g}, "
                  "alpha = 1:", ""]
        for k, v in chk.items():
            if k != "thickness":
                lines.append(f"- {k}: {v['a=1']:.5g} (a = 1) -> {v['a=0.5']:.5g} (a = 0.5), "
                             f"{100 * v['relative']:+.2f} %")
    return "\n".join(lines) + "\n"


def figure(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    th, an = res["rows"]["thickness"], res["rows"]["angle"]
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.2))
    x = np.array([r["X_over_h"] for r in th])
    ax = axs[0]
    ax.loglog(x, [r["energy_over_kappa"] for r in th], "o-", label="E / kappa")
    em = np.array([r["energy_middle_over_kappa"] for r in th])
    ax.loglog(x, em, "s-", label="E in the middle half |x| <= X/4, / kappa")
    ax.loglog(x, em[-1] * (x / x[-1]) ** (1 / 3), "k--", label="(X/h)^(1/3)")
    ax.set_xlabel("X / h")
    ax.legend()
    ax = axs[1]
    ax.semilogx(x, [r["bending_over_stretching"] for r in th], "o-", label="sheet")
    ax.semilogx(x, [r["bending_over_stretching_middle"] for r in th], "s-",
                label="middle half |x| <= X/4")
    ax.semilogx(x, [r["bending_over_stretching_midpoint"] for r in th], "^-",
                label="across the midpoint")
    fine = res["rows"]["spacing"]
    ax.semilogx([r["X_over_h"] for r in fine], [r["bending_over_stretching_middle"] for r in fine],
                "s", mfc="none", ms=10, color="C1", label="middle half, a = 0.5")
    ax.axhline(5, color="k", ls="--", label="5 (Lobkovsky & Witten 1997)")
    ax.set_xlabel("X / h")
    ax.set_ylabel("bending / stretching")
    ax.legend()
    ax = axs[2]
    a = np.array([r["angle"] for r in an])
    e = np.array([r["energy_over_kappa"] for r in an])
    ax.loglog(a, e, "o-", label="E / kappa")
    ax.loglog(a, e[-1] * (a / a[-1]) ** (7 / 3), "k--", label="alpha^(7/3)")
    ax.set_xlabel("alpha (rad)")
    ax.legend()
    c = res["convergence"]
    fig.suptitle(f"ridge study: X = {th[0]['length']:g} a; {c['n']} states, max fmax "
                 f"{c['max_fmax']:.0e} k a")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    return study_main(argv, __doc__.splitlines()[0], "ridge", study, analyse, report, figure)


if __name__ == "__main__":
    sys.exit(main())
