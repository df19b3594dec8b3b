"""Study building blocks: fits with intervals, the resumable store, continuation."""

import numpy as np
import pytest

from ase_sheet.studies.chain import run_series
from ase_sheet.studies.fit import loglog_fit
from ase_sheet.studies.paper.study import crescent_series
from ase_sheet.studies.series import Series
from ase_sheet.studies.store import StudyStore


def test_loglog_fit_recovers_a_power_law_and_its_interval():
    x = np.array([0.06, 0.08, 0.1, 0.14, 0.2])
    y = 3.0 * x**0.5
    f = loglog_fit(x, y)
    assert f["slope"] == pytest.approx(0.5, abs=1e-12)
    assert f["prefactor"] == pytest.approx(3.0, rel=1e-12)
    assert f["slope_ci"][0] == pytest.approx(0.5) and f["slope_ci"][1] == pytest.approx(0.5)
    assert f["n"] == 5 and f["dof"] == 3
    rng = np.random.default_rng(1)
    noisy = y * np.exp(rng.normal(scale=0.05, size=len(x)))
    g = loglog_fit(noisy * 0 + x, noisy)
    lo, hi = g["slope_ci"]
    assert lo < g["slope"] < hi and hi - lo > 0.01
    with pytest.raises(ValueError):
        loglog_fit([1.0, -2.0], [1.0, 2.0])
    assert np.isnan(loglog_fit([1.0, 2.0], [1.0, 2.0])["slope_ci"][0])


# the shared small scene (tests/conftest.py): a crescent at every analysis default
SMALL = {"amplitude": 0.003, "reference": {"thickness": 0.102, "separation": 10.0}}
SERIES_KW = dict(
    name="h-small",
    side=20,
    points=[{"thickness": h, "separation": 10.0} for h in (0.102, 0.11, 0.12)],
    **SMALL,
)
SERIES = crescent_series(**SERIES_KW)


@pytest.fixture
def seed_row(small_relaxed):
    """``put(url, name)`` stores the test run's relaxed small scene as point 0 of series
    ``name``: the very cold start run_series would compute there (the same scene and
    relax() call), so these tests do not repeat it.  run_series' own cold start is
    exercised by the mini study and the path checks."""
    from ase_sheet.scenes.crescent import analyze

    def put(url, name: str) -> None:
        atoms, record = small_relaxed
        StudyStore(url).save(atoms, name, 0, analyze(atoms), dict(record, substeps=1))

    return put


def test_series_runs_by_continuation_stores_every_point_once_and_resumes(tmp_path, seed_row):
    store = StudyStore(tmp_path / "study.db")
    seed_row(tmp_path / "study.db", "h-small")
    ids = run_series(SERIES, store, log=None)
    assert len(ids) == 3
    rows = store.rows("h-small")
    assert [r.index for r in rows] == [0, 1, 2]
    assert all(r.converged and r.crescent for r in rows)
    assert [r.thickness for r in rows] == [0.102, 0.11, 0.12]
    rule = [0.003 * (h / 0.102) ** 2 for h in (0.102, 0.11, 0.12)]
    assert [r.amplitude for r in rows] == pytest.approx(rule)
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
    # the same names with another amplitude rule, or a fixed beta the stored states do
    # not have, are another study: refused, not mixed in
    other = crescent_series(**{**SERIES_KW, "amplitude": 0.2})
    with pytest.raises(RuntimeError, match="the rule gives"):
        run_series(other, store, log=None)
    fixed = crescent_series(**{**SERIES_KW, "mode": "beta", "beta": rows[0].beta + 0.01})
    with pytest.raises(RuntimeError, match="not within"):
        run_series(fixed, store, log=None)
    moved = crescent_series(**{**SERIES_KW, "span": 7.0})  # a cold start of another scene
    with pytest.raises(RuntimeError, match="span"):
        run_series(moved, store, log=None)


def test_series_rejects_bad_definitions():
    pts = [{"thickness": 0.1, "separation": 10.0}]
    with pytest.raises(ValueError, match="no points"):
        crescent_series("x", 20, [])
    with pytest.raises(ValueError, match="bad point"):
        crescent_series("x", 20, [{"thickness": -1, "separation": 10.0}])
    with pytest.raises(ValueError, match="needs a beta"):
        crescent_series("x", 20, pts, mode="beta")
    with pytest.raises(ValueError, match="needs a beta to solve"):
        crescent_series("x", 20, pts, amplitude=None)
    with pytest.raises(ValueError, match="reference point"):
        crescent_series("x", 20, pts, amplitude=None, beta=2.5)
    with pytest.raises(ValueError, match="mode"):
        crescent_series("x", 20, pts, mode="fast")


def test_a_solved_reference_amplitude_seeds_rule_and_beta_series(tmp_path, seed_row):
    """amplitude=None solves A_ref for beta at the reference point; 'seed' reuses it."""
    ref = {"thickness": 0.102, "separation": 10.0}
    store = StudyStore(tmp_path / "r.db")
    cold = crescent_series("seed", 20, [ref], amplitude=0.003, reference=ref)
    seed_row(tmp_path / "r.db", "seed")
    run_series(cold, store, log=None)  # finds its point stored
    target = 2.64  # the seed has 2.6208: A must move
    solve = crescent_series("ref", 20, [ref], mode="beta", amplitude=None, reference=ref,
                            beta=target, beta_tol=0.003, seed=("seed", 0),
                            analysis=cold.analysis)
    run_series(solve, store, log=None)
    row = store.find("ref", 0)
    assert abs(row.beta - target) <= 0.003 and row.amplitude < 0.003
    assert len(store.search(row)) >= 2 and row.mode == "hold"
    pts = [ref, {"thickness": 0.11, "separation": 10.0}]
    rule = crescent_series("rule", 20, pts, amplitude="seed", reference=ref, beta=target,
                  seed=("ref", 0), analysis=cold.analysis)
    run_series(rule, store, log=None)
    rows = store.rows("rule")
    assert rows[0].amplitude == pytest.approx(row.amplitude)
    assert rows[1].amplitude == pytest.approx(row.amplitude * (0.11 / 0.102) ** 2)
    with pytest.raises(ValueError, match="needs a seed"):
        crescent_series("x", 20, pts, amplitude="seed")
    with pytest.raises(ValueError, match="both swept and fixed"):
        Series("x", [{"side": 20}], scene="crescent", fixed={"side": 20})


def test_run_order_goes_outward_from_the_seed():
    from ase_sheet.studies.series import run_order

    pts = [{"thickness": h, "separation": 30.0} for h in (0.06, 0.08, 0.1, 0.13, 0.17)]
    s = crescent_series("x", 60, pts)
    order = run_order(s, {"thickness": 0.102, "separation": 30.0})
    assert order == [(2, None), (3, 2), (4, 3), (1, 2), (0, 1)]
    assert run_order(s, None)[0] == (0, None)


def _mini_study(n: int = 3):
    pts = [{"thickness": h, "separation": 10.0} for h in (0.102, 0.11, 0.12, 0.13, 0.14, 0.15)[:n]]
    return [crescent_series("mini", 20, pts, **SMALL)]


@pytest.mark.slow  # an end-to-end run (10-15 s): CI's slow tier
def test_mini_paper_study_end_to_end_through_dask_then_resumes(tmp_path):
    """The miniature study (side 20, three thicknesses, one sweep in both modes) on a
    Dask LocalCluster, its report, and a second run on local processes that finds
    everything stored."""
    pytest.importorskip("distributed")
    from ase_sheet.studies.paper.report import write_report
    from ase_sheet.studies.paper.study import mini_study, run
    from examples.reproduce_paper import main

    study = mini_study()
    url = str(tmp_path / "mini.db")
    # the command line (= `ase-sheet study mini --dask local`), through the example
    assert main(["--mini", "--out", str(tmp_path / "cli"), "--db", url, "--dask", "local",
                 "--workers", "2"]) == 0
    assert (tmp_path / "cli" / "report.md").stat().st_size > 1000
    store = StudyStore(url)
    rows = store.rows()
    assert sorted((r.series, r.index) for r in rows) == sorted(
        [("seed", 0), ("check/h_S10#2", 0)]
        + [(f"h_S10/{m}", i) for m in ("rule", "beta") for i in range(3)]
    )
    assert all(r.converged and r.crescent for r in rows)
    # every continued state kept its tip (a predictor had once thrown a fixed-beta step
    # onto a tipless branch with the target beta: width 145 a)
    assert all(r.data["measurements"]["flags"]["sharp_tip"] for r in rows)
    target = study.sweeps[0].beta
    beta_rows = store.rows("h_S10/beta")
    assert all(abs(r.beta - target) <= study.beta_tol for r in beta_rows)
    rule_rows = store.rows("h_S10/rule")
    # the rule series drifts in beta (which is why both modes are run) ...
    assert max(abs(r.beta - target) for r in rule_rows) > study.beta_tol
    # ... and the fixed-beta amplitudes are not the rule's
    assert beta_rows[2].amplitude != pytest.approx(rule_rows[2].amplitude, rel=0.05)
    # continuation: the chain's points after the first needed few Newton iterations
    seed_steps = store.find("seed", 0).data["relax"]["steps"]
    assert all(r.data["relax"]["steps"] < seed_steps / 3 for r in rule_rows[1:])
    out = write_report(study, url, tmp_path / "report")
    text = (tmp_path / "report" / "report.md").read_text()
    assert "| S = 10 (mini) (vs h) | rule |" in text and "| S = 10 (mini) (vs h) | beta |" in text
    assert out["convergence"]["all_converged"]
    assert {"width", "Rc rows 1-3"} <= set(out["fits"]["h_S10/rule"])
    assert out["fits"]["h_S10/rule"]["width"]["n"] == 3
    # the checked fits leave out exactly the flagged points
    from ase_sheet.scenes.crescent import LATTICE_WIDTH

    for name in ("h_S10/rule", "h_S10/beta"):
        ms = [r.data["measurements"] for r in store.rows(name)]
        gone = out["checked_fits"]["dropped"][name]
        assert gone["width"] == sum(
            m["width"]["width"] < LATTICE_WIDTH or not m["flags"]["sharp_tip"] for m in ms)
        for c in ms[0]["crescent_radius"]:
            assert gone[f"Rc {c}"] == sum(
                not (m["flags"]["crescent_line_one_sided"][c] and m["flags"]["sharp_tip"])
                for m in ms)
    assert "### Slopes on checked points only" in text
    for f in out["figures"]:
        assert (tmp_path / "report" / "figures" / f.split("/")[-1]).stat().st_size > 1000
    # the path check: the cold start lands on the continued state
    (check,) = out["path_checks"]
    assert abs(check["relative_difference"]["energy"]) < 1e-8
    assert check["max_displacement"] < 1e-5
    # resume: a second run, on local processes, computes nothing new
    ids = [r.id for r in store.rows()]
    run(study, url, log=None)
    assert [r.id for r in StudyStore(url).rows()] == ids


def test_study_runs_on_a_process_pool_and_resumes(tmp_path, seed_row):
    from ase_sheet.studies.run import run_study

    url = str(tmp_path / "p.db")
    seed_row(url, "mini")
    ids = run_study(_mini_study(), url, log=None)
    assert len(ids["mini"]) == 3
    assert run_study(_mini_study(), url, log=None) == ids  # nothing new computed
    assert len(StudyStore(url).rows()) == 3


KILL_SCRIPT = """
import sys
from ase_sheet.studies.run import run_study
from tests.test_studies import _mini_study
run_study(_mini_study(6), sys.argv[1], log=None)
"""


@pytest.mark.slow  # a study killed and rerun in processes (6 s): CI's slow tier
def test_a_study_killed_midway_completes_on_restart(tmp_path):
    import os
    import signal
    import sqlite3
    import subprocess
    import sys
    import time

    from ase_sheet.studies.run import run_study

    url = str(tmp_path / "k.db")
    proc = subprocess.Popen(
        [sys.executable, "-c", KILL_SCRIPT, url], cwd=os.getcwd(), process_group=0
    )
    try:
        t0 = time.time()
        while time.time() - t0 < 120:
            try:
                if os.path.exists(url) and len(StudyStore(url).rows()) >= 1:
                    break
            except (TypeError, sqlite3.OperationalError):
                pass  # the child is creating the file's tables (ASE's init is not atomic)
            time.sleep(0.2)
        os.killpg(proc.pid, signal.SIGKILL)  # the runner and its worker processes
        proc.wait()
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    before = len(StudyStore(url).rows())
    assert 1 <= before < 6  # six points: a kill after the first lands midway even on a busy host
    run_study(_mini_study(6), url, log=None)
    rows = StudyStore(url).rows("mini")
    assert [r.index for r in rows] == list(range(6))  # every point stored exactly once


def test_study_workers_hold_blas_to_one_thread(monkeypatch, tmp_path):
    """One series per core: a worker's BLAS threads would only fight the other
    workers (measured 2.2-2.6x slower per point side by side), so _run_one holds
    every BLAS library to one thread while it runs, and only then."""
    from threadpoolctl import threadpool_info, threadpool_limits

    from ase_sheet.studies import run as run_mod

    seen = []

    def fake_run_series(series, store, log=None):
        seen.append([p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"])
        return []

    monkeypatch.setattr(run_mod, "run_series", fake_run_series)
    with threadpool_limits(limits=2, user_api="blas"):
        run_mod._run_one(SERIES, str(tmp_path / "t.db"), False)
        after = [p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"]
    assert seen and seen[0] and all(n == 1 for n in seen[0])
    assert after == [2] * len(after)  # restored for the caller


def test_a_sweep_can_start_from_another_sweeps_point():
    """h_S35 / h_S40 start from the separation sweep's nearby point, mode for mode,
    instead of from the seed (the seed is S = 30: a long first step)."""
    from ase_sheet.studies.paper.study import Study, Sweep, paper_study

    study = paper_study()
    for mode in ("rule", "beta"):
        s35 = study.series(study.sweep("h_S35"), mode)
        assert s35.seed == (f"S_h0.127/{mode}", 3)
        assert study.sweep("S_h0.127").points[3] == {"thickness": 0.127, "separation": 35.0}
        assert study.series(study.sweep("h_S30_medium"), mode).seed == ("seed", 0)
    names = {s.name for s in study.all_series()}
    assert {"S_h0.127/rule", "S_h0.127/beta"} <= names  # the seeds are run by the study
    bad = Sweep("x", "thickness", [{"thickness": 0.1, "separation": 30.0}], 2.7, None,
                "7-8", "x", start=("S_h0.127", 3))
    with pytest.raises(ValueError, match="start needs a given amplitude"):
        Study("s", 60, study.reference, [bad], []).series(bad, "rule")


def test_a_failing_series_is_reported_and_the_others_run_on(tmp_path, seed_row):
    from ase_sheet.studies.run import run_study

    url = str(tmp_path / "f.db")
    pts = _mini_study(2)[0].points
    opts = dict(SMALL)
    seed_row(url, "a")
    broken = crescent_series("a", 20, pts, **{**opts, "amplitude": 0.2})  # not the stored study
    fine = crescent_series("b", 20, pts[:1], **{**opts, "amplitude": "seed"}, seed=("a", 0))
    orphan = crescent_series("c", 20, pts[1:], **opts, seed=("a", 1))
    lines = []

    class Log:
        def write(self, text):
            lines.append(text)

        def flush(self):
            pass

    with pytest.raises(RuntimeError, match="2 series did not complete") as err:
        run_study([broken, fine, orphan], url, log=Log(), poll=0.5)
    assert "a: series 'a'" in str(err.value) and "the rule gives" in str(err.value)
    assert "c: not run, its seed ('a', 1) was never stored" in str(err.value)
    assert any("series a FAILED" in t for t in lines)
    assert [r.index for r in StudyStore(url).rows("b")] == [0]  # b ran on and is stored


def test_a_step_too_long_is_split_until_it_goes(monkeypatch):
    """advance(): a failed step is retried from the previous state, then split at its
    log-midpoint, recursively.  A stand-in relaxation that only succeeds for steps of
    at most 7 % in h (the bookkeeping, not the physics) checks the splitting."""
    import math
    from types import SimpleNamespace

    from ase_sheet.scenes import crescent
    from ase_sheet.studies import chain as series_mod

    calls = []

    def fake_relax(atoms, fmax, options, certify=True):
        h = atoms.info["crescent"]["thickness"]
        ok = abs(math.log(h / atoms.info["reached_h"])) <= 0.07
        calls.append((round(atoms.info["reached_h"], 5), round(h, 5), ok))
        if ok:
            atoms.info["reached_h"] = h
        result = SimpleNamespace(converged=ok, message="" if ok else "not converged",
                                 todict=lambda: {"converged": ok})
        return result, SimpleNamespace(ok=True, branch=False, message="")

    monkeypatch.setattr(series_mod, "_relax", fake_relax)
    prev = crescent(side=10, thickness=0.1, separation=5.0, amplitude=0.1)
    prev.info["reached_h"] = 0.1
    target = {"thickness": 0.12, "separation": 5.0, "amplitude": 0.1}
    atoms, rec = series_mod.advance(prev, target, 1e-9)
    assert "failure" not in rec and atoms.info["reached_h"] == pytest.approx(0.12)
    assert atoms.info["crescent"]["thickness"] == pytest.approx(0.12)
    # 0.1 -> 0.12 (18 %) fails, so do its halves (9 %); the quarters (4.6 %) go
    ok_steps = [(a, b) for a, b, ok in calls if ok]
    assert len(ok_steps) == 4
    hs = [0.1] + [b for _, b in ok_steps]
    assert all(abs(math.log(b / a)) <= 0.07 for a, b in zip(hs[:-1], hs[1:], strict=True))
    assert rec["substeps"] == len(calls)
    # with no splitting allowed the step fails and says why
    prev.info["reached_h"] = 0.1
    _, rec = series_mod.advance(prev, target, 1e-9, depth=0)
    assert rec["failure"] == "not converged"


def test_compare_stores_finds_the_one_state_that_moved(tmp_path, small_relaxed, capsys):
    """Positive control: a store against a copy of itself is bit-identical.  Negative
    control: one node moved by 1e-7 a in one of two points is found, with its point."""
    from ase_sheet.cli import main
    from ase_sheet.scenes.crescent import analyze
    from ase_sheet.studies.compare import compare_stores

    atoms, record = small_relaxed
    m = analyze(atoms)

    def store(path, shift, scale=1.0):
        s = StudyStore(path)
        for i, dz in enumerate((0.0, shift)):
            state = atoms.copy()
            state.calc = atoms.calc
            state.positions[7, 2] += dz
            e = state.get_potential_energy()
            if i == 1:
                state.info["crescent"] = {**state.info["crescent"],
                                          "amplitude": scale * state.info["crescent"]["amplitude"]}
            s.save(state, "x", i, m, {**record, "energy": e})
        return str(path)

    a, a2 = store(tmp_path / "a.db", 0.0), store(tmp_path / "a2.db", 0.0)
    b = store(tmp_path / "b.db", 1e-7)
    assert compare_stores(a, a2).identical()
    c = compare_stores(a, b)
    assert not c.identical() and c.n_common == 2
    assert c.max_position == pytest.approx(1e-7, rel=1e-6) and c.worst["position"] == "x#1"
    assert 0 < c.max_energy < 1e-9
    assert main(["compare", a, a2]) == 0
    assert main(["compare", a, b]) == 1
    assert main(["compare", a, b, "--position-tol", "1e-6", "--energy-tol", "1e-9"]) == 0
    out = capsys.readouterr().out
    assert "largest node displacement:          1.000e-07 a (x#1)" in out
    from ase_sheet import __version__

    assert f"a: {a} (written by ase_sheet {__version__})" in out  # both stores' versions
    assert main(["compare", a, str(tmp_path / "missing.db")]) == 2
    # a point whose scene moved (A solved to another value) is compared apart
    d = compare_stores(a, store(tmp_path / "d.db", 1e-7, scale=1 + 1e-6))
    assert d.max_position == 0.0 and d.max_scene == pytest.approx(1e-6, rel=1e-6)
    assert d.moved["n"] == 1 and d.moved["position"] == pytest.approx(1e-7, rel=1e-6)
    assert not d.identical() and not d.within(1e-9, 1e-8) and d.within(1e-9, 1e-6)


def test_a_lock_file_left_by_a_killed_writer_does_not_block_the_store(tmp_path, seed_row):
    """A writer killed inside ase.db's locked section leaves ``<db>.lock`` behind; with
    ASE's default lock file every later write waited for it forever (a study resumed
    after SIGKILL hung).  The store relies on SQLite's own locking instead."""
    url = tmp_path / "s.db"
    seed_row(url, "x")
    (tmp_path / "s.db.lock").write_text("")  # what the killed writer left
    import threading

    writer = threading.Thread(target=seed_row, args=(url, "y"), daemon=True)
    writer.start()
    writer.join(timeout=30)  # at once; with ASE's lock file: forever
    assert not writer.is_alive(), "the store waited for a stale lock file"
    assert [r.series for r in StudyStore(url).rows()] == ["x", "y"]


def test_the_report_reads_the_store_in_one_query(tmp_path, seed_row, monkeypatch):
    """write_report builds every table from one select (it made one per series, point
    and figure: 114 for the paper study).  Control: the same tables read from the
    store itself take one query each."""
    from ase_sheet.studies.paper.report import series_table, write_report
    from ase_sheet.studies.paper.study import mini_study

    url = tmp_path / "m.db"
    for name in ("h_S10/rule", "h_S10/beta", "seed"):
        seed_row(url, name)
    store = StudyStore(url)
    calls = []
    cls = type(store.db)
    real = cls.select
    monkeypatch.setattr(cls, "select", lambda self, *a, **k: (calls.append(k), real(
        self, *a, **k))[1])
    write_report(mini_study(), str(url), tmp_path / "report")
    assert len(calls) == 1 and (tmp_path / "report" / "report.md").exists()
    calls.clear()
    for name in ("h_S10/rule", "h_S10/beta", "seed"):
        assert series_table(store, name) is not None
    assert len(calls) == 3


def test_compare_reads_any_scenes_parameters():
    """``ase-sheet compare`` compares the scene parameters a row holds, whatever the
    scene (a d-cone store has no separation: it raised AttributeError before)."""
    from ase_sheet.studies.compare import _scene_change

    dcone = {"radius": 24.0, "support": 16.0, "depth": 1.6, "spacing": 0.5, "J": 0.00125}
    assert _scene_change(dcone, dict(dcone)) == 0.0
    assert _scene_change(dcone, {**dcone, "depth": 1.6 * (1 + 3e-6)}) == pytest.approx(3e-6)
    assert _scene_change(dcone, {**dcone, "support": 12.0}) == pytest.approx(0.25)
    assert _scene_change(dcone, {"side": 60, "thickness": 0.102}) == float("inf")
    assert _scene_change({"start": "cone"}, {"start": "dents"}) == float("inf")


@pytest.mark.parametrize("damage", ["positions", "energy"])
def test_a_non_finite_row_is_a_difference_and_never_a_finished_point(
        tmp_path, small_relaxed, capsys, damage):
    """A row with NaN positions or a NaN energy used to compare "identical states (bit
    for bit)" under any tolerance (non-finite differences were dropped), and a study
    resumed over it reported it converged."""
    from ase_sheet.cli import main
    from ase_sheet.scenes.crescent import analyze
    from ase_sheet.studies.compare import compare_stores
    from ase_sheet.studies.store import StoreError

    atoms, record = small_relaxed
    m = analyze(atoms)

    def store(path, bad):
        s = StudyStore(path)
        for i in (0, 1):
            state = atoms.copy()
            state.calc = atoms.calc
            e = state.get_potential_energy()
            if bad and i == 1:
                if damage == "positions":
                    state.positions[3, 0] = np.nan
                else:
                    e = float("nan")
            s.save(state, "x", i, m, {**record, "energy": e})
        return str(path)

    good, bad = store(tmp_path / "good.db", False), store(tmp_path / "bad.db", True)
    assert compare_stores(good, store(tmp_path / "good2.db", False)).identical()  # control
    for a, b in ((bad, bad), (good, bad), (bad, good)):
        c = compare_stores(a, b)
        assert not c.identical() and not c.within(1e300, 1e300)
        field = "position" if damage == "positions" else "energy"
        assert c.worst[field] == "x#1" and c.rows[1][field] == float("inf")
    assert main(["compare", bad, bad, "--energy-tol", "1", "--position-tol", "1"]) == 1
    out = capsys.readouterr().out
    assert "identical states" not in out and "within energy 1 and position 1 a: False" in out
    store_ = StudyStore(bad)
    assert store_.find("x", 0) is not None  # the control: a sound row reads
    with pytest.raises(StoreError, match=r"row \d+ \(point x#1\) holds .*delete it"):
        store_.find("x", 1)
    with pytest.raises(StoreError, match="point x#1"):
        store_.rows()
