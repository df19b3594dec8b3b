"""Speed against accuracy in the quantities users publish.

Usage::

    python benchmarks/bench_speed_accuracy.py [--budget 60] [--start continuation|cold]
        [--out docs/benchmarks/speed_accuracy.md]
    python benchmarks/bench_speed_accuracy.py --lattice [--out docs/speed_accuracy_lattice.md]

Methods axis: on the standard scene (side 60, h = 0.102, S = 30) every method runs
once from the same start with a watcher that snapshots the state the first time the
largest force falls below each rung of a tolerance ladder (1e-2 ... 1e-10 k a).  Each
snapshot is measured (``analyze``) and compared with a SheetNewton reference converged
to fmax <= 1e-11: relative errors in energy, width and R_c (every point choice: the
largest), absolute errors in beta (rad) and in the tip position (a).  Starts:
``continuation`` (the relaxed A = 1 state with A raised to 1.1: a sweep's situation)
or ``cold`` (the cone start).  ``--budget`` s per first-order method, ``--newton-budget``
for Newton (which is run to the end of the ladder).

Lattice axis (``--lattice``): the same physical scene at side 30, 60 and 120 (a halved
each time: h = 0.051, 0.102, 0.204 and S = 15, 30, 60 in each lattice's units), each
started from the coarser state scaled by two with the amplitude matched to the same
beta (``find_amplitude``); cost (wall time) against width/h and R_c/S.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np
from _out import Lines

LADDER = [10.0**-k for k in range(2, 11)]
METHODS = ["newton", "newton-no-prelude", "lbfgs", "cg", "fire"]


class Budget(Exception):
    pass


def measure(atoms) -> dict:
    from ase_sheet.scenes.crescent import analyze

    r = analyze(atoms)
    out = {"energy": float(atoms.get_potential_energy())}
    if "width" in r:
        out.update(
            width=r["width"]["width"],
            tip_x=r["width"]["tip_x"],
            beta=r["beta"]["beta"],
            Rc=dict(r["crescent_radius"]),
        )
    return out


def errors(q: dict, ref: dict) -> dict:
    e = {"energy": abs(q["energy"] / ref["energy"] - 1)}
    if "width" not in q:
        return {**e, "width": np.nan, "Rc": np.nan, "beta": np.nan, "tip_x": np.nan}
    e["width"] = abs(q["width"] / ref["width"] - 1)
    e["Rc"] = max(abs(q["Rc"][c] / ref["Rc"][c] - 1) for c in ref["Rc"])
    e["beta"] = abs(q["beta"] - ref["beta"])
    e["tip_x"] = abs(q["tip_x"] - ref["tip_x"])
    return e


def ladder_run(method: str, atoms, budget: float) -> list[dict]:
    """Run once; snapshot (time, force calls, positions) at each ladder rung."""
    from ase.optimize import LBFGS
    from ase.optimize.sciopt import Converged, OptimizerConvergenceError

    from ase_sheet.relaxation import make_optimizer

    calls0 = atoms.calc.n_evaluations
    t0 = time.perf_counter()
    snaps: list[dict] = []
    todo = list(LADDER)
    base = "newton" if method.startswith("newton") else method
    stop = Converged if base == "cg" else Budget

    def watch():
        f = float(np.abs(atoms.get_forces()).max())
        t = time.perf_counter() - t0
        while todo and f <= todo[0]:
            snaps.append({"tol": todo.pop(0), "fmax": f, "wall": t,
                          "calls": atoms.calc.n_evaluations - calls0,
                          "positions": atoms.positions.copy()})
        if not todo or t > budget:
            raise stop

    try:
        if method == "newton":  # relax()'s default: an L-BFGS prelude to fmax 1e-3
            pre = LBFGS(atoms, logfile=None, maxstep=0.5, alpha=1.0, memory=20)
            pre.attach(watch)
            pre.run(fmax=1e-3, steps=10**6)
        opt = make_optimizer(base, atoms)
        opt.attach(watch)
        opt.run(fmax=min(LADDER) * 0.99, steps=10**7)
    except (Budget, Converged, OptimizerConvergenceError):
        pass
    end = {"tol": None, "fmax": float(np.abs(atoms.get_forces()).max()),
           "wall": time.perf_counter() - t0, "calls": atoms.calc.n_evaluations - calls0,
           "positions": atoms.positions.copy()}
    return snaps + [end]


def methods_axis(args, say) -> None:
    from ase_sheet.relaxation import ConvergenceWarning, relax
    from ase_sheet.scenes import crescent
    from ase_sheet.scenes.crescent import set_amplitude

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        start = crescent(side=args.side)
        if args.start == "continuation":
            relax(start, fmax=1e-10, log=None)
            set_amplitude(start, 1.1)
        x0 = start.positions.copy()
        ref = start.copy()
        ref.calc = start.calc
        ref.info = dict(start.info)
        t = time.perf_counter()
        res = relax(ref, fmax=1e-11, log=None)
    say(f"reference: SheetNewton to fmax {res.fmax:.1e} (net {max(map(abs, res.net_force)):.1e}), "
        f"{time.perf_counter() - t:.1f} s, E = {res.energy:.12e}")
    qref = measure(ref)
    say(f"reference measurements: width {qref['width']:.5f} a, beta {qref['beta']:.5f}, "
        f"tip x {qref['tip_x']:.3f} a, R_c " + ", ".join(f"{k} {v:.4f}" for k, v in
                                                     qref["Rc"].items()))
    say()
    say("| method | stop at fmax <= | reached fmax | wall s | force calls | energy (rel.) | "
        "width (rel.) | R_c (rel., worst choice) | beta (rad) | tip x (a) |")
    say("|---|---|---|---|---|---|---|---|---|---|")
    curves = {}
    for m in args.methods:
        atoms = crescent(side=args.side, amplitude=start.info["crescent"]["amplitude"])
        atoms.positions = x0
        budget = max(args.budget, args.newton_budget) if m.startswith("newton") else args.budget
        snaps = ladder_run(m, atoms, budget)
        rows = []
        for s in snaps:
            atoms.positions = s["positions"]
            e = errors(measure(atoms), qref)
            rows.append({**s, **e})
            tol = "end (budget)" if s["tol"] is None else f"{s['tol']:.0e}"
            say(f"| {m} | {tol} | {s['fmax']:.1e} | {s['wall']:.2f} | {s['calls']} | "
                f"{e['energy']:.1e} | {e['width']:.1e} | {e['Rc']:.1e} | {e['beta']:.1e} | "
                f"{e['tip_x']:.1e} |")
        curves[m] = rows
    if args.out:
        fig = Path(args.out).with_suffix("").as_posix() + f"_{args.start}.png"
        chart(curves, fig, f"{args.start} start, side {args.side}; reference fmax {res.fmax:.0e}")
        say()
        say(f"![speed against accuracy]({Path(fig).name})")


def chart(curves: dict, path: str, title: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    qs = [("energy", "energy (relative)"), ("width", "width (relative)"),
          ("Rc", "R_c (relative, worst choice)"), ("beta", "beta (rad)"),
          ("tip_x", "tip position (a)")]
    fig, axes = plt.subplots(1, len(qs), figsize=(18, 3.8))
    for ax, (q, label) in zip(axes, qs, strict=True):
        for k, (m, rows) in enumerate(curves.items()):
            x = [r["wall"] for r in rows]
            y = [max(r[q], 1e-16) for r in rows]
            ax.plot(x, y, "o-", ms=3, color=f"C{k}", label=m)
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("wall time / s")
        ax.set_title(f"error in {label}", fontsize=9)
    axes[0].legend(fontsize=7)
    fig.suptitle(f"speed against accuracy ({title}); points: tolerance ladder 1e-2 ... 1e-10",
                 fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def lattice_axis(args, say) -> None:
    """Side 60 (the standard scene) first; finer sides from the scaled-up state,
    coarser ones from the scaled-down one, each at the standard scene's beta."""
    from ase_sheet.relaxation import ConvergenceWarning, relax
    from ase_sheet.scenes import crescent
    from ase_sheet.scenes.crescent import analyze, find_amplitude, similar_scene

    if 60 not in args.sides:
        raise SystemExit("--sides must include 60 (the standard scene anchors the axis)")
    order = [60] + sorted(s for s in args.sides if s > 60) + sorted(
        (s for s in args.sides if s < 60), reverse=True)
    rows = {}
    states = {}
    beta = None
    for side in order:
        f = side / 60
        h, S, m = 0.102 * f, 30.0 * f, 4.0 * f
        t = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            if side == 60:
                atoms = crescent()
            else:
                near = max(s for s in states if s < side) if side > 60 else min(
                    s for s in states if s > side)
                atoms = similar_scene(states[near], side / near)
                find_amplitude(atoms, beta, tol=1e-3, fmax=1e-9,
                               beta_options={"tip_margin": m, "dent_margin": m})
            res = relax(atoms, fmax=1e-9, log=None)
        wall = time.perf_counter() - t
        r = analyze(atoms, tip_margin=m, dent_margin=m)
        if beta is None:
            beta = r["beta"]["beta"]
        states[side] = atoms
        rows[side] = (h, S, atoms.info["crescent"]["amplitude"], r, res, wall)
    say("| side | h (a) | S (a) | A | beta | width/h | R_c/S (rows 1-3; rows 2-4; rows 1,3,5) "
        "| fmax | wall s |")
    say("|---|---|---|---|---|---|---|---|---|")
    for side in sorted(rows):
        h, S, amp, r, res, wall = rows[side]
        rc = "; ".join(f"{v / S:.4f}" for v in r["crescent_radius"].values())
        say(f"| {side} | {h:.4g} | {S:.4g} | {amp:.4g} | {r['beta']['beta']:.4f} | "
            f"{r['width']['width_h']:.3f} | {rc} | {res.fmax:.1e} | {wall:.0f} |")
    fine = max(rows)
    say()
    for side in sorted(rows)[:-1]:
        a, b = rows[side][3], rows[fine][3]
        dw = a["width"]["width_h"] / b["width"]["width_h"] - 1
        sa, sb = rows[side][1], rows[fine][1]  # R_c / S in each lattice's own units
        drc = [(x / sa) / (y / sb) - 1 for x, y in zip(a["crescent_radius"].values(),
                                                        b["crescent_radius"].values(),
                                                        strict=True)]
        say(f"side {side} against side {fine}: width/h {100 * dw:+.1f} %, R_c/S "
            + ", ".join(f"{100 * d:+.1f} %" for d in drc))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--budget", type=float, default=60.0)
    ap.add_argument("--start", choices=["continuation", "cold"], default="continuation")
    ap.add_argument("--methods", nargs="+", default=METHODS, choices=METHODS)
    ap.add_argument("--newton-budget", type=float, default=600.0,
                    help="s for the Newton methods (they run to the end of the ladder)")
    ap.add_argument("--lattice", action="store_true")
    ap.add_argument("--sides", type=int, nargs="+", default=[30, 60, 120])
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    say = Lines()

    if args.lattice:
        lattice_axis(args, say)
    else:
        methods_axis(args, say)
    say.write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
