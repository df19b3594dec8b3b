"""No result lost: every command checks its outputs before any work, never replaces a
file unasked, writes through a temporary file renamed when complete (so a failed or
killed run leaves the earlier file as it was), and refuses bad paths and stores with
exit 2, the path named and no traceback."""

import os
import signal
import sqlite3
import subprocess
import sys
import time

import numpy as np
import pytest
from conftest import SMALL_ARGS

from ase_sheet import ExternalTerm, SheetCalculator, hexagonal_sheet, relax
from ase_sheet.cli import main
from ase_sheet.outputs import OutputError, check_outputs, replacing
from ase_sheet.relaxation import Recording


@pytest.fixture
def no_work(monkeypatch):
    """Any relaxation started by a command fails the test: its refusal must come first."""
    def forbidden(*args, **kwargs):
        raise AssertionError("the command started work before checking its outputs")

    monkeypatch.setattr("ase_sheet.cli.scene_command.cold_relax", forbidden)


def _refused(capsys, *words):
    err = capsys.readouterr().err
    assert "Traceback" not in err and all(w in err for w in words), err
    return err


def test_scene_outputs_are_checked_before_any_work(tmp_path, capsys, no_work):
    keep = tmp_path / "keep.traj"
    keep.write_bytes(b"a finished result")
    (tmp_path / "d").mkdir()
    cases = {  # -o value -> what the refusal names
        "run.json": "must end in .traj",  # once: the summary written over the frames
        str(keep): "exists; refusing to replace it",
        str(tmp_path / "d"): "is a directory",
        str(tmp_path / "missing" / "x.traj"): "does not exist",
    }
    for target, why in cases.items():
        assert main(["crescent", *SMALL_ARGS, "-o", target, "--quiet"]) == 2
        _refused(capsys, why)
    for scene in ("ridge", "dcone"):
        assert main([scene, "-o", str(keep), "--quiet"]) == 2
        _refused(capsys, str(keep), "exists")
    assert keep.read_bytes() == b"a finished result"
    # the summary beside an existing trajectory counts as well
    (tmp_path / "new.json").write_text("{}")
    assert main(["crescent", *SMALL_ARGS, "-o", str(tmp_path / "new.traj"), "--quiet"]) == 2
    _refused(capsys, "new.json exists")


def test_two_outputs_never_share_a_path(tmp_path):
    with pytest.raises(OutputError, match="two outputs would share one path"):
        check_outputs([tmp_path / "a.traj", tmp_path / "." / "a.traj"])
    assert len(check_outputs([tmp_path / "a.traj", tmp_path / "a.json"])) == 2


class _Boom(Exception):
    pass


class _FailsLater(ExternalTerm):
    """A term whose evaluation fails after ``after`` calls (a crash mid-run)."""

    def __init__(self, after: int):
        self.after, self.calls = after, 0

    def energy_forces(self, pos_t, forces_t, node_energies):
        self.calls += 1
        if self.calls > self.after:
            raise _Boom("the run failed")
        return 0.0

    def hessian_blocks(self, positions, blocks):
        pass

    def todict(self):
        return self.term_dict(after=self.after)


def _leftovers(folder):
    return sorted(p.name for p in folder.iterdir() if ".part" in p.name)


def test_a_failed_run_leaves_the_earlier_trajectory_intact(tmp_path):
    keep = tmp_path / "keep.traj"
    keep.write_bytes(b"the earlier result")
    atoms = hexagonal_sheet(4)
    atoms.positions[:, 2] = 0.1 * np.sin(atoms.positions[:, 0])
    atoms.calc = SheetCalculator(thickness=0.1, potentials=[_FailsLater(5)])
    with pytest.raises(OutputError, match="exists"):  # unasked: refused at once
        relax(atoms, trajectory=str(keep), log=None)
    with pytest.raises(_Boom):
        relax(atoms, trajectory=Recording(str(keep), overwrite=True), log=None)
    assert keep.read_bytes() == b"the earlier result"
    assert _leftovers(tmp_path) == []  # the temporary file went with the failure
    # the control: a run that completes replaces the file with its frames
    atoms.calc = SheetCalculator(thickness=0.1)
    assert relax(atoms, trajectory=Recording(str(keep), overwrite=True), log=None).converged
    assert keep.read_bytes() != b"the earlier result" and _leftovers(tmp_path) == []


def test_replacing_renames_only_a_complete_file(tmp_path):
    target = tmp_path / "r.txt"
    target.write_text("old")
    with pytest.raises(_Boom), replacing(target) as tmp:
        tmp.write_text("half")
        raise _Boom
    assert target.read_text() == "old" and _leftovers(tmp_path) == []
    with replacing(target) as tmp:
        assert tmp.parent == tmp_path and tmp.suffix == ".txt"
        tmp.write_text("new")
    assert target.read_text() == "new"
    mask = os.umask(0)
    os.umask(mask)
    assert target.stat().st_mode & 0o777 == 0o666 & ~mask  # not mkstemp's 0600


def test_a_killed_rerun_leaves_the_earlier_trajectory_intact(tmp_path):
    """The report's case: a rerun onto a converged keep.traj, killed mid-run, used to
    leave two unrelaxed frames.  Killed once its temporary file exists, the rerun
    leaves keep.traj byte for byte."""
    keep = tmp_path / "keep.traj"
    keep.write_bytes(b"a converged result")
    proc = subprocess.Popen([sys.executable, "-m", "ase_sheet.cli", "crescent", "--side", "40",
                             "--coarse-levels", "0", "-o", str(keep), "--overwrite", "--quiet"],
                            cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        for _ in range(600):
            if _leftovers(tmp_path) or proc.poll() is not None:
                break
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read().decode()
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait()
    finally:
        if proc.poll() is None:
            proc.kill()
    assert keep.read_bytes() == b"a converged result"
    assert _leftovers(tmp_path)  # what the killed run wrote, beside it, named as partial


def test_export_refuses_bad_targets_before_reading(small_crescent_run, tmp_path, capsys):
    traj = small_crescent_run[0]
    (tmp_path / "d").mkdir()
    existing = tmp_path / "old.vtu"
    existing.write_text("kept")
    for target, why in {str(tmp_path / "x.obj"): "must end in .vtu",
                        str(tmp_path / "no" / "x.vtu"): "does not exist",
                        str(tmp_path / "d"): "is a directory",
                        str(traj): "must end in",  # its own input
                        str(existing): "exists"}.items():
        assert main(["export", str(traj), target]) == 2
        _refused(capsys, why)
    assert existing.read_text() == "kept"
    pytest.importorskip("meshio")
    assert main(["export", str(traj), str(existing), "--overwrite"]) == 0
    assert existing.stat().st_size > 1000 and _leftovers(tmp_path) == []


def test_analyze_keeps_an_earlier_analysis_unless_asked(small_crescent_run, tmp_path,
                                                        capsys):
    import shutil

    traj = tmp_path / "c.traj"
    shutil.copy(small_crescent_run[0], traj)
    assert main(["analyze", str(traj), "--no-figures"]) == 0
    first = (tmp_path / "c_analysis.json").read_text()
    assert main(["analyze", str(traj), "--no-figures"]) == 2
    _refused(capsys, "c_analysis.json exists")
    assert (tmp_path / "c_analysis.json").read_text() == first
    assert main(["analyze", str(traj), "--no-figures", "--overwrite"]) == 0


def test_analyze_of_a_damaged_topology_record_exits_2(small_crescent_run, tmp_path, capsys):
    import ase.io

    atoms = ase.io.read(small_crescent_run[0])
    for damage, why in (({"lattice": "hexagonal", "side": "x", "spacing": 1.0}, "side"),
                        ({"lattice": "hexagonal", "side": 10**6, "spacing": 1.0}, "nodes"),
                        ({"lattice": "triangles", "n_nodes": 1261}, "triangles"),
                        ([1, 2], "not a dict")):
        atoms.info["ase_sheet"] = damage
        path = tmp_path / "damaged.traj"
        path.unlink(missing_ok=True)
        ase.io.write(path, atoms)
        t0 = time.perf_counter()
        assert main(["analyze", str(path), "--no-figures"]) == 2
        assert time.perf_counter() - t0 < 5  # a side of 10^6 is never built
        _refused(capsys, "damaged", why)


def test_compare_refuses_what_is_not_a_store(small_crescent_run, tmp_path, capsys):
    junk = tmp_path / "junk.db"
    junk.write_text("not a database")
    foreign = tmp_path / "foreign.db"  # somebody's SQLite database: never written into
    con = sqlite3.connect(foreign)
    con.execute("CREATE TABLE t (x)")
    con.commit()
    con.close()
    before = foreign.read_bytes()
    empty = tmp_path / "empty.db"
    empty.write_bytes(b"")
    for a, why in ((str(small_crescent_run[0]), "ending in .db"), (str(junk), "not an SQLite"),
                   (str(tmp_path / "none.db"), "no such store"),
                   (str(foreign), "not an ase.db store"), (str(empty), "an empty file")):
        assert main(["compare", a, a]) == 2
        _refused(capsys, a, why)
    assert foreign.read_bytes() == before and empty.read_bytes() == b""
    fresh = str(tmp_path / "fresh.db")
    from ase_sheet.studies.store import StudyStore

    StudyStore(fresh).db.count()  # an ase.db store with no points
    assert main(["compare", fresh, fresh]) == 2
    _refused(capsys, "hold no points")


def _mini_seed_store(url):
    """A store holding what ``study mini`` stores first (its side-20 seed), unmarked
    as stores were before they named their study."""
    from ase.db import connect

    from ase_sheet.io import write_row

    atoms = hexagonal_sheet(3)
    atoms.calc = SheetCalculator(thickness=0.1)
    atoms.get_potential_energy()
    params = {"side": 20, "thickness": 0.102, "separation": 10.0, "amplitude": 0.003}
    write_row(connect(url), atoms, series="seed", index=0, scene="crescent",
              data={"scene": {"name": "crescent", "parameters": params}, "relax": {}})


def test_a_store_belongs_to_one_study(tmp_path, capsys, monkeypatch):
    from ase_sheet.studies import run as run_module
    from ase_sheet.studies.paper.study import graded_large_study, mini_study
    from ase_sheet.studies.store import StoreError, StudyStore

    monkeypatch.setattr(run_module, "process_pool", lambda *a: pytest.fail("work started"))
    url = str(tmp_path / "mini.db")
    _mini_seed_store(url)
    # the report's case: graded_large on a mini store, refused whole before any work
    assert main(["study", "graded_large", "--db", url, "--out", str(tmp_path / "o")]) == 2
    _refused(capsys, "holds another study", "side")
    # a marked store: another study's label is refused, its own accepted
    store = StudyStore(url)
    mini = mini_study()
    run_module.claim_store(store, mini.label(), mini.all_series())
    assert store.label() == {"study": "mini", "side": 20, "sheet": {}}
    with pytest.raises(StoreError, match="belongs to the study"):
        store.claim(graded_large_study().label())
    with pytest.raises(StoreError, match="belongs to the study"):
        store.claim(mini_study(side=30).label())
    store.claim(mini.label())  # the same study resumes


def test_study_paths_and_stores_exit_2(tmp_path, capsys, monkeypatch):
    from ase_sheet.cli import study_command as cli
    from ase_sheet.studies import store as store_module

    (tmp_path / "afile").write_text("x")
    junk = tmp_path / "junk.db"
    junk.write_text("not sqlite")
    (tmp_path / "empty").mkdir()
    cases = [
        (["--db", str(tmp_path / "no" / "s.db")], "does not exist"),
        (["--out", str(tmp_path / "afile")], "a file of that name exists"),
        (["--out", str(tmp_path / "x" / "y")], "does not exist"),
        (["--db", str(junk)], "not an SQLite database"),
        (["--out", str(tmp_path / "empty"), "--report-only"], "no such store"),
    ]
    for extra, why in cases:
        assert main(["study", "mini", *extra]) == 2
        _refused(capsys, why)
    assert list((tmp_path / "empty").iterdir()) == []  # no empty store made
    # a store another process holds
    locked = tmp_path / "locked.db"
    sqlite3.connect(locked).execute("CREATE TABLE t (x)").connection.commit()
    holder = sqlite3.connect(locked, isolation_level=None)
    holder.execute("BEGIN EXCLUSIVE")
    monkeypatch.setattr(store_module, "LOCK_WAIT", 0.2)
    try:
        assert main(["study", "mini", "--db", str(locked)]) == 2
        _refused(capsys, "another process holds it")
    finally:
        holder.execute("ROLLBACK")
    # no scheduler at the address
    pytest.importorskip("distributed")
    monkeypatch.setattr(cli, "DASK_TIMEOUT", 1)
    t0 = time.perf_counter()
    assert main(["study", "mini", "--out", str(tmp_path / "dk"), "--dask",
                 "tcp://127.0.0.1:9"]) == 2
    assert time.perf_counter() - t0 < 20
    _refused(capsys, "no scheduler answered")


def test_a_scene_parameter_named_like_a_command_option_is_named(monkeypatch, capsys):
    """A scene may have a parameter called ``force`` (docs/guide/your_own_scene.md's plate
    does); one called ``overwrite`` clashes with the command's own option and the CLI
    says which scene to fix instead of a traceback."""
    from dataclasses import dataclass

    from ase_sheet.scenes import Scene, base, parameter, register_scene

    monkeypatch.setattr(base, "_SCENES", dict(base._SCENES))

    @register_scene
    @dataclass(frozen=True)
    class Clash(Scene):
        name = "clash"
        overwrite: float = parameter(1.0, "a load")

        def build(self, start=None):
            raise NotImplementedError

        def terms(self):
            return []

    with pytest.raises(SystemExit) as exit_:
        main(["clash"])
    assert exit_.value.code == 2
    _refused(capsys, "scene 'clash'", "--overwrite", "rename the parameter")
