"""The study's numbers from its store: each series' table, log-log fits with 95 %
intervals, the sensitivity to beta, the path checks and how converged every state is."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ...scenes.crescent.report import LATTICE_WIDTH
from ..fit import loglog_fit
from ..store import StoreSnapshot, StudyStore
from .plan import StudyPlan


def series_table(store: StudyStore | StoreSnapshot, name: str) -> dict | None:
    """Arrays (point order) of one stored series; None if nothing is stored."""
    rows = store.rows(name)
    if not rows:
        return None
    m = [r.data["measurements"] for r in rows]
    out: dict[str, Any] = {
        "index": np.array([r.index for r in rows]),
        "thickness": np.array([r.thickness for r in rows]),
        "separation": np.array([r.separation for r in rows]),
        "amplitude": np.array([r.amplitude for r in rows]),
        "converged": np.array([bool(r.converged) for r in rows]),
        "fmax": np.array([r.fmax_reached for r in rows]),
        "wall_time": np.array([r.wall_time for r in rows]),
        "energy": np.array([r.energy_total for r in rows]),
        "beta": np.array([x.get("beta", {}).get("beta", np.nan) for x in m]),
        "width": np.array([x.get("width", {}).get("width", np.nan) for x in m]),
        "quality": np.array([x.get("width", {}).get("fit_quality_max_b2_b3", np.nan) for x in m]),
    }
    choices = list(m[0].get("crescent_radius", {}))
    out["Rc"] = {c: np.array([x.get("crescent_radius", {}).get(c, np.nan) for x in m])
                 for c in choices}
    # a row without a flag (stored before it existed) counts as unchecked
    out["sharp_tip"] = np.array([bool(x.get("flags", {}).get("sharp_tip")) for x in m])
    # widths of at least LATTICE_WIDTH spacings at the tip (a graded sheet's spacing
    # there is finer than a; a row stored before tip_spacing existed had a = 1)
    out["resolved"] = out["width"] >= LATTICE_WIDTH * np.array(
        [x.get("width", {}).get("tip_spacing", 1.0) for x in m])
    out["Rc_one_sided"] = {
        c: np.array([bool(x.get("crescent_radius_points", {}).get(c, {}).get("one_sided"))
                     for x in m])
        for c in choices
    }
    return out


def tables(study: StudyPlan, store: StudyStore | StoreSnapshot):
    """(sweep, mode, series name, table) for every stored series of the study."""
    for sw in study.sweeps:
        for mode in ("rule", "beta"):
            t = series_table(store, f"{sw.name}/{mode}")
            if t is not None:
                yield sw, mode, f"{sw.name}/{mode}", t


def _fit(x, y) -> dict | None:
    ok = np.isfinite(y) & (y > 0)
    if ok.sum() < 3:
        return None
    return loglog_fit(x[ok], y[ok])


def fits(study: StudyPlan, store: StudyStore | StoreSnapshot, checked: bool = False) -> dict:
    """{series name: {"width": fit, "Rc <choice>": fit, ...}} against the varied
    parameter, plus "G": R_c = G (h S^2)^(1/3) over the beta ~ 2.74 sweeps, per mode
    and choice (geometric mean, t interval).

    ``checked``: only the points whose measurement passed its checks, all fixed
    before any fit: a sharp tip (``analyze``'s ``sharp_tip``), widths of at least
    LATTICE_WIDTH a (``lattice_resolved``) and R_c from one-sided crescent lines
    (``crescent_line_one_sided``); "dropped" then counts what each fit left out."""
    from scipy import stats

    out: dict = {}
    pooled: dict = {}
    dropped: dict = {}
    for sw, mode, name, t in tables(study, store):
        x = t[sw.vary]
        tip = t["sharp_tip"] if checked else np.ones(len(x), bool)
        keep = tip & t["resolved"] if checked else tip
        f = {"width": _fit(x[keep], t["width"][keep])}
        gone = {"width": int((~keep).sum())}
        for c, rc in t["Rc"].items():
            keep = tip & t["Rc_one_sided"][c] if checked else tip
            f[f"Rc {c}"] = _fit(x[keep], rc[keep])
            gone[f"Rc {c}"] = int((~keep).sum())
            if abs(sw.beta - 2.74) < 0.01:
                g = rc[keep] / (t["thickness"][keep] * t["separation"][keep] ** 2) ** (1 / 3)
                pooled.setdefault((mode, c), []).extend(g[np.isfinite(g) & (g > 0)])
        out[name] = f
        dropped[name] = gone
    G = {}
    for (mode, c), g in pooled.items():
        lg = np.log(np.asarray(g))
        n = len(lg)
        if n < 3:
            continue
        half = stats.t.ppf(0.975, n - 1) * lg.std(ddof=1) / math.sqrt(n)
        G[f"{mode}: {c}"] = {
            "G": float(np.exp(lg.mean())),
            "ci": [float(np.exp(lg.mean() - half)), float(np.exp(lg.mean() + half))],
            "spread": float(lg.std(ddof=1)),
            "n": n,
        }
    out["G"] = G
    if checked:
        out["dropped"] = dropped
    return out


def beta_sensitivity(study: StudyPlan, store: StudyStore | StoreSnapshot) -> dict:
    """d ln(width) / d ln(pi - beta) at fixed (h, S), from each point's rule and
    fixed-beta states (same point, different A): how much a beta drift moves the
    width.  Mean and standard deviation per sweep over points whose betas differ."""
    out = {}
    for sw in study.sweeps:
        r, b = (series_table(store, f"{sw.name}/{m}") for m in ("rule", "beta"))
        if r is None or b is None:
            continue
        common = np.intersect1d(r["index"], b["index"])
        vals = []
        for i in common:
            jr = int(np.flatnonzero(r["index"] == i)[0])
            jb = int(np.flatnonzero(b["index"] == i)[0])
            db = math.log((math.pi - r["beta"][jr]) / (math.pi - b["beta"][jb]))
            if abs(db) > 1e-3:
                vals.append(math.log(r["width"][jr] / b["width"][jb]) / db)
        if vals:
            out[sw.name] = {"mean": float(np.mean(vals)), "std": float(np.std(vals)),
                            "n": len(vals)}
    return out


def path_checks(study: StudyPlan, store: StudyStore | StoreSnapshot) -> list[dict]:
    """Each cold-start check state against the same point reached by continuation."""

    def q(row):
        m = row.data["measurements"]
        return {
            "energy": row.energy_total,
            "beta": m.get("beta", {}).get("beta"),
            "width": m.get("width", {}).get("width"),
            **{f"Rc {c}": v for c, v in m.get("crescent_radius", {}).items()},
            "fmax": row.fmax_reached,
            "wall_time": row.wall_time,
        }

    out = []
    for c in study.checks:
        cold = store.find(study.check_name(c), 0)
        warm = store.find(f"{c['sweep']}/rule", c["index"])
        if cold is None or warm is None:
            continue
        a, b = q(cold), q(warm)
        rel = {k: (b[k] / a[k] - 1) if a[k] and b[k] is not None else None
               for k in a if k not in ("fmax", "wall_time")}
        da = np.abs(store.atoms(cold).positions - store.atoms(warm).positions).max()
        tips = [bool(r.data["measurements"].get("flags", {}).get("sharp_tip"))
                for r in (cold, warm)]
        out.append({"point": f"{c['sweep']}#{c['index']}", "cold": a, "continued": b,
                    "relative_difference": rel, "max_displacement": float(da),
                    "sharp_tip": {"cold": tips[0], "continued": tips[1]}})
    return out


def convergence(study: StudyPlan, store: StudyStore | StoreSnapshot) -> dict:
    rows = store.rows()
    if not rows:
        return {"n": 0, "max_fmax": float("nan"), "all_converged": False}
    return {
        "n": len(rows),
        "max_fmax": float(max(r.fmax_reached for r in rows)),
        "all_converged": all(bool(r.converged) for r in rows),
        "not_converged": [f"{r.series}#{r.index}" for r in rows if not r.converged],
        "verdicts": {k or "not certified": sum(1 for r in rows if r.get("verdict") == k)
                     for k in ("minimum", "saddle", "undetermined", None)},
    }
