"""The fill-reducing ordering of SheetNewton's sparse LU: nested-dissection leaf sizes
against SuperLU's own orderings, side by side in one run.

    python benchmarks/bench_ordering.py [--leaves 200 100 50 25 12 6] [--out MD]

For each sheet (the standard crescent's cold-start chain: side 30, side 30 with its
tip disc, side 60; the graded sheet with a 20 a tip disc; the similar side-120 scene;
the d-cone at spacing 0.5), the reduced Hessian of the scene's start state, shifted by
1e-3 of its largest diagonal entry so every factorisation succeeds (the fill depends on
the pattern only), is factorised as ``SheetNewton._refactor`` does it (symmetric mode,
the rows and columns permuted by :func:`~ase_sheet.newton.dissection_order` with
``leaf`` unknowns per leaf) and by SuperLU's MMD_AT_PLUS_A and COLAMD.  Printed: factor
entries (L + U), factorisation and one triangular solve (ms, best of 3 rounds), each
relative to the 200-unknown leaf (the ordering before 9a36fa8).
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.sparse as sp
from _out import Lines
from scipy.sparse.linalg import splu

from ase_sheet.linalg import dissection_order
from ase_sheet.newton import SheetNewton
from ase_sheet.scenes import DConeScene
from ase_sheet.scenes.crescent import CrescentScene
from ase_sheet.scenes.multilevel import levels_of


def sheets() -> list[tuple[str, object]]:
    standard = CrescentScene.create()
    chain = levels_of(standard, 2)
    return [
        ("crescent side 30 (coarsest level)", chain[2]),
        ("crescent side 30 + tip disc 10 a", chain[1]),
        ("crescent side 60 (standard)", chain[0]),
        ("crescent side 60 + tip disc 20 a at a/2", standard.replace(tip_radius=20.0)),
        ("crescent side 120 (similar scene)", standard.replace(
            side=120, thickness=0.204, separation=60.0, amplitude=256.0, xi=2.0)),
        ("d-cone spacing 0.5", DConeScene.create(spacing=0.5)),
    ]


def timed(fn, rounds: int = 3, repeats: int = 1) -> tuple[float, object]:
    best, out = np.inf, None
    for _ in range(rounds):
        t = time.perf_counter()
        for _ in range(repeats):
            out = fn()
        best = min(best, (time.perf_counter() - t) / repeats)
    return best, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--leaves", nargs="*", type=int, default=[200, 100, 50, 25, 12, 6])
    ap.add_argument("--out", help="also write the table to this file")
    args = ap.parse_args(argv)
    say = Lines()
    say(f"command: `python benchmarks/bench_ordering.py --leaves "
        f"{' '.join(map(str, args.leaves))}`")
    say()
    say("| sheet | unknowns | ordering | L + U entries | factorisation ms | solve ms | "
        "entries / leaf 200 | factorisation / leaf 200 | solve / leaf 200 |")
    say("|---|---|---|---|---|---|---|---|---|")
    for name, scene in sheets():
        atoms = scene.build()
        opt = SheetNewton(atoms, logfile=None)
        H = (opt.PT @ atoms.calc.get_hessian(atoms) @ opt.P).tocsr()
        H = (H + 1e-3 * float(np.abs(H.diagonal()).max()) * sp.identity(H.shape[0])).tocsr()
        P = opt.P.tocsc()
        xy = atoms.positions[P.indices[P.indptr[:-1]] // 3, :2]
        v = np.random.default_rng(0).random(H.shape[0])
        rows, ref = [], None
        orders = [(f"dissection, leaf {leaf}", leaf) for leaf in args.leaves]
        orders += [("SuperLU MMD_AT_PLUS_A", "MMD_AT_PLUS_A"), ("SuperLU COLAMD", "COLAMD")]
        for label, how in orders:
            if isinstance(how, int):
                perm = dissection_order(xy, H, leaf=how)
                M, spec = H[perm][:, perm].tocsc(), "NATURAL"
            else:
                M, spec = H.tocsc(), how
            t_fac, lu = timed(lambda M=M, spec=spec: splu(
                M, permc_spec=spec, diag_pivot_thresh=0.0, options={"SymmetricMode": True}))
            t_sol, _ = timed(lambda lu=lu, v=v: lu.solve(v), repeats=20)
            nnz = lu.L.nnz + lu.U.nnz
            if how == 200:
                ref = (nnz, t_fac, t_sol)
            rows.append((label, nnz, t_fac, t_sol))
        for label, nnz, t_fac, t_sol in rows:
            rel = (f"{nnz / ref[0]:.3f} | {t_fac / ref[1]:.2f} | {t_sol / ref[2]:.2f}"
                   if ref else "- | - | -")
            say(f"| {name} | {H.shape[0]} | {label} | {nnz} | {1e3 * t_fac:.1f} | "
                f"{1e3 * t_sol:.2f} | {rel} |")
    say.write(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
