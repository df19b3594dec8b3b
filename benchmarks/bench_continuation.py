"""A study's continuation point, timed: the standard crescent's relaxed state moved to
A = 1.1, 1.2, 1.3 in turn, as a series does it (``studies.chain.advance``: the scene's
new parameters applied to the previous state, relaxed to fmax 1e-9 and certified), by
this checkout's code and, with ``--against``, another's, alternated in fresh processes.

    python benchmarks/bench_continuation.py [--against CHECKOUT] [--rounds 2] [--out MD]

Each process first relaxes the standard scene cold (not timed: that is
``bench_relax.py --start cold``), then times the three points; printed per point the
wall time of ``advance`` (the relaxation with its verdict), the Newton steps, the
verdict's own time, and the final energy, and per code the median point.  The states of
the two codes are compared point by point (energy, largest node distance).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from _out import Lines

TARGETS = (1.1, 1.2, 1.3)


def child(dump: str) -> None:
    from ase_sheet.scenes import cold_relax
    from ase_sheet.scenes.crescent import CrescentScene
    from ase_sheet.studies.chain import advance

    small = CrescentScene.create(side=20, separation=10.0, amplitude=0.003)
    cold_relax(small, log=None)  # the kernels compiled outside the timing
    atoms, *_ = cold_relax(CrescentScene.create(), log=None)
    rows, positions = [], []
    for a in TARGETS:
        t = time.perf_counter()
        atoms, rec = advance(atoms, {"amplitude": a}, 1e-9)
        wall = time.perf_counter() - t
        verdict = rec.get("verdict") or {}
        rows.append({"A": a, "wall": wall, "steps": rec.get("steps"),
                     "verdict": verdict.get("kind"), "verdict_s": verdict.get("wall_time"),
                     "energy": rec.get("energy"), "fmax": rec.get("fmax"),
                     "converged": rec.get("converged")})
        positions.append(atoms.positions.copy())
    np.savez(dump, positions=np.array(positions), meta=json.dumps(rows))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--against", metavar="CHECKOUT")
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--out")
    ap.add_argument("--dump", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.dump:
        child(args.dump)
        return 0
    here = str(Path(__file__).resolve().parents[1])
    codes = ([("before", str(Path(args.against).resolve()))] if args.against else []) + [
        ("after" if args.against else "this", here)]
    runs: dict[str, list] = {who: [] for who, _ in codes}
    for r in range(args.rounds):
        for who, root in codes:
            with tempfile.TemporaryDirectory() as d:
                subprocess.run([sys.executable, __file__, "--dump", f"{d}/out.npz"],
                               env=dict(os.environ, PYTHONPATH=root), check=True)
                z = np.load(f"{d}/out.npz")
                runs[who].append((json.loads(str(z["meta"])), z["positions"]))
            print(f"round {r + 1}: {who} " + ", ".join(
                f"{p['wall']:.2f} s" for p in runs[who][-1][0]), flush=True)
    say = Lines()
    say("command: `python benchmarks/bench_continuation.py"
        + (f" --against {args.against}" if args.against else "")
        + f" --rounds {args.rounds}`; " + "; ".join(f"{who}: `{root}`" for who, root in codes))
    say()
    say("| code | round | A | wall s | Newton steps | verdict (s) | E | fmax |")
    say("|---|---|---|---|---|---|---|---|")
    for who, rs in runs.items():
        for r, (rows, _) in enumerate(rs, 1):
            for p in rows:
                vs = f"{p['verdict_s']:.2f}" if p["verdict_s"] is not None else "-"
                say(f"| {who} | {r} | {p['A']} | {p['wall']:.2f} | {p['steps']} | "
                    f"{p['verdict']} ({vs}) | {p['energy']:.12e} | {p['fmax']:.1e} |")
    say()
    for who, rs in runs.items():
        walls = [p["wall"] for rows, _ in rs for p in rows]
        say(f"{who}: median point {np.median(walls):.2f} s over {len(walls)} points")
    if args.against:
        (rb, pb), (ra, pa) = runs["before"][-1], runs["after"][-1]
        say()
        say("last round, point by point: " + "; ".join(
            f"A {b['A']}: E {a['energy'] / b['energy'] - 1:+.1e} relative, nodes "
            f"{np.linalg.norm(xa - xb, axis=1).max():.1e} a"
            for b, a, xb, xa in zip(rb, ra, pb, pa, strict=True)))
        mb = np.median([p["wall"] for rows, _ in runs["before"] for p in rows])
        ma = np.median([p["wall"] for rows, _ in runs["after"] for p in rows])
        say(f"median point before / after: {mb / ma:.2f}")
    say.write(args.out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
