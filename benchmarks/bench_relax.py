"""Every relaxation method on the standard crescent scene, from the same starts.

Usage: ``python benchmarks/bench_relax.py [--side 60] [--budget 120]
[--out docs/benchmarks/relax.md]``
or ``python benchmarks/bench_relax.py --start cold [--out docs/benchmarks/relax_cold.md]``

``--start cold`` times a scene from scratch (default: the standard crescent; ``--scene
dcone --set spacing=0.5``), side by side in one run: its default start as relax() runs
it (L-BFGS prelude to fmax 1e-3, then Newton) and the multilevel start
(``ase_sheet.scenes.multilevel``: the scene's coarser levels, the coarsest relaxed the
same way and each finer one by Newton from its prolongation, to fmax 1e-6 below the
scene and 1e-9 on it), each phase with its wall time, steps, factorisations, Hessians
and CG iterations, and the state reached against the first path's.  ``--paths uniform``
adds the multilevel start of dc71903: the coarser levels without their tip discs, and
Newton's default options on them.  ``--against CHECKOUT [--rounds 3]`` times the
multilevel start of another checkout's ``ase_sheet`` (a git worktree of an older
commit: the before) and of this one (the after), alternated in fresh processes, each
code's kernels compiled first, with every round's wall time, their ratio, both final
states compared and the last round's phases.

Scene: side 60, h = 0.102 a, S = 30 a, A = 1 (beta = 2.742 rad; ``--amplitude``).  Two starts:

* ``cone``: the scene's symmetry-breaking cone start;
* ``continuation``: the relaxed A = 1 state with A raised to 1.1, the situation of
  every point of a sweep.

The reference for each start is SheetNewton (with its L-BFGS prelude) run to
fmax <= 1e-10.  Every other method gets ``--budget`` seconds of wall time from the same
start; the table gives iterations, force calls, wall time, final energy error, fmax
and net force, the time each method first came within 1e-8 (relative) of the
reference energy, and the ratio of that time to SciPyFminCG's.  When a method never
gets there, the table says when it last improved the energy by 1e-10 relative
("stalled") and how far off it ended.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from pathlib import Path

import numpy as np


class Budget(Exception):
    pass


def run(method: str, atoms, budget: float, e_ref: float | None, fmax: float = 1e-10) -> dict:
    from ase.optimize.sciopt import Converged, OptimizerConvergenceError

    from ase_sheet.convergence import net_external_force
    from ase_sheet.relaxation import make_optimizer

    calls0 = atoms.calc.n_evaluations
    t0 = time.perf_counter()
    state = {"best": np.inf, "t_best": 0.0, "t_hit": None, "steps": 0}
    if method == "newton":  # with relax()'s default L-BFGS prelude to fmax 1e-3
        from ase.optimize import LBFGS

        pre = LBFGS(atoms, logfile=None, maxstep=0.5, alpha=1.0, memory=20)
        pre.run(fmax=1e-3, steps=10**6)
        state["steps"] = pre.nsteps
    opt = make_optimizer(method, atoms)
    stop = Converged if method == "cg" else Budget

    def watch():
        t = time.perf_counter() - t0
        e = atoms.get_potential_energy()
        state["steps"] += 1
        if e < state["best"] * (1 - 1e-10):
            state["best"], state["t_best"] = e, t
        if e_ref is not None and state["t_hit"] is None and abs(e / e_ref - 1) <= 1e-8:
            state["t_hit"] = t
        if t > budget:
            raise stop

    opt.attach(watch)
    stopped = ""
    try:
        opt.run(fmax=fmax, steps=10**7)
    except Budget:
        stopped = "budget"
    except OptimizerConvergenceError:
        stopped = "line search failed"
    if method == "cg" and time.perf_counter() - t0 > budget:
        stopped = "budget"
    wall = time.perf_counter() - t0
    e = atoms.get_potential_energy()
    return {
        "method": method,
        "steps": state["steps"],
        "force_calls": atoms.calc.n_evaluations - calls0,
        "wall": wall,
        "energy": e,
        "fmax": float(np.abs(atoms.get_forces()).max()),
        "net": float(np.abs(net_external_force(atoms)).max()),
        "t_hit": state["t_hit"],
        "t_stall": state["t_best"],
        "stopped": stopped,
    }


def table(rows: list[dict], e_ref: float) -> str:
    cg = next((r for r in rows if r["method"] == "cg"), None)
    cg_t = cg["t_hit"] if cg and cg["t_hit"] is not None else None
    lines = [
        "| method | iterations | force calls | wall s | (E - E_ref)/E_ref | fmax | net force "
        "| t to 1e-8 in E (s) | speed-up vs CG |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        hit = r["t_hit"]
        if hit is None and r["wall"] - r["t_stall"] < 0.05 * r["wall"]:
            reach = f"never (still improving at {r['wall']:.0f} s)"
        elif hit is None:
            reach = f"never (stalled from {r['t_stall']:.0f} s on)"
        else:
            reach = f"{hit:.1f}"
        if hit is not None and cg_t is not None:
            ratio = f"{cg_t / hit:.1f}x"
        elif hit is not None and cg is not None:
            ratio = f">= {cg['wall'] / hit:.2g}x (CG not there after {cg['wall']:.0f} s)"
        else:
            ratio = "-"
        lines.append(
            f"| {r['method']} | {r['steps']} | {r['force_calls']} | {r['wall']:.1f} "
            f"| {r['energy'] / e_ref - 1:+.2e} | {r['fmax']:.1e} | {r['net']:.1e} | {reach} "
            f"| {ratio} |"
        )
    return "\n".join(lines)


def _phases(atoms, label: str, prelude: bool, fmax: float, **newton) -> list[dict]:
    """Relax ``atoms`` as relax() does (optional L-BFGS prelude to 1e-3, then Newton to
    ``fmax`` with the options ``newton``), one dict per phase."""
    from ase_sheet.relaxation import make_optimizer

    out = []
    if prelude:
        t = time.perf_counter()
        opt = make_optimizer("lbfgs", atoms)
        opt.run(fmax=1e-3, steps=10**6)
        out.append({"phase": f"{label}: L-BFGS prelude", "nodes": len(atoms),
                    "steps": opt.nsteps, "wall": time.perf_counter() - t})
    t = time.perf_counter()
    opt = make_optimizer("newton", atoms, net_tol=fmax, **newton)
    opt.run(fmax=fmax, steps=2000)
    out.append({"phase": f"{label}: Newton", "nodes": len(atoms), "steps": opt.nsteps,
                "wall": time.perf_counter() - t, "factorizations": opt.factorizations,
                "t_factor": opt.t_factor, "t_hessian": opt.t_hessian,
                "cg": opt.cg_iterations, "rejected": opt.rejected,
                "energy": atoms.get_potential_energy(),
                "fmax": float(np.abs(atoms.get_forces()).max())})
    return out


def cold(args) -> list[str]:
    """A scene from scratch: its default start, and the multilevel start."""
    scene, chain, rows, totals = cold_runs(args)
    return cold_tables(scene, chain, rows, totals)


def cold_runs(args) -> tuple:
    """Time the cold ``args.paths``: (scene, chain, phase rows, totals per path)."""
    from threadpoolctl import threadpool_limits

    from ase_sheet.convergence import net_external_force
    from ase_sheet.scenes import multilevel, scene_class
    from ase_sheet.scenes.multilevel import COARSE_FMAX, levels_of

    given = dict(kv.split("=", 1) for kv in args.set)
    cls = scene_class(args.scene)
    hints = {k: v[1] for k, v in cls.parameters().items()}
    params = {k: type(hints[k])(v) if hints.get(k) is not None else float(v)
              for k, v in given.items()}
    if args.scene == "crescent":
        params.setdefault("side", args.side)
        params.setdefault("amplitude", args.amplitude)
    scene = cls.create(**params)
    chain = levels_of(scene, scene.coarse_levels, at_most=True)
    rows, totals = [], {}
    with threadpool_limits(limits=1, user_api="blas"):  # as relax() runs
        for path in args.paths:
            t0 = time.perf_counter()
            if path == "cone":
                atoms = scene.build()
                rows += _phases(atoms, "default start", True, 1e-9)
            else:
                # "uniform": the levels of dc71903, the coarser lattices without their
                # tip discs, relaxed with Newton's defaults (the before in one run)
                levels = chain if path == "multilevel" else [
                    level for i, level in enumerate(chain)
                    if i == 0 or not getattr(level, "tip_radius", 0)]
                atoms = None
                for depth, level in enumerate(reversed(levels)):
                    last = depth == len(levels) - 1
                    label = f"{path}, level {len(levels) - 1 - depth}"
                    if depth:
                        t = time.perf_counter()
                        atoms = level.prolong(atoms)
                        rows.append({"phase": f"{label}: prolongation", "nodes": len(atoms),
                                     "wall": time.perf_counter() - t})
                    else:
                        atoms = level.build()
                    # "uniform" also as dc71903 relaxed its coarse levels
                    options = {} if last or path == "uniform" else {
                        **getattr(multilevel, "COARSE_OPTIONS", {}), **level.coarse_options}
                    rows += _phases(atoms, label, depth == 0, 1e-9 if last else COARSE_FMAX,
                                    **options)
                    check = level.check(atoms)
                    if not last and not check.ok:  # as multilevel_start: drop it
                        rows.append({"phase": f"{label}: fails its check ({check.message}); "
                                     "dropped, the default start instead",
                                     "nodes": len(atoms), "wall": 0.0})
                        atoms = scene.build()
                        rows += _phases(atoms, "default start", True, 1e-9)
                        break
            totals[path] = {"wall": time.perf_counter() - t0,
                            "energy": atoms.get_potential_energy(),
                            "net": float(np.abs(net_external_force(atoms)).max()),
                            "fmax": float(np.abs(atoms.get_forces()).max()),
                            "positions": atoms.positions.copy()}
            print(f"[{path}] {totals[path]['wall']:.1f} s, E = {totals[path]['energy']:.12e}",
                  flush=True)
    return scene, chain, rows, totals


#: The per-phase table's header, and one row of it.
PHASE_HEADER = ["| phase | nodes | steps | wall s | factorisations (s) | Hessians s "
                "| CG iterations | rejected | E reached | fmax |",
                "|---|---|---|---|---|---|---|---|---|---|"]


def phase_line(r: dict) -> str:
    if "factorizations" in r:
        return (f"| {r['phase']} | {r['nodes']} | {r['steps']} | {r['wall']:.1f} "
                f"| {r['factorizations']} ({r['t_factor']:.1f}) | {r['t_hessian']:.1f} "
                f"| {r['cg']} | {r['rejected']} | {r['energy']:.12e} | {r['fmax']:.1e} |")
    return (f"| {r['phase']} | {r['nodes']} | {r.get('steps', '-')} | {r['wall']:.1f} "
            "| - | - | - | - | - | - |")


def cold_tables(scene, chain, rows: list[dict], totals: dict) -> list[str]:
    first = next(iter(totals))
    e_ref = totals[first]["energy"]
    lines = [f"scene: {scene.name} " + ", ".join(f"{k} = {v:g}" for k, v in scene.todict().items()
                                                 if isinstance(v, (int, float))),
             f"levels (0 = the scene): {len(chain) - 1} coarser", "", *PHASE_HEADER]
    lines += [phase_line(r) for r in rows]
    lines += ["", f"| path | wall s | E | (E - E_{first})/E_{first} | max node distance "
              f"from {first}'s (a) | fmax | net force |", "|---|---|---|---|---|---|---|"]
    for path, t in totals.items():
        dist = float(np.linalg.norm(t["positions"] - totals[first]["positions"], axis=1).max())
        lines.append(f"| {path} | {t['wall']:.1f} | {t['energy']:.12e} "
                     f"| {t['energy'] / e_ref - 1:+.1e} | {dist:.1e} | {t['fmax']:.1e} "
                     f"| {t['net']:.1e} |")
    for path, t in list(totals.items())[1:]:
        lines.append(f"\n{path}: {totals[first]['wall'] / t['wall']:.2f}x faster than {first}")
    return lines


def against(args) -> list[str]:
    """The multilevel cold start by another checkout's ase_sheet ("before") and by this
    one's ("after"), alternated in fresh processes for ``args.rounds`` rounds (each code's
    kernels compiled first by a small scene), and the two final states compared."""
    import json
    import os
    import subprocess
    import tempfile

    here = str(Path(__file__).resolve().parents[1])
    base = str(Path(args.against).resolve())
    scene_args = ["--scene", args.scene, "--side", str(args.side), "--amplitude",
                  str(args.amplitude), "--set", *args.set]

    def once(root: str, extra: list[str]) -> dict:
        with tempfile.TemporaryDirectory() as d:
            dump = f"{d}/out.npz"
            subprocess.run([sys.executable, __file__, "--start", "cold", "--paths",
                            "multilevel", "--dump", dump, *extra],
                           env=dict(os.environ, PYTHONPATH=root), check=True,
                           stdout=subprocess.DEVNULL)
            z = np.load(dump)
            return {"positions": z["positions"], **json.loads(str(z["meta"]))}

    for root in (base, here):  # compile each checkout's kernels outside the timing
        once(root, ["--scene", "crescent", "--side", "20", "--set", "separation=10",
                    "amplitude=0.003"])
    runs: dict[str, list[dict]] = {"before": [], "after": []}
    for r in range(args.rounds):
        for who, root in (("before", base), ("after", here)):
            runs[who].append(once(root, scene_args))
            print(f"round {r + 1}: {who} {runs[who][-1]['wall']:.1f} s", flush=True)
    lines = [f"before: ase_sheet from `{args.against}`; after: from `{here}`; "
             f"{args.rounds} rounds, before and after alternated, fresh processes", "",
             "| round | before s | after s | before / after |", "|---|---|---|---|"]
    for r, (b, a) in enumerate(zip(runs["before"], runs["after"], strict=True), 1):
        lines.append(f"| {r} | {b['wall']:.1f} | {a['wall']:.1f} | {b['wall'] / a['wall']:.2f} |")
    med = {who: float(np.median([x["wall"] for x in v])) for who, v in runs.items()}
    lines.append(f"| median | {med['before']:.1f} | {med['after']:.1f} "
                 f"| {med['before'] / med['after']:.2f} |")
    b, a = runs["before"][-1], runs["after"][-1]
    dist = float(np.linalg.norm(a["positions"] - b["positions"], axis=1).max())
    lines += ["", f"final states (last round): E before {b['energy']:.12e}, after "
              f"{a['energy']:.12e}, relative {a['energy'] / b['energy'] - 1:+.1e}; largest "
              f"node distance {dist:.1e} a; fmax {b['fmax']:.1e} / {a['fmax']:.1e}; net force "
              f"{b['net']:.1e} / {a['net']:.1e}", "",
              "phases of the last round:", "", *PHASE_HEADER]
    lines += [phase_line(dict(row, phase=f"{who}: {row['phase']}"))
              for who, run in (("before", b), ("after", a)) for row in run["rows"]]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--budget", type=float, default=120.0, help="seconds per first-order run")
    ap.add_argument("--amplitude", type=float, default=1.0, help="A of the first start")
    ap.add_argument("--methods", nargs="+", default=["cg", "lbfgs", "fire"])
    ap.add_argument("--starts", nargs="+", default=["cone", "continuation"])
    ap.add_argument("--start", choices=["cold"], default=None,
                    help="cold: time the scene from scratch per phase (cone vs multilevel)")
    ap.add_argument("--paths", nargs="+", default=["cone", "multilevel"],
                    choices=["cone", "multilevel", "uniform"],
                    help="with --start cold: paths to time "
                    "(cone: the scene's default start)")
    ap.add_argument("--scene", default="crescent", help="with --start cold: the scene")
    ap.add_argument("--set", nargs="*", default=[], metavar="NAME=VALUE",
                    help="with --start cold: scene parameters (e.g. spacing=0.5)")
    ap.add_argument("--out", default=None, help="also write the tables to this Markdown file")
    ap.add_argument("--against", metavar="CHECKOUT",
                    help="with --start cold: time another checkout's ase_sheet (e.g. a git "
                    "worktree of an older commit) against this one, alternated")
    ap.add_argument("--rounds", type=int, default=3, help="with --against: rounds")
    ap.add_argument("--dump", help=argparse.SUPPRESS)  # --against's child processes
    args = ap.parse_args()
    warnings.simplefilter("ignore")
    if args.start == "cold" and args.dump:
        import json

        _, _, rows, totals = cold_runs(args)
        t = totals["multilevel"]
        meta = {"rows": rows, **{k: t[k] for k in ("wall", "energy", "net", "fmax")}}
        np.savez(args.dump, positions=t["positions"], meta=json.dumps(meta))
        return
    if args.start == "cold":
        text = "\n".join(against(args) if args.against else cold(args))
        print(text)
        if args.out:
            Path(args.out).parent.mkdir(parents=True, exist_ok=True)
            Path(args.out).write_text(
                f"# bench_relax --start cold: {args.scene}\n\ncommand: `python "
                f"benchmarks/bench_relax.py {' '.join(sys.argv[1:])}`\n\n{text}\n")
        return

    from ase_sheet.scenes import crescent
    from ase_sheet.scenes.crescent import check_crescent, deformation_angle, set_amplitude

    side, sep = args.side, args.side / 2
    report = [f"# bench_relax: side {side}, h = 0.102 a, S = {sep:g} a\n"]
    report.append(f"command: `python benchmarks/bench_relax.py {' '.join(sys.argv[1:])}`\n")

    def start(kind: str, ref_positions=None):
        atoms = crescent(side=side, separation=sep, amplitude=args.amplitude)
        if kind == "continuation":
            atoms.positions = ref_positions
            set_amplitude(atoms, 1.1 * args.amplitude)
        return atoms

    ref_positions = None
    for kind in ("cone", "continuation"):
        if kind == "continuation" and ref_positions is None:
            # the continuation start needs the relaxed A = 1 state
            atoms = start("cone")
            run("newton", atoms, budget=3600.0, e_ref=None)
            ref_positions = atoms.positions.copy()
        if kind not in args.starts:
            continue
        atoms = start(kind, ref_positions)
        newton = run("newton", atoms, budget=3600.0, e_ref=None)
        e_ref = newton["energy"]
        newton["t_hit"] = newton["wall"]
        if kind == "cone":
            ref_positions = atoms.positions.copy()
        rows = [newton]
        check = check_crescent(atoms)
        beta = deformation_angle(atoms).beta if check.found else float("nan")
        print(
            f"[{kind}] newton: {newton['wall']:.1f} s, E = {e_ref:.12e}, "
            f"fmax {newton['fmax']:.1e}, {check.message}, beta = {beta:.4f}"
        )
        report.append(f"reference state ({kind}): {check.message}, beta = {beta:.4f} rad\n")
        for m in args.methods:
            r = run(m, start(kind, ref_positions), args.budget, e_ref)
            rows.append(r)
            print(
                f"[{kind}] {m}: {r['wall']:.1f} s, dE/E = {r['energy'] / e_ref - 1:+.2e}",
                flush=True,
            )
        text = table(rows, e_ref)
        print(f"\n## start: {kind}\n\n{text}\n")
        report.append(f"## start: {kind} (E_ref = {e_ref:.12e})\n\n{text}\n")
    if args.out:
        Path(args.out).parent.mkdir(parents=True, exist_ok=True)
        Path(args.out).write_text("\n".join(report))


if __name__ == "__main__":
    main()
