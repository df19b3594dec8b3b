"""The cost of a stability verdict (``ase_sheet.modes.lowest_modes``) against the
relaxation it certifies, measured side by side in one run.

    python benchmarks/bench_modes.py            # the standard scene and the small one
    python benchmarks/bench_modes.py --small    # the small scene only (seconds)

Prints, per scene: nodes, the cold relaxation's wall time, the verdict's (median of
three), their ratio, and the verdict.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
import warnings

from ase_sheet.modes import lowest_modes
from ase_sheet.scenes import CrescentScene, cold_relax

SCENES = {"standard": {}, "small": {"side": 20, "separation": 10.0, "amplitude": 0.003}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small", action="store_true")
    args = ap.parse_args(argv)
    names = ["small"] if args.small else ["small", "standard"]
    print("| scene | nodes | cold relaxation (s) | verdict (s) | ratio | verdict |")
    print("|---|---|---|---|---|---|")
    for name in names:
        scene = CrescentScene.create(**SCENES[name])
        t0 = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            atoms, result, *_ = cold_relax(scene, log=None)
        t_relax = time.perf_counter() - t0
        times, v = [], None
        for _ in range(3):
            v = lowest_modes(atoms)
            times.append(v.wall_time)
        t_v = statistics.median(times)
        print(f"| {name} | {len(atoms)} | {t_relax:.2f} | {t_v:.3f} | {t_v / t_relax:.3f} | "
              f"{v.kind}, lowest {v.lowest[0]:.3e} k |")
        sys.stdout.flush()
    return 0


if __name__ == "__main__":
    sys.exit(main())
