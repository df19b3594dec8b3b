"""Refusals where tracebacks were: bad environment settings, a user scene named like a
command, a JSON store, unbounded counts, functions given Atoms without a sheet's
calculator, out-of-range indices.  Each says what is wrong in one line (the CLI: exit
2, no traceback); each has its control beside it."""

import math
import os
import subprocess
import sys

import pytest

from ase_sheet import PointForce, clamped_edge, hexagonal_sheet
from ase_sheet.cli import main


def _cli(*args, env=None, cwd=None):
    base = {k: v for k, v in os.environ.items() if not k.startswith("ASE_SHEET_")}
    run = subprocess.run([sys.executable, "-m", "ase_sheet.cli", *args], capture_output=True,
                         text=True, env={**base, **(env or {})}, cwd=cwd, timeout=120)
    return run.returncode, run.stderr


@pytest.mark.parametrize("value", ["0", "-1", "nan", "abc", "inf"])
def test_a_bad_memory_limit_is_one_line(value, tmp_path):
    code, err = _cli("crescent", "--side", "10", "-o", str(tmp_path / "c.traj"),
                     env={"ASE_SHEET_MEMORY_GIB": value})
    assert code == 2 and "Traceback" not in err and len(err.strip().splitlines()) == 1, err
    assert f"ASE_SHEET_MEMORY_GIB must be a positive number of GiB, got {value!r}" in err


def test_bad_settings_of_the_factorisation_and_the_modules(tmp_path):
    (tmp_path / "raiser.py").write_text("raise RuntimeError('boom')\n")
    (tmp_path / "broken.py").write_text("def (\n")
    cases = {("ASE_SHEET_FACTORIZATION", "bogus"): "choose one of",
             ("ASE_SHEET_MODULES", ".relative"): "not an absolute module name",
             ("ASE_SHEET_MODULES", "raiser"): "RuntimeError: boom",
             ("ASE_SHEET_SCENES", "broken"): "SyntaxError"}
    for (var, value), said in cases.items():
        code, err = _cli("crescent", "--side", "10", "-o", str(tmp_path / "c.traj"),
                         env={var: value, "PYTHONPATH": str(tmp_path)}, cwd=tmp_path)
        assert code == 2 and "Traceback" not in err and said in err, (var, value, err)
    code, err = _cli("crescent", "--help", env={"ASE_SHEET_FACTORIZATION": "superlu"})
    assert code == 0, err  # the control: a good value passes


def test_a_scene_named_like_a_command_is_named(tmp_path):
    (tmp_path / "clash.py").write_text(
        "from dataclasses import dataclass\n"
        "from ase_sheet.scenes import Scene, register_scene\n"
        "@register_scene\n@dataclass(frozen=True)\nclass Export(Scene):\n"
        "    name = 'export'\n"
        "    def build(self, start=None): ...\n    def terms(self): return []\n")
    code, err = _cli("export", "--help", env={"ASE_SHEET_MODULES": "clash",
                                             "PYTHONPATH": str(tmp_path)})
    assert code == 2 and "Traceback" not in err
    assert "scene 'export' (clash) is named like the command 'ase-sheet export'" in err


def test_a_json_store_is_refused_before_any_work(tmp_path, capsys):
    assert main(["study", "mini", "--db", str(tmp_path / "s.json"),
                 "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "ASE's JSON database has no locking" in err and "Traceback" not in err


def test_modes_and_workers_are_bounded(tmp_path, capsys, monkeypatch):
    with pytest.raises(SystemExit) as exit_:
        main(["analyze", "x.traj", "--modes", "1000000000"])
    assert exit_.value.code == 2 and "an integer from 0 to 100" in capsys.readouterr().err
    from ase_sheet.cli import study_command

    assert study_command._capped_workers(1000, 4) == 4
    assert "--workers 1000 capped at 4 (the study has 4 series" in capsys.readouterr().err
    assert study_command._capped_workers(3, 4) == 3  # the control: not capped
    assert capsys.readouterr().err == ""


def test_functions_of_a_sheet_say_when_the_atoms_have_no_sheet_calculator():
    from ase.calculators.emt import EMT

    from ase_sheet.analysis.strain import triangle_fields
    from ase_sheet.modes import lowest_modes

    atoms = hexagonal_sheet(4)
    for calc, got in ((None, "no calculator"), (EMT(), "a EMT")):
        atoms.calc = calc
        for f in (lowest_modes, triangle_fields):
            with pytest.raises(ValueError, match=f"needs atoms with a SheetCalculator, these "
                                                 f"have {got}"):
                f(atoms)


@pytest.mark.parametrize("rows", [math.inf, math.nan, 1.5, 0, True])
def test_clamped_edge_rows_must_be_a_count(rows):
    with pytest.raises(ValueError, match="rows must be a whole number >= 1"):
        clamped_edge(hexagonal_sheet(4), rows=rows)


@pytest.mark.parametrize("nodes", [2**70, 1.5, [1, 2.0], True])
def test_point_force_nodes_must_be_indices(nodes):
    with pytest.raises(ValueError, match="nodes must be an index or a list of indices"):
        PointForce(nodes, (0, 0, 1))
    assert PointForce([1, 2], (0, 0, 1)).nodes.tolist() == [1, 2]  # the control


def test_a_missing_frame_is_named_with_the_frames_there(small_crescent_run, capsys):
    path, _, _ = small_crescent_run
    assert main(["analyze", str(path), "--frame", "99", "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "has no frame 99: it holds" in err and "StopIteration" not in err


@pytest.mark.parametrize("url, said", [
    ("mysql://someone@127.0.0.1/x", "mysql:// is not supported"),
    ("postgresql://nobody@127.0.0.1:1/x", None)])
def test_a_server_store_is_checked_before_any_work(url, said, tmp_path, capsys):
    """It was refused only once the study had started (and in several lines)."""
    if said is None:
        try:
            import ase_db_backends.postgresql  # noqa: F401
            import psycopg2  # noqa: F401
            said = "the server does not answer"
        except ImportError:
            said = "pip install 'ase_sheet[server]'"
    assert main(["study", "mini", "--db", url, "--out", str(tmp_path / "o")]) == 2
    cap = capsys.readouterr()
    assert said in cap.err and len(cap.err.strip().splitlines()) == 1, cap.err
    assert "series" not in cap.out  # nothing started


def test_an_unknown_scene_points_at_the_modules_setting(capsys):
    """argparse's "invalid choice" said nothing of how a scene of one's own is offered."""
    with pytest.raises(SystemExit) as exit_:
        main(["ribbon", "--twist", "0.3"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "'ribbon' is no command or scene" in err
    assert "ASE_SHEET_MODULES" in err and "crescent" in err


def test_the_default_check_does_not_repeat_the_scene_name():
    """The CLI prints "<scene>: <message>"; the default message said "ribbon: ribbon: ..."."""
    from test_continuation import Ribbon

    message = Ribbon().check(Ribbon().build()).message
    assert message == "no check defined (any state is accepted)"


def test_a_loaded_state_knows_its_topology_and_a_text_file_says_what_to_do(
        small_crescent_run, tmp_path):
    """``calc.topology`` of a freshly loaded state raised "has not seen a sheet yet";
    an extxyz round trip said "cannot rebuild the energy" and no more."""
    from ase.io import write

    from ase_sheet.analysis.state import StateError, load_state

    path, _, _ = small_crescent_run
    atoms = load_state(path)
    assert atoms.calc.topology.n_nodes == len(atoms)
    write(tmp_path / "s.extxyz", atoms)
    with pytest.raises(StateError, match="extxyz keeps positions only.*from the .traj"):
        load_state(tmp_path / "s.extxyz")
