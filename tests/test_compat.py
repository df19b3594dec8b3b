"""Rows written by 0.1.0 before scenes were named (tests/data/store_before_scenes.db:
one point of ``ase-sheet study mini`` run at c377d9d) read back through
:mod:`ase_sheet.compat`: the crescent, its parameters, its search, its state."""

import shutil
from pathlib import Path

import pytest

from ase_sheet.compat import row_scene, row_search
from ase_sheet.studies.store import StudyStore

OLD = Path(__file__).parent / "data" / "store_before_scenes.db"


@pytest.fixture
def old_store(tmp_path):
    copy = tmp_path / "old.db"
    shutil.copy(OLD, copy)  # a store is opened for writing: never the committed file
    return StudyStore(str(copy), create=False)


def test_an_old_row_is_upgraded_to_its_scene_and_search(old_store):
    (row,) = old_store.rows()
    assert "scene" not in row.data and "scene" not in row.key_value_pairs
    rec = row_scene(row)
    assert rec["name"] == "crescent" and rec["module"] is None
    assert rec["parameters"]["amplitude"] == row.amplitude
    assert rec["parameters"]["side"] == 20 and rec["parameters"]["separation"] == 10.0
    trials = row_search(row)
    assert trials and trials == row.data["amplitude_search"]
    assert old_store.search(row) == trials


def test_an_old_row_comes_back_as_a_live_state_with_the_same_energy(old_store):
    """The state rebuilt from the row (calculator, scene record) gives the energy that
    version stored to round-off: the old row and today's calculator agree."""
    (row,) = old_store.rows()
    atoms = old_store.atoms(row)
    assert atoms.info["scene"]["name"] == "crescent"
    assert atoms.get_potential_energy() == pytest.approx(row.energy_total, rel=1e-12)
    split = atoms.calc.get_energy_split(atoms)
    assert split["bending"] == pytest.approx(row.E_bending, rel=1e-12)


def test_a_new_record_wins_over_the_old_layout():
    """Control: a row that carries ``data["scene"]`` is read from it, not from the
    measurements an old row would use."""

    class Row(dict):
        def __init__(self, data, kvp):
            super().__init__(kvp)
            self.data = data

    new = Row({"scene": {"name": "ridge", "module": None, "parameters": {"angle": 1.0}},
               "measurements": {"scene": {"angle": 2.0}}, "search": [{"x": 1}]}, {})
    assert row_scene(new) == {"name": "ridge", "module": None, "parameters": {"angle": 1.0}}
    assert row_search(new) == [{"x": 1}]
    with pytest.raises(KeyError):
        row_scene(Row({}, {}))  # neither layout: not silently a crescent
