"""A crescent of more than a million nodes relaxed by Newton on this machine: the
standard scene's similar scene at side 640 (1,230,721 nodes), from its coarser levels,
to fmax 1e-9 with the net external force balanced, with wall time and peak memory.

    python benchmarks/million_node.py [--side 640] [--threads 2] [--log FILE]
        [--out MD] [--traj FILE]

Side n is the standard scene scaled by n / 60 (``bench_scale.scene``: h, S and xi times
n / 60 in lattice units, A times (n / 60)^8), so its state is the standard state at
n / 60 times the resolution: energies of similar states scale as n^2 (each halving of
the spacing quarters a coarse level's energy, ``tests/test_multilevel.py``), and the
printed E (60 / n)^2 is to be read against the standard scene's 7.458e-3.  The cold
start is ``cold_relax`` (the scene's coarser levels down to side 40, each relaxed to
fmax 1e-6, the last by Newton to 1e-9 and certified by its lowest modes).  Printed: every
level's progress (the relaxation's own log), the peak resident memory sampled every
0.5 s per level, and a summary table.
"""

from __future__ import annotations

import argparse
import resource
import sys
import threading
import time

import numpy as np
from _out import Lines
from bench_scale import scene


class Peak:
    """The process's resident memory, sampled every ``dt`` s from /proc (GiB)."""

    def __init__(self, dt: float = 0.5):
        self.dt, self.peak, self._stop = dt, 0.0, threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    @staticmethod
    def now() -> float:
        with open("/proc/self/status") as fh:
            for line in fh:
                if line.startswith("VmRSS:"):
                    return int(line.split()[1]) / 2**20
        return 0.0

    def _run(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self.now())
            time.sleep(self.dt)

    def reset(self) -> float:
        p, self.peak = self.peak, self.now()
        return p


class Tee:
    """Writes to every stream; at each coarse level's closing line, notes the peak
    memory since the last one."""

    def __init__(self, peak: Peak, *streams):
        self.peak, self.streams, self.levels = peak, streams, []

    def write(self, text):
        if text.startswith("level "):
            self.levels.append(self.peak.reset())
            text = text.rstrip("\n") + f", peak {self.levels[-1]:.2f} GiB\n"
        for s in self.streams:
            s.write(text)
            s.flush()

    def flush(self):
        for s in self.streams:
            s.flush()


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--side", type=int, default=640)
    ap.add_argument("--threads", type=int, default=2, help="BLAS / PARDISO threads")
    ap.add_argument("--log", help="also write the relaxation's log to this file")
    ap.add_argument("--out", help="write the summary table to this file")
    ap.add_argument("--traj", help="write the final state to this .traj")
    args = ap.parse_args(argv)

    from ase_sheet.convergence import net_external_force
    from ase_sheet.factorization import default_backend
    from ase_sheet.scenes import cold_relax

    say = Lines()
    peak = Peak()
    logfile = open(args.log, "w") if args.log else None  # noqa: SIM115 - closed below
    log = Tee(peak, sys.stdout, *([logfile] if logfile else []))
    sc = scene(args.side)
    t0 = time.perf_counter()
    atoms, result, check, coarse, _ = cold_relax(sc, log=log, fmax=1e-9,
                                                 blas_threads=args.threads)
    wall = time.perf_counter() - t0
    if logfile:
        logfile.close()
    rss = max(peak.reset(), resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 2**20)
    f = atoms.get_forces()
    net = net_external_force(atoms)
    e = atoms.get_potential_energy()
    say(f"command: `python benchmarks/million_node.py --side {args.side} --threads "
        f"{args.threads}`; factorisation backend {default_backend()}")
    say()
    say("| quantity | value |")
    say("|---|---|")
    say(f"| nodes | {len(atoms)} |")
    say(f"| status | {result.status} {result.message} |")
    say(f"| verdict | {(result.verdict or {}).get('kind')} |")
    say(f"| fmax (constrained) k a | {np.sqrt((atoms.get_forces() ** 2).sum(1)).max():.2e} |")
    say(f"| largest force component, unconstrained, k a | {np.abs(f).max():.2e} |")
    say(f"| net external force k a | {np.abs(net).max():.2e} |")
    say(f"| E k a^2 | {e:.12e} |")
    say(f"| E (60 / side)^2 | {e * (60 / args.side) ** 2:.6e} |")
    say(f"| scene check | {check.message} |")
    say(f"| wall s | {wall:.0f} |")
    say(f"| peak resident memory GiB | {rss:.2f} |")
    say()
    say("| level | nodes | steps | wall s | E | fmax | peak GiB |")
    say("|---|---|---|---|---|---|---|")
    for c, p in zip(coarse, log.levels, strict=False):
        steps = ", ".join(f"{m} {n}" for m, n in c["steps"])
        say(f"| {c['level']} | {c['nodes']} | {steps} | {c['wall_time']:.0f} | "
            f"{c['energy']:.10e} | {c['fmax']:.1e} | {p:.2f} |")
    steps = ", ".join(f"{s['method']} {s['steps']}" for s in result.stages)
    say(f"| 0 | {len(atoms)} | {steps} | {result.wall_time:.0f} | {result.energy:.10e} | "
        f"{result.fmax:.1e} | {rss:.2f} |")
    say.write(args.out)
    if args.traj:
        from ase.io import write

        write(args.traj, atoms)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
