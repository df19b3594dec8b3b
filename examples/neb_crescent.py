"""The barrier between two coexisting crescents, with ASE's own NEB (climbing image) on
this calculator, the transition state certified by its saddle index (ase_sheet.modes).

    python examples/neb_crescent.py --db paper_study/study.db [--images 7] [-o neb.traj]

The two minima are those of docs/results/paper_study.md's branch search at h = 0.0632
(h_S30_medium/rule#0): the published state, and the one plain continuation from the
next point (h = 0.0803) reaches.  Each image gets its own SheetCalculator (ASE's NEB
evaluates the images one by one) and keeps the mirror constraint; the path is relaxed
by FIRE, first without, then with the climbing image.  Prints the energies along the
path, the barrier from each side, and the climbing image's verdict (a transition state
has index 1).  The worked example of using ASE's tools with the calculator.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np
from ase.mep import NEB
from ase.optimize import FIRE

from ase_sheet import SheetCalculator
from ase_sheet.modes import lowest_modes
from ase_sheet.outputs import check_output, replacing, save_figure
from ase_sheet.relaxation import ConvergenceWarning, relax
from ase_sheet.scenes import scene_of
from ase_sheet.studies.store import StudyStore


def minima(store: StudyStore, series: str, index: int):
    """(published, continued): the two minima of the point."""
    published = store.atoms(store.find(series, index))
    continued = store.atoms(store.find(series, index + 1))
    scene_of(published).apply(continued)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        relax(continued, fmax=1e-9, log=None)
    return published, continued


def _figure(path, images, energies, e_a, top, verdict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = [np.linalg.norm(b.positions - a.positions)
             for a, b in zip(images, images[1:], strict=False)]
    s = np.concatenate([[0.0], np.cumsum(steps)])
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    ax.plot(s, 1e4 * (energies - e_a) / abs(e_a), "o-")
    ax.plot(s[top], 1e4 * (energies[top] - e_a) / abs(e_a), "r*", ms=14,
            label=f"climbing image: index {verdict.index}, lowest {verdict.lowest[0]:.1e} k")
    ax.set_xlabel("path length |dx| (a)")
    ax.set_ylabel("(E - E_A) / |E_A|  (1e-4)")
    ax.set_title("h = 0.0632, S = 30: published minimum A to B (NEB, climbing image)",
                 fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    save_figure(fig, path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", required=True)
    ap.add_argument("--point", default="h_S30_medium/rule#0", metavar="SERIES#INDEX")
    ap.add_argument("--images", type=int, default=7, help="images between the minima")
    ap.add_argument("--fmax", type=float, default=1e-6, help="NEB force tolerance (k a)")
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("-o", "--output", default=None, help="the path as a .traj")
    ap.add_argument("--figure", default=None, help="the energy along the path (.png)")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    if args.output:
        check_output(args.output, args.overwrite, suffixes=(".traj",))
    if args.figure:
        check_output(args.figure, args.overwrite, suffixes=(".png",))
    series, index = args.point.rsplit("#", 1)
    store = StudyStore(args.db, create=False)
    t0 = time.perf_counter()
    a, b = minima(store, series, int(index))
    e_a, e_b = a.get_potential_energy(), b.get_potential_energy()
    print(f"minima: E_A {e_a:.10e}, E_B {e_b:.10e} k a^2 ((B - A) / A {(e_b - e_a) / e_a:+.3e}), "
          f"largest node distance {np.abs(a.positions - b.positions).max():.3f} a")
    images = [a]
    for _ in range(args.images):
        im = a.copy()
        im.calc = SheetCalculator.from_parameters(a.calc.parameters)
        images.append(im)
    images.append(b)
    neb = NEB(images, climb=False, method="improvedtangent", allow_shared_calculator=False)
    neb.interpolate(apply_constraint=True)
    for climb in (False, True):
        neb.climb = climb
        opt = FIRE(neb, logfile=None, dt=0.05, maxstep=0.05)
        done = opt.run(fmax=args.fmax if climb else 10 * args.fmax, steps=args.steps)
        print(f"{'climbing' if climb else 'plain'} NEB: {'converged' if done else 'NOT converged'}"
              f" after {opt.nsteps} steps, fmax {np.abs(neb.get_forces()).max():.2e}, "
              f"{time.perf_counter() - t0:.0f} s")
    energies = np.array([im.get_potential_energy() for im in images])
    top = int(np.argmax(energies))
    print("path (E - E_A) / |E_A|: " + ", ".join(f"{(e - e_a) / abs(e_a):+.3e}" for e in energies))
    print(f"barrier from A {(energies[top] - e_a) / abs(e_a):+.3e}, from B "
          f"{(energies[top] - e_b) / abs(e_a):+.3e} (relative to |E_A|), image {top}")
    v = lowest_modes(images[top], k=3)
    print(f"climbing image: {v.line()}")
    if args.figure:
        _figure(args.figure, images, energies, e_a, top, v)
    if args.output:
        from ase.io.trajectory import Trajectory

        with replacing(args.output) as tmp, Trajectory(str(tmp), "w") as traj:
            for im in images:
                traj.write(im)
        print(f"wrote {args.output}")
    return 0 if v.kind == "saddle" and v.index == 1 else 1


if __name__ == "__main__":
    sys.exit(main())
