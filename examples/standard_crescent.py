"""The paper's standard crescent (side 60, h = 0.102 a, S = 30 a, A = 1), relaxed and
measured: the Python version of ``ase-sheet crescent && ase-sheet analyze``.

    python examples/standard_crescent.py [-o standard.traj]
    python examples/standard_crescent.py --side 20 --separation 10 --amplitude 0.003  # seconds

About 3 minutes on 2 cores.  Writes the trajectory, ``standard_analysis.json`` and the
three figures next to it, and prints the measurements with the state's convergence.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ase_sheet import crescent, relax
from ase_sheet.analysis.report import analyze, to_json, write_figures


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="standard.traj")
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--separation", type=float, default=30.0, help="S (a)")
    ap.add_argument("--amplitude", type=float, default=1.0, help="A (k a^10)")
    args = ap.parse_args(argv)
    # default: side 60, h = 0.102, S = 30, A = 1 (beta ~ 2.74)
    atoms = crescent(side=args.side, separation=args.separation, amplitude=args.amplitude)
    result = relax(atoms, fmax=1e-9, trajectory=args.output)
    print(
        f"relaxed: converged {result.converged}, fmax {result.fmax:.1e}, {result.wall_time:.0f} s"
    )
    r = analyze(args.output)
    stem = Path(args.output).with_suffix("")
    stem.with_name(stem.name + "_analysis.json").write_text(to_json(r))
    figures = write_figures(r, stem)
    w = r["width"]
    print(
        f"beta {r['beta']['beta']:.4f} rad, tip curvature {w['tip_curvature']:.4f}/a "
        f"({w['tip_curvature_h']:.4f}/h), width {w['width']:.2f} a"
    )
    print("R_c: " + ", ".join(f"{k} {v:.2f} a" for k, v in r["crescent_radius"].items()))
    print(f"top 3 % of nodes: {100 * r['stretching']['top3_share']:.1f} % of stretching energy")
    print("figures: " + ", ".join(figures))
    return r


if __name__ == "__main__":
    main()
