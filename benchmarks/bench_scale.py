"""How the cost of a Newton step grows with the sheet: the crescent's similar scene at
side n, each piece timed and the peak memory read, per factorisation backend.

    python benchmarks/bench_scale.py [--sides 60 120 240 480 640]
        [--backends pardiso superlu] [--superlu-up-to 240] [--out MD]

Side n is the standard scene scaled by n / 60 (h, S and xi times n / 60 in lattice
units, A times (n / 60)^8: the similar scene of ``CrescentScene.coarser``, at any
ratio), in its cone start state, with the mirror symmetry (the unknowns are about half
of 3 N).  Each (side, backend) runs in a fresh process, so its peak resident memory
(``ru_maxrss``) is its own: the sheet, its Hessian, the reduced Hessian, the order and
one factorisation of H + sigma I, with sigma = 3 of H's largest diagonal entry (so that
every backend factors the same positive definite matrix; fill depends on the pattern
only).  Columns: evaluation (energy and forces, the second call), Hessian (the
calculator's, second call), reduction (P^T H P, second call), ordering
(``dissection_order``), analysis (PARDISO's symbolic factorisation; SuperLU has none),
factorisation, one solve, factor entries, one SheetNewton step from the start with
``shift_bound`` (as a coarse level starts; its factorisations in brackets), peak
memory.  Exponents are fitted over the sides of each backend (log-log least squares
on nodes).
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time

import numpy as np
from _out import Lines


def scene(side: int):
    from ase_sheet.scenes.crescent import CrescentScene

    r = side / 60.0
    return CrescentScene.create(side=side, thickness=0.102 * r, separation=side / 2,
                                xi=r, amplitude=r ** 8)


def child(side: int, backend: str) -> dict:
    import scipy.sparse as sp

    from ase_sheet.factorization import Factorizer
    from ase_sheet.linalg import PIVOT_FLOOR, dissection_order
    from ase_sheet.newton import SheetNewton

    out: dict = {"side": side, "backend": backend}
    t = time.perf_counter()
    atoms = scene(side).build()
    out["nodes"] = len(atoms)
    out["build"] = time.perf_counter() - t
    atoms.get_forces()
    atoms.positions[:, 2] += 1e-9
    t = time.perf_counter()
    atoms.get_forces()
    out["evaluation"] = time.perf_counter() - t
    calc = atoms.calc
    calc.get_hessian(atoms)
    atoms.positions[:, 2] -= 1e-9
    t = time.perf_counter()
    H3 = calc.get_hessian(atoms)
    out["hessian"] = time.perf_counter() - t
    opt = SheetNewton(atoms, logfile=None)
    opt._reduce(H3)
    t = time.perf_counter()
    H = opt._reduce(H3)
    out["reduction"] = time.perf_counter() - t
    out["unknowns"] = H.shape[0]
    del H3
    P = opt.P.tocsc()
    xy = atoms.positions[P.indices[P.indptr[:-1]] // 3, :2]
    t = time.perf_counter()
    perm = dissection_order(xy, H)
    out["ordering"] = time.perf_counter() - t
    M = (H + 3.0 * float(np.abs(H.diagonal()).max()) * sp.identity(H.shape[0])).tocsr()
    t = time.perf_counter()
    fz = Factorizer(M, perm, backend=backend, floor=PIVOT_FLOOR)
    out["analysis"] = time.perf_counter() - t
    t = time.perf_counter()
    f = fz(M)
    out["factorisation"] = time.perf_counter() - t
    out["entries"] = f.entries
    b = np.random.default_rng(0).standard_normal(H.shape[0])
    f.solve(b)
    t = time.perf_counter()
    x = f.solve(b)
    out["solve"] = time.perf_counter() - t
    out["residual"] = float(np.linalg.norm(M @ x - b) / np.linalg.norm(b))
    del f, M, x
    fz.release()
    os.environ["ASE_SHEET_FACTORIZATION"] = backend
    # as a coarse level starts: the Lanczos bound skips the shifts that cannot work
    opt = SheetNewton(atoms, logfile=None, shift_bound=True)
    t = time.perf_counter()
    opt.step()
    out["newton_step"] = time.perf_counter() - t
    out["step_factorisations"] = opt.factorizations
    out["peak_gib"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20
    return out


def fit(rows: list[dict], key: str) -> str:
    pts = [(r["nodes"], r[key]) for r in rows if r.get(key)]
    if len(pts) < 2:
        return "-"
    x, y = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
    return f"N^{np.polyfit(x, y, 1)[0]:.2f}"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", nargs="*", type=int, default=[60, 120, 240, 480, 640])
    ap.add_argument("--backends", nargs="*", default=["pardiso", "superlu"])
    ap.add_argument("--superlu-up-to", type=int, default=240,
                    help="largest side SuperLU is run at (its L and U outgrow 24 GiB "
                         "near side 480)")
    ap.add_argument("--out", help="also write the table to this file")
    ap.add_argument("--child", nargs=2, help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(child(int(args.child[0]), args.child[1])))
        return 0
    say = Lines()
    say(f"command: `python benchmarks/bench_scale.py --sides {' '.join(map(str, args.sides))} "
        f"--backends {' '.join(args.backends)} --superlu-up-to {args.superlu_up_to}`")
    say()
    cols = ["evaluation", "hessian", "reduction", "ordering", "analysis", "factorisation",
            "solve", "newton_step"]
    say("| backend | side | nodes | unknowns | " + " | ".join(
        f"{c.replace('_', ' ')} s" for c in cols) + " | factor entries | peak GiB |")
    say("|---|---|---|---|" + "---|" * len(cols) + "---|---|")
    rows: dict[str, list[dict]] = {b: [] for b in args.backends}
    for backend in args.backends:
        for side in args.sides:
            if backend == "superlu" and side > args.superlu_up_to:
                continue
            proc = subprocess.run([sys.executable, __file__, "--child", str(side), backend],
                                  capture_output=True, text=True)
            if proc.returncode != 0:
                say(f"| {backend} | {side} | failed: {proc.stderr.strip().splitlines()[-1]} |")
                continue
            r = json.loads(proc.stdout.strip().splitlines()[-1])
            rows[backend].append(r)
            cells = [f"{r[c]:.3g}" for c in cols]
            cells[-1] += f" ({r['step_factorisations']})"
            say(f"| {backend} | {side} | {r['nodes']} | {r['unknowns']} | " + " | ".join(cells)
                + f" | {r['entries']:.3g} | {r['peak_gib']:.2f} |")
    say()
    say("growth, fitted over each backend's sides (time or size ~ N^p, N the nodes):")
    say()
    say("| backend | " + " | ".join(c.replace("_", " ") for c in cols)
        + " | factor entries | peak memory |")
    say("|---|" + "---|" * (len(cols) + 2))
    for backend, rs in rows.items():
        say(f"| {backend} | " + " | ".join(fit(rs, c) for c in cols + ["entries", "peak_gib"])
            + " |")
    say.write(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
