"""The paper's lattice-spacing check (Sec. IV.A, Fig. 4): halve a, i.e. double h, S
and the side at fixed a, at the same deformation angle, and compare the tip
curvature in units of 1/h.

    python examples/lattice_spacing.py [--side 60] [--thickness 0.102] [--amplitude 1]

The base scene (side, h, S = side/2, A) is relaxed and its beta measured.  The doubled
scene (2 side, 2 h, 2 S) starts from the base state scaled by two with A = 512 A_base
(``similar_scene``, whose docstring gives the reason); ``--fine-amplitude`` overrides
it.  ``find_amplitude`` then matches beta by continuation.  Both are relaxed
to fmax 1e-9 and measured with ``analyze``.  ``--side 20`` (against 40) runs in
minutes; ``--side 60`` (against 120) in tens of minutes.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

from ase_sheet.relaxation import ConvergenceWarning, relax
from ase_sheet.scenes import crescent
from ase_sheet.scenes.crescent import analyze, find_amplitude, scaled_amplitude, similar_scene


def measure(atoms, beta: float | None, margin: float) -> dict:
    """Relax a scene (first matching ``beta`` if given) and measure it."""
    t0 = time.perf_counter()
    amp = atoms.info["crescent"]["amplitude"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        if beta is not None:
            opts = {"tip_margin": margin, "dent_margin": margin}
            amp, _ = find_amplitude(atoms, beta, log=sys.stdout, beta_options=opts)
    result = relax(atoms, fmax=1e-9, log=None)
    r = analyze(atoms, dent_margin=margin, tip_margin=margin)
    scene = atoms.info["crescent"]
    if "measurement_error" in r["flags"] or not r["flags"]["crescent_found"]:
        raise SystemExit(f"side {scene['side']}: {r['flags']}")
    return {
        "side": scene["side"],
        "h": scene["thickness"],
        "S": scene["separation"],
        "A": amp,
        "beta": r["beta"]["beta"],
        "converged": result.converged,
        "fmax": result.fmax,
        "tip_curvature_h": r["width"]["tip_curvature_h"],
        "width_h": r["width"]["width_h"],
        "wall": time.perf_counter() - t0,
        "atoms": atoms,
    }


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--thickness", type=float, default=0.102)
    ap.add_argument("--amplitude", type=float, default=None, help="base A (default: rules)")
    ap.add_argument("--margin", type=float, default=4.0, help="tip/dent margins of the base (a)")
    ap.add_argument("--fine-amplitude", type=float, default=None, help="doubled scene's start A")
    args = ap.parse_args(argv)
    s, h = args.side, args.thickness
    amp = scaled_amplitude(h, s / 2) if args.amplitude is None else args.amplitude
    base = measure(crescent(side=s, thickness=h, separation=s / 2, amplitude=amp), None,
                   args.margin)
    print(f"base scene: beta = {base['beta']:.4f} rad", flush=True)
    fine = similar_scene(base["atoms"], 2, amplitude=args.fine_amplitude)
    fine = measure(fine, base["beta"], 2 * args.margin)
    rows = [base, fine]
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
