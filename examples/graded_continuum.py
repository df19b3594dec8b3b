"""Continuum checks on graded sheets (issue 14): the lattice's membrane and hinge
weights across the transitions between spacings, against uniform sheets.

    python examples/graded_continuum.py [--side 20] [--radius 10]

Sheets: hexagons of side ``--side`` (a = 1) at uniform spacing a, a/2, a/4; the disc
r < ``--radius`` refined once ("graded"), and again inside r < radius/2 ("graded
twice", a/4 there); and, as the control, the once-graded mesh with springs on every
bond and J on every hinge ("springs only": the model before the closure treatment of
:mod:`ase_sheet.bonded.closure`).  Every sheet has k = 1 and J = 1 (the Seung-Nelson
moduli of an equilateral lattice do not depend on its spacing).  Printed, one table:

* bending energy of isometric shapes: cylinders of radius R about y and about x, a
  spherical cap of radius R, for R = 20 a and 8 a; the whole sheet's, and the energy
  per area of the nodes within r < 3 side / 4 ("interior": no free-edge hinges, all
  transitions inside);
* a uniform in-plane strain (the patch test), small and 10 %: stretching energy and
  the largest force on an interior node (zero for an exact discretisation);
* Y2D and nu from the interior energy per area of three strains of 1e-4 (each the
  mean of +strain and -strain), against 2k/sqrt3 and 1/3;
* a repulsive potential 2 a below the sheet, per area (``area_weights``) and per node:
  the total force.

``--fit-hinge-weights`` prints instead the hinge weight per closure hinge type that
would make the once-graded sheet's interior bending energy exact for the three R = 20
shapes (a least-squares solve; equilateral pairs keep weight 1).
"""

from __future__ import annotations

import argparse

import numpy as np

from ase_sheet import RepulsivePotential, SheetCalculator, hexagonal_sheet
from ase_sheet.mesh.lattice import INFO_KEY
from ase_sheet.mesh.refinement import CLOSURE_KEY, area_weights, refine
from ase_sheet.mesh.shapes import boundary_nodes

STRAIN = np.array([[1e-3, 0.4e-3], [0.4e-3, -0.5e-3]])
MODULI_STRAIN = 1e-4
Y2D, NU = 2.0 / np.sqrt(3.0), 1.0 / 3.0  # k = 1
COLUMNS = ("uniform a", "uniform a/2", "uniform a/4", "graded", "graded twice",
           "springs only")


def _disc(r: float):
    return lambda c: np.hypot(c[:, 0], c[:, 1]) < r


def sheets(side: int, radius: float) -> dict:
    graded = refine(hexagonal_sheet(side), _disc(radius))
    control = graded.copy()
    control.info[INFO_KEY] = {k: v for k, v in graded.info[INFO_KEY].items()
                              if k != CLOSURE_KEY}
    return {
        "uniform a": hexagonal_sheet(side),
        "uniform a/2": hexagonal_sheet(2 * side, 0.5),
        "uniform a/4": hexagonal_sheet(4 * side, 0.25),
        "graded": graded,
        "graded twice": refine(graded, _disc(radius / 2)),
        "springs only": control,
    }


def _interior(sheet, side: int) -> tuple[np.ndarray, float]:
    inner = np.hypot(*sheet.positions[:, :2].T) < 0.75 * side
    return inner, float(area_weights(sheet)[inner].sum() * np.sqrt(3.0) / 2.0)


def _bent(sheet, shape, side: int) -> tuple[float, float]:
    a = sheet.copy()
    a.positions = shape(a.positions.copy())
    a.calc = SheetCalculator(k=1.0, J=1.0)
    e = a.calc.get_node_energies(a)["bending"]
    inner, area = _interior(sheet, side)
    return float(e.sum()), float(e[inner].sum()) / area


def cylinder(axis: int, R: float):
    def shape(p):
        u = p[:, axis].copy()
        p[:, axis] = R * np.sin(u / R)
        p[:, 2] = R * (1 - np.cos(u / R))
        return p
    return shape


def cap(R: float):
    def shape(p):
        r = np.hypot(p[:, 0], p[:, 1])
        s = np.where(r > 0, R * np.sin(r / R) / np.maximum(r, 1e-300), 1.0)
        p[:, 0] *= s
        p[:, 1] *= s
        p[:, 2] = R * (1 - np.cos(r / R))
        return p
    return shape


def _strained(sheet, eps):
    a = sheet.copy()
    a.positions[:, :2] += a.positions[:, :2] @ np.asarray(eps).T
    a.calc = SheetCalculator(k=1.0, J=1.0)
    return a


def patch(sheet, scale: float) -> tuple[float, float]:
    a = _strained(sheet, scale * STRAIN)
    inner = np.setdiff1d(np.arange(len(a)), boundary_nodes(a))
    return a.calc.get_energy_split(a)["stretching"], float(np.abs(a.get_forces()[inner]).max())


def moduli(sheet, side: int) -> tuple[float, float]:
    """(Y2D, nu) from the interior stretching energy per area of three small strains."""
    inner, area = _interior(sheet, side)
    e = MODULI_STRAIN

    def psi(m):  # the mean of +m and -m cancels the cubic term
        out = []
        for sign in (1, -1):
            a = _strained(sheet, sign * m)
            out.append(a.calc.get_node_energies(a)["stretching"][inner].sum() / area)
        return np.mean(out)

    xx = psi(np.diag([e, 0.0]))
    shear = psi(np.array([[0.0, e], [e, 0.0]]))
    mu = shear / (2 * e * e)  # psi = mu eps:eps + lambda/2 (tr eps)^2
    lam = 2 * (xx / (e * e) - mu)
    return 4 * mu * (lam + mu) / (lam + 2 * mu), lam / (lam + 2 * mu)


def pushed(sheet, per_area: bool) -> float:
    a = sheet.copy()
    w = area_weights(a) if per_area else None
    a.calc = SheetCalculator(k=1.0, J=1.0, potentials=[
        RepulsivePotential((0.3, 0.1, -2.0), 1.0, xi=1.0, weights=w)])
    return float(a.get_forces().sum(axis=0)[2])


def fit_hinge_weights(side: int, radius: float) -> dict:
    """{discrete-shells weight of a hinge type: the weight that makes the interior
    bending of both cylinders and the cap (R = 20) equal the uniform a/2 sheet's}."""
    from ase_sheet.bonded.closure import graded_moduli
    from ase_sheet.bonded.rest_angles import dihedral_angles
    from ase_sheet.mesh.lattice import Topology

    s = sheets(side, radius)
    graded, fine = s["graded"], s["uniform a/2"]
    topo = Topology.from_atoms(graded)
    kind = graded_moduli(topo).hinge_weight.round(9)
    types = np.unique(kind)
    inner, area = _interior(graded, side)
    share = inner[topo.hinges].sum(axis=1) / 4.0  # a quarter of a hinge per node
    M, rhs = [], []
    for shape in (cylinder(0, 20.0), cylinder(1, 20.0), cap(20.0)):
        a = graded.copy()
        a.positions = shape(a.positions.copy())
        e = (1 - np.cos(dihedral_angles(a))) * share
        M.append([e[kind == t].sum() / area for t in types])
        rhs.append(_bent(fine, shape, side)[1])
    M, rhs = np.array(M), np.array(rhs)
    free = types != 1.0
    sol = np.linalg.lstsq(M[:, free], rhs - M[:, ~free].sum(axis=1), rcond=None)[0]
    return {float(t): float(w) for t, w in zip(types[free], sol, strict=True)}


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=20)
    ap.add_argument("--radius", type=float, default=10.0)
    ap.add_argument("--fit-hinge-weights", action="store_true")
    args = ap.parse_args(argv)
    if args.fit_hinge_weights:
        fit = fit_hinge_weights(args.side, args.radius)
        print("| discrete-shells weight | weight making the interior exact |\n|---|---|")
        for t, w in fit.items():
            print(f"| {t:.4f} | {w:+.3f} |")
        return fit
    s = sheets(args.side, args.radius)
    rows: dict[str, dict] = {}
    for R in (20.0, 8.0):
        for name, shape in ((f"cylinder R = {R:g} about y", cylinder(0, R)),
                            (f"cylinder R = {R:g} about x", cylinder(1, R)),
                            (f"spherical cap R = {R:g}", cap(R))):
            e = {k: _bent(v, shape, args.side) for k, v in s.items()}
            rows[f"bending, {name}"] = {k: v[0] for k, v in e.items()}
            rows[f"bending per area, interior, {name}"] = {k: v[1] for k, v in e.items()}
    for scale, label in ((1.0, "strain 1e-3"), (100.0, "strain 10 %")):
        p = {k: patch(v, scale) for k, v in s.items()}
        rows[f"stretching, uniform {label}"] = {k: v[0] for k, v in p.items()}
        rows[f"max interior force, uniform {label}"] = {k: v[1] for k, v in p.items()}
    m = {k: moduli(v, args.side) for k, v in s.items()}
    rows["Y2D / (2k/sqrt3) - 1, interior"] = {k: v[0] / Y2D - 1 for k, v in m.items()}
    rows["nu / (1/3) - 1, interior"] = {k: v[1] / NU - 1 for k, v in m.items()}
    rows["potential force, per area"] = {k: pushed(v, True) for k, v in s.items()}
    rows["potential force, per node"] = {k: pushed(v, False) for k, v in s.items()}
    print(f"hexagon side {args.side}; graded: r < {args.radius:g} at a/2, graded twice: "
          f"and r < {args.radius / 2:g} at a/4; nodes: "
          + ", ".join(f"{k} {len(v)}" for k, v in s.items() if k != "springs only"))
    print("\nRelative to uniform a/2 (the last three columns and uniform a, a/4), except "
          "the force and moduli rows (absolute):\n")
    print("| quantity | uniform a/2 | " + " | ".join(c for c in COLUMNS if c != "uniform a/2")
          + " |")
    print("|---" * len(COLUMNS) + "|---|")
    for name, r in rows.items():
        ref = r["uniform a/2"]
        absolute = "force, uniform" in name or " - 1" in name
        cells = []
        for c in COLUMNS:
            if c == "uniform a/2":
                continue
            cells.append(f"{r[c]:.2e}" if absolute else f"{r[c] / ref - 1:+.2e}")
        print(f"| {name} | {ref:.6e} | " + " | ".join(cells) + " |")
    return rows


if __name__ == "__main__":
    main()
