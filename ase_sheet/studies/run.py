"""Running many series: one code path for local processes and for clusters.

``run_study`` takes any ``concurrent.futures.Executor``: a ``ProcessPoolExecutor``
locally (the default, one worker per core), or ``distributed.Client(address)
.get_executor()`` for a Dask cluster (the optional ``dask`` extra).  Each series is
one task that opens the store itself, so workers share nothing but the database; the
parent reports progress (points stored, elapsed, ETA) by reading the store.
"""

from __future__ import annotations

import os
import sys
import threading
import time
from collections.abc import Iterator
from concurrent.futures import FIRST_COMPLETED, Executor, ProcessPoolExecutor, wait
from contextlib import contextmanager

from ..outputs import quiet
from .chain import run_series
from .series import Series
from .store import StoreError, StudyStore


def _run_one(series: Series, url: str, verbose: bool) -> list[int]:
    from threadpoolctl import threadpool_limits

    # The executor is the parallelism: one series per core.  OpenBLAS's own threads
    # (numpy's and SciPy's copies, 2 each here) then only fight over the cores: two
    # points side by side took 1.9-2.6x as long as one alone, 1.0-1.2x with BLAS held
    # to one thread (benchmarks/bench_parallel.py).  relax() does this too; here it
    # also covers the analysis and the amplitude searches.
    # A worker's own lines (the point it is on, each point done) go to its stdout:
    # the console for local processes, the worker log on a Dask cluster.
    with threadpool_limits(limits=1):
        return run_series(series, StudyStore(url), log=quiet(sys.stdout) if verbose else None)


def _exit_with_parent(poll: float = 0.5) -> None:
    """Worker initializer: end this process when its parent dies.  A killed parent
    (SIGKILL, a lost terminal) runs no clean-up, and a worker in the middle of a series
    would otherwise relax on for minutes, orphaned, writing into the store."""
    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(poll)
            if os.getppid() != parent:  # re-parented: the parent is gone
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


def process_pool(workers: int | None = None) -> ProcessPoolExecutor:
    """A local process pool whose workers exit when this process dies (default: one
    worker per core)."""
    return ProcessPoolExecutor(max_workers=workers or os.cpu_count() or 1,
                               initializer=_exit_with_parent)


@contextmanager
def study_executor(workers: int | None = None, dask: str | None = None) -> Iterator[Executor]:
    """The executor a study script runs on: a local process pool of ``workers``, or,
    with ``dask`` an address or ``"local"`` (a LocalCluster of ``workers`` single-thread
    processes), a Dask cluster's executor (the optional ``dask`` extra).  Closed on exit."""
    if not dask:
        with process_pool(workers) as ex:
            yield ex
        return
    try:
        import distributed
    except ImportError as exc:
        raise RuntimeError("a Dask cluster needs the optional extra: "
                           "pip install 'ase_sheet[dask]'") from exc
    cluster = (distributed.LocalCluster(n_workers=workers or os.cpu_count() or 1,
                                        threads_per_worker=1, processes=True)
               if dask == "local" else None)
    try:
        with distributed.Client(cluster or dask) as client:
            yield client.get_executor()
    finally:
        if cluster is not None:
            cluster.close()


def _stored(store: StudyStore, names: set[str]) -> int:
    return sum(store.db.count(series=n) for n in names)


def claim_store(store: StudyStore, label: dict, series: list[Series]) -> None:
    """Make ``store`` the study ``label``'s, or refuse it whole (:class:`StoreError`)
    before any work: a store marked for another study, or an unmarked one (written
    before stores were marked) holding a series this study does not run or a point
    whose fixed parameters are not this study's."""
    if store.label() is None:
        by_name = {s.name: s for s in series}
        for row in store.rows():
            s = by_name.get(row.series)
            why = ""
            if s is None:
                why = f"its series {row.series!r} is not one of this study's"
            else:
                params = store.parameters(row)
                bad = {k: params.get(k) for k, v in s.fixed.items() if params.get(k) != v}
                if bad:
                    why = (f"its point {row.series}#{row.index} has {bad}, this study "
                           f"{ {k: s.fixed[k] for k in bad} }")
            if why:
                raise StoreError(f"{store.url} holds another study ({why}): use a new "
                                 "store (--db or --out) for this one")
    store.claim(label)


def run_study(
    series: list[Series],
    url: str = "study.db",
    executor: Executor | None = None,
    log=sys.stdout,
    poll: float = 5.0,
    label: dict | None = None,
) -> dict[str, list[int]]:
    """Run every series (skipping stored points) and return their row ids by name.

    A series whose seed is another series' point is submitted once that point is
    stored, so one call runs a whole study in dependency order (list order among
    the ready ones); the executor does the scheduling.  A series that fails is
    reported at once and the others run on (what they compute is stored); at the end
    a RuntimeError lists every series that failed or never got its seed.  ``label``
    (JSON-ready: the study's name and what makes it the same study): the store must be
    this study's or new (:func:`claim_store`), checked before any work.
    """
    names = [s.name for s in series]
    if len(set(names)) != len(names):
        raise ValueError(f"series names must be unique: {names}")
    total = sum(len(s.points) for s in series)
    store = StudyStore(url)  # create the file before the workers race to
    if label is not None:
        claim_store(store, label, series)
    waiting = list(series)
    for s in waiting:
        if s.seed is not None and s.seed[0] not in names and store.find(*s.seed) is None:
            raise ValueError(f"series {s.name!r}: seed {s.seed} is neither stored nor run here")
    own = executor is None
    pool: Executor = (process_pool(min(len(series), os.cpu_count() or 1)) if executor is None
                      else executor)
    t0 = time.perf_counter()
    wanted = set(names)
    start = _stored(store, wanted)
    futures: dict = {}
    last = (start, t0)
    failed: dict[str, BaseException] = {}
    seen: set = set()

    def collect() -> None:
        _collect(futures, seen, failed, log)

    try:
        while True:
            collect()
            for s in [s for s in waiting if s.seed is None or store.find(*s.seed) is not None]:
                futures[pool.submit(_run_one, s, url, log is not None)] = s.name
                waiting.remove(s)
            running = {f for f in futures if not f.done()}
            if not running:
                if any(s.seed is not None and store.find(*s.seed) is not None
                       for s in waiting):
                    continue  # a seed landed just now: submit its series
                collect()
                break  # all done; whatever still waits will never get its seed
            wait(running, timeout=poll, return_when=FIRST_COMPLETED)
            if log:
                last = _progress(log, _stored(store, wanted), total, start, t0, last)
        _raise_failures(failed, waiting)
        return {futures[f]: f.result() for f in futures}
    finally:
        if own:
            pool.shutdown()


def _collect(futures: dict, seen: set, failed: dict, log) -> None:
    """Every future finished since the last look, however fast it was: a failure is
    said at once, and the series that do not need it run on (nothing they compute is
    lost)."""
    for f in [f for f in futures if f.done() and f not in seen]:
        seen.add(f)
        exc = f.exception()
        if exc is not None:
            failed[futures[f]] = exc
            if log:
                log.write(f"study: series {futures[f]} FAILED: {exc}\n")
                log.flush()


def _progress(log, n: int, total: int, start: int, t0: float, last: tuple) -> tuple:
    """A line when a point lands, else once a minute; returns (points, time) of the last."""
    if n == last[0] and time.perf_counter() - last[1] < 60:
        return last
    el = time.perf_counter() - t0
    rate = (n - start) / el if el > 0 and n > start else 0.0
    eta = f"{(total - n) / rate:.0f} s" if rate > 0 else "?"
    log.write(f"study: {n}/{total} points stored, {el:.0f} s elapsed, ETA {eta}\n")
    log.flush()
    return n, time.perf_counter()


def _raise_failures(failed: dict, waiting: list) -> None:
    """RuntimeError listing every series that failed or never got its seed."""
    if not (failed or waiting):
        return
    lines = [f"{n}: {e}" for n, e in failed.items()]
    lines += [f"{s.name}: not run, its seed {s.seed} was never stored" for s in waiting]
    first = next(iter(failed.values()), None)  # its traceback rides along
    raise RuntimeError(f"{len(lines)} series did not complete:\n  " + "\n  ".join(lines)) \
        from first
