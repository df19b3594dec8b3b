"""Where methods fail, and what the user sees: the stability map.

Usage: ``python benchmarks/stability_map.py [--out docs/guide/stability.md] [--full]``

Each condition is set up, relaxed, and classified only by what the package itself
reports (``RelaxResult``, ``check_crescent``, the ``analyze`` flags): the table says
what happened and which message a user gets.  Small scenes (side 20, S = 10) unless
noted; ``--full`` adds the separation limits at side 60 (paper: S ~ 26-41), from the
relaxed standard scene by continuation (~minutes).
"""

from __future__ import annotations

import argparse
import signal
import sys
import time
import warnings

from _out import Lines

SMALL = {"side": 20, "separation": 10.0, "amplitude": 0.1}


def _relax(atoms, **kw):
    from ase_sheet.relaxation import ConvergenceWarning, relax

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return relax(atoms, log=None, **kw)


def _sees(res, atoms) -> str:
    from ase_sheet.scenes.crescent import check_crescent

    status = "converged" if res.converged else f"NOT converged: {res.message or 'see fmax'}"
    check = check_crescent(atoms)
    return f"relax: {status} (fmax {res.fmax:.1e}); check_crescent: {check.message}"


def no_symmetry(method: str):
    from ase_sheet.constraints import MirrorSymmetry
    from ase_sheet.scenes import crescent

    atoms = crescent(**SMALL)
    mirror = MirrorSymmetry.from_atoms(atoms, pin=None)
    atoms.set_constraint()
    res = _relax(atoms, method=method, fmax=1e-7, steps=20000 if method != "newton" else 500)
    asym = mirror.max_asymmetry(atoms)
    return (f"{method}: y-mirror asymmetry {asym:.1e} a after {res.steps} steps",
            _sees(res, atoms))


def dents_start(method: str):
    from ase_sheet.scenes import crescent
    from ase_sheet.scenes.crescent import check_crescent

    atoms = crescent(**SMALL, start="dents")
    before = check_crescent(atoms)
    res = _relax(atoms, method=method, fmax=1e-9, steps=20000 if method != "newton" else 2000)
    after = check_crescent(atoms)
    return (f"{method}: (x,y,z) -> (-x,y,-z) asymmetry {before.asymmetry:.0e} at the start, "
            f"{after.asymmetry:.1e} after {res.steps} steps",
            f"at the start check_crescent: {before.message[:60]}...; after: "
            + _sees(res, atoms))


def unpinned(method: str):
    from ase_sheet.scenes import crescent

    atoms = crescent(**SMALL, pin=False)
    x0 = atoms.positions[:, 0].mean()
    res = _relax(atoms, method=method, fmax=1e-9, steps=20000 if method != "newton" else 2000)
    drift = atoms.positions[:, 0].mean() - x0
    return f"{method}: mean x drift {drift:+.2e} a, {res.steps} steps", _sees(res, atoms)


def separation(S: float, side: int = 20, seed=None):
    from ase_sheet.scenes import crescent
    from ase_sheet.studies.chain import advance

    if seed is None:
        atoms = crescent(side=side, separation=S, amplitude=SMALL["amplitude"] * 10 / S)
        res = _relax(atoms, fmax=1e-9)
        return f"side {side}, S = {S:g} from a cold start", _sees(res, atoms)
    a0 = seed.info["crescent"]
    target = {"thickness": a0["thickness"], "separation": S,
              "amplitude": a0["amplitude"] * a0["separation"] / S}
    atoms, rec = advance(seed, target, 1e-9, depth=3)
    from ase_sheet.scenes.crescent import check_crescent

    why = rec.get("failure", "reached")
    return (f"side {side}, S = {S:g} by continuation from S = {a0['separation']:g}: {why}",
            f"relax: {'converged' if rec['converged'] else 'NOT converged'}; "
            f"check_crescent: {check_crescent(atoms).message}")


def thin_sheet(h: float):
    from ase_sheet.scenes import crescent
    from ase_sheet.scenes.crescent import analyze

    atoms = crescent(**{**SMALL, "thickness": h})
    res = _relax(atoms, fmax=1e-9)
    r = analyze(atoms, dent_margin=1.0, tip_margin=2.0)
    if "width" not in r:
        return f"h = {h:g}: not measured", _sees(res, atoms)
    w = r["width"]["width"]
    return (f"h = {h:g}: width {w:.2f} a (tip curvature {1 / w:.2f} /a)",
            _sees(res, atoms) + f"; analyze: lattice_resolved = "
            f"{r['flags']['lattice_resolved']}")


def fire_dt(dt: float, maxstep: float):
    from ase_sheet.scenes import crescent

    atoms = crescent(**SMALL)
    res = _relax(atoms, method="fire", fmax=1e-6, steps=20000, dt=dt, maxstep=maxstep)
    return f"FIRE dt = {dt:g}, maxstep = {maxstep:g}: {res.steps} steps", _sees(res, atoms)


def cg_below_roundoff():
    from ase_sheet.scenes import crescent

    atoms = crescent(**SMALL)
    _relax(atoms, fmax=1e-10)
    res = _relax(atoms, method="cg", fmax=1e-16)
    return "SciPyFminCG asked for fmax 1e-16 (below round-off)", _sees(res, atoms)


def step_limit():
    from ase_sheet.scenes import crescent

    atoms = crescent(**SMALL)
    res = _relax(atoms, fmax=1e-9, steps=5, prelude=None)
    return "Newton capped at 5 steps from the cone start", _sees(res, atoms)


CONDITIONS = [
    ("no mirror symmetry", lambda: no_symmetry("cg")),
    ("no mirror symmetry", lambda: no_symmetry("newton")),
    ("C2-symmetric start (the paper's dents)", lambda: dents_start("newton")),
    ("C2-symmetric start (the paper's dents)", lambda: dents_start("cg")),
    ("x-translation unpinned", lambda: unpinned("newton")),
    ("x-translation unpinned", lambda: unpinned("cg")),
    ("separation too small", lambda: separation(3.0)),
    ("separation too large", lambda: separation(17.0)),
    ("thin sheet", lambda: thin_sheet(0.02)),
    ("thin sheet", lambda: thin_sheet(0.005)),
    ("FIRE step too large", lambda: fire_dt(5.0, 50.0)),
    ("FIRE step too large", lambda: fire_dt(50.0, 1e3)),
    ("CG line-search failure", cg_below_roundoff),
    ("step limit", step_limit),
]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None)
    ap.add_argument("--full", action="store_true", help="add side-60 separation limits")
    ap.add_argument("--budget", type=int, default=300,
                    help="s per condition; a condition still running is stopped and says so")
    args = ap.parse_args(argv)

    class OverBudget(Exception):
        pass

    def stop(signum, frame):
        raise OverBudget(f"still running after {args.budget} s: stopped by the script's budget")

    signal.signal(signal.SIGALRM, stop)
    conds = list(CONDITIONS)
    if args.full:
        from ase_sheet.scenes import crescent

        seed = crescent()
        _relax(seed, fmax=1e-9)
        for S in (20.0, 24.0, 44.0, 48.0):
            conds.append((f"separation S = {S:g} at side 60",
                          lambda S=S: separation(S, 60, seed)))
    say = Lines()  # one table row per condition as it finishes: a cut-off run keeps its rows
    say("| condition | outcome (measured) | what the user sees | s |")
    say("|---|---|---|---|")
    for name, fn in conds:
        t = time.perf_counter()
        signal.alarm(args.budget)
        try:
            outcome, sees = fn()
        except OverBudget as exc:
            outcome, sees = "not finished", str(exc)
        except Exception as exc:  # an exception is also what the user sees
            outcome, sees = "raised", f"{type(exc).__name__}: {exc}"
        finally:
            signal.alarm(0)
        say(f"| {name} | {outcome} | {sees.replace('|', '/')} | {time.perf_counter() - t:.1f} |")
        say.write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
