"""Compare two result stores state by state: are two runs of a study the same states?

For every point (series, index) in either store: the relative difference of the stored
energies, the largest node displacement between the stored positions (a), and the
differences of the measured beta and width; points only one store holds are listed.
This is the evidence behind a claim such as "identical states" (docs/paper_study.md).
"""

from __future__ import annotations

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

    def identical(self) -> bool:
        """Bit for bit: the same points, the same energies and positions."""
        return (not self.only_a and not self.only_b and self.max_energy == 0.0
                and self.max_position == 0.0)

    def within(self, energy: float, position: float) -> bool:
        return (not self.only_a and not self.only_b and self.max_energy <= energy
                and self.max_position <= position)


def compare_stores(url_a: str, url_b: str) -> Comparison:
    """State-by-state comparison of two study stores (any ase.db URLs)."""
    a, b = StudyStore(url_a), StudyStore(url_b)
    rows_a = {(r.series, r.index): r for r in a.rows()}
    rows_b = {(r.series, r.index): r for r in b.rows()}
    common = sorted(set(rows_a) & set(rows_b))
    out = []
    for key in common:
        ra, rb = rows_a[key], rows_b[key]
        pa, pb = ra.positions, rb.positions
        dx = float(np.abs(pa - pb).max()) if pa.shape == pb.shape else float("inf")
        de = abs(rb.energy_total - ra.energy_total) / abs(ra.energy_total)
        beta = (abs(rb.beta - ra.beta) if "beta" in ra and "beta" in rb else float("nan"))
        width = (abs(rb.width / ra.width - 1) if "width" in ra and "width" in rb
                 else float("nan"))
        out.append({"point": f"{key[0]}#{key[1]}", "energy": de, "position": dx,
                    "beta": beta, "width": width})

    def worst(field: str) -> tuple[float, str]:
        vals = [(r[field], r["point"]) for r in out if np.isfinite(r[field])]
        top = max(vals) if vals else (0.0, "")
        return top if top[0] > 0 else (0.0, "all equal")

    maxima = {f: worst(f) for f in ("energy", "position", "beta", "width")}
    return Comparison(
        n_common=len(common),
        only_a=[f"{s}#{i}" for s, i in sorted(set(rows_a) - set(rows_b))],
        only_b=[f"{s}#{i}" for s, i in sorted(set(rows_b) - set(rows_a))],
        max_energy=maxima["energy"][0],
        max_position=maxima["position"][0],
        max_beta=maxima["beta"][0],
        max_width=maxima["width"][0],
        worst={f: m[1] for f, m in maxima.items()},
        rows=out,
    )


def format_comparison(c: Comparison, url_a: str, url_b: str) -> str:
    """The comparison as the text the CLI prints."""
    lines = [
        f"a: {url_a}",
        f"b: {url_b}",
        f"{c.n_common} points in both; only in a: {len(c.only_a)}, only in b: {len(c.only_b)}",
        f"largest relative energy difference: {c.max_energy:.3e} ({c.worst['energy']})",
        f"largest node displacement:          {c.max_position:.3e} a ({c.worst['position']})",
        f"largest beta difference:            {c.max_beta:.3e} rad ({c.worst['beta']})",
        f"largest relative width difference:  {c.max_width:.3e} ({c.worst['width']})",
    ]
    for name, only in (("a", c.only_a), ("b", c.only_b)):
        if only:
            lines.append(f"only in {name}: " + ", ".join(only[:20]))
    lines.append("identical states (bit for bit)" if c.identical() else "NOT bit-identical")
    return "\n".join(lines)
