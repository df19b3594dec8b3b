"""Compare two result stores state by state: are two runs of a study the same states?

For every point (series, index) in either store: the largest relative difference of its
scene parameters (any scene's: the crescent's h, S, A), the relative difference of the
stored energies, the largest node displacement between the stored positions (a), and
the differences of the measured beta and width (where the scene measures them);
points only one store holds are listed.  States are compared separately where the
scenes are equal and where they moved (a fixed-beta point's A is solved, so a round-off
change of the state moves A a little and with it the state).
This is the evidence behind a claim such as "identical states" (docs/results/paper_study.md).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .store import StudyStore


@dataclass
class Comparison:
    """The outcome of :func:`compare_stores` (lengths in a, energies relative)."""

    n_common: int
    only_a: list
    only_b: list
    max_energy: float  # largest |E_b - E_a| / |E_a|
    max_position: float  # largest node displacement, a
    max_beta: float  # rad
    max_width: float  # relative
    worst: dict  # (series#index) of each maximum
    rows: list  # one dict per common point
    max_scene: float = 0.0  # largest relative change of a scene parameter
    moved: dict | None = None  # the same maxima over the points whose scene moved
    versions: tuple = ((), ())  # the code versions (code_version) that wrote a and b

    def identical(self) -> bool:
        """Bit for bit: the same points, scenes, energies and positions."""
        return (not self.only_a and not self.only_b and self.max_scene == 0.0
                and self.max_energy == 0.0 and self.max_position == 0.0)

    def within(self, energy: float, position: float) -> bool:
        """Every point in both stores, and (over all points) energies and positions
        within the given differences."""
        worst_e = max(self.max_energy, (self.moved or {}).get("energy", 0.0))
        worst_x = max(self.max_position, (self.moved or {}).get("position", 0.0))
        return (not self.only_a and not self.only_b and worst_e <= energy
                and worst_x <= position)


def _scene_change(pa: dict, pb: dict) -> float:
    """Largest relative change of the numeric scene parameters two rows share (any
    scene: the crescent's h, S, A; the d-cone's depth, thickness, ...); inf when the
    rows hold different scenes or parameters."""
    if set(pa) != set(pb):
        return float("inf")
    change = 0.0
    for k, va in pa.items():
        vb = pb[k]
        if isinstance(va, bool) or not isinstance(va, (int, float)):
            if va != vb:
                return float("inf")
            continue
        change = max(change, _difference(abs(vb / va - 1) if va else abs(vb)))
    return change


def _difference(value) -> float:
    """A difference as a float; a non-finite one (a NaN position or energy in either
    row) is infinitely large, never dropped."""
    value = float(value)
    return value if math.isfinite(value) else float("inf")


def compare_stores(url_a: str, url_b: str) -> Comparison:
    """State-by-state comparison of two study stores (any ase.db URLs)."""
    a, b = StudyStore(url_a, create=False), StudyStore(url_b, create=False)
    rows_a = {(r.series, r.index): r for r in a.rows(checked=False)}
    rows_b = {(r.series, r.index): r for r in b.rows(checked=False)}
    common = sorted(set(rows_a) & set(rows_b))
    out = []
    for key in common:
        ra, rb = rows_a[key], rows_b[key]
        pa, pb = ra.positions, rb.positions
        dx = _difference(np.abs(pa - pb).max()) if pa.shape == pb.shape else float("inf")
        ea, eb = ra.get("energy_total"), rb.get("energy_total")
        de = float("inf") if ea is None or eb is None else _difference(
            abs(eb - ea) / abs(ea) if ea else abs(eb))
        beta = (_difference(abs(rb.beta - ra.beta)) if "beta" in ra and "beta" in rb
                else float("nan"))
        width = (_difference(abs(rb.width / ra.width - 1))
                 if "width" in ra and "width" in rb else float("nan"))
        scene = _scene_change(StudyStore.parameters(ra), StudyStore.parameters(rb))
        out.append({"point": f"{key[0]}#{key[1]}", "scene": scene, "energy": de,
                    "position": dx, "beta": beta, "width": width})

    def worst(field: str, rows: list) -> tuple[float, str]:
        vals = [(r[field], r["point"]) for r in rows if not math.isnan(r[field])]
        top = max(vals) if vals else (0.0, "")
        return top if top[0] > 0 else (0.0, "all equal")

    fields = ("energy", "position", "beta", "width")
    same = [r for r in out if r["scene"] == 0.0]
    moved = [r for r in out if r["scene"] != 0.0]
    maxima = {f: worst(f, same) for f in fields}
    moved_max = {f: worst(f, moved) for f in (*fields, "scene")}
    def versions(rows) -> tuple:
        return tuple(sorted({str(r.get("code_version", "?")) for r in rows.values()}))

    return Comparison(
        versions=(versions(rows_a), versions(rows_b)),
        n_common=len(common),
        only_a=[f"{s}#{i}" for s, i in sorted(set(rows_a) - set(rows_b))],
        only_b=[f"{s}#{i}" for s, i in sorted(set(rows_b) - set(rows_a))],
        max_energy=maxima["energy"][0],
        max_position=maxima["position"][0],
        max_beta=maxima["beta"][0],
        max_width=maxima["width"][0],
        worst={f: m[1] for f, m in maxima.items()},
        rows=out,
        max_scene=moved_max["scene"][0],
        moved={"n": len(moved), **{f: m[0] for f, m in moved_max.items()},
               "worst": {f: m[1] for f, m in moved_max.items()}},
    )


def format_comparison(c: Comparison, url_a: str, url_b: str) -> str:
    """The comparison as the text the CLI prints."""
    m = c.moved or {"n": 0}
    def written(v: tuple) -> str:
        return f" (written by ase_sheet {', '.join(v)})" if v else ""

    lines = [
        f"a: {url_a}{written(c.versions[0])}",
        f"b: {url_b}{written(c.versions[1])}",
        f"{c.n_common} points in both; only in a: {len(c.only_a)}, only in b: {len(c.only_b)}",
        f"{c.n_common - m['n']} points with the same scene (every parameter equal):",
        f"  largest relative energy difference: {c.max_energy:.3e} ({c.worst['energy']})",
        f"  largest node displacement:          {c.max_position:.3e} a ({c.worst['position']})",
        f"  largest beta difference:            {c.max_beta:.3e} rad ({c.worst['beta']})",
        f"  largest relative width difference:  {c.max_width:.3e} ({c.worst['width']})",
    ]
    if m["n"]:
        w = m["worst"]
        lines += [
            f"{m['n']} points whose scene moved (largest relative change of a parameter: "
            f"{m['scene']:.3e}, {w['scene']}):",
            f"  largest relative energy difference: {m['energy']:.3e} ({w['energy']})",
            f"  largest node displacement:          {m['position']:.3e} a ({w['position']})",
            f"  largest beta difference:            {m['beta']:.3e} rad ({w['beta']})",
            f"  largest relative width difference:  {m['width']:.3e} ({w['width']})",
        ]
    for name, only in (("a", c.only_a), ("b", c.only_b)):
        if only:
            lines.append(f"only in {name}: " + ", ".join(only[:20]))
    lines.append("identical states (bit for bit)" if c.identical() else "NOT bit-identical")
    return "\n".join(lines)
