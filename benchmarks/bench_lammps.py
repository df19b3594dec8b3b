"""Peer comparison with LAMMPS on the identical energy, in the same run.

Usage: ``python benchmarks/bench_lammps.py [--side 60] [--budget 300]
[--out docs/results/lammps.md]``
(needs the ``bench`` extra: ``pip install -e '.[bench]'``, the PyPI ``lammps`` wheel and
``mpich``, whose ``libmpi.so.12`` is loaded before the first ``lammps()`` call).

The standard scene's energy written for LAMMPS (units lj, atom_style full):

* springs: ``bond_style harmonic`` with K = k/2 and r0 = the rest length
  (LAMMPS: E = K (r - r0)^2; ours: k/2 (r - r0)^2);
* bending: ``dihedral_style harmonic`` with K = J, d = +1, n = 1 on the atoms
  (wing k, edge i, edge j, wing l) of each hinge: E = J (1 + cos phi); for the
  LAMMPS dihedral angle phi (180 deg on a flat sheet) cos phi = -n1.n2, so this is
  our J (1 - n1.n2) exactly (checked below on the start state);
* the six potentials: ``fix efield/lepton`` with V(x, y, z) = sum_c A_c /
  (|r - c|^8 + xi^8) and unit charges (``fix_modify energy yes``): exact, no cutoff.

LAMMPS has no mirror-symmetry constraint, so it minimises the whole sheet (the pin's x
held by ``fix setforce``); the start is exactly symmetric and so are its forces.

Printed and written to ``--out``: energy and force agreement on the start state, the
time per energy+force evaluation (best of 5 rounds of the mean of ``--repeats`` calls,
one thread each), and the
relaxation from the continuation start (the relaxed A = 1 state with A raised to 1.1):
SheetNewton against ``min_style cg`` and ``min_style hftn`` (``min_modify norm max``, so
ftol is a max-force tolerance like ours), each against the Newton reference energy.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _out import Lines, best_of


def load_lammps():
    """Import the LAMMPS wheel, loading MPICH's libmpi.so.12 first if it is there."""
    for lib in glob.glob(os.path.join(sys.prefix, "lib", "libmpi.so.12*")):
        ctypes.CDLL(lib, mode=ctypes.RTLD_GLOBAL)
        break
    try:
        from lammps import lammps
    except ImportError as exc:  # pragma: no cover - optional
        raise SystemExit(f"LAMMPS is not installed ({exc}): pip install -e '.[bench]'") from exc
    return lammps


def write_data(path: Path, atoms, topo, k: float, J: float) -> None:
    """A LAMMPS data file: atoms with unit charge, one bond type, one dihedral type."""
    pos = atoms.positions
    lo, hi = pos.min(axis=0) - 50.0, pos.max(axis=0) + 50.0
    rest = np.broadcast_to(topo.rest_lengths, (topo.n_bonds,))
    if not np.allclose(rest, rest[0]):
        raise ValueError("this writer assumes one rest length")
    lines = [
        "ase_sheet crescent scene",
        "",
        f"{len(atoms)} atoms",
        f"{topo.n_bonds} bonds",
        f"{topo.n_hinges} dihedrals",
        "1 atom types",
        "1 bond types",
        "1 dihedral types",
        "",
        f"{lo[0]:.6f} {hi[0]:.6f} xlo xhi",
        f"{lo[1]:.6f} {hi[1]:.6f} ylo yhi",
        f"{lo[2]:.6f} {hi[2]:.6f} zlo zhi",
        "",
        "Masses",
        "",
        "1 1.0",
        "",
        "Bond Coeffs",
        "",
        f"1 {k / 2!r} {float(rest[0])!r}",
        "",
        "Dihedral Coeffs",
        "",
        f"1 {J!r} 1 1",
        "",
        "Atoms # full",
        "",
    ]
    lines += [f"{n + 1} 1 1 1.0 {x!r} {y!r} {z!r}" for n, (x, y, z) in enumerate(pos.tolist())]
    lines += ["", "Bonds", ""]
    lines += [f"{n + 1} 1 {a + 1} {b + 1}" for n, (a, b) in enumerate(topo.bonds)]
    lines += ["", "Dihedrals", ""]
    lines += [
        f"{n + 1} 1 {kk + 1} {i + 1} {j + 1} {ll + 1}"
        for n, (i, j, kk, ll) in enumerate(topo.hinges)
    ]
    path.write_text("\n".join(lines) + "\n")


def potential_expression(calc) -> str:
    terms = []
    for t in calc.terms:
        (x0, y0, z0), a, xi = t.center.tolist(), float(t.amplitude), float(t.xi)
        terms.append(
            f"{a!r}/(((x-({x0!r}))^2+(y-({y0!r}))^2+(z-({z0!r}))^2)^4+{xi**8!r})"
        )
    return "+".join(terms)


class Lammps:
    """The scene in a LAMMPS instance (one process, one thread)."""

    def __init__(self, atoms, pin: int | None):
        from ase_sheet.material import J_from_thickness
        from ase_sheet.mesh.lattice import Topology

        lammps = load_lammps()
        calc = atoms.calc
        topo = Topology.from_atoms(atoms)
        self.tmp = tempfile.TemporaryDirectory()
        data = Path(self.tmp.name) / "sheet.data"
        prm = calc.parameters
        k = float(prm["k"])
        J = float(prm["J"]) if prm.get("J") is not None else J_from_thickness(prm["thickness"], k)
        write_data(data, atoms, topo, k, J)
        self.lmp = lammps(cmdargs=["-log", "none", "-screen", "none", "-nocite"])
        cmds = [
            "units lj",
            "atom_style full",
            "boundary f f f",
            "atom_modify map array sort 0 0.0",
            "bond_style harmonic",
            "dihedral_style harmonic",
            "read_data " + str(data),
            "pair_style zero 1.0",
            "pair_coeff * *",
            "special_bonds lj/coul 1.0 1.0 1.0",
            "neighbor 0.1 bin",
            "neigh_modify delay 0 every 1000 check yes one 100 page 100000",
            f"fix pot all efield/lepton \"{potential_expression(calc)}\"",
            "fix_modify pot energy yes",
            "thermo_style custom step pe fnorm fmax",
            "thermo_modify norm no",  # lj units divide pe by the atom count by default
            "thermo 0",
        ]
        if pin is not None:
            cmds += [f"group pin id {pin + 1}", "fix hold pin setforce 0.0 NULL NULL"]
        for c in cmds:
            self.lmp.command(c)
        self.n = len(atoms)
        self.hftn_iterations = 20

    def set_positions(self, pos: np.ndarray) -> None:
        x = self.lmp.numpy.extract_atom("x")
        ids = self.lmp.numpy.extract_atom("id")
        x[:] = pos[ids - 1]

    def evaluate(self) -> tuple[float, np.ndarray]:
        # "pre no" would skip the force computation after the positions were changed
        # from outside (measured: stale energies); "pre yes" recomputes them
        self.lmp.command("run 0 pre yes post no")
        return self.lmp.get_thermo("pe"), self._per_atom("f")

    def _per_atom(self, name: str) -> np.ndarray:
        """A per-atom (N, 3) LAMMPS array in our node order (LAMMPS sorts by its own)."""
        arr = self.lmp.numpy.extract_atom(name)
        ids = self.lmp.numpy.extract_atom("id")
        out = np.empty((self.n, 3))
        out[ids - 1] = arr[: self.n]
        return out

    def time_per_step(self, n: int = 200) -> float:
        """LAMMPS's own cost of one force evaluation: MD steps (fix nve, a tiny dt)
        timed as (t(n + 20 steps) - t(20 steps)) / n, so one setup cancels (s)."""
        self.lmp.command("fix integ all nve")
        self.lmp.command("timestep 1e-9")
        ts = []
        for steps in (20, 20 + n):
            t = time.perf_counter()
            self.lmp.command(f"run {steps} pre yes post no")
            ts.append(time.perf_counter() - t)
        self.lmp.command("unfix integ")
        return (ts[1] - ts[0]) / n

    def minimize(self, style: str, fmax: float, budget: float) -> dict:
        self.lmp.command(f"min_style {style}")
        # hftn has no norm option: its ftol is on the 2-norm, stricter than the max
        self.lmp.command("min_modify norm " + ("two" if style == "hftn" else "max"))
        self.lmp.command(f"timer timeout {budget:.0f}")
        # hftn does not look at the timer (the first run's log: ~10 min for 20 iterations
        # at side 60), so it gets an iteration cap instead; the wall time says its cost
        maxiter = self.hftn_iterations if style == "hftn" else 10_000_000
        t = time.perf_counter()
        self.lmp.command(f"minimize 0.0 {fmax:g} {maxiter} 100000000")
        wall = time.perf_counter() - t
        self.lmp.command("timer timeout off")
        return {"energy": self.lmp.get_thermo("pe"), "wall": wall,
                "positions": self._per_atom("x")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--budget", type=float, default=300.0, help="s per LAMMPS minimisation")
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--reference", default=None, help=".traj of the relaxed A = 1 scene")
    ap.add_argument("--out", default=None)
    ap.add_argument("--no-relax", action="store_true", help="only parts 1 and 2")
    ap.add_argument("--hftn-iterations", type=int, default=20)
    args = ap.parse_args(argv)
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    import warnings

    from ase_sheet.analysis.state import load_state
    from ase_sheet.relaxation import ConvergenceWarning, relax
    from ase_sheet.scenes import crescent
    from ase_sheet.scenes.crescent import set_amplitude

    say = Lines()

    # 1. the start state: energy and forces against LAMMPS
    scene = {"side": args.side, "separation": args.side / 2}
    if args.side != 60:
        scene["amplitude"] = 0.1 * (args.side / 20) ** 2  # a small crescent for checks
    start = crescent(**scene)
    pin = start.constraints[0].pin
    lmp = Lammps(start, pin)
    lmp.set_positions(start.positions)
    e_l, f_l = lmp.evaluate()
    e_o = start.get_potential_energy()
    f_o = start.get_forces(apply_constraint=False)
    if pin is not None:
        f_o = f_o.copy()
        f_o[pin, 0] = 0.0
    say(f"# ase_sheet against LAMMPS {lmp.lmp.version()} (side {args.side}, "
        f"{len(start)} nodes, one thread each)")
    say()
    say("## The same energy on the cone start state")
    say()
    say(f"energy: ours {e_o:.15e}, LAMMPS {e_l:.15e}, relative difference "
        f"{abs(e_l / e_o - 1):.1e}")
    df = np.abs(f_l - f_o).max()
    say(f"forces: max |difference| {df:.1e} k a (max |force| {np.abs(f_o).max():.2e}; "
        f"relative {df / np.abs(f_o).max():.1e})")
    split = start.calc.get_energy_split(start)
    say("energy split (ours): " + ", ".join(f"{k} {v:.6e}" for k, v in split.items()))
    # and on a second, perturbed state (a stale evaluation would show here)
    rng = np.random.default_rng(1)
    moved = start.positions + 0.05 * rng.standard_normal(start.positions.shape)
    lmp.set_positions(moved)
    e_l2, f_l2 = lmp.evaluate()
    probe = start.copy()
    probe.calc = type(start.calc).from_parameters(start.calc.parameters)
    probe.positions = moved
    f_o2 = probe.get_forces(apply_constraint=False).copy()
    if pin is not None:
        f_o2[pin, 0] = 0.0
    e_o2 = probe.get_potential_energy()
    say(f"a perturbed state (0.05 a noise): energy relative difference {abs(e_l2 / e_o2 - 1):.1e}, "
        f"forces {np.abs(f_l2 - f_o2).max() / np.abs(f_o2).max():.1e} relative")

    # 2. time per evaluation (positions changed each time so nothing is cached)
    rng = np.random.default_rng(0)
    jitter = [start.positions + 1e-6 * rng.standard_normal(start.positions.shape)
              for _ in range(2)]
    k = {"ours": 0, "theirs": 0}  # each side alternates its own two states: no cache hit
    n0 = start.calc.n_evaluations

    def ours():
        k["ours"] ^= 1
        start.positions = jitter[k["ours"]]
        start.get_forces(apply_constraint=False)

    def theirs():
        k["theirs"] ^= 1
        lmp.set_positions(jitter[k["theirs"]])
        lmp.evaluate()

    t_o = best_of(ours, args.repeats)
    t_l = best_of(theirs, args.repeats)
    buf = np.zeros_like(start.positions)
    empty = np.empty(0)

    def kernel():  # our kernels on raw arrays, without ASE's Atoms/Calculator layer
        k["ours"] ^= 1
        buf[:] = 0.0
        start.calc.evaluate(jitter[k["ours"]], buf, empty, empty, empty, False)

    t_k = best_of(kernel, args.repeats)
    lmp.set_positions(start.positions)
    t_step = min(lmp.time_per_step() for _ in range(3))
    # and without the potentials: fix efield/lepton builds its compiled expressions in
    # every post_force call, a per-step cost nearly independent of the sheet size
    lmp.lmp.command("unfix pot")
    t_bonded = min(lmp.time_per_step() for _ in range(3))
    bare = start.copy()
    bare.calc = type(start.calc).from_parameters({**start.calc.parameters, "potentials": []})

    def ours_bonded():
        k["ours"] ^= 1
        bare.positions = jitter[k["ours"]]
        bare.get_forces(apply_constraint=False)

    t_ob = best_of(ours_bonded, args.repeats)
    if start.calc.n_evaluations - n0 != 5 * args.repeats:
        raise RuntimeError("an evaluation was served from the cache: the timing is void")

    say()
    say("## Time per energy + forces evaluation (best of 5 rounds of the mean of "
        f"{args.repeats} calls)")
    say()
    say(f"ours through ASE (full sheet) {1e3 * t_o:.3f} ms, our kernels alone "
        f"{1e3 * t_k:.3f} ms")
    say(f"LAMMPS: one MD step inside a run (its inner loop: forces + a trivial nve update) "
        f"{1e3 * t_step:.3f} ms; one evaluation from outside (run 0 pre yes: setup each "
        f"time) {1e3 * t_l:.3f} ms")
    say(f"springs + hinges only (no potentials): ours through ASE {1e3 * t_ob:.3f} ms, "
        f"LAMMPS bonds + dihedrals inner loop {1e3 * t_bonded:.3f} ms, ours/LAMMPS = "
        f"{t_ob / t_bonded:.2f}")
    say(f"ours/LAMMPS = {t_k / t_step:.2f} (kernels against LAMMPS's inner loop), "
        f"{t_o / t_step:.2f} (through ASE against the inner loop), {t_o / t_l:.3f} "
        "(through ASE against an outside evaluation)")

    if args.no_relax:
        say.write(args.out)
        return 0
    # 3. relaxation from the continuation start
    if args.reference:
        ref = load_state(args.reference)
    else:
        ref = crescent(**scene)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            relax(ref, fmax=1e-10, log=None)
    cont = ref.copy()
    cont.calc = ref.calc
    cont.info = dict(ref.info)
    set_amplitude(cont, 1.1 * cont.info["crescent"]["amplitude"])
    x0 = cont.positions.copy()
    t = time.perf_counter()
    res = relax(cont, fmax=1e-10, log=None)
    t_newton = time.perf_counter() - t
    e_ref = res.energy
    say()
    say("## Relaxation from the continuation start (the relaxed scene, A raised by 10 %)")
    say()
    say(f"ours, SheetNewton to fmax 1e-10: {t_newton:.1f} s, E = {e_ref:.12e} "
        f"(fmax {res.fmax:.1e}, {'converged' if res.converged else 'NOT converged'})")
    say()
    say("| LAMMPS min_style | ftol | wall s | energy error (rel.) | "
        "max |f| | vs our Newton |")
    say("|---|---|---|---|---|---|")
    lmp2 = Lammps(cont, pin)
    lmp2.hftn_iterations = args.hftn_iterations
    for style in ("cg", "hftn"):
        lmp2.set_positions(x0)
        out = lmp2.minimize(style, 1e-10, args.budget)
        _, f = lmp2.evaluate()
        err = abs(out["energy"] / e_ref - 1)
        norm = "2-norm" if style == "hftn" else "max"
        say(f"| {style} | 1e-10 ({norm}) | {out['wall']:.1f} | {err:.1e} | "
            f"{np.abs(f).max():.1e} | "
            f"{out['wall'] / t_newton:.0f}x the time"
            + (" (budget hit)" if style == "cg" and out["wall"] >= args.budget * 0.98 else "")
            + (f" ({args.hftn_iterations} iterations, the cap)" if style == "hftn" else "")
            + " |")
    say.write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
