"""Linear against quadratic prolongation onto graded sheets (issue 14, item 4), side by
side in one run.

    python benchmarks/bench_prolongation.py [--sheets 20 28,20 28,24,20] [--side-120]
        [--out MD]

One cold start of the standard scene (side 60, h 0.102, S 30, A 1), then for each
graded sheet (its levels' radii in a, outermost first, about x = 0.73 S) the relaxed
uniform state carried over by ``meshes.interpolate`` of order 1 (linear in the uniform
sheet's triangles) and of order 2 (a least-squares quadratic through the 12 nearest
nodes, what ``CrescentScene.prolong`` does), each through the mirror constraint, then
Newton to fmax 1e-9 from each.  Printed: the start's energy above the minimum, Newton
steps and wall time, and the two minima's energy difference and largest node distance
(the same state or not).  ``--side-120``: also the uniform a/2 sheet (side 120, the
exact similar scene: h, S, xi doubled in its units, A x 256), from the side-60 state by
the uniform sheets' linear midpoints (``transfer.prolong``) and by the quadratic.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
from _out import Lines

from ase_sheet.mesh.lattice import Topology
from ase_sheet.mesh.shapes import interpolate
from ase_sheet.relaxation import relax
from ase_sheet.scenes import cold_relax
from ase_sheet.scenes.crescent import CrescentScene
from ase_sheet.scenes.crescent.transfer import prolong


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sheets", nargs="*", default=["20", "28,20", "28,24,20"])
    ap.add_argument("--side-120", action="store_true")
    ap.add_argument("--out", help="also write the table to this file")
    args = ap.parse_args(argv)
    standard = CrescentScene.create()
    t = time.perf_counter()
    base, res, check, _, _ = cold_relax(standard, fmax=1e-9, log=None)
    if not check.ok:
        raise SystemExit(f"the standard scene's cold start failed its check: {check.message}")
    print(f"standard scene cold: {time.perf_counter() - t:.1f} s", file=sys.stderr)
    flat = standard.sheet()
    tri = Topology.from_atoms(flat).triangles
    say = Lines()
    say("| sheet | nodes | order | start E - E_min | Newton steps | wall s | E_min | fmax |")
    say("|---|---|---|---|---|---|---|---|")
    sheets = [(spec, None) for spec in args.sheets]
    if args.side_120:
        sheets.append(("side 120", standard.replace(side=120, thickness=0.204,
                                                     separation=60.0, amplitude=256.0,
                                                     xi=2.0)))
    for spec, scene in sheets:
        if scene is None:
            radii = [float(x) for x in spec.split(",")]
            scene = standard.replace(tip_radius=radii[0], tip_levels=len(radii),
                                     tip_inner=radii[-1] if len(radii) > 1 else None)
            label, scale = f"{spec.replace(',', '/')} a/{2 ** len(radii)}", 1.0
        else:
            label, scale = "uniform a/2 (side 120)", 2.0  # its lengths in units of a/2
        target = scene.sheet().positions
        states = {}
        for order in (1, 2):
            atoms = scene.build(pin=True)
            if scale != 1.0 and order == 1:
                # the uniform sheets' linear midpoints (scene.prolong now picks the
                # quadratic for a resolved state: it cannot be the linear row)
                atoms.positions = prolong(base.positions, standard.side)
            else:
                atoms.set_positions(interpolate(scale * flat.positions, tri,
                                                scale * base.positions, target,
                                                order=order))
            e0 = atoms.get_potential_energy()
            t = time.perf_counter()
            r = relax(atoms, fmax=1e-9, prelude=None, log=None)
            states[order] = (atoms, e0, r, time.perf_counter() - t)
            print(f"{spec} order {order}: {r.steps} steps, {r.status}", file=sys.stderr)
        for order, (atoms, e0, r, wall) in states.items():
            say(f"| {label} | {len(atoms)} | {order} | {e0 - r.energy:.3e} | {r.steps} | "
                f"{wall:.1f} | {r.energy:.12e} | {r.fmax:.1e} |")
        (a1, _, r1, _), (a2, _, r2, _) = states[1], states[2]
        say(f"| | | same state? | dE {r2.energy - r1.energy:+.1e}, largest node distance "
            f"{np.abs(a1.positions - a2.positions).max():.1e} a | | | | |")
    say.write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
