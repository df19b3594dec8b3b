"""Euler buckling of a clamped strip, read from the lowest eigenvalue crossing zero,
against beam theory with the lattice's moduli (``ase_sheet.material``).

    python benchmarks/buckling_threshold.py [--lengths 40 80 160] [--widths 4 8 16 32]

A strip of length L and width W (lattice units) with two rows clamped at each end is
compressed by moving its ends together (every node's x scaled by 1 - strain, the
in-plane state then relaxed flat); the flat state stays stationary at any strain, and
the strain where the lowest curvature of the reduced Hessian
(``ase_sheet.modes.lowest_modes``) crosses zero is found by bisection.  Theory for a
clamped-clamped beam: strain_c = 4 pi^2 D / (Y_2D L_eff^2), with D the strip's bending
rigidity, kappa (1 - nu_b^2) for a narrow strip whose anticlastic curvature is free
(nu_b = -1/3, the lattice's bending Poisson ratio: kappa_G = -(1 - nu_b) kappa) and
kappa for a wide one; L_eff is the distance between the innermost clamped rows.
Prints a Markdown table.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings

import numpy as np
from ase.constraints import FixAtoms

from ase_sheet import SheetCalculator, meshes, relax
from ase_sheet.material import (
    BENDING_POISSON_RATIO,
    bending_modulus,
    gaussian_modulus,
    young_modulus_2d,
)
from ase_sheet.modes import lowest_modes

THICKNESS = 0.5  # a: J = k h^2 / 8 = 0.03125


def strip(length: float, width: float, strain: float):
    """The compressed strip, its in-plane state relaxed flat; (atoms, L_eff)."""
    atoms = meshes.rectangle(length, width)
    x = atoms.positions[:, 0]
    ends = np.unique(np.round(np.abs(x), 6))[-2:]  # the two outermost columns of nodes
    clamped = np.abs(x) >= ends[0] - 1e-6
    inner = float(2 * ends[0])
    atoms.positions[:, 0] *= 1.0 - strain
    atoms.set_constraint(FixAtoms(mask=clamped))
    atoms.calc = SheetCalculator(thickness=THICKNESS)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        relax(atoms, fmax=1e-10, log=None, certify=False)
    assert np.abs(atoms.positions[:, 2]).max() == 0.0  # still flat: stationary
    return atoms, inner


def threshold(length: float, width: float, guess: float, rounds: int = 18) -> float:
    """The strain where the lowest eigenvalue crosses zero (bisection in log strain)."""
    lo, hi = 0.2 * guess, 5.0 * guess
    for _ in range(rounds):
        mid = math.sqrt(lo * hi)
        atoms, _ = strip(length, width, mid)
        if lowest_modes(atoms, k=1).lowest[0] < 0:
            hi = mid
        else:
            lo = mid
    return math.sqrt(lo * hi)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--lengths", type=float, nargs="+", default=[40.0, 80.0, 160.0])
    ap.add_argument("--widths", type=float, nargs="+", default=[4.0, 8.0, 16.0, 32.0])
    args = ap.parse_args(argv)
    J = THICKNESS**2 / 8
    kappa, Y = bending_modulus(J), young_modulus_2d(1.0)
    nu_b = 1.0 + gaussian_modulus(J) / kappa  # kappa_G = -(1 - nu_b) kappa
    assert abs(nu_b - BENDING_POISSON_RATIO) < 1e-12
    print(f"h = {THICKNESS} a, kappa = {kappa:.5f} k, Y_2D = {Y:.5f} k/a^2, bending "
          f"Poisson ratio {nu_b:.4f}")
    print("")
    print("| W (a) | L (a) | L_eff (a) | nodes | strain_c measured | narrow-beam theory | "
          "ratio | wide-plate theory | ratio | s |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for W in args.widths:
        for L in args.lengths:
            t0 = time.perf_counter()
            atoms, L_eff = strip(L, W, 0.0)
            narrow = 4 * math.pi**2 * kappa * (1 - nu_b**2) / (Y * L_eff**2)
            wide = 4 * math.pi**2 * kappa / (Y * L_eff**2)
            eps = threshold(L, W, narrow)
            print(f"| {W:g} | {L:g} | {L_eff:.3f} | {len(atoms)} | {eps:.5e} | {narrow:.5e} | "
                  f"{eps / narrow:.4f} | {wide:.5e} | {eps / wide:.4f} | "
                  f"{time.perf_counter() - t0:.1f} |")
            sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
