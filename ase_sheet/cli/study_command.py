"""``ase-sheet study NAME``: a registered study run into a store, then its report."""

from __future__ import annotations

import json
import os
import sys
from pathlib import Path

from ..budget import SheetTooLarge, require_relaxation
from ..factorization import default_backend
from ..outputs import OutputError, write_text
from ..studies.run import process_pool
from ..studies.store import StoreError, check_store
from .common import refused

#: Seconds to reach a Dask scheduler before the study is refused.
DASK_TIMEOUT = 10


def study(args) -> int:
    plan = args.plan
    out = Path(args.out or f"{args.name}_study")
    db = args.db or str(out / "study.db")
    try:  # every path, the store and the memory before any work
        if out.exists() and not out.is_dir():
            raise OutputError(out, f"--out {out}: a file of that name exists; name a folder")
        if not out.parent.is_dir():
            raise OutputError(out, f"--out {out}: its folder {out.parent} does not exist")
        check_store(db, create=not args.report_only, folder=out)
        if not args.report_only:
            _check_study_memory(plan, args.workers)
    except (OutputError, StoreError, SheetTooLarge) as exc:
        return refused("study", exc)
    args.workers = _capped_workers(args.workers, len(plan.all_series()))
    out.mkdir(exist_ok=True)
    return _run_study(args, plan, out, db)


#: Workers per core beyond which more only contend (each relaxes a sheet and holds its
#: factor; BLAS is held to one thread per worker).
WORKERS_PER_CORE = 4


def _capped_workers(workers: int | None, series: int) -> int | None:
    """``--workers`` at most the study's series (a worker runs one series at a time) and
    :data:`WORKERS_PER_CORE` per core, with a note when capped."""
    if workers is None:
        return None
    cap = min(series, WORKERS_PER_CORE * (os.cpu_count() or 1))
    if workers > cap:
        why = (f"the study has {series} series, one per worker at a time" if cap == series
               else f"{WORKERS_PER_CORE} per core on {os.cpu_count()} cores")
        print(f"note: --workers {workers} capped at {cap} ({why})", file=sys.stderr)
        return cap
    return workers


def _check_study_memory(study, workers: int | None) -> None:
    """Every worker relaxes a sheet of the study's size at once."""
    scene = study.scene()
    n = min(workers or os.cpu_count() or 1, len(study.all_series()))
    require_relaxation(scene.estimated_nodes(), "newton",
                       f"{n} study workers' sheets (side {study.side})", default_backend(),
                       workers=n)


def _run_study(args, study, out: Path, db: str) -> int:
    executor, cluster, client = None, None, None
    if args.dask:
        try:
            import distributed
        except ImportError:
            return refused("study", "--dask needs the optional extra: "
                            "pip install 'ase_sheet[dask]'")
        if args.dask == "local":
            cluster = distributed.LocalCluster(
                n_workers=args.workers, threads_per_worker=1, processes=True
            )
            client = distributed.Client(cluster)
        else:
            try:
                client = distributed.Client(args.dask, timeout=DASK_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                return refused("study", f"--dask {args.dask}: no scheduler answered within "
                                f"{DASK_TIMEOUT} s ({type(exc).__name__}: {exc})")
        executor = client.get_executor()
    elif args.workers:
        executor = process_pool(args.workers)
    times = None
    times_file = out / "run_times.json"
    try:
        if not args.report_only:
            print(f"study {args.name!r}: side {study.side}, results in {db}", flush=True)
            try:
                times = study.run(db, executor=executor)
            except StoreError as exc:  # another study's store: nothing was run
                return refused("study", exc)
            except RuntimeError as exc:  # a point not reached
                print(f"study stopped: {exc}\n(every point finished is stored in {db})",
                      file=sys.stderr)
                return 1
            times["workers"] = (
                f"Dask ({args.dask})" if args.dask else (args.workers or os.cpu_count())
            )
            write_text(times_file, json.dumps(times))
        elif times_file.exists():  # the last run's wall time, kept for the report
            times = json.loads(times_file.read_text())
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        elif executor is not None and not args.dask:
            executor.shutdown()
    results = study.write_report(db, out, times=times)
    conv = results["convergence"]
    print(f"wrote {out / 'report.md'}, {out / 'results.json'} and {len(results['figures'])} "
          f"figures; {conv['n']} states, all converged: {conv['all_converged']}")
    return 0 if conv["all_converged"] else 1
