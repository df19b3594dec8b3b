"""The memory budget against measured peaks: each scene command at its defaults and the
paper study, the whole process (or process tree) measured beside the estimate the
command checks before any work.

Usage::

    python benchmarks/memory_peaks.py [--out docs/guide/memory_peaks.md]

A scene command's peak is its resident set's maximum (``wait4``'s ``ru_maxrss``, exact);
the study's is the largest sum, sampled every 50 ms, of the proportional set sizes
(``Pss``: shared pages split between the processes that share them) of the command and
its workers.  Each command runs first compiling the kernels into a fresh cache, then
with them cached, once for each factorisation backend available.  The estimate is
:func:`ase_sheet.budget.command_bytes` for the scene's ``estimated_nodes()`` (and, for
the study, its workers) with that backend.  Printed: nodes, estimate, peaks, estimate /
peak (the budget must bound the peak from above, by at most 1.5x).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from _out import Lines


def _tree(root: int) -> list[int]:
    children: dict[int, list[int]] = {}
    for entry in os.listdir("/proc"):
        if entry.isdigit():
            try:
                with open(f"/proc/{entry}/stat") as fd:
                    ppid = int(fd.read().rsplit(")", 1)[1].split()[1])
            except (OSError, IndexError, ValueError):
                continue
            children.setdefault(ppid, []).append(int(entry))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo.extend(children.get(pid, []))
    return out


def _pss(pid: int) -> int:
    try:
        with open(f"/proc/{pid}/smaps_rollup") as fd:
            for line in fd:
                if line.startswith("Pss:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        pass
    return 0


def measure(argv: list[str], cwd: str, tree: bool, env: dict) -> tuple[float, float]:
    """(peak bytes, wall s) of ``argv`` run in ``cwd`` with ``env``."""
    t0 = time.perf_counter()
    proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
                            env=env)
    peak = 0
    while tree:
        if proc.poll() is not None:
            break
        peak = max(peak, sum(_pss(p) for p in _tree(proc.pid)))
        time.sleep(0.05)
    if tree:
        code, maxrss = proc.wait(), 0
    else:
        _, status, usage = os.wait4(proc.pid, 0)
        code, maxrss = os.waitstatus_to_exitcode(status), usage.ru_maxrss * 1024
    wall = time.perf_counter() - t0
    if code not in (0, 1):
        raise RuntimeError(f"{argv} failed: {proc.stderr.read().decode()[-2000:]}")
    return (peak if tree else maxrss), wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None)
    args = ap.parse_args()
    from ase_sheet.budget import command_bytes
    from ase_sheet.factorization import BACKEND_VARIABLE, available_backends
    from ase_sheet.scenes import registered_scenes
    from ase_sheet.studies.paper.study import paper_study

    exe = [sys.executable, "-m", "ase_sheet.cli"]
    say = Lines()
    say(f"# Memory: the budget's estimate against the measured peak ({time.strftime('%Y-%m-%d')})")
    say("")
    say(f"`python benchmarks/memory_peaks.py`, {os.cpu_count()} cores.  Each command runs "
        "twice on a kernel cache of its own: first compiling the kernels (a fresh cache, as "
        "a first run on a new machine), then with them cached.")
    ratios = []
    gib = 2.0**30
    for backend in available_backends():
        say("")
        say(f"Newton's factorisation by {backend} (`{BACKEND_VARIABLE}={backend}`):")
        say("")
        say("| command | nodes | estimate | peak, compiling | peak, cached | estimate / peak |")
        say("|---|---|---|---|---|---|")
        base_env = {**os.environ, BACKEND_VARIABLE: backend}
        with tempfile.TemporaryDirectory() as tmp:
            def both(argv, tree, tag, tmp=tmp, base_env=base_env):
                env = {**base_env, "ASE_SHEET_CACHE": os.path.join(tmp, f"cache_{tag}")}
                cold, _ = measure([*argv, "--out", "cold"] if tree else argv, tmp, tree, env)
                again = [*argv, "--out", "warm"] if tree else [*argv, "--overwrite"]
                warm, _ = measure(again, tmp, tree, env)
                return cold, warm

            rows = []
            for name in ("crescent", "ridge", "dcone"):
                nodes = registered_scenes()[name].create().estimated_nodes()
                rows.append((f"`ase-sheet {name}`", nodes,
                             command_bytes(nodes, "newton", backend),
                             *both([*exe, name, "-o", f"{name}.traj", "--quiet"], False, name)))
            plan = paper_study()
            workers = min(os.cpu_count() or 1, len(plan.all_series()))
            nodes = plan.scene().estimated_nodes()
            rows.append((f"`ase-sheet study paper` ({workers} workers)", workers * nodes,
                         command_bytes(nodes, "newton", backend, workers=workers),
                         *both([*exe, "study", "paper"], True, "study")))
        for label, nodes, est, cold, warm in rows:
            say(f"| {label} | {nodes:,.0f} | {est / gib:.3f} GiB | {cold / gib:.3f} GiB | "
                f"{warm / gib:.3f} GiB | {est / max(cold, warm):.2f} to "
                f"{est / min(cold, warm):.2f} |")
            ratios += [est / cold, est / warm]
    say("")
    say(f"Estimate / peak from {min(ratios):.2f} to {max(ratios):.2f}.")
    say.write(args.out)


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).parent))
    main()
