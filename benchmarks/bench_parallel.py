"""Two relaxations side by side: what BLAS threads do to a study's parallelism.

Usage::

    python benchmarks/bench_parallel.py [--traj relaxed.traj] [--side 60] [--repeats 2]
        [--cold] [--out docs/guide/parallel.md]

A study runs one series per core.  Each job here is one continuation point of a
thickness sweep (the relaxed standard scene moved to h = 0.1295, A by the h^2 rule,
relaxed to fmax 1e-9), run in a fresh worker process: alone (with and without the
limit), then two at once with the BLAS libraries' default threads, then two at once
with them held to one thread (``threadpoolctl``, as ``studies.run`` and ``relax``
do).  Printed: wall time per job and the ratios to the lone job.  The start is
``--traj``'s last frame (a relaxed state of the standard scene, e.g. the main job's
``crescent.traj``), or a cold relaxation (~2 min).  ``--cold`` adds one cold
relaxation alone with each thread setting (steps and time per step: the cold path's
step count varies with rounding).  ``relax()`` holds BLAS to one thread by default;
this benchmark passes ``blas_threads=None`` for the "default" rows.
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor

from _out import Lines

H, H_REF = 0.1295, 0.102


def job(path: str | None, limit: bool, side: int = 60) -> tuple[float, int]:
    """Relax the continuation point from the state in ``path`` (None: the standard
    scene from its cold start); (wall time s, Newton steps)."""
    from ase.io import read

    from ase_sheet.relaxation import relax
    from ase_sheet.scenes import crescent
    from ase_sheet.scenes.crescent import set_scene

    if path is None:
        atoms = crescent(side=side)
    else:
        atoms = read(path)
        s = atoms.info["crescent"]
        set_scene(atoms, H, s["separation"], s["amplitude"] * (H / s["thickness"]) ** 2)
    atoms.get_forces()  # kernels compiled and loaded before the clock starts
    t = time.perf_counter()
    res = relax(atoms, fmax=1e-9, log=None, blas_threads=1 if limit else None)
    wall = time.perf_counter() - t
    if not res.converged:
        raise RuntimeError(f"benchmark point did not converge: {res.message}")
    return wall, res.stages[-1]["steps"]


def side_by_side(path: str | None, n: int, limit: bool, side: int) -> list[tuple]:
    with ProcessPoolExecutor(max_workers=n) as ex:
        return list(ex.map(job, [path] * n, [limit] * n, [side] * n))


def cold_rows(args, say) -> None:
    say(f"cold start of the standard scene (side {args.side}), alone, fmax 1e-9")
    say()
    say("| BLAS threads | wall (s) | Newton steps | s per step |")
    say("|---|---|---|---|")
    for label, limit in (("default", False), ("1", True)):
        ((wall, steps),) = side_by_side(None, 1, limit, args.side)
        say(f"| {label} | {wall:.1f} | {steps} | {wall / steps:.3f} |")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--traj", default=None, help="a relaxed standard scene (last frame)")
    ap.add_argument("--side", type=int, default=60, help="side of the cold start")
    ap.add_argument("--repeats", type=int, default=2, help="rounds of each case (best kept)")
    ap.add_argument("--cold", action="store_true",
                    help="also time one cold relaxation alone per thread setting (~2 x 100 s)")
    ap.add_argument("--out", default=None, help="also write the tables to this Markdown file")
    args = ap.parse_args()
    say = Lines()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.traj
        if path is None:
            from ase.io import write

            from ase_sheet.relaxation import relax
            from ase_sheet.scenes import crescent

            atoms = crescent(side=args.side)
            print("relaxing the standard scene from cold (~2 min at side 60) ...", flush=True)
            relax(atoms, fmax=1e-9, log=None)
            path = os.path.join(tmp, "start.traj")
            write(path, atoms)
        rows = []
        for label, n, limit in (
            ("alone", 1, False),
            ("alone, BLAS held to 1 thread", 1, True),
            ("2 at once, default BLAS threads", 2, False),
            ("2 at once, BLAS held to 1 thread", 2, True),
        ):
            best = None
            for _ in range(args.repeats):
                times = [t for t, _ in side_by_side(path, n, limit, args.side)]
                if best is None or max(times) < max(best):
                    best = times
            rows.append((label, best))
            print(f"{label}: {', '.join(f'{t:.2f}' for t in best)} s", flush=True)
    lone = rows[0][1][0]
    say(f"continuation point h {H_REF} -> {H}, fmax 1e-9, {os.cpu_count()} cores, "
        f"best of {args.repeats}")
    say()
    say("| case | wall per job (s) | slowest / alone |")
    say("|---|---|---|")
    for label, times in rows:
        say(f"| {label} | {', '.join(f'{t:.2f}' for t in times)} | {max(times) / lone:.2f} |")
    if args.cold:
        say()
        cold_rows(args, say)
    say.write(args.out)


if __name__ == "__main__":
    main()
