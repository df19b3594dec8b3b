"""The crescent scene (paper Sec. III) and the relaxation methods on small versions."""

import json
import subprocess
import sys
import warnings

import numpy as np
import pytest
from conftest import SMALL

from ase_sheet.relaxation import ConvergenceWarning, relax
from ase_sheet.scenes import crescent
from ase_sheet.scenes.crescent import PUSH, check_crescent, scaled_amplitude

#: Two relaxed states are the same minimum when their energies agree to this (relative)
#: and no node differs by more than SAME_POSITION a.  Two starts of the small scene
#: agree to ~1e-14 in energy and ~1e-6 a in positions (fmax 1e-9 over the softest
#: mode); the neighbours these must reject differ by ~1 % in energy (other crescent
#: positions on the lattice) or by O(1) a at an equal energy (the mirror-image crescent).
SAME_ENERGY = 1e-10
SAME_POSITION = 1e-5


def same_state(a, b) -> tuple[bool, float, float]:
    """(same, relative energy difference, largest node distance) of two states."""
    ea, eb = a.get_potential_energy(), b.get_potential_energy()
    de = abs(ea - eb) / abs(ea)
    dx = float(np.abs(a.positions - b.positions).max())
    return de <= SAME_ENERGY and dx <= SAME_POSITION, de, dx


def mirror_image(atoms):
    """The state mapped by (x, y, z) -> (-x, y, -z), which leaves the forcing (and so
    the energy) unchanged: a crescent pointing the other way."""
    from ase_sheet.analysis.state import load_state
    from ase_sheet.scenes.crescent.measure import x_mirror_nodes

    img = load_state(atoms)
    img.positions = atoms.positions[x_mirror_nodes(atoms)] * [-1.0, 1.0, -1.0]
    return img


@pytest.mark.parametrize("side,sep", [(20, 10.0), (60, 30.0)])
def test_initial_state_pushes_every_force_the_intended_way(side, sep):
    atoms = crescent(side=side, separation=sep)
    fz = atoms.calc.get_term_forces(atoms)[:, 2]
    assert np.all(np.sign(fz) == PUSH), fz
    check = check_crescent(atoms)
    assert check.forces_ok and check.found  # the cone start breaks the C2 symmetry
    assert atoms.constraints[0].pin is not None


def test_scene_geometry_and_scaling_rules():
    atoms = crescent(side=20, separation=10.0, amplitude=0.2)
    terms = atoms.calc.terms
    centres = np.array([t.center for t in terms])
    y = 20 * np.sqrt(3) / 4
    np.testing.assert_allclose(
        centres, [(10, y, 0), (10, 0, 0), (10, -y, 0), (-10, y, 0), (-10, 0, 0), (-10, -y, 0)]
    )
    assert [t.amplitude for t in terms] == [0.2, 0.4, 0.2, 0.2, 0.4, 0.2]
    assert scaled_amplitude(0.204, 30.0) == pytest.approx(4 * scaled_amplitude(0.102, 30.0))
    assert scaled_amplitude(0.102, 60.0) == pytest.approx(0.5 * scaled_amplitude(0.102, 30.0))
    info = atoms.info["crescent"]
    assert info["J"] == pytest.approx(0.102**2 / 8)
    with pytest.raises(ValueError, match="separation"):
        crescent(side=20, separation=25.0)
    with pytest.raises(ValueError, match="amplitude"):
        crescent(side=20, separation=10.0, amplitude=-1.0)


def test_newton_relaxes_small_scene_to_1e_9(small_relaxed):
    atoms, r = small_relaxed
    assert r["converged"] and r["fmax_ok"] and r["net_ok"] and r["status"] == "converged"
    assert r["fmax"] <= 1e-9
    assert np.abs(r["net_force"]).max() <= 1e-9
    assert np.abs(atoms.get_forces()).max() == pytest.approx(r["fmax"], rel=1e-6)
    assert atoms.constraints[0].max_asymmetry(atoms.positions) == 0.0
    check = check_crescent(atoms)
    assert check.found, check.message
    assert r["method"] == "lbfgs+newton"


def test_two_starts_reach_the_same_state(small_relaxed):
    atoms, _ = small_relaxed
    other = crescent(**SMALL, cone=dict(slope=0.08, dent=1.0))
    assert not np.allclose(other.positions, crescent(**SMALL).positions)
    r2 = relax(other, fmax=1e-9, log=None)
    assert r2.converged
    same, de, dx = same_state(atoms, other)
    assert same, (de, dx)
    np.testing.assert_allclose(
        other.calc.get_term_forces(other), atoms.calc.get_term_forces(atoms), rtol=1e-6, atol=1e-9
    )


def test_same_state_tells_neighbouring_minima_apart(small_relaxed):
    """The criterion of the test above rejects (a) the mirror-image crescent, a minimum
    of exactly the same energy, and (b) the minimum of a scene whose A is 1 % larger
    (energies ~0.3 % apart, well inside the 1 % an energy-only check allowed)."""
    atoms, _ = small_relaxed
    img = mirror_image(atoms)
    # the image is a minimum too (the forcing is invariant), at the same energy
    assert np.abs(img.get_forces()).max() <= 1e-8
    assert img.get_potential_energy() == pytest.approx(atoms.get_potential_energy(), rel=1e-12)
    same, de, dx = same_state(atoms, img)
    assert not same and dx > 0.1
    near = crescent(**{**SMALL, "amplitude": 1.01 * SMALL["amplitude"]})
    near.positions = atoms.positions
    assert relax(near, fmax=1e-9, log=None).converged
    same, de, dx = same_state(atoms, near)
    assert not same and 1e-4 < de < 1e-2, de


def test_symmetric_start_is_detected_and_reported():
    atoms = crescent(**SMALL, start="dents")
    check = check_crescent(atoms)
    assert not check.found and check.forces_ok
    assert check.asymmetry < 1e-12
    assert "no crescent" in check.message


def test_escaped_sheet_is_detected():
    atoms = crescent(**SMALL)
    atoms.positions = atoms.positions + [0.0, 0.0, 10.0]  # above every centre
    check = check_crescent(atoms)
    assert not check.forces_ok and not check.found
    assert "1, 3, 5" in check.message.replace("[", "").replace("]", "")


def test_non_convergence_is_a_status_and_a_warning():
    atoms = crescent(**SMALL)
    with pytest.warns(ConvergenceWarning, match="did not converge"):
        r = relax(atoms, method="lbfgs", fmax=1e-9, steps=5, log=None)
    assert not r.converged and not r.fmax_ok
    assert "step limit" in r.message


def test_relax_holds_blas_to_its_threads_while_it_runs(monkeypatch):
    from threadpoolctl import threadpool_info, threadpool_limits

    import ase_sheet.relaxation.run as rel

    seen = []
    run = rel.run_stage

    def spy(opt, fmax, steps):
        seen.append({p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"})
        return run(opt, fmax, steps)

    monkeypatch.setattr(rel, "run_stage", spy)
    with threadpool_limits(limits=2, user_api="blas"):
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            relax(crescent(**SMALL), method="lbfgs", steps=3, log=None)
            relax(crescent(**SMALL), method="lbfgs", steps=3, log=None, blas_threads=None)
        after = {p["num_threads"] for p in threadpool_info() if p["user_api"] == "blas"}
    assert seen == [{1}, {2}] and after == {2}
    with pytest.raises(ValueError, match="blas_threads"):
        relax(crescent(**SMALL), blas_threads=0)


def test_fmax_alone_is_not_convergence(small_relaxed):
    """CG stopped at fmax 1e-4: every node is below fmax, yet the potentials' net force
    is over 10x fmax and the energy over 1 % above the minimum (measured 9.0e-3 and
    167 %; at fmax 1e-5, 6 s instead of 1 s, 5.9e-4 and 8 %), with nodes 0.1 a or more
    from where they end (measured 2.6 a)."""
    ref, _ = small_relaxed
    atoms = crescent(**SMALL)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        r = relax(atoms, method="cg", fmax=1e-4, log=None)
    assert r.fmax_ok and r.fmax <= 1e-4
    assert not r.net_ok and not r.converged and r.status == "not converged"
    assert "do not balance" in r.message
    assert np.abs(r.net_force).max() > 10 * 1e-4
    e_min = ref.get_potential_energy()
    assert (r.energy - e_min) / e_min > 1e-2
    assert np.abs(atoms.positions - ref.positions).max() > 0.1


def test_newton_and_cg_agree_on_a_clamped_disc():
    from ase.constraints import FixAtoms

    from ase_sheet import RepulsivePotential, SheetCalculator
    from examples.indenter import disc  # a non-crescent scene

    def make():
        atoms = disc(6.0)
        r = np.linalg.norm(atoms.positions[:, :2], axis=1)
        atoms.set_constraint(FixAtoms(mask=r > 5.0))
        atoms.calc = SheetCalculator(
            thickness=0.5, potentials=[RepulsivePotential((0, 0, 1.5), 5.0)]
        )
        return atoms

    a, b = make(), make()
    ra = relax(a, fmax=1e-10, log=None, prelude=None)
    rb = relax(b, method="cg", fmax=1e-8, net_tol=np.inf, log=None)
    assert ra.converged and rb.fmax_ok
    assert rb.energy == pytest.approx(ra.energy, rel=1e-8)


@pytest.mark.slow
def test_cg_run_long_reaches_the_newton_state(small_relaxed):
    atoms, r = small_relaxed
    other = crescent(**SMALL)
    relax(other, method="lbfgs", fmax=1e-4, log=None)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        rc = relax(other, method="cg", fmax=1e-8, log=None)
    assert rc.energy == pytest.approx(r["energy"], rel=1e-6)


READ_BACK = """
import json, sys
import ase.io
from ase_sheet.analysis.state import load_state
atoms = ase.io.read(sys.argv[1])  # what ASE reads; load_state restores the symmetry
print(json.dumps({
    "constraint": type(load_state(sys.argv[1]).constraints[0]).__name__,
    "scene": atoms.info["crescent"],
    "has_energies": atoms.calc.results.get("energies") is not None,
    "energy": atoms.get_potential_energy(),
    # the constrained force: ASE alone sees the raw forces, the pin's reaction included
    "fmax": float(abs(load_state(sys.argv[1]).get_forces()).max()),
    "frames": len(ase.io.read(sys.argv[1], ":")),
}))
"""


def test_cli_writes_traj_and_json_readable_in_a_fresh_process(small_crescent_run):
    out, code, printed = small_crescent_run
    assert code == 0
    assert "status: converged" in printed and "beta = " in printed
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["relaxation"]["converged"] and summary["check"]["ok"]
    assert 0 < summary["measurements"]["beta"]["beta"] < np.pi
    got = json.loads(
        subprocess.run(
            [sys.executable, "-c", READ_BACK, str(out)], capture_output=True, text=True, check=True
        ).stdout
    )
    assert got["constraint"] == "MirrorSymmetry"
    assert got["has_energies"]
    for key in ("thickness", "separation", "amplitude", "k", "J", "side"):
        assert key in got["scene"]
    assert got["energy"] == pytest.approx(summary["relaxation"]["energy"], rel=1e-12)
    assert got["fmax"] <= 1e-9
    assert got["frames"] >= 2


def test_prolong_maps_a_coarse_sheet_onto_the_fine_lattice():
    from ase_sheet import hexagonal_sheet
    from ase_sheet.scenes.crescent import prolong

    coarse = hexagonal_sheet(5).positions
    fine = hexagonal_sheet(10).positions
    np.testing.assert_allclose(prolong(coarse, 5), fine * 1.0, atol=1e-12)  # flat: exact
    # a curved coarse state: fine nodes on coarse nodes copy them (doubled), the others
    # sit at the mean of an edge's ends
    bent = coarse.copy()
    bent[:, 2] = 0.1 * bent[:, 0] ** 2
    p = prolong(bent, 5)
    j = np.rint(fine[:, 1] / (np.sqrt(3) / 2)).astype(int)
    i = np.rint(fine[:, 0] - j / 2).astype(int)
    on_node = (i % 2 == 0) & (j % 2 == 0)  # fine node (i, j) = coarse node (i/2, j/2)
    assert on_node.sum() == len(coarse)
    np.testing.assert_allclose(np.sort(p[on_node, 2]), np.sort(2 * bent[:, 2]), atol=1e-12)
    with pytest.raises(ValueError, match="do not form a sheet"):
        prolong(coarse[:-1], 5)


def test_restrict_undoes_prolong_and_similar_scene_scales_the_scene():
    from ase_sheet.scenes.crescent import prolong, restrict, similar_scene

    rng = np.random.default_rng(3)
    coarse = rng.standard_normal((3 * 5 * 6 + 1, 3))
    np.testing.assert_array_equal(restrict(prolong(coarse, 5), 10), coarse)
    with pytest.raises(ValueError, match="even side"):
        restrict(prolong(coarse, 5)[:10], 9)
    atoms = crescent(**SMALL)
    fine = similar_scene(atoms, 2)
    a, b = atoms.info["crescent"], fine.info["crescent"]
    assert (b["side"], b["thickness"], b["separation"]) == (40, 2 * a["thickness"], 20.0)
    assert b["amplitude"] == pytest.approx(512 * a["amplitude"])
    # the same shape, every length doubled: back down, it is the original state
    np.testing.assert_allclose(restrict(fine.positions, 40), atoms.positions, atol=1e-12)
    back = similar_scene(fine, 0.5)
    assert back.info["crescent"]["amplitude"] == pytest.approx(a["amplitude"])
    with pytest.raises(ValueError, match="factor"):
        similar_scene(atoms, 3)


def test_span_keeps_the_outer_centres_where_they_are_on_a_larger_sheet():
    import math

    from ase_sheet.scenes.crescent import set_scene, similar_scene

    paper = crescent(side=20, thickness=0.102, separation=10.0, amplitude=0.1)
    assert "span" not in paper.info["crescent"]  # default: the paper's placement
    y20 = 20 * math.sqrt(3) / 4
    big = crescent(side=30, thickness=0.102, separation=10.0, amplitude=0.1, span=y20)
    def centres(atoms):
        return np.array([p["kwargs"]["center"] for p in atoms.calc.parameters.potentials])

    np.testing.assert_allclose(centres(big), centres(paper))  # same scene, larger sheet
    assert centres(crescent(side=30, separation=10.0, amplitude=0.1))[0, 1] > y20
    set_scene(big, amplitude=0.2)  # a continuation step keeps it
    assert big.info["crescent"]["span"] == y20
    np.testing.assert_allclose(centres(big), centres(paper))
    assert similar_scene(big, 2).info["crescent"]["span"] == 2 * y20
    with pytest.raises(ValueError, match="span"):
        crescent(side=20, separation=10.0, amplitude=0.1, span=20.0)


@pytest.mark.parametrize("converged", [True, False])
def test_the_tipless_warning_says_converged_only_when_it_is(converged):
    """It called every state "this converged state", even under a NOT converged status."""
    from ase_sheet.scenes.crescent import CrescentScene

    m = {"flags": {"crescent_found": True, "sharp_tip": False, "converged": converged},
         "beta": {"beta": 2.7, "tip_x": 20.0},
         "width": {"tip_curvature": -0.1, "tip_x": 20.0, "width": 6.0,
                   "fit_quality_max_b2_b3": 0.01, "tip_prominence": 1.2},
         "crescent_radius": {"rows 1-3": 5.0}, "stretching": {"top3_share": 0.6}}
    line = next(ln for ln in CrescentScene().describe(m) if "no sharp tip" in ln)
    assert ("this converged state is not a crescent" in line) is converged
    assert ("this state (not converged) is not a crescent" in line) is not converged
