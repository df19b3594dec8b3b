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
import time
from concurrent.futures import Executor, ProcessPoolExecutor, wait

from .series import Series, run_series
from .store import StudyStore


def _run_one(series: Series, url: str) -> list[int]:
    return run_series(series, StudyStore(url), log=None)


def run_study(
    series: list[Series],
    url: str = "study.db",
    executor: Executor | None = None,
    log=sys.stdout,
    poll: float = 5.0,
) -> dict[str, list[int]]:
    """Run every series (skipping stored points) and return their row ids by name."""
    names = [s.name for s in series]
    if len(set(names)) != len(names):
        raise ValueError(f"series names must be unique: {names}")
    total = sum(len(s.points) for s in series)
    store = StudyStore(url)  # create the file before the workers race to
    own = executor is None
    if own:
        executor = ProcessPoolExecutor(max_workers=min(len(series), os.cpu_count() or 1))
    t0 = time.perf_counter()
    start = len(store.rows())
    try:
        futures = {executor.submit(_run_one, s, url): s.name for s in series}
        pending = set(futures)
        while pending:
            done, pending = wait(pending, timeout=poll)
            for f in done:
                f.result()  # a failed series raises here, with its traceback
            if log:
                n = len(store.rows())
                el = time.perf_counter() - t0
                rate = (n - start) / el if el > 0 and n > start else 0.0
                eta = f"{(total - n) / rate:.0f} s" if rate > 0 else "?"
                log.write(f"study: {n}/{total} points stored, {el:.0f} s elapsed, ETA {eta}\n")
                log.flush()
        return {futures[f]: f.result() for f in futures}
    finally:
        if own:
            executor.shutdown()
