"""A clamped circular sheet pressed by one repulsive indenter (not the crescent).

Shows the calculator serving other membrane work as it is: a disc cut from the
triangular lattice (``ase_sheet.mesh.shapes.disc``), its rim clamped with ASE's
``FixAtoms``, a ``RepulsivePotential`` above the centre, relaxed with ASE's LBFGS and
written to ``indenter.traj`` (every 25th step and the final state).  Lattice units (a = 1, k = 1).

    python examples/indenter.py [--radius 15] [--thickness 0.2] [--amplitude 50] [-o indenter.traj]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from ase.constraints import FixAtoms
from ase.io.trajectory import Trajectory
from ase.optimize import LBFGS

from ase_sheet import RepulsivePotential, SheetCalculator
from ase_sheet.mesh.shapes import disc
from ase_sheet.outputs import OutputError, check_output, replacing


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description="clamped disc under a point indenter")
    ap.add_argument("--radius", type=float, default=15.0)
    ap.add_argument("--thickness", type=float, default=0.2)
    ap.add_argument("--amplitude", type=float, default=50.0, help="indenter A (k a^10)")
    ap.add_argument("--height", type=float, default=2.0, help="indenter centre above the sheet")
    ap.add_argument("--fmax", type=float, default=1e-5)
    ap.add_argument("-o", "--output", default="indenter.traj")
    ap.add_argument("--overwrite", action="store_true", help="replace an existing output")
    args = ap.parse_args(argv)
    try:
        check_output(args.output, args.overwrite, suffixes=(".traj",))
    except OutputError as exc:
        ap.error(str(exc))

    atoms = disc(args.radius)
    r = np.linalg.norm(atoms.positions[:, :2], axis=1)
    rim = r > args.radius - 1.0
    atoms.set_constraint(FixAtoms(mask=rim))
    indenter = RepulsivePotential((0.0, 0.0, args.height), args.amplitude, xi=1.0)
    atoms.calc = SheetCalculator(thickness=args.thickness, potentials=[indenter])
    print(f"disc of radius {args.radius:g}: {len(atoms)} nodes, {rim.sum()} clamped")

    t0 = time.perf_counter()
    opt = LBFGS(atoms, logfile=None, maxstep=0.2, alpha=1.0)
    # every 25th step plus the last: ASE re-encodes atoms.info (our topology) per frame
    with replacing(args.output) as tmp, Trajectory(tmp, "w", atoms) as traj:
        opt.attach(traj.write, interval=25)
        converged = opt.run(fmax=args.fmax, steps=20000)
        traj.write()
    wall = time.perf_counter() - t0

    split = atoms.calc.get_energy_split(atoms)
    centre = int(np.argmin(r))
    fz = atoms.calc.get_term_forces(atoms)[0, 2]
    out = {
        "converged": bool(converged),
        "steps": opt.nsteps,
        "fmax": float(np.abs(atoms.get_forces()).max()),
        "deflection": float(-atoms.positions[centre, 2]),
        "indenter_force": float(fz),
        **{f"E_{k}": v for k, v in split.items()},
        "wall_s": wall,
    }
    print(
        f"{'converged' if converged else 'NOT converged'} after {opt.nsteps} LBFGS steps "
        f"({wall:.1f} s), fmax = {out['fmax']:.1e}"
    )
    print(f"centre deflection {out['deflection']:.4f} a under indenter force {fz:.4f} k a")
    print("energy: " + ", ".join(f"{k} {v:.6g}" for k, v in split.items()))
    print(f"trajectory: {args.output}")
    return out


if __name__ == "__main__":
    main()
