"""Continuum checks on a graded sheet (issue 14): what today's model gives across the
transition between lattice spacings, against the uniform sheets of spacing a and a/2.

    python examples/graded_continuum.py [--side 20] [--radius 10]

The graded sheet is a hexagon of side ``--side`` (a = 1) with the disc r < ``--radius``
refined once (``ase_sheet.refinement.refine``).  Every sheet gets the same k = 1 per
bond and J = 1 per hinge (the Seung-Nelson moduli of an equilateral lattice do not
depend on its spacing).  Printed, one table:

* bending energy of isometric shapes (a cylinder of radius 20 a about y and about x, a
  spherical cap of radius 20 a);
* a uniform in-plane strain (the patch test): stretching energy and the largest force
  on an interior node (zero for an exact discretisation);
* a repulsive potential 2 a below the sheet, per area (node weights from
  ``area_weights``) and per node: the total force.
"""

from __future__ import annotations

import argparse

import numpy as np

from ase_sheet import RepulsivePotential, SheetCalculator, hexagonal_sheet
from ase_sheet.meshes import boundary_nodes
from ase_sheet.refinement import area_weights, refine

R = 20.0  # a
STRAIN = np.array([[1e-3, 0.4e-3], [0.4e-3, -0.5e-3]])


def sheets(side: int, radius: float) -> dict:
    return {
        "uniform a": hexagonal_sheet(side),
        "uniform a/2": hexagonal_sheet(2 * side, 0.5),
        "graded": refine(hexagonal_sheet(side),
                         lambda c: np.hypot(c[:, 0], c[:, 1]) < radius),
    }


def _bending(sheet, shape) -> float:
    a = sheet.copy()
    a.positions = shape(a.positions.copy())
    a.calc = SheetCalculator(k=1.0, J=1.0)
    return a.calc.get_energy_split(a)["bending"]


def cylinder(axis: int):
    def shape(p):
        u = p[:, axis]
        p[:, axis] = R * np.sin(u / R)
        p[:, 2] = R * (1 - np.cos(u / R))
        return p
    return shape


def cap(p):
    r = np.hypot(p[:, 0], p[:, 1])
    s = np.where(r > 0, R * np.sin(r / R) / np.maximum(r, 1e-300), 1.0)
    p[:, 0] *= s
    p[:, 1] *= s
    p[:, 2] = R * (1 - np.cos(r / R))
    return p


def patch(sheet) -> tuple[float, float]:
    a = sheet.copy()
    a.positions[:, :2] += a.positions[:, :2] @ STRAIN.T
    a.calc = SheetCalculator(k=1.0, J=1.0)
    inner = np.setdiff1d(np.arange(len(a)), boundary_nodes(a))
    return a.calc.get_energy_split(a)["stretching"], float(np.abs(a.get_forces()[inner]).max())


def pushed(sheet, per_area: bool) -> float:
    a = sheet.copy()
    w = area_weights(a) if per_area else None
    a.calc = SheetCalculator(k=1.0, J=1.0, potentials=[
        RepulsivePotential((0.3, 0.1, -2.0), 1.0, xi=1.0, weights=w)])
    return float(a.get_forces().sum(axis=0)[2])


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=20)
    ap.add_argument("--radius", type=float, default=10.0)
    args = ap.parse_args(argv)
    s = sheets(args.side, args.radius)
    rows = {
        f"bending, cylinder R = {R:g} about y": {k: _bending(v, cylinder(0)) for k, v in s.items()},
        f"bending, cylinder R = {R:g} about x": {k: _bending(v, cylinder(1)) for k, v in s.items()},
        f"bending, spherical cap R = {R:g}": {k: _bending(v, cap) for k, v in s.items()},
    }
    p = {k: patch(v) for k, v in s.items()}
    rows["stretching, uniform strain"] = {k: v[0] for k, v in p.items()}
    rows["max interior force, uniform strain"] = {k: v[1] for k, v in p.items()}
    rows["potential force, per area"] = {k: pushed(v, True) for k, v in s.items()}
    rows["potential force, per node"] = {k: pushed(v, False) for k, v in s.items()}
    print(f"graded: hexagon side {args.side}, r < {args.radius:g} refined once; "
          f"nodes: " + ", ".join(f"{k} {len(v)}" for k, v in s.items()))
    print("\n| quantity | uniform a | uniform a/2 | graded | graded / (a/2) - 1 |")
    print("|---|---|---|---|---|")
    for name, r in rows.items():
        rel = r["graded"] / r["uniform a/2"] - 1 if r["uniform a/2"] else float("nan")
        rel_text = "-" if "interior force" in name else f"{rel:+.2e}"
        print(f"| {name} | {r['uniform a']:.6e} | {r['uniform a/2']:.6e} | "
              f"{r['graded']:.6e} | {rel_text} |")
    return rows


if __name__ == "__main__":
    main()
