"""A d-cone: a disc pushed at its centre into a ring; relax, measure, draw.

    python examples/dcone.py [--support 16] [--depth 1.6] [--thickness 0.1] [--spacing 1]

The disc has radius 1.5 R; prints the pushing force, the lifted sector's angle, the
core radius and the curvature checks, and writes the state (``.traj``) and a figure
(height, stretching near the core, the ring's contact forces) beside it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ase.io import write

from ase_sheet.scenes import DConeScene, cold_relax


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--support", type=float, default=16.0, help="ring radius R (a)")
    ap.add_argument("--depth", type=float, default=1.6, help="d (a)")
    ap.add_argument("--thickness", type=float, default=0.1, help="h (a)")
    ap.add_argument("--spacing", type=float, default=1.0, help="mesh spacing (a)")
    ap.add_argument("-o", "--output", default="dcone.traj")
    args = ap.parse_args(argv)
    scene = DConeScene(radius=1.5 * args.support, support=args.support, depth=args.depth,
                       thickness=args.thickness, spacing=args.spacing)
    # from the scene's coarser meshes where it has them (docs/benchmarks/cold_start.md)
    atoms, res, check, _, _ = cold_relax(scene, fmax=1e-9, log=None)
    m = scene.measure(atoms)
    print(f"d-cone R = {args.support:g} a, d = {args.depth:g} a, h = {args.thickness:g} a, "
          f"spacing {args.spacing:g}: {len(atoms)} nodes, {res.status} in {res.steps} steps, "
          f"{res.wall_time:.1f} s, fmax {res.fmax:.1e} k a")
    print(check.message)
    for line in scene.describe(m):
        print(line)
    write(args.output, atoms)
    figs = scene.figures(m, Path(args.output).with_suffix(""))
    print(f"wrote {args.output} and {', '.join(figs)}")
    return {"converged": res.converged, "fmax": res.fmax, "ok": check.ok,
            **m["dcone"], "figures": figs}


if __name__ == "__main__":
    sys.exit(0 if main()["converged"] else 1)
