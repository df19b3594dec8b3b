"""An adaptively resolved crescent (issue 14): relax, refine the tip, relax, until the
width, beta and the energy change by less than a tolerance (R_c does not
converge in the spacing: docs/results/graded_crescent.md).

    python examples/adaptive_crescent.py [--thickness 0.02] [--tol 0.01] [--max-levels 5]
        [--side 60 --separation S --amplitude A] [--out adaptive.traj]

The scene is the standard crescent at ``--thickness`` with the paper's amplitude rule
(A ~ h^2 at S = 30) unless ``--amplitude`` is given.  Level 0 is the uniform lattice
(a cold start, multilevel); every next level refines about the tip the last level
measured (``CrescentScene.refined``: a disc of 0.67 S at a/2, then one level of half
the spacing more inside it each time, the coarser rings moved out by 0.13 S, so that
no ring comes within 0.67 S of the tip).  Printed per level: nodes, wall time, the
spacing at the tip, the width in a and in tip spacings, beta, the energy, and each
quantity's change from the level before.
"""

from __future__ import annotations

import argparse
import sys

from ase.io import write

from ase_sheet.scenes import CrescentScene, adapt
from ase_sheet.scenes.crescent.report import levels_table


def main(argv=None) -> list[dict]:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thickness", type=float, default=0.02)
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--separation", type=float, default=None, help="S (a); default side/2")
    ap.add_argument("--amplitude", type=float, default=None,
                    help="A; default the paper's rule at (h, S)")
    ap.add_argument("--tol", type=float, default=0.01)
    ap.add_argument("--max-levels", type=int, default=5)
    ap.add_argument("--out", default=None, help="write the finest state (.traj)")
    args = ap.parse_args(argv)
    scene = CrescentScene.create(side=args.side, thickness=args.thickness,
                                 separation=args.separation, amplitude=args.amplitude)
    quantities = ("energy", "width", "beta")  # R_c does not converge in the spacing
    atoms, finest, levels = adapt(scene, quantities=quantities, tol=args.tol,
                                  max_levels=args.max_levels,
                                  measure_options={"row_spacing": 1.0}, log=sys.stderr)
    print(f"crescent side {scene.side}, h = {args.thickness:g}, S = {scene.separation:g}, "
          f"A = {scene.amplitude:.4g}; tolerance {args.tol:g}\n")
    print("\n".join(levels_table(levels)))
    print(f"\nstopped: {levels[-1]['stopped']}")
    if args.out:
        write(args.out, atoms)
    return levels


if __name__ == "__main__":
    main()
