"""Pinned: the published numbers of the standard scene, and cross-checks too slow for CI.

The golden values below are the standard crescent (side 60, h = 0.102 a, S = 30 a,
A = 1) relaxed from its cone start with Newton to fmax 1e-9 and measured with
``analyze``'s defaults, as produced by commit GOLDEN_COMMIT (`ase-sheet crescent` and
`ase-sheet analyze`, docs/results/standard_crescent.md).  Tolerances: neighbouring minima of
this scene differ by ~1 % in energy and by lattice spacings in tip position; so the
energy is held to 1e-9 (relative) and every measurement to 1e-6, which a change of
minimum, of the measurement or of the scene breaks.  The measurements are taken after
a further Newton relaxation to fmax 1e-11: at fmax 1e-9 they still depend on the path
at ~1e-6 (2026-12-17: a fresh venv's numpy 2.4.6 / SciPy 1.17.1 took 979 Newton steps
instead of 983 and stopped at fmax 3.3e-10 with the width 1.0e-6 above its pinned
value, at the code of 6c78417 as at f2f297e's); one more step (fmax 2e-13) brought
the width to 3.9e-8 of it.  A change that moves them is a bug until explained.
Since b1920ce the fixture relaxes the scene the way the main job (`ase-sheet
crescent`) does, from its coarser level (docs/benchmarks/cold_start.md): the same state as the
cone start's (energy to 3.4e-15, nodes to 1.6e-6 a at fmax 1e-9), so the same pinned
values.
"""

import numpy as np
import pytest
from conftest import SMALL

from ase_sheet.relaxation import relax
from ase_sheet.scenes import CrescentScene, crescent
from ase_sheet.scenes.crescent import analyze
from ase_sheet.scenes.multilevel import multilevel_start

GOLDEN_COMMIT = "f2f297e"  # 2026-12-15; docs/results/standard_crescent.md
GOLDEN = {
    "energy": 7.458138870572024e-03,  # k a^2
    "beta": 2.7421211972373416,  # rad
    "width": 5.882527029538183,  # a
    "Rc_rows_2_4": 5.518276750765704,  # a
    "top3_share": 0.6089826054615832,
}

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def standard():
    # side 60, h = 0.102, S = 30, A = 1, as the main job relaxes it
    atoms, coarse = multilevel_start(CrescentScene.create(), 2)
    assert [c["nodes"] for c in coarse] == [2791, 3937] and all(c["ok"] for c in coarse)
    result = relax(atoms, fmax=1e-9, log=None, prelude=None)
    assert result.converged
    # measured where they no longer depend on the path (see the module docstring)
    relax(atoms, fmax=1e-11, log=None, prelude=None)
    return atoms, result, analyze(atoms)


def test_the_standard_scene_reproduces_its_published_numbers(standard):
    atoms, result, m = standard
    assert result.converged and m["flags"]["converged"] and m["flags"]["sharp_tip"]
    got = {
        "energy": result.energy,
        "beta": m["beta"]["beta"],
        "width": m["width"]["width"],
        "Rc_rows_2_4": m["crescent_radius"]["rows 2-4"],
        "top3_share": m["stretching"]["top3_share"],
    }
    assert got["energy"] == pytest.approx(GOLDEN["energy"], rel=1e-9)
    for key in ("beta", "width", "Rc_rows_2_4", "top3_share"):
        assert got[key] == pytest.approx(GOLDEN[key], rel=1e-6), key


#: The standard scene on a graded sheet (issue 14; docs/results/graded_crescent.md): the tip disc
#: r = 14 a about x = 0.73 S at a/2, relaxed from the standard state (prolonged) to fmax
#: 1e-9 and on to 1e-11, R_c on rows of a/2; produced by commit GRADED_COMMIT.
GRADED_COMMIT = "4c9fd51"  # 2026-12-17
GRADED = {
    "energy": 7.465232833181618e-03,
    "beta": 2.741883755321798,
    "width": 5.563776443536415,
    "Rc_rows_2_4": 5.330427152416941,
    "top3_share": 0.6124999810352246,  # by area
    "nodes": 13171,
}


def test_the_graded_standard_scene_reproduces_its_published_numbers(standard):
    atoms, _, _ = standard
    scene = CrescentScene.create(tip_radius=14.0)
    graded = scene.prolong(atoms)
    assert len(graded) == GRADED["nodes"]
    result = relax(graded, fmax=1e-9, log=None, prelude=None)
    assert result.converged
    relax(graded, fmax=1e-11, log=None, prelude=None)
    m = scene.measure(graded, row_spacing=0.5)
    assert m["flags"]["sharp_tip"] and m["flags"]["lattice_resolved"]
    assert graded.get_potential_energy() == pytest.approx(GRADED["energy"], rel=1e-9)
    got = {"beta": m["beta"]["beta"], "width": m["width"]["width"],
           "Rc_rows_2_4": m["crescent_radius"]["rows 2-4"],
           "top3_share": m["stretching"]["top3_share"]}
    for key, value in got.items():
        assert value == pytest.approx(GRADED[key], rel=1e-6), key


def test_the_energy_agrees_with_lammps():
    """The same energy written for LAMMPS (bond/dihedral harmonic + fix efield/lepton,
    benchmarks/bench_lammps.py) on the small scene's start and a perturbed state:
    energies to 1e-12 and forces to 1e-10 relative (round-off of two codes)."""
    import sys
    from pathlib import Path

    pytest.importorskip("lammps")
    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from bench_lammps import Lammps

    atoms = crescent(**SMALL)
    pin = atoms.constraints[0].pin
    lmp = Lammps(atoms, pin)
    rng = np.random.default_rng(1)
    for pos in (atoms.positions, atoms.positions + 0.05 * rng.standard_normal((len(atoms), 3))):
        probe = atoms.copy()
        probe.calc = type(atoms.calc).from_parameters(atoms.calc.parameters)
        probe.positions = pos
        lmp.set_positions(pos)
        e_l, f_l = lmp.evaluate()
        f_o = probe.get_forces(apply_constraint=False).copy()
        f_o[pin, 0] = 0.0  # LAMMPS holds the pin's x by setforce
        assert e_l == pytest.approx(probe.get_potential_energy(), rel=1e-12)
        np.testing.assert_allclose(f_l, f_o, atol=1e-10 * np.abs(f_o).max())

