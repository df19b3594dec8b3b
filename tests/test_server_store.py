"""Studies on a real server and a real cluster: a PostgreSQL server and a Dask scheduler
with worker processes, started here (``tests/servers.py``; ``.ci/run`` installs
PostgreSQL where it is missing).  Skipped, with one line saying why, where no server
can be had.

ASE's PostgreSQL backend lost 19-29 of 120 rows to ``ForeignKeyViolation`` when four
processes saved 30 rows each at once (every one of three tries on the code before
:mod:`ase_sheet.studies.server`), and ``study mini`` on two Dask workers lost a series
in one run of four."""

import multiprocessing
import subprocess
import sys
import time

import numpy as np
import pytest
from servers import dask_cluster, postgres_missing, postgres_server

pytestmark = pytest.mark.slow

WHY = postgres_missing()


@pytest.fixture(scope="module")
def new_database():
    if WHY:
        pytest.skip(f"no PostgreSQL server: {WHY}")
    with postgres_server() as new:
        yield new


def _writer(url: str, w: int, n: int, start: float, errors) -> None:
    from ase_sheet.scenes.crescent import CrescentScene
    from ase_sheet.studies.store import StudyStore

    atoms = CrescentScene(side=10, separation=5.0).build()
    atoms.positions[:, 2] = 0.01 * w  # each writer's rows are its own
    store = StudyStore(url)
    while time.time() < start:  # all at once
        time.sleep(0.001)
    for i in range(n):
        try:
            store.save(atoms, f"w{w}", i, {"flags": {"crescent_found": False}},
                       {"energy": 1.0 + w, "converged": True, "method": "newton",
                        "wall_time": 0.0, "fmax": 0.0})
        except Exception as exc:  # counted: the test says what was lost and why
            errors.put(f"w{w}#{i}: {exc!r}"[:200])


def test_writers_saving_at_once_lose_nothing(new_database):
    from ase_sheet.studies.store import StudyStore

    url = new_database()
    ctx = multiprocessing.get_context("spawn")
    errors = ctx.Queue()
    start = time.time() + 4  # past the workers' imports
    procs = [ctx.Process(target=_writer, args=(url, w, 30, start, errors)) for w in range(4)]
    for p in procs:
        p.start()
    for p in procs:
        p.join(timeout=120)
    lost = []
    while not errors.empty():
        lost.append(errors.get())
    assert lost == [] and [p.exitcode for p in procs] == [0] * 4
    rows = StudyStore(url, create=False).rows()
    assert sorted((r.series, r.index) for r in rows) == sorted(
        (f"w{w}", i) for w in range(4) for i in range(30))
    for r in rows:  # every row holds its own writer's state and energy
        w = int(r.series[1:])
        assert r.energy_total == 1.0 + w and np.all(r.positions[:, 2] == 0.01 * w)
        assert len(r.numbers) == len(r.positions)


def test_mini_study_on_a_cluster_matches_the_sqlite_run(new_database, tmp_path):
    """``study mini`` on a PostgreSQL store and a Dask cluster of two worker processes,
    five times on fresh databases: no failure, and the states those of the SQLite run
    on local processes."""
    from ase_sheet.studies.compare import compare_stores

    def study(*args):
        run = subprocess.run([sys.executable, "-m", "ase_sheet.cli", "study", "mini", *args],
                             capture_output=True, text=True, cwd=tmp_path, timeout=600)
        assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
        return run

    study("--out", "local", "--workers", "2")
    local = str(tmp_path / "local" / "study.db")
    with dask_cluster(workers=2) as scheduler:
        for k in range(5):
            url = new_database()
            study("--db", url, "--dask", scheduler, "--out", f"cluster{k}")
            c = compare_stores(local, url)
            assert not c.only_a and not c.only_b and c.n_common == 8
            assert c.within(1e-10, 1e-6), (k, c.max_energy, c.max_position, c.moved)
