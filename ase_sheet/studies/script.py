"""The command line of a study script: run its series into a store, analyse, write.

A scene's study script (``examples/ridge_study.py``, ``examples/dcone_study.py``)
defines its series, an analysis of the store, a report and a figure, and hands them to
:func:`study_main`, which gives it ``--out --workers --small --dask``, runs (or resumes)
the series, and writes OUT/study.db, OUT/results.json, OUT/report.md and the figure.
"""

from __future__ import annotations

import argparse
import json
import time
from collections.abc import Callable
from pathlib import Path

from ..outputs import write_text
from .run import run_study, study_executor
from .store import StoreError


def study_main(argv, description: str, name: str, series: Callable, analyse: Callable,
               report: Callable, figure: Callable) -> int:
    """Parse ``argv``, run ``series(small)`` into OUT/study.db, ``analyse(url,
    series)`` -> results (with ``results["convergence"]["all_converged"]``), write
    ``report(results)`` and ``figure(results, path)`` (OUT/NAME_study.png).  Exit
    status 0 when every state converged."""
    ap = argparse.ArgumentParser(description=description)
    ap.add_argument("--out", default=f"{name}_study")
    ap.add_argument("--workers", type=int, default=2, help="processes")
    ap.add_argument("--small", action="store_true", help="the reduced set (CI)")
    ap.add_argument("--dask", default=None, metavar="ADDRESS",
                    help="run on a Dask cluster ('local': a LocalCluster of --workers)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        ap.error(f"--out {out}: a file of that name exists; name a folder")
    if not out.parent.is_dir():
        ap.error(f"--out {out}: its folder {out.parent} does not exist")
    out.mkdir(exist_ok=True)
    todo = series(args.small)
    url = str(out / "study.db")
    t0 = time.perf_counter()
    try:
        with study_executor(args.workers, args.dask) as ex:
            run_study(todo, url, executor=ex, label={"study": name})
    except StoreError as exc:
        ap.exit(2, f"{ap.prog}: error: {exc}\n")
    wall = time.perf_counter() - t0
    res = analyse(url, todo)
    res["wall_time"] = wall
    write_text(out / "results.json", json.dumps(res, indent=1))
    text = report(res) + f"\nWall time of this run: {wall:.0f} s ({args.workers} workers).\n"
    write_text(out / "report.md", text)
    figure(res, out / f"{name}_study.png")
    print(text)
    return 0 if res["convergence"]["all_converged"] else 1
