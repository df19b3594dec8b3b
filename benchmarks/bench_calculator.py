"""Kernel time per energy+forces against time per ``atoms.get_forces()`` through ASE.

Usage: ``python benchmarks/bench_calculator.py [--sides 60 120] [--repeat 9]``
       ``python benchmarks/bench_calculator.py --against /path/to/other/checkout``
       ``python benchmarks/bench_calculator.py --graded 14 [--levels 1 2]``

``--graded R``: kernel and Hessian time per node on the side-60 sheet with the crescent
scene's tip disc of radius R refined ``--levels`` times (closure membrane, discrete-
shells weights, potentials per area) against the uniform side-60 and side-120 sheets and
the uniform sheet of its own size (per-node cost grows with size: cache),
timed in alternation; prints the ratios per node (issue 14's target: <= 1.2).

``--against``: the same measurement of another checkout of the package (e.g. a git
worktree of the previous commit), run in alternating subprocesses, rounds
interleaved so that both see the same machine noise; prints each one's best times
and the ratio this/other.

Runs on one thread (numba kernels are serial).  For each side it times, on the same
gently curved state with the crescent scene's six potentials:
  kernel  -- SheetCalculator.evaluate on raw arrays (springs + hinges + potentials),
  ase     -- atoms.get_forces() after a position change (check_state, copy, kernels,
             constraint projection with MirrorSymmetry attached),
and prints best-of-repeat times and the ratio ase/kernel (target: kernel <= 1.0 ms at
side 60, ASE overhead <= 20 %).
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np


def best_times(fns, repeat: int, number: int) -> list[float]:
    """Best time per call of each function, measured in alternation so that all see
    the same machine noise (this host is shared)."""
    for fn in fns:
        fn()
    best = [np.inf] * len(fns)
    for _ in range(repeat):
        for k, fn in enumerate(fns):
            t = time.perf_counter()
            for _ in range(number):
                fn()
            best[k] = min(best[k], (time.perf_counter() - t) / number)
    return best


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", type=int, nargs="+", default=[60, 120])
    ap.add_argument("--repeat", type=int, default=30)
    ap.add_argument("--against", default=None, help="another checkout to compare with")
    ap.add_argument("--rounds", type=int, default=5, help="alternations with --against")
    ap.add_argument("--json", action="store_true", help=argparse.SUPPRESS)
    ap.add_argument("--graded", type=float, default=None, help="tip disc radius (a)")
    ap.add_argument("--levels", type=int, nargs="+", default=[1, 2])
    args = ap.parse_args()
    if args.graded is not None:
        return graded(args)
    if args.json:  # one measurement for --against: this process's package
        import json

        print(json.dumps([measure(side, args.repeat) for side in args.sides]))
        return
    if args.against:
        return compare(args)
    ref = np.random.default_rng(0).random(2_000_000)
    (t_ref,) = best_times([ref.sum], args.repeat, 10)
    # a fixed memory-bound reference: on this shared host it has varied 2x within a day
    print(f"machine reference: numpy sum of 2e6 doubles = {1e3 * t_ref:.3f} ms")
    print(f"{'side':>5} {'nodes':>7} {'kernel ms':>10} {'ase ms':>8} {'ase/kernel':>10}")
    for side in args.sides:
        n, tk, ta = measure(side, args.repeat)
        print(f"{side:5d} {n:7d} {1e3 * tk:10.3f} {1e3 * ta:8.3f} {ta / tk:10.2f}")


def compare(args) -> None:
    import json
    import os
    import subprocess
    import sys
    from pathlib import Path

    here = str(Path(__file__).resolve().parents[1])
    trees = {"this": here, "other": str(Path(args.against).resolve())}
    best: dict = {k: {} for k in trees}
    for r in range(args.rounds):
        for name, tree in trees.items():
            env = dict(os.environ, PYTHONPATH=tree)
            out = subprocess.run(
                [sys.executable, __file__, "--json", "--repeat", str(args.repeat),
                 "--sides", *map(str, args.sides)],
                env=env, capture_output=True, text=True, check=True, cwd="/").stdout
            for n, tk, ta in json.loads(out):
                old = best[name].get(n, (np.inf, np.inf))
                best[name][n] = (min(old[0], tk), min(old[1], ta))
        print(f"round {r + 1}/{args.rounds} done", flush=True)
    print(f"this: {trees['this']}\nother: {trees['other']}")
    print(f"{'nodes':>7} {'kernel ms':>18} {'ase ms':>18} {'ratio kernel':>13} {'ratio ase':>10}")
    for n in best["this"]:
        (tk, ta), (ok, oa) = best["this"][n], best["other"][n]
        print(f"{n:7d} {1e3 * tk:8.3f} / {1e3 * ok:7.3f} {1e3 * ta:8.3f} / {1e3 * oa:7.3f} "
              f"{tk / ok:13.3f} {ta / oa:10.3f}")


def graded(args) -> None:
    """Time per node of energy+forces and of the Hessian, graded against uniform."""
    from ase_sheet.scenes.crescent import CrescentScene

    def setup(scene):
        atoms = scene.build()  # the cone start: curved, every term active
        calc = atoms.calc
        kernel = _kernel(atoms)

        def hessian():
            calc.results.pop("hessian", None)
            calc.get_hessian(atoms)

        return len(atoms), kernel, hessian

    base = CrescentScene.create()
    scenes = {"uniform side 60": base,
              "uniform side 120": base.replace(side=120, thickness=0.204, separation=60.0,
                                               amplitude=256.0, xi=2.0)}
    graded_names = []
    for n in args.levels:
        name = f"graded r {args.graded:g}, {n} level(s)"
        scenes[name] = base.replace(tip_radius=args.graded, tip_levels=n)
        graded_names.append(name)
    # per node, a sheet's cost grows with its size (cache: side 120 costs 1.05-1.15x
    # side 60's): each graded sheet is also compared with the uniform side of its size
    twins = {}
    for name in graded_names:
        nodes = len(scenes[name].sheet())
        side = max(10, round((-3 + math.sqrt(9 + 12 * (nodes - 1))) / 6))  # 3 s (s+1) + 1
        twins[name] = f"uniform side {side}"
        scenes.setdefault(twins[name], base.replace(side=side, separation=side / 2))
    built = {k: setup(v) for k, v in scenes.items()}
    kt = best_times([b[1] for b in built.values()], args.repeat, 20)
    ht = best_times([b[2] for b in built.values()], max(3, args.repeat // 5), 1)
    per = {name: (kt[i] / b[0], ht[i] / b[0]) for i, (name, b) in enumerate(built.items())}
    k0, h0 = per["uniform side 60"]
    print(f"{'sheet':>28} {'nodes':>7} {'kernel ms':>10} {'per node / side 60':>19} "
          f"{'/ same size':>12} {'Hessian ms':>11} {'per node / side 60':>19} "
          f"{'/ same size':>12}")
    for (name, (n, _, _)), tk, th in zip(built.items(), kt, ht, strict=True):
        pk, ph = per[name]
        twin = per.get(twins.get(name, ""))
        same_k = f"{pk / twin[0]:12.3f}" if twin else f"{'':>12}"
        same_h = f"{ph / twin[1]:12.3f}" if twin else f"{'':>12}"
        print(f"{name:>28} {n:7d} {1e3 * tk:10.3f} {pk / k0:19.3f} {same_k} "
              f"{1e3 * th:11.2f} {ph / h0:19.3f} {same_h}")


def _kernel(atoms):
    """A call of the calculator's kernels on raw arrays (energy and forces, no ASE), at
    the atoms' positions."""
    calc = atoms.calc
    atoms.get_forces()
    pos = np.ascontiguousarray(atoms.positions)
    forces = np.zeros_like(pos)
    none = np.zeros(0)

    def kernel():
        forces.fill(0.0)
        calc.evaluate(pos, forces, none, none, none, False)

    return kernel


def measure(side: int, repeat: int) -> tuple[int, float, float]:
    """(nodes, kernel seconds, ASE get_forces seconds) on a curved, loaded sheet."""
    from ase_sheet import MirrorSymmetry, RepulsivePotential, SheetCalculator, hexagonal_sheet

    atoms = hexagonal_sheet(side)
    x, y = atoms.positions[:, 0], atoms.positions[:, 1]
    atoms.positions[:, 2] = 0.05 * side * np.sin(x / side) * np.cos(y / side)
    s = side / 2
    pots = [
        RepulsivePotential((sx * s, sy * side * np.sqrt(3) / 4, 0.0), 1e-3 * (2 if sy == 0 else 1))
        for sx in (-1, 1)
        for sy in (-1, 0, 1)
    ]
    atoms.set_constraint(MirrorSymmetry.from_atoms(atoms))
    calc = SheetCalculator(thickness=0.102, potentials=pots)
    atoms.calc = calc
    kernel = _kernel(atoms)
    step = [0]

    def through_ase():
        step[0] += 1
        atoms.positions[0, 2] += 1e-12 if step[0] % 2 else -1e-12
        atoms.get_forces()

    number = max(5, int(200 * (60 / side) ** 2))
    tk, ta = best_times([kernel, through_ase], repeat, number)
    return len(atoms), tk, ta


if __name__ == "__main__":
    main()
