"""Command line: ``ase-sheet crescent`` (relax a crescent scene).

    ase-sheet crescent [--side 60 --thickness 0.102 --separation 30]
                       [--amplitude A | --beta B] [--method newton] [--fmax 1e-9]
                       [--start cone] [-o crescent.traj] [--quiet]

Writes the trajectory and a JSON summary next to it (``crescent.json``), prints beta,
the energy and the convergence status; exits with 1 if the relaxation did not converge
or no crescent formed (the results are still written).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def _crescent(args) -> int:
    import warnings

    from . import __version__
    from .analysis.profile import deformation_angle
    from .relaxation import ConvergenceWarning, relax
    from .scenes.crescent import check_crescent, crescent, find_amplitude

    out = Path(args.output)
    log = None if args.quiet else sys.stdout
    atoms = crescent(
        side=args.side,
        thickness=args.thickness,
        separation=args.separation,
        amplitude=args.amplitude,
        start=args.start,
    )
    scene = atoms.info["crescent"]
    if log:
        log.write(
            f"crescent: side {args.side} ({len(atoms)} nodes), h = {args.thickness} a, "
            f"S = {args.separation} a, A = {scene['amplitude']:.5g}, method {args.method}\n"
        )
    history = None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # reported below instead
        if args.beta is not None:
            if log:
                log.write(f"finding A for beta = {args.beta} rad by continuation\n")
            amp, history = find_amplitude(
                atoms, args.beta, fmax=max(args.fmax, 1e-7), method=args.method, log=log
            )
        result = relax(
            atoms, method=args.method, fmax=args.fmax, trajectory=str(out), quiet=args.quiet
        )
    check = check_crescent(atoms)
    beta = deformation_angle(atoms) if check.found else None
    summary = {
        "ase_sheet": __version__,
        "scene": atoms.info["crescent"],
        "relaxation": result.todict(),
        "crescent": check.todict(),
        "beta": None if beta is None else beta.todict(),
        "energy_split": atoms.calc.get_energy_split(atoms),
        "amplitude_search": history,
        "trajectory": str(out),
    }
    json_path = out.with_suffix(".json")
    json_path.write_text(json.dumps(summary, indent=2))
    status = "converged" if result.converged else f"NOT converged ({result.message})"
    print(
        f"status: {status}: fmax {result.fmax:.2e} (target {result.target_fmax:.0e}), "
        f"net force {max(abs(v) for v in result.net_force):.2e}, "
        f"{result.steps} steps, {result.wall_time:.1f} s"
    )
    print(f"crescent: {check.message}")
    if beta is not None:
        print(f"beta = {beta.beta:.4f} rad (tip at x = {beta.tip_x:.2f} a)")
    split = summary["energy_split"]
    print(
        f"energy = {result.energy:.10e} k a^2 (stretching {split['stretching']:.6e}, "
        f"bending {split['bending']:.6e}, potential {split['potential']:.6e})"
    )
    print(f"wrote {out} and {json_path}")
    return 0 if (result.converged and check.found) else 1


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="ase-sheet", description="ase_sheet command line")
    sub = ap.add_subparsers(dest="command", required=True)
    c = sub.add_parser("crescent", help="relax the isolated-crescent scene (paper Sec. III)")
    c.add_argument("--side", type=int, default=60, help="hexagon side in lattice spacings")
    c.add_argument("--thickness", type=float, default=0.102, help="h in lattice units")
    c.add_argument("--separation", type=float, default=30.0, help="S in lattice units")
    g = c.add_mutually_exclusive_group()
    g.add_argument("--amplitude", type=float, default=None, help="A (default: paper's rules)")
    g.add_argument("--beta", type=float, default=None, help="find A for this beta (rad)")
    c.add_argument("--method", default="newton", choices=["newton", "cg", "lbfgs", "fire"])
    c.add_argument("--fmax", type=float, default=1e-9, help="force tolerance (k a)")
    c.add_argument("--start", default="cone", choices=["cone", "coarse", "dents"])
    c.add_argument("-o", "--output", default="crescent.traj")
    c.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    if args.command == "crescent":
        return _crescent(args)
    return 2  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
