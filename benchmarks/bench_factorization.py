"""SheetNewton's factorisation backends side by side: SuperLU (the fallback) and MKL
PARDISO, one and two threads, on the six sheets of ``bench_ordering.py`` (plus larger
similar scenes with ``--sides``).

    python benchmarks/bench_factorization.py [--sides 240] [--out MD]

Each sheet's reduced Hessian at its scene's start state is shifted by 3 of its largest
diagonal entry (every backend then factors the same positive definite matrix; fill
depends on the pattern only) and factored in the order SheetNewton uses
(``dissection_order``, leaf 25) through :class:`ase_sheet.factorization.Factorizer`.
Printed: analysis (PARDISO's symbolic factorisation, once per pattern; SuperLU has
none), numeric factorisation and one solve (best of 3), factor entries and bytes
(``Factor.nbytes``), and the ratios of factorisation, solve and bytes to SuperLU's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp
from _out import Lines
from bench_ordering import sheets
from bench_scale import scene as similar
from threadpoolctl import threadpool_limits

from ase_sheet.factorization import Factorizer, available_backends
from ase_sheet.linalg import dissection_order
from ase_sheet.newton import SheetNewton


def best(fn, rounds: int = 3):
    out, t_best = None, np.inf
    for _ in range(rounds):
        t = time.perf_counter()
        out = fn()
        t_best = min(t_best, time.perf_counter() - t)
    return t_best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sides", nargs="*", type=int, default=[240],
                    help="also the crescent's similar scene at these sides")
    ap.add_argument("--out", help="also write the table to this file")
    args = ap.parse_args(argv)
    say = Lines()
    say(f"command: `python benchmarks/bench_factorization.py --sides "
        f"{' '.join(map(str, args.sides))}`")
    say()
    say("| sheet | unknowns | backend | analysis ms | factorisation ms | solve ms | entries | "
        "MB | factorisation / SuperLU | solve / SuperLU | MB / SuperLU |")
    say("|---|---|---|---|---|---|---|---|---|---|---|")
    cases = sheets() + [(f"crescent side {n} (similar scene)", similar(n)) for n in args.sides]
    runs = [("superlu", 1)] + [("pardiso", t) for t in (1, 2) if "pardiso" in
                               available_backends()]
    for name, sc in cases:
        atoms = sc.build()
        opt = SheetNewton(atoms, logfile=None)
        H = opt._reduce(atoms.calc.get_hessian(atoms))
        H = (H + 3.0 * float(np.abs(H.diagonal()).max()) * sp.identity(H.shape[0])).tocsr()
        P = opt.P.tocsc()
        perm = dissection_order(atoms.positions[P.indices[P.indptr[:-1]] // 3, :2], H)
        b = np.random.default_rng(0).standard_normal(H.shape[0])
        ref = None
        for backend, threads in runs:
            with threadpool_limits(limits=threads):
                t = time.perf_counter()
                fz = Factorizer(H, perm, backend=backend)
                t_an = time.perf_counter() - t
                t_fac, f = best(lambda fz=fz, H=H: fz(H))
                t_sol, x = best(lambda f=f, b=b: f.solve(b), rounds=5)
            assert np.linalg.norm(H @ x - b) <= 1e-10 * np.linalg.norm(b)
            if backend == "superlu":
                ref = (t_fac, t_sol, f.nbytes)
            label = backend if backend == "superlu" else f"{backend}, {threads} thread" + (
                "s" if threads > 1 else "")
            an = "-" if backend == "superlu" else f"{1e3 * t_an:.0f}"
            say(f"| {name} | {H.shape[0]} | {label} | {an} | {1e3 * t_fac:.1f} | "
                f"{1e3 * t_sol:.2f} | {f.entries} | {f.nbytes / 2**20:.0f} | "
                f"{t_fac / ref[0]:.2f} | {t_sol / ref[1]:.2f} | {f.nbytes / ref[2]:.2f} |")
            del f
            fz.release()
    say.write(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
