"""The paper's lattice-spacing check (Sec. IV.A, Fig. 4): halve a, i.e. double h, S
and the side at fixed a, at the same deformation angle, and compare the tip
curvature in units of 1/h.

    python examples/lattice_spacing.py [--side 60] [--thickness 0.102] [--beta 2.74]

Both scenes find their amplitude for the target beta by continuation
(``find_amplitude``), then relax to fmax 1e-9 and are measured with ``analyze``.
Side 60 against side 120 takes of the order of an hour on 2 cores; ``--side 20``
(against 40) runs in minutes.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

from ase_sheet.analysis.report import analyze
from ase_sheet.relaxation import ConvergenceWarning, relax
from ase_sheet.scenes import crescent
from ase_sheet.scenes.crescent import find_amplitude, scaled_amplitude


def measure(side: int, h: float, S: float, beta: float) -> dict:
    t0 = time.perf_counter()
    amp = scaled_amplitude(h, S)  # the paper's rules as a first guess
    atoms = crescent(side=side, thickness=h, separation=S, amplitude=amp)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        amp, history = find_amplitude(atoms, beta, log=sys.stdout)
    result = relax(atoms, fmax=1e-9, quiet=True)
    r = analyze(atoms)
    return {
        "side": side,
        "h": h,
        "S": S,
        "A": amp,
        "beta": r["beta"]["beta"],
        "converged": result.converged,
        "fmax": result.fmax,
        "tip_curvature_h": r["width"]["tip_curvature_h"],
        "width_h": r["width"]["width_h"],
        "wall": time.perf_counter() - t0,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--thickness", type=float, default=0.102)
    ap.add_argument("--beta", type=float, default=2.74)
    args = ap.parse_args(argv)
    s, h = args.side, args.thickness
    rows = [measure(s, h, s / 2, args.beta), measure(2 * s, 2 * h, s, args.beta)]
    print(
        f"{'side':>5} {'h':>6} {'S':>5} {'A':>9} {'beta':>7} {'C_tip*h':>9} {'w/h':>8} "
        f"{'fmax':>8} {'wall s':>7}"
    )
    for r in rows:
        print(
            f"{r['side']:5d} {r['h']:6.3f} {r['S']:5.1f} {r['A']:9.4g} {r['beta']:7.4f} "
            f"{r['tip_curvature_h']:9.5f} {r['width_h']:8.3f} {r['fmax']:8.1e} {r['wall']:7.0f}"
        )
    a, b = rows
    change = b["tip_curvature_h"] / a["tip_curvature_h"] - 1
    print(f"tip curvature in 1/h changes by {100 * change:+.1f} % when a is halved")


if __name__ == "__main__":
    main()
