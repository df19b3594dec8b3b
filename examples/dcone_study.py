"""The d-cone's sweeps (issue 13): depth, thickness, ring size and lattice spacing,
stored and resumable, with fits and a figure.

    python examples/dcone_study.py [--out dcone_study] [--workers 2] [--small]

Series (lattice units, k = 1; disc radius 1.5 R; mesh spacing 0.5 unless stated):

* ``depth``: R = 16, h = 0.1, d = 0.8 ... 2.4 (d/R 0.05 ... 0.15), continued upwards;
* ``thickness``: R = 16, d = 1.6, h = 0.2 ... 0.025, continued downwards;
* ``support12``, ``support16``, ``support20``: h = 0.1, d = 0.1 R, one cold start each;
* ``coarse``: the point R = 16, h = 0.1, d = 1.6 on the mesh of spacing 1 (the
  lattice check: the main series' spacing is half of it).

Fits (log-log, 95 % t intervals, every point of a series): F against d, R_c against h
and R (theory h^(1/3) R^(2/3)), the rim's |k_small / k_large| against h (Wang & Witten
2011: (h/R)^(1/3)).  Writes OUT/study.db, OUT/results.json, OUT/report.md and
OUT/dcone_study.png; ``--small`` runs a reduced set at spacing 1 (CI).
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

DEPTHS = (0.8, 1.2, 1.6, 2.4)
THICKNESSES = (0.2, 0.1, 0.05, 0.025)
SUPPORTS = (12, 16, 20)
KEYS = ("force", "force_R_over_kappa", "lifted_angle", "angle_resolution", "core_radius",
        "core_radius_half",
        "ring_takeoff_excess_ratio", "generator_curvature_slope", "rim_curvature_ratio")


def study(small: bool = False) -> list[Series]:
    a = 1.0 if small else 0.5
    disc = {"radius": 24.0, "support": 16.0, "spacing": a}
    depths = DEPTHS[1:3] if small else DEPTHS
    hs = THICKNESSES[:2] if small else THICKNESSES
    out = [
        Series("depth", [{"depth": d} for d in depths], scene="dcone",
               fixed={**disc, "thickness": 0.1}),
        Series("thickness", [{"thickness": h} for h in hs], scene="dcone",
               fixed={**disc, "depth": 1.6}),
    ]
    out += [Series(f"support{R}", [{"thickness": 0.1}], scene="dcone",
                   fixed={"radius": 1.5 * R, "support": float(R), "depth": 0.1 * R,
                          "spacing": a})
            for R in (SUPPORTS[:2] if small else SUPPORTS)]
    if not small:
        out.append(Series("coarse", [{"thickness": 0.1}], scene="dcone",
                          fixed={**disc, "spacing": 1.0, "depth": 1.6}))
    return out


def _row(r) -> dict:
    m = r.data["measurements"]
    return {"radius": r.radius, "support": r.support, "depth": r.depth,
            "thickness": r.thickness, "spacing": r.spacing, "nodes": r.natoms,
            "energy": r.energy_total, **{k: m["dcone"][k] for k in KEYS},
            "check": m.get("check", {}).get("message", ""),
            "fmax": m["state"]["fmax"], "net_force": m["state"]["net_force"],
            "converged": bool(r.converged), "steps": r.data["relax"]["steps"],
            "wall": r.wall_time}


def _fit(x, y, theory) -> dict:
    ok = [(a, b) for a, b in zip(x, y, strict=True) if np.isfinite(b) and b > 0]
    if len(ok) < 2:
        return {"slope": float("nan"), "ci": [float("nan")] * 2, "n": len(ok),
                "theory": theory}
    f = loglog_fit(*zip(*ok, strict=True))
    return {"slope": f["slope"], "ci": list(f["slope_ci"]), "n": f["n"], "theory": theory}


def analyse(url: str, series: list[Series]) -> dict:
    store = StudyStore(url)
    rows = {s.name: [_row(r) for r in store.rows(s.name)] for s in series}
    dep, th = rows["depth"], rows["thickness"]
    sup = sorted((r for n, rs in rows.items() if n.startswith("support") for r in rs),
                 key=lambda r: r["support"])
    fits = {
        "F_vs_depth": _fit([r["depth"] for r in dep], [r["force"] for r in dep], None),
        "Rc_vs_h": _fit([r["thickness"] for r in th], [r["core_radius"] for r in th], 1 / 3),
        "Rc_vs_R": _fit([r["support"] for r in sup], [r["core_radius"] for r in sup], 2 / 3),
        "Rc_vs_depth": _fit([r["depth"] for r in dep], [r["core_radius"] for r in dep], None),
        "Rhalf_vs_h": _fit([r["thickness"] for r in th], [r["core_radius_half"] for r in th],
                           1 / 3),
        "Rhalf_vs_R": _fit([r["support"] for r in sup], [r["core_radius_half"] for r in sup],
                           2 / 3),
        "Rhalf_vs_depth": _fit([r["depth"] for r in dep],
                               [r["core_radius_half"] for r in dep], None),
        "rim_ratio_vs_h": _fit([r["thickness"] for r in th],
                               [abs(r["rim_curvature_ratio"]) for r in th], 1 / 3),
    }
    checks = {}
    if "coarse" in rows and rows["coarse"]:
        c = rows["coarse"][0]
        fine = [r for r in th if r["thickness"] == c["thickness"]]
        if fine:
            f = fine[0]
            checks["spacing"] = {k: {"a=1": c[k], f"a={f['spacing']:g}": f[k],
                                     "relative": f[k] / c[k] - 1 if c[k] else float("nan")}
                                 for k in ("force", "lifted_angle", "core_radius",
                                           "core_radius_half",
                                           "ring_takeoff_excess_ratio",
                                           "generator_curvature_slope", "rim_curvature_ratio")}
    every = [r for rs in rows.values() for r in rs]
    conv = {"n": len(every), "all_converged": all(r["converged"] for r in every),
            "max_fmax": max(r["fmax"] for r in every),
            "max_net_force": max(r["net_force"] for r in every)}
    return {"rows": rows, "fits": fits, "checks": checks, "convergence": conv}


def report(res: dict) -> str:
    c = res["convergence"]
    lines = ["# d-cone study (examples/dcone_study.py)", "",
             f"{c['n']} states, all converged: {c['all_converged']} (max fmax "
             f"{c['max_fmax']:.1e} k a, max net force {c['max_net_force']:.1e})", "",
             "| series | R | d/R | h | a | nodes | F (k a) | F R/kappa | lifted (deg) | "
             "R_c (a) | R_half (a) | take-off excess / uniform | generator slope | "
             "rim k_s/k_l | fmax | steps | s |", "|" + "---|" * 17]
    for name, rs in res["rows"].items():
        for r in rs:
            lines.append(
                f"| {name} | {r['support']:g} | {r['depth'] / r['support']:.3g} | "
                f"{r['thickness']:g} | {r['spacing']:g} | {r['nodes']} | {r['force']:.5g} | "
                f"{r['force_R_over_kappa']:.4g} | {r['lifted_angle']:.1f} +- "
                f"{r['angle_resolution']:.1f} | {r['core_radius']:.3f} | "
                f"{r['core_radius_half']:.3f} | "
                f"{r['ring_takeoff_excess_ratio']:.3f} | {r['generator_curvature_slope']:.3f} | "
                f"{r['rim_curvature_ratio']:.3f} | {r['fmax']:.0e} | {r['steps']} | "
                f"{r['wall']:.1f} |")
    lines += ["", "| fit | slope [95 % CI] | n | theory |", "|---|---|---|---|"]
    for name, f in res["fits"].items():
        lo, hi = f["ci"]
        ci = f"[{lo:.3f}, {hi:.3f}]" if np.isfinite(lo) else "(no CI)"
        th = "-" if f["theory"] is None else f"{f['theory']:.3f}"
        lines.append(f"| {name} | {f['slope']:.3f} {ci} | {f['n']} | {th} |")
    if "spacing" in res["checks"]:
        lines += ["", "Lattice spacing halved at R = 16, h = 0.1, d = 1.6:", ""]
        for k, v in res["checks"]["spacing"].items():
            a, b = (x for x in v if x != "relative")
            lines.append(f"- {k}: {v[a]:.5g} ({a}) -> {v[b]:.5g} ({b}), "
                         f"{100 * v['relative']:+.1f} %")
    return "\n".join(lines) + "\n"


def figure(res: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dep, th = res["rows"]["depth"], res["rows"]["thickness"]
    fig, axs = plt.subplots(1, 3, figsize=(14, 4.2))
    ax = axs[0]
    ax.loglog([r["depth"] for r in dep], [r["force"] for r in dep], "o-")
    ax.set_xlabel("depth d (a)")
    ax.set_ylabel("pushing force F (k a)")
    ax = axs[1]
    ax.plot([r["depth"] / r["support"] for r in dep], [r["lifted_angle"] for r in dep], "o-",
            label="against d/R (h = 0.1)")
    ax.plot([r["thickness"] / r["support"] * 10 for r in th], [r["lifted_angle"] for r in th],
            "s-", label="against 10 h/R (d/R = 0.1)")
    ax.axhline(139, color="k", ls="--", label="139 deg (Cerda & Mahadevan 2005)")
    ax.set_ylabel("lifted sector (deg)")
    ax.legend()
    ax = axs[2]
    hs = np.array([r["thickness"] for r in th])
    rc = np.array([r["core_radius"] for r in th])
    ax.loglog(hs, rc, "o-", label="R_c: crescent on the lifted axis")
    ax.loglog(hs, [r["core_radius_half"] for r in th], "s-", label="R_half: half the stretching")
    ok = np.isfinite(rc)
    if ok.any():
        i = np.flatnonzero(ok)[0]
        ax.loglog(hs, rc[i] * (hs / hs[i]) ** (1 / 3), "k--", label="h^(1/3)")
    ax.set_xlabel("h (a)")
    ax.set_ylabel("core radius R_c (a)")
    ax.legend()
    c = res["convergence"]
    fig.suptitle(f"d-cone study: R = 16 a; {c['n']} states, max fmax {c['max_fmax']:.0e} k a")
    fig.tight_layout()
    save_figure(fig, path, dpi=90)
    plt.close(fig)


def main(argv=None) -> int:
    return study_main(argv, __doc__.splitlines()[0], "dcone", study, analyse, report, figure)


if __name__ == "__main__":
    sys.exit(main())
