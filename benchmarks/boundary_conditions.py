"""Supports of a disc against Timoshenko & Woinowsky-Krieger's circular plates.

    python benchmarks/boundary_conditions.py [--out docs/guide/boundary_conditions_table.md]

Small deflection (w0 / h ~ 0.02; J = 1, k = 1: h = 2.83 a, D = sqrt3/2), a central point
load P (``PointForce`` on the centre node) or a uniform pressure q (the follower
``pressure``; at this deflection the same as a dead load), for three supports:

* clamped: the two outer rows of nodes fixed (``FixAtoms``), the edge taken at the
  rim's smallest radius;
* simply supported: the disc (one spacing larger) resting on a ``RingSupport`` of
  radius R, mirror-symmetric with the centre pinned;
* the rim's z held (``FixCartesian`` on the boundary nodes): what a user might try.

Theory (Timoshenko & Woinowsky-Krieger, Secs. 15-19), with the lattice's bending
Poisson ratio nu_b = -1/3 (``ase_sheet.material.BENDING_POISSON_RATIO``):
w0 = P R^2 / (16 pi D) and q R^4 / (64 D) clamped, times (3 + nu_b) / (1 + nu_b) = 4 and
(5 + nu_b) / (1 + nu_b) = 7 simply supported.  The effective radius is the R at which
the theory gives the measured w0.
"""

from __future__ import annotations

import argparse
import warnings

import numpy as np
from ase.constraints import FixAtoms, FixCartesian

from ase_sheet import MirrorSymmetry, PointForce, RingSupport, SheetCalculator, meshes, relax
from ase_sheet.material import BENDING_POISSON_RATIO, thickness_from_J

J = 1.0
D = np.sqrt(3.0) / 2.0 * J
H = thickness_from_J(J)
NU = BENDING_POISSON_RATIO
FACTOR = {"point": (3 + NU) / (1 + NU), "pressure": (5 + NU) / (1 + NU)}


def theory(load: str, amount: float, radius: float, support: str) -> float:
    base = amount * radius**2 / (16 * np.pi * D) if load == "point" else \
        amount * radius**4 / (64 * D)
    return base * (FACTOR[load] if support == "simply supported" else 1.0)


def effective_radius(load: str, amount: float, w0: float, support: str) -> float:
    f = FACTOR[load] if support == "simply supported" else 1.0
    if load == "point":
        return float(np.sqrt(16 * np.pi * D * w0 / (amount * f)))
    return float((64 * D * w0 / (amount * f)) ** 0.25)


def sheet(support: str, R: float):
    """(atoms, the support's nominal radius, extra terms)."""
    if support == "simply supported":
        a = meshes.disc(R + 1.0)
        a.set_constraint(MirrorSymmetry.from_atoms(a, pin="center"))
        return a, R, [RingSupport((0, 0, -0.5), R, tube=0.5, stiffness=50.0)]
    a = meshes.disc(R)
    r = np.hypot(a.positions[:, 0], a.positions[:, 1])
    rim = meshes.boundary_nodes(a)
    edge = float(r[rim].min())
    if support == "clamped":
        a.set_constraint(FixAtoms(indices=np.flatnonzero(r > edge - 0.9)))
    else:
        a.set_constraint([FixCartesian(rim, mask=[False, False, True]),
                          MirrorSymmetry.from_atoms(a, pin="center")])
    return a, edge, []


def run(support: str, load: str, R: float) -> dict:
    ss = support == "simply supported"
    target = 0.02 * H  # w0 / h
    f = FACTOR[load] if ss else 1.0
    amount = (target * 16 * np.pi * D / (f * R**2) if load == "point"
              else target * 64 * D / (f * R**4))
    a, edge, terms = sheet(support, R)
    r = np.hypot(a.positions[:, 0], a.positions[:, 1])
    c = int(np.argmin(r))
    if load == "point":
        terms = [PointForce(c, (0, 0, -amount)), *terms]
    a.calc = SheetCalculator(J=J, potentials=terms,
                             **({"pressure": -amount} if load == "pressure" else {}))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = relax(a, log=None, fmax=1e-12, prelude=None)
    ring = np.abs(r - edge) < 0.5 if ss else np.isin(np.arange(len(a)),
                                                    meshes.boundary_nodes(a))
    w0 = float(a.positions[ring, 2].mean() - a.positions[c, 2])
    th = theory(load, amount, edge, "simply supported" if ss else "clamped")
    return {"support": support, "load": load, "R": R, "edge": edge, "w0": w0,
            "theory": th, "ratio": w0 / th, "status": str(res.status),
            "verdict": (res.verdict or {}).get("kind"),
            "R_eff": effective_radius(load, amount, w0, support if ss else "clamped")}


def main(argv=None) -> str:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radii", type=float, nargs="+", default=[10.0, 20.0, 40.0])
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    lines = ["| support | load | R (a) | edge radius used (a) | w0 (a) | theory (a) | "
             "ratio | effective radius (a) | state |", "|---|---|---|---|---|---|---|---|---|"]
    for support in ("clamped", "simply supported", "rim z held"):
        for load in ("point", "pressure"):
            for R in args.radii:
                m = run(support, load, R)
                lines.append(f"| {support} | {load} | {R:g} | {m['edge']:.2f} | {m['w0']:.4e} | "
                             f"{m['theory']:.4e} | {m['ratio']:.3f} | {m['R_eff']:.2f} | "
                             f"{m['status']}, {m['verdict']} |")
                print(lines[-1], flush=True)
    text = "\n".join(lines) + "\n"
    if args.out:
        from ase_sheet.outputs import write_text

        write_text(args.out, text)
    return text


if __name__ == "__main__":
    main()
