"""What each term costs, and what the crescent scene really needs.

Usage: ``python benchmarks/bench_terms.py [--traj crescent.traj]
[--out docs/results/model_needs.md]``

On the relaxed standard scene (from ``--traj``, e.g. the main job's output, or
relaxed here): (1) the time of one energy + forces evaluation with and without the
six potentials, and of one Hessian; (2) the potential cutoff r_c beyond which the
neglected potential energy, summed exactly over the sheet, is below 1e-16 of the
total energy, and the share of nodes inside it; (3) where a Newton continuation step
spends its time (evaluations, Hessians, factorisations, the rest of the linear
algebra), i.e. what evaluating only the master half of the sheet could save.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np
from _out import Lines, best_of


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--traj", default=None)
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    from ase_sheet.analysis.state import load_state
    from ase_sheet.calculator import SheetCalculator
    from ase_sheet.newton import SheetNewton
    from ase_sheet.relaxation import ConvergenceWarning, relax
    from ase_sheet.scenes import crescent
    from ase_sheet.scenes.crescent import set_amplitude

    say = Lines()

    if args.traj:
        atoms = load_state(args.traj)
    else:
        atoms = crescent()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            relax(atoms, fmax=1e-10, log=None)
    calc = atoms.calc
    prm = dict(calc.parameters)
    bare = SheetCalculator.from_parameters({**prm, "potentials": []})
    rng = np.random.default_rng(0)
    pos = [atoms.positions + 1e-7 * rng.standard_normal(atoms.positions.shape) for _ in range(2)]
    k = [0]

    def ev(c):
        a = atoms.copy()
        a.calc = c

        def f():
            k[0] ^= 1
            a.positions = pos[k[0]]  # new positions: nothing cached
            a.get_forces(apply_constraint=False)

        return f

    t_full = best_of(ev(SheetCalculator.from_parameters(prm)), 20)
    t_bare = best_of(ev(bare), 20)
    hk = atoms.copy()
    hk.calc = SheetCalculator.from_parameters(prm)

    def hess():  # new positions each call: no cached Hessian
        k[0] ^= 1
        hk.positions = pos[k[0]]
        hk.calc.get_hessian(hk)

    t_hess = best_of(hess, 5)
    say(f"# What the crescent scene needs (side {atoms.info['crescent']['side']}, "
        f"{len(atoms)} nodes)")
    say()
    say("## Cost per evaluation (best of repeats, one thread, through ASE)")
    say()
    say(f"energy + forces, all terms: {1e3 * t_full:.2f} ms; without the six potentials "
        f"{1e3 * t_bare:.2f} ms; so the potentials cost {1e3 * (t_full - t_bare):.2f} ms "
        f"({100 * (t_full - t_bare) / t_full:.0f} %); exact Hessian {1e3 * t_hess:.1f} ms")
    # (2) the potential cutoff
    e_total = float(atoms.get_potential_energy())
    say()
    say("## A cutoff for the potentials")
    say()
    say("| r_c (a) | neglected energy / total | nodes inside (share) |")
    say("|---|---|---|")
    r = np.stack([np.linalg.norm(atoms.positions - t.center, axis=1) for t in calc.terms])
    amps = np.array([t.amplitude for t in calc.terms])[:, None]
    xi8 = np.array([t.xi for t in calc.terms])[:, None] ** 8
    u = amps / (r**8 + xi8)
    chosen = None
    for rc in (5, 10, 20, 30, 40, 60, 80):
        neglected = float(u[r > rc].sum()) / e_total
        inside = float((r <= rc).any(axis=0).mean())
        say(f"| {rc} | {neglected:.1e} | {inside:.2f} |")
        if chosen is None and neglected < 1e-16:
            chosen = (rc, inside)
    say()
    if chosen is None:
        say("No r_c inside the sheet keeps the neglected energy below 1e-16 of the total: "
            "the 1/r^8 tail summed over ~10^4 nodes is larger than that even at r = 80 a, "
            "so an exact evaluation needs every node: no cutoff is kept.")
    else:
        say(f"The first r_c with a neglected energy below 1e-16 of the total is {chosen[0]} a, "
            f"which still holds {100 * chosen[1]:.0f} % of the nodes: at most "
            f"{100 * (1 - chosen[1]) * (t_full - t_bare) / t_full:.0f} % of an evaluation "
            "could be saved, before the cost of keeping a neighbour list.")
    # (3) a Newton continuation step: where the time goes
    cont = atoms.copy()
    cont.calc = SheetCalculator.from_parameters(prm)
    cont.info = dict(atoms.info)
    set_amplitude(cont, 1.1 * atoms.info["crescent"]["amplitude"])
    opt = SheetNewton(cont, logfile=None)
    n0 = cont.calc.n_evaluations
    t = time.perf_counter()
    opt.run(fmax=1e-10, steps=500)
    wall = time.perf_counter() - t
    evals = cont.calc.n_evaluations - n0
    t_eval = evals * t_full
    say()
    say("## A Newton continuation step (A raised by 10 %): where the time goes")
    say()
    say(f"{opt.nsteps} iterations, {wall:.2f} s: {evals} evaluations (~{t_eval:.2f} s, "
        f"{100 * t_eval / wall:.0f} %), Hessians {opt.t_hessian:.2f} s "
        f"({100 * opt.t_hessian / wall:.0f} %), {opt.factorizations} factorisations "
        f"{opt.t_factor:.2f} s ({100 * opt.t_factor / wall:.0f} %), the rest (CG solves, "
        f"sparse products) {wall - t_eval - opt.t_hessian - opt.t_factor:.2f} s.")
    say()
    say("Newton already works in the master half's coordinates (the reduced Hessian has "
        "half the unknowns); evaluating only the master half of the energy would save at "
        f"most half of the evaluation and Hessian time, i.e. "
        f"{50 * (t_eval + opt.t_hessian) / wall:.0f} % of a Newton relaxation here.")
    say.write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
