"""Study building blocks: fits with intervals, the resumable store, continuation."""

import numpy as np
import pytest

from ase_sheet.studies.fit import loglog_fit
from ase_sheet.studies.series import Series, run_series
from ase_sheet.studies.store import StudyStore


def test_loglog_fit_recovers_a_power_law_and_its_interval():
    x = np.array([0.06, 0.08, 0.1, 0.14, 0.2])
    y = 3.0 * x**0.5
    f = loglog_fit(x, y)
    assert f["slope"] == pytest.approx(0.5, abs=1e-12)
    assert f["prefactor"] == pytest.approx(3.0, rel=1e-12)
    assert f["slope_ci"][0] == pytest.approx(0.5) and f["slope_ci"][1] == pytest.approx(0.5)
    rng = np.random.default_rng(1)
    noisy = y * np.exp(rng.normal(scale=0.05, size=len(x)))
    g = loglog_fit(noisy * 0 + x, noisy)
    lo, hi = g["slope_ci"]
    assert lo < g["slope"] < hi and hi - lo > 0.01
    with pytest.raises(ValueError):
        loglog_fit([1.0, -2.0], [1.0, 2.0])
    assert np.isnan(loglog_fit([1.0, 2.0], [1.0, 2.0])["slope_ci"][0])


SERIES = Series(
    name="h-small",
    side=20,
    points=[
        {"thickness": h, "separation": 10.0, "amplitude": 0.1 * (h / 0.102) ** 2}
        for h in (0.102, 0.11, 0.12)
    ],
    analysis={"dent_margin": 1.0, "tip_margin": 2.0},
)


def test_series_runs_by_continuation_stores_every_point_once_and_resumes(tmp_path):
    store = StudyStore(tmp_path / "study.db")
    ids = run_series(SERIES, store, log=None)
    assert len(ids) == 3
    rows = store.rows("h-small")
    assert [r.index for r in rows] == [0, 1, 2]
    assert all(r.converged and r.crescent for r in rows)
    assert [r.thickness for r in rows] == [0.102, 0.11, 0.12]
    # continuation: the later points needed far fewer iterations than the cold start
    steps = [r.data["relax"]["steps"] for r in rows]
    assert steps[1] < steps[0] / 5 and steps[2] < steps[0] / 5
    # a second run computes nothing new
    again = run_series(SERIES, StudyStore(tmp_path / "study.db"), log=None)
    assert again == ids
    assert len(store.rows()) == 3
    # an interrupted run (last point missing) completes with every point stored once
    lost = rows[2].energy_total
    store.db.delete([ids[-1]])
    run_series(SERIES, StudyStore(tmp_path / "study.db"), log=None)
    rows = store.rows("h-small")
    assert [r.index for r in rows] == [0, 1, 2]
    # recomputed from the stored neighbour, it is the same state as before
    assert rows[2].energy_total == pytest.approx(lost, rel=1e-10)
    with pytest.raises(RuntimeError, match="already stored"):
        store.save(
            store.atoms(rows[0]), "h-small", 0, rows[0].data["measurements"], rows[0].data["relax"]
        )


def _mini_study():
    pts = [
        {"thickness": h, "separation": 10.0, "amplitude": 0.1 * (h / 0.102) ** 2}
        for h in (0.102, 0.11, 0.12)
    ]
    return [Series("mini", 20, pts, analysis={"dent_margin": 1.0, "tip_margin": 2.0})]


def test_study_runs_on_a_process_pool_and_resumes(tmp_path):
    from ase_sheet.studies.run import run_study

    url = str(tmp_path / "p.db")
    ids = run_study(_mini_study(), url, log=None)
    assert len(ids["mini"]) == 3
    assert run_study(_mini_study(), url, log=None) == ids  # nothing new computed
    assert len(StudyStore(url).rows()) == 3


def test_study_runs_through_dask(tmp_path):
    distributed = pytest.importorskip("distributed")
    from ase_sheet.studies.run import run_study

    url = str(tmp_path / "d.db")
    with distributed.LocalCluster(n_workers=1, threads_per_worker=1, processes=True) as cluster:
        with distributed.Client(cluster) as client:
            ids = run_study(_mini_study(), url, executor=client.get_executor(), log=None)
    rows = StudyStore(url).rows("mini")
    assert [r.index for r in rows] == [0, 1, 2] and len(ids["mini"]) == 3
    assert all(r.converged for r in rows)


KILL_SCRIPT = """
import sys
from ase_sheet.studies.run import run_study
from tests.test_studies import _mini_study
run_study(_mini_study(), sys.argv[1], log=None)
"""


def test_a_study_killed_midway_completes_on_restart(tmp_path):
    import os
    import signal
    import subprocess
    import sys
    import time

    from ase_sheet.studies.run import run_study

    url = str(tmp_path / "k.db")
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_SCRIPT, url], cwd=os.getcwd(), start_new_session=True
    )
    try:
        t0 = time.time()
        while time.time() - t0 < 120:
            if os.path.exists(url) and len(StudyStore(url).rows()) >= 1:
                break
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGKILL)  # the runner and its worker processes
        proc.wait()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    before = len(StudyStore(url).rows())
    assert 1 <= before < 3
    run_study(_mini_study(), url, log=None)
    rows = StudyStore(url).rows("mini")
    assert [r.index for r in rows] == [0, 1, 2]  # every point stored exactly once
