"""The thin sheet (h = 0.02 a) resolved (issue 14): continuation in h on the uniform
lattice from the standard scene, then adaptive refinement about the tip until the
width is resolved and settled.

    python examples/thin_crescent.py [--thickness 0.02] [--ratio 0.8] [--tol 0.01]
        [--max-levels 5] [--out thin.traj]

A cold start of h = 0.02 at the paper's amplitude rule (A ~ h^2 at S = 30) flips the
sheet (measured: 2397 Newton steps, 1203 s, forces 4 and 6 reversed), so the state is
reached as a study reaches it: from the standard scene, h lowered by ``--ratio`` per
step with A by the rule, each step relaxed from the last (Newton, fmax 1e-9).  The
uniform state at the end then goes through ``ase_sheet.scenes.adapt`` (a disc of
0.67 S at a/2 about the measured tip, then half the spacing more inside it, the
coarser rings moved out so that none comes within 0.67 S of the tip, re-centred each
level) until width, beta and the energy change by less than ``--tol``.
Printed: the chain (h, A, beta, width, steps, time) and one row per adaptive level.
"""

from __future__ import annotations

import argparse
import sys
import time

from ase.io import write

from ase_sheet.relaxation import relax
from ase_sheet.scenes import CrescentScene, adapt, cold_relax
from ase_sheet.scenes.crescent.report import levels_table
from ase_sheet.scenes.crescent.scene import scaled_amplitude


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--thickness", type=float, default=0.02)
    ap.add_argument("--ratio", type=float, default=0.8)
    ap.add_argument("--tol", type=float, default=0.01)
    ap.add_argument("--max-levels", type=int, default=5)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    scene = CrescentScene.create()
    t = time.perf_counter()
    atoms, result, check, _, _ = cold_relax(scene, fmax=1e-9, log=None)
    chain = [(scene.thickness, scene.amplitude, result, time.perf_counter() - t,
              scene.measure(atoms))]
    h = scene.thickness
    while h > args.thickness:
        h = max(args.thickness, h * args.ratio)
        scene = scene.replace(thickness=h, amplitude=scaled_amplitude(h, scene.separation))
        scene.apply(atoms)
        t = time.perf_counter()
        result = relax(atoms, fmax=1e-9, prelude=None, log=None)
        m = scene.measure(atoms)
        chain.append((h, scene.amplitude, result, time.perf_counter() - t, m))
        print(f"h {h:.4f}: {result.status}, {result.steps} steps, "
              f"{scene.headline(m) if scene.ok(m) else scene.check(atoms).message}",
              file=sys.stderr, flush=True)
        if not (scene.check(atoms).ok and scene.ok(m)):
            break
    print("Continuation on the uniform lattice (side 60, S = 30, A by the rule):\n")
    print("| h (a) | A | status | Newton steps | wall s | beta | width (a) | width / h |")
    print("|---|---|---|---|---|---|---|---|")
    for h, amp, r, wall, m in chain:
        b = m.get("beta", {}).get("beta", float("nan"))
        w = m.get("width", {}).get("width", float("nan"))
        print(f"| {h:.4f} | {amp:.4g} | {r.status} | {r.steps} | {wall:.1f} | {b:.4f} | "
              f"{w:.4f} | {w / h:.2f} |")
    out = {"chain": chain}
    if not (scene.check(atoms).ok and scene.ok(chain[-1][4])) or h > args.thickness:
        print(f"\nthe chain lost the crescent at h = {h:.4f}: no adaptive levels")
        return out
    atoms, finest, levels = adapt(scene, atoms, quantities=("energy", "width", "beta"),
                                  tol=args.tol, max_levels=args.max_levels,
                                  measure_options={"row_spacing": 1.0}, log=sys.stderr)
    print(f"\nAdaptive refinement at h = {h:g} (tolerance {args.tol:g}):\n")
    print("\n".join(levels_table(levels)))
    print(f"\nstopped: {levels[-1]['stopped']}")
    if args.out:
        write(args.out, atoms)
    out["levels"] = levels
    return out


if __name__ == "__main__":
    main()
