"""A stretching ridge (Lobkovsky's minimal ridge): relax, measure, draw.

    python examples/ridge.py [--length 48] [--thickness 0.025] [--angle 1.0] [-o ridge.traj]

A ``length`` x ``length`` sheet held in a frame folded by ``angle`` (rad) along its
midline; prints the energy over kappa, bending / stretching (asymptotic theory 5), the
midpoint's sag and the ridge's radius of curvature, and writes the state (``.traj``)
and a figure of the energy maps and profiles beside it.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ase.io import write

from ase_sheet.scenes import RidgeScene, cold_relax


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--length", type=float, default=48.0, help="X (a)")
    ap.add_argument("--thickness", type=float, default=0.025, help="h (a)")
    ap.add_argument("--angle", type=float, default=1.0, help="alpha (rad)")
    ap.add_argument("--spacing", type=float, default=1.0, help="mesh spacing (a)")
    ap.add_argument("-o", "--output", default="ridge.traj")
    args = ap.parse_args(argv)
    scene = RidgeScene(length=args.length, width=args.length, angle=args.angle,
                       thickness=args.thickness, spacing=args.spacing)
    # from the scene's coarser meshes where it has them (docs/benchmarks/cold_start.md)
    atoms, res, check, _, _ = cold_relax(scene, fmax=1e-9, log=None)
    m = scene.measure(atoms)
    print(f"ridge X = {args.length:g} a, h = {args.thickness:g} a, alpha = {args.angle:g}: "
          f"{len(atoms)} nodes, {res.status} in {res.steps} steps, {res.wall_time:.1f} s, "
          f"fmax {res.fmax:.1e} k a")
    print(check.message)
    for line in scene.describe(m):
        print(line)
    write(args.output, atoms)
    figs = scene.figures(m, Path(args.output).with_suffix(""))
    print(f"wrote {args.output} and {', '.join(figs)}")
    return {"converged": res.converged, "fmax": res.fmax, **m["ridge"], "figures": figs}


if __name__ == "__main__":
    sys.exit(0 if main()["converged"] else 1)
