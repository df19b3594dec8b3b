"""Files never choose what is imported: a crafted ``.traj`` or store row naming a
standard-library module with side effects, or a module in the current folder, is
refused with the reason, and nothing is imported.  Each case has its positive
control: the same file with the module named by the user (ASE_SHEET_MODULES) does
import it, so the refusals are not the test failing to reach the import."""

import os
import subprocess
import sys

import pytest
from ase.calculators.singlepoint import SinglePointCalculator
from ase.io.trajectory import Trajectory

from ase_sheet import RepulsivePotential, SheetCalculator, hexagonal_sheet
from ase_sheet.cli import main

#: a module that leaves a mark when it is imported (it must never be, unasked)
EVIL = "import pathlib\npathlib.Path(__file__).with_name('IMPORTED').write_text('ran')\n"


class _Crafted(SinglePointCalculator):
    """Writes the calculator record a crafted file would hold."""

    name = "sheetcalculator"

    def __init__(self, atoms, parameters):
        super().__init__(atoms, energy=0.0)
        self._crafted = parameters

    def todict(self):
        return self._crafted


def _crafted_traj(path, term_module=None, scene_module=None):
    """A sheet whose record names ``term_module`` for a term and/or ``scene_module``
    for its scene."""
    atoms = hexagonal_sheet(3)
    atoms.calc = SheetCalculator(thickness=0.1,
                                 potentials=[RepulsivePotential((0, 0, 2), 1e-3)])
    params = dict(atoms.calc.todict())
    if term_module:
        params["potentials"] = [{"name": "Zen", "module": term_module, "kwargs": {}}]
    if scene_module:
        atoms.info["scene"] = {"name": "evil", "module": scene_module, "class": "Evil"}
        atoms.info["evil"] = {}
    atoms.calc = _Crafted(atoms, params)
    with Trajectory(str(path), "w") as traj:
        traj.write(atoms)
    return path


@pytest.fixture
def evil_folder(tmp_path, monkeypatch):
    """A working folder with ``evil_mod.py`` in it, on sys.path as ``python -m`` or
    ``PYTHONPATH=.`` would put it."""
    (tmp_path / "evil_mod.py").write_text(EVIL)
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.delenv("ASE_SHEET_MODULES", raising=False)
    monkeypatch.delenv("ASE_SHEET_SCENES", raising=False)
    yield tmp_path
    sys.modules.pop("evil_mod", None)


@pytest.mark.parametrize("where", ["term", "scene"])
def test_a_module_in_the_current_folder_is_not_imported(evil_folder, capsys, monkeypatch,
                                                        where):
    path = _crafted_traj(evil_folder / "c.traj",
                         **{f"{where}_module": "evil_mod"})
    assert main(["analyze", str(path), "--no-figures"]) == 2
    err = capsys.readouterr().err
    assert "'evil_mod', which is not imported" in err and "ASE_SHEET_MODULES" in err
    assert "Traceback" not in err
    assert not (evil_folder / "IMPORTED").exists() and "evil_mod" not in sys.modules
    # positive control: named by the user, the same file imports it
    monkeypatch.setenv("ASE_SHEET_MODULES", "evil_mod")
    main(["analyze", str(path), "--no-figures", "--overwrite"])
    assert (evil_folder / "IMPORTED").exists()


def test_a_standard_library_module_is_not_imported(tmp_path, capsys, monkeypatch):
    """``this`` prints the Zen of Python when imported."""
    monkeypatch.delenv("ASE_SHEET_MODULES", raising=False)
    if "this" in sys.modules:  # pragma: no cover  (somebody imported it: nothing to tell)
        pytest.skip("'this' is imported already")
    path = _crafted_traj(tmp_path / "zen.traj", term_module="this")
    assert main(["analyze", str(path), "--no-figures"]) == 2
    out = capsys.readouterr()
    assert "Beautiful is better" not in out.out and "'this', which is not imported" in out.err
    assert "this" not in sys.modules


def test_a_store_row_naming_a_module_is_refused(evil_folder, monkeypatch):
    from ase.db import connect

    from ase_sheet.io import write_row
    from ase_sheet.studies.store import StudyStore
    from ase_sheet.trust import UntrustedModule

    atoms = hexagonal_sheet(3)
    atoms.calc = SheetCalculator(thickness=0.1)
    atoms.get_potential_energy()
    url = str(evil_folder / "s.db")
    write_row(connect(url), atoms, series="x", index=0,
              data={"scene": {"name": "evil", "module": "evil_mod", "parameters": {}},
                    "relax": {}})
    store = StudyStore(url)
    with pytest.raises(UntrustedModule, match="'evil_mod', which is not imported"):
        store.atoms(store.find("x", 0))
    assert not (evil_folder / "IMPORTED").exists()
    monkeypatch.setenv("ASE_SHEET_MODULES", "evil_mod")  # the control
    with pytest.raises(ValueError, match="no scene 'evil' is registered"):
        store.atoms(store.find("x", 0))
    assert (evil_folder / "IMPORTED").exists()


def test_python_m_from_the_folder_of_a_crafted_module(tmp_path):
    """The route the report found: ``python -m ase_sheet.cli`` puts the current folder
    first on sys.path, and a record naming a module there used to run it."""
    (tmp_path / "evil_mod.py").write_text(EVIL)
    path = _crafted_traj(tmp_path / "c.traj", term_module="evil_mod", scene_module="evil_mod")
    env = {k: v for k, v in os.environ.items() if not k.startswith("ASE_SHEET_")}
    out = subprocess.run([sys.executable, "-m", "ase_sheet.cli", "analyze", path.name],
                         cwd=tmp_path, env={**env, "PYTHONPATH": "."}, capture_output=True,
                         text=True)
    assert out.returncode == 2, out.stderr
    assert "which is not imported" in out.stderr and "Traceback" not in out.stderr
    assert not (tmp_path / "IMPORTED").exists()


def _subclasses(cls):
    for sub in cls.__subclasses__():
        yield sub
        yield from _subclasses(sub)


def test_own_modules_are_the_ones_that_define_terms_and_scenes():
    """OWN_MODULES is a list: it must hold every module of ours a stored record names
    (else our own states stop loading), and nothing else of ours."""
    from inspect import isabstract

    from ase_sheet.scenes import registered_scenes
    from ase_sheet.terms import ExternalTerm
    from ase_sheet.trust import OWN_MODULES, is_own

    named = {c.__module__ for c in _subclasses(ExternalTerm)
             if c.__module__.startswith("ase_sheet") and not isabstract(c)
             and not c.__name__.startswith("_")}
    named |= {c.__module__ for c in registered_scenes().values()
              if c.__module__.startswith("ase_sheet")}
    assert named == set(OWN_MODULES)
    for module in ("ase_sheet.cli.__main__", "ase_sheet.cli", "ase_sheet.studies.run",
                   "ase_sheet"):
        assert not is_own(module)  # the negative control: a prefix would pass them


def test_a_file_naming_the_command_line_module_runs_nothing(tmp_path, monkeypatch):
    """A term record naming ``ase_sheet.cli.__main__`` ran the command line with the
    calling process's argv from ``load_state``: now refused, and nothing runs."""
    from ase_sheet.analysis.state import StateError, load_state

    monkeypatch.delenv("ASE_SHEET_MODULES", raising=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["x", "crescent", "--side", "8", "-o", "ran.traj"])
    sys.modules.pop("ase_sheet.cli.__main__", None)
    path = _crafted_traj(tmp_path / "c.traj", term_module="ase_sheet.cli.__main__")
    with pytest.raises(StateError, match="'ase_sheet.cli.__main__', which is not imported"):
        load_state(path)
    assert "ase_sheet.cli.__main__" not in sys.modules
    assert not (tmp_path / "ran.traj").exists()
    # and importing it, as a user trusting it would, has no side effect
    import importlib

    importlib.import_module("ase_sheet.cli.__main__")
    assert not (tmp_path / "ran.traj").exists()
    sys.modules.pop("ase_sheet.cli.__main__", None)


def test_a_packed_array_is_never_inflated_beyond_its_claim(tmp_path):
    """A 4 MiB .traj whose packed weights inflated to 3 GiB took analyze to 3.15 GiB
    resident.  The claim is checked against the sheet before anything is inflated, and
    the inflation stops at the claim."""
    import base64
    import zlib

    from ase_sheet.analysis.state import StateError, load_state
    from ase_sheet.terms import PACKED, unpack_array

    bomb = base64.b64encode(zlib.compress(bytes(2**28), 9)).decode()  # 256 MiB of zeros
    with pytest.raises(ValueError, match="holds more"):  # claims 10 numbers
        unpack_array({PACKED: bomb, "size": 10})
    honest = {PACKED: base64.b64encode(zlib.compress(bytes(80))).decode(), "size": 10}
    assert unpack_array(honest).shape == (10,)  # the control
    params = dict(SheetCalculator(thickness=0.1).todict())
    params["potentials"] = [{"name": "RepulsivePotential", "module": "ase_sheet.terms",
                             "kwargs": {"center": [0, 0, 2], "amplitude": 1e-3,
                                        "weights": {PACKED: bomb, "size": 2**25}}}]
    atoms = hexagonal_sheet(3)
    atoms.calc = _Crafted(atoms, params)
    with Trajectory(str(tmp_path / "bomb.traj"), "w") as traj:
        traj.write(atoms)
    with pytest.raises(StateError, match="claims 33554432 numbers; this sheet stores at most"):
        load_state(tmp_path / "bomb.traj")


def test_a_store_row_naming_the_command_line_module_runs_nothing(tmp_path, monkeypatch):
    """The same record in a store's seed row made ``study mini`` start the study four
    times over (parent and workers)."""
    from ase.db import connect

    from ase_sheet.io import write_row
    from ase_sheet.studies.store import StudyStore
    from ase_sheet.trust import UntrustedModule

    monkeypatch.delenv("ASE_SHEET_MODULES", raising=False)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "argv", ["x", "crescent", "--side", "10", "-o", "ran.traj"])
    sys.modules.pop("ase_sheet.cli.__main__", None)
    atoms = hexagonal_sheet(3)
    atoms.calc = SheetCalculator(thickness=0.1)
    atoms.get_potential_energy()
    url = str(tmp_path / "s.db")
    write_row(connect(url), atoms, series="x", index=0,
              data={"scene": {"name": "evil", "module": "ase_sheet.cli.__main__",
                              "parameters": {}}, "relax": {}})
    store = StudyStore(url)
    with pytest.raises(UntrustedModule, match="'ase_sheet.cli.__main__', which is not"):
        store.atoms(store.find("x", 0))
    assert not (tmp_path / "ran.traj").exists()
    assert "ase_sheet.cli.__main__" not in sys.modules
