"""The study's report: fits with 95 % intervals, the paper's Figs. 7-11, beta along
every series, the path check, and a Markdown page setting our numbers beside the
paper's.  Reads only the results store: it can be rerun on any study database."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from ...outputs import save_figure, write_text
from ...scenes.crescent.measure import TIP_PROMINENCE
from ...scenes.crescent.report import LATTICE_WIDTH
from ..store import StoreSnapshot, StudyStore
from .fits import beta_sensitivity, convergence, fits, path_checks, series_table, tables
from .plan import StudyPlan


def _style(mode):
    return {"rule": dict(mfc="none", ls="--"), "beta": dict(ls="-")}[mode]


#: The paper's Figs. 7-11: (file, figure group, quantity, swept parameter).
PANELS = [
    ("fig7_width_vs_h", "7-8", "width", "thickness"),
    ("fig8_Rc_vs_h", "7-8", "Rc", "thickness"),
    ("fig9_width_vs_S", "9-10", "width", "separation"),
    ("fig10_Rc_vs_S", "9-10", "Rc", "separation"),
    ("fig11_width_vs_h_S35_S40", "11", "width", "thickness"),
]


def figures(study: StudyPlan, store: StudyStore | StoreSnapshot, fitted: dict,
            out: Path) -> list[str]:
    """Figs. 7-11 (log-log with fits, points that fail their measurement check
    crossed) and beta along every series, as PNGs in ``out``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    files = []
    choice = None
    conv = convergence(study, store)
    tag = f"all states: fmax <= {conv['max_fmax']:.0e} k a" if conv["n"] else "no states"
    for fname, group, q, vary in PANELS:
        sweeps = [s for s in study.sweeps if s.figure == group and s.vary == vary]
        if not sweeps:
            continue
        fig, ax = plt.subplots(figsize=(6.0, 4.4))
        choice = _panel(ax, store, fitted, sweeps, q, vary, choice)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel({"thickness": "h / a", "separation": "S / a"}[vary])
        ylab = "width 1/|C_tip| / a" if q == "width" else f"R_c / a ({choice})"
        ax.set_ylabel(ylab)
        ax.set_title(f"{fname.split('_')[0]}: {ylab.split(' ')[0]} vs "
                     f"{vary} (slope [95 % CI])\n{tag}", fontsize=9)
        ax.legend(fontsize=7)
        files.append(_save(plt, fig, out / f"{fname}.png"))
    files.append(_beta_figure(plt, study, store, tag, out))
    return files


def _panel(ax, store: StudyStore | StoreSnapshot, fitted: dict, sweeps: list, q: str, vary: str,
           choice: str | None) -> str | None:
    """One figure's series, fits and failed checks; returns the R_c point choice."""
    marked = False
    for k, sw in enumerate(sweeps):
        color = f"C{k}"
        for mode in ("rule", "beta"):
            t = series_table(store, f"{sw.name}/{mode}")
            if t is None:
                continue
            if q == "Rc":
                choice = choice or next(iter(t["Rc"]))
                y, key = t["Rc"][choice], f"Rc {choice}"
                failed = ~(t["Rc_one_sided"][choice] & t["sharp_tip"])
            else:
                y, key = t["width"], "width"
                failed = ~(t["resolved"] & t["sharp_tip"])
            x = t[vary]
            f = fitted.get(f"{sw.name}/{mode}", {}).get(key)
            lab = f"{sw.label}, {mode}"
            if f:
                lo, hi = f["slope_ci"]
                lab += f": {f['slope']:.3f} [{lo:.3f}, {hi:.3f}], {f['dof']} dof"
                xx = np.geomspace(x.min(), x.max(), 20)
                ax.plot(xx, f["prefactor"] * xx ** f["slope"], color=color,
                        lw=0.8, **{"ls": _style(mode)["ls"]})
            ax.plot(x, y, "o" if mode == "beta" else "s", color=color, ls="none",
                    mfc=_style(mode).get("mfc", color), label=lab)
            if failed.any():
                ax.plot(x[failed], y[failed], "kx", ms=9, ls="none",
                        label=None if marked else "check failed (" + (
                            "no tip or not one-sided" if q == "Rc"
                            else f"no tip or width < {LATTICE_WIDTH:g} spacings") + ")")
                marked = True
    return choice


def _beta_figure(plt, study: StudyPlan, store: StudyStore | StoreSnapshot, tag: str,
                 out: Path) -> str:
    """beta along every series, thickness and separation sweeps side by side."""
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2), sharey=True)
    for k, sw in enumerate(study.sweeps):
        ax = axes[0 if sw.vary == "thickness" else 1]
        for mode in ("rule", "beta"):
            t = series_table(store, f"{sw.name}/{mode}")
            if t is None:
                continue
            ax.plot(t[sw.vary], t["beta"], "o-" if mode == "beta" else "s--",
                    color=f"C{k}", mfc=_style(mode).get("mfc", f"C{k}"),
                    label=f"{sw.name} {mode}", ms=4)
    for ax, v in zip(axes, ("h / a", "S / a"), strict=True):
        ax.set_xlabel(v)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=6)
    axes[0].set_ylabel("beta / rad")
    fig.suptitle(f"deformation angle along every series ({tag})", fontsize=9)
    return _save(plt, fig, out / "beta_along_series.png")


def _save(plt, fig, path: Path) -> str:
    fig.tight_layout()
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    return str(path)


def _ci(f, paper=None) -> str:
    if not f:
        return "n/a"
    lo, hi = f["slope_ci"]
    dof = f.get("dof", f["n"] - 2)
    if dof < 1:
        return f"{f['slope']:.3f} (n {f['n']}: no interval)"
    s = f"{f['slope']:.3f} [{lo:.3f}, {hi:.3f}] ({dof} dof)"
    if paper is not None:
        s += " (contains)" if lo <= paper <= hi else ""
    return s


def _intro(study: StudyPlan, conv: dict, times: dict | None) -> list[str]:
    """The title, how converged the states are, how slopes are fitted, the wall time."""
    L = [f"# The {study.name} study: scaling of the crescent (paper Secs. IV.B-C)", ""]
    L += [
        f"Side {study.side}; every state relaxed by Newton to fmax <= {study.fmax:g} k a "
        f"(largest reached: {conv['max_fmax']:.1e}; "
        f"{'all' if conv['all_converged'] else 'NOT all'} {conv['n']} states converged"
        + (f"; not: {', '.join(conv['not_converged'])}" if conv.get("not_converged") else "")
        + "; stationary points: " + ", ".join(
            f"{n} {k}" for k, n in conv.get("verdicts", {}).items() if n)
        + ", from the inertia of each state's reduced Hessian, `ase_sheet.modes`"
        + ").  Slopes are log-log least-squares fits with 95 % confidence intervals "
        "(Student t with n - 2 degrees of freedom, given as dof: with few points the "
        "interval is wide because t is large, 12.7 at 1 dof, 4.3 at 2); "
        "`rule` = the paper's amplitude rules (A ~ h^2, A ~ 1/S), "
        "`beta` = A solved at every point for the sweep's fixed beta "
        f"(tolerance {study.beta_tol} rad).",
        "",
    ]
    if times:
        L += [f"Wall time of the last run on this machine: {times['total']:.0f} s "
              f"({times['total'] / 60:.1f} min) with {times.get('workers', '?')} workers "
              "(points already stored when it started cost nothing).", ""]
    return L


def _exponents(study: StudyPlan, store: StudyStore | StoreSnapshot, fitted: dict) -> list[str]:
    """Our exponents beside the paper's, every series."""
    L = ["## Exponents, ours beside the paper's", "",
          "| sweep | mode | beta range | width slope [95 % CI] | paper | "
          "R_c slopes [95 % CI] per point choice | paper |",
          "|---|---|---|---|---|---|---|"]
    for sw, mode, name, t in tables(study, store):
        f = fitted.get(name, {})
        rc = "; ".join(f"{k[3:]}: {_ci(v, sw.paper.get('Rc'))}" for k, v in f.items()
                       if k.startswith("Rc"))
        pw, pr = sw.paper.get("width"), sw.paper.get("Rc")
        var = "h" if sw.vary == "thickness" else "S"
        L.append(
            f"| {sw.label} (vs {var}) | {mode} | {np.nanmin(t['beta']):.3f}–"
            f"{np.nanmax(t['beta']):.3f} | {_ci(f.get('width'), pw)} | "
            f"{pw if pw is not None else '–'} | {rc} | {pr if pr is not None else '–'} |"
        )
    L += ["", "\"(contains)\": the paper's value lies inside our interval.", ""]
    return L


def _checked_slopes(study: StudyPlan, store: StudyStore | StoreSnapshot, chk: dict) -> list[str]:
    """The slopes on the points that pass every measurement check."""
    L: list[str] = []
    if chk.get("dropped"):
        L += ["### Slopes on checked points only",
              "", "States with a sharp tip (|C_tip| at least "
              f"{TIP_PROMINENCE:g}x the median |C_par| on the line), widths of at least "
              f"{LATTICE_WIDTH:g} lattice spacings at the tip (below it the tip is a handful of "
              "triangles) and R_c from crescent lines whose chosen points lie on one side of "
              "the tip (a row's stretching maximum can jump across the plateau there, which "
              "the circle fit cannot see); the checks are fixed in `analyze`, not chosen "
              "per series.  (n dropped) after each slope.", "",
              "| series | width slope [95 % CI] | paper | R_c slopes per point choice | paper |",
              "|---|---|---|---|---|"]
        for sw, _mode, name, _t in tables(study, store):
            f, gone = chk[name], chk["dropped"][name]
            rc = "; ".join(f"{k[3:]}: {_ci(v, sw.paper.get('Rc'))} ({gone[k]})"
                           for k, v in f.items() if k.startswith("Rc"))
            L.append(f"| {name} | {_ci(f['width'], sw.paper.get('width'))} ({gone['width']}) | "
                     f"{sw.paper.get('width', '–')} | {rc} | "
                     f"{sw.paper.get('Rc') if sw.paper.get('Rc') is not None else '–'} |")
        L.append("")
    return L


def _sensitivity(study: StudyPlan, store: StudyStore | StoreSnapshot) -> list[str]:
    """How much a beta drift moves the width."""
    L: list[str] = []
    sens = beta_sensitivity(study, store)
    if sens:
        L += ["### How much a beta drift moves the width", "",
              "d ln(width) / d ln(pi - beta) at fixed h and S, from each point's rule and "
              "fixed-beta states:", "", "| sweep | mean | std | points |", "|---|---|---|---|"]
        for k, v in sens.items():
            L.append(f"| {k} | {v['mean']:.2f} | {v['std']:.2f} | {v['n']} |")
        L.append("")
    return L


def _prefactor(fitted: dict, chk: dict) -> list[str]:
    """The prefactor G of R_c = G (h S^2)^(1/3)."""
    L: list[str] = []
    if fitted.get("G"):
        L += ["## Prefactor G of R_c = G (h S^2)^(1/3) (beta ~ 2.74 sweeps)", "",
              "| points | mode: point choice | G | 95 % CI | spread of log G | n |",
              "|---|---|---|---|---|---|"]
        for label, src in (("all", fitted), ("checked", chk)):
            for k, g in src.get("G", {}).items():
                L.append(f"| {label} | {k} | {g['G']:.3f} | [{g['ci'][0]:.3f}, "
                         f"{g['ci'][1]:.3f}] | {g['spread']:.3f} | {g['n']} |")
        L.append("")
    return L


def _path_checks(checks: list[dict]) -> list[str]:
    """Each path check: a cold start against its continuation."""
    L: list[str] = []
    for check in checks:
        L += [f"## Path check {check['point']}: cold start against continuation", "",
              f"Point {check['point']} (rule mode), relaxed once "
              "from a cold start and once at the end of its continuation chain.", "",
              "| quantity | cold start | continued | relative difference |", "|---|---|---|---|"]
        for k, v in check["relative_difference"].items():
            a, b = check["cold"][k], check["continued"][k]
            L.append(f"| {k} | {a:.6g} | {b:.6g} | {v:+.1e} |" if v is not None
                     else f"| {k} | {a} | {b} | n/a |")
        L += ["", f"Largest node displacement between the two states: "
              f"{check['max_displacement']:.1e} a."]
        tips = check.get("sharp_tip", {})
        if not all(tips.values()):
            L += ["", "Sharp tip (a crescent): " + ", ".join(
                f"{k} {'yes' if v else 'NO'}" for k, v in tips.items()) + "."]
        L.append("")
    return L


def _points(store: StudyStore | StoreSnapshot) -> list[str]:
    """Every stored point, and what its marks mean."""
    L = ["## Points", "", "| series | h | S | A | beta | width | " +
          " | ".join(f"R_c {c}" for c in _choices(store)) + " | fmax | lowest eig. (k) | "
          "wall s |",
          "|---|---|---|---|---|---|" + "---|" * len(_choices(store)) + "---|---|---|"]
    for r in store.rows():
        m = r.data["measurements"]
        sided = m.get("flags", {}).get("crescent_line_one_sided", {})
        tipless = "" if m.get("flags", {}).get("sharp_tip") else " (no tip)"
        rc = " | ".join(f"{v:.3f}" + ("" if sided.get(c) else " †")
                        for c, v in m.get("crescent_radius", {}).items())
        L.append(f"| {r.series}#{r.index} | {r.thickness:.4g} | {r.separation:.4g} | "
                 f"{r.amplitude:.4g} | {m.get('beta', {}).get('beta', float('nan')):.4f} | "
                 f"{m.get('width', {}).get('width', float('nan')):.3f}{tipless} | {rc} | "
                 f"{r.fmax_reached:.1e} | {_lowest(r)} | {r.wall_time:.1f} |")
    L += ["", "†: not one-sided (the crescent line's chosen points lie on both sides of the "
          "tip); (no tip): no sharp curvature peak on the line, not a crescent.  Both are "
          "left out of the checked fits.", "", "## Figures", ""]
    return L


def markdown(study: StudyPlan, store: StudyStore | StoreSnapshot, fitted: dict, chk: dict,
             checks: list[dict],
             times: dict | None, files: list[str], out: Path) -> str:
    """The report page (Markdown); ``chk``: ``fits(..., checked=True)``."""
    L = _intro(study, convergence(study, store), times)
    L += _exponents(study, store, fitted) + _checked_slopes(study, store, chk)
    L += _sensitivity(study, store) + _prefactor(fitted, chk) + _path_checks(checks)
    L += _points(store)
    L += [f"![{Path(f).stem}]({Path(f).relative_to(out)})" for f in files]
    return "\n".join(L) + "\n"




def _lowest(row) -> str:
    """A point's lowest reduced eigenvalue and, unless a minimum, its verdict."""
    kind = row.get("verdict")
    if kind is None:
        return "not certified"
    low = row.get("lowest_eigenvalue")
    text = "n/a" if low is None else f"{low:.2e}"
    return text if kind == "minimum" else f"{text} ({kind.upper()})"


def _choices(store: StudyStore | StoreSnapshot) -> list[str]:
    rows = store.rows()
    return list(rows[0].data["measurements"].get("crescent_radius", {})) if rows else []


def write_report(study: StudyPlan, url: str, out: str | Path, times: dict | None = None) -> dict:
    """Fits, figures, report.md and results.json in ``out``; returns the results."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    store = StoreSnapshot(StudyStore(url, create=False))  # one query; the rest reads memory
    fitted = fits(study, store)
    chk = fits(study, store, checked=True)
    check = path_checks(study, store)
    files = figures(study, store, fitted, out / "figures")
    text = markdown(study, store, fitted, chk, check, times, files, out)
    write_text(out / "report.md", text)
    results = {"fits": fitted, "path_checks": check, "times": times,
               "checked_fits": chk,
               "beta_sensitivity": beta_sensitivity(study, store),
               "convergence": convergence(study, store),
               "figures": [str(Path(f).relative_to(out)) for f in files]}
    write_text(out / "results.json", json.dumps(results, indent=2))
    return results
