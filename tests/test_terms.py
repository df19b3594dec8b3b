"""The external-term contract: a user's term, written to the base class's docstring,
works in the calculator, reports its net force, and comes back from a .traj in a
fresh process once the user names its module (a file alone never imports it)."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from ase_sheet import ExternalTerm, SheetCalculator, hexagonal_sheet
from ase_sheet.terms import term_from_dict
from ase_sheet.trust import allow_modules

USER_TERM = textwrap.dedent('''
    import numpy as np
    from ase_sheet import ExternalTerm

    class Tether(ExternalTerm):
        """U = c/2 sum_i z_i^2: every node tied to z = 0 by a soft spring c."""

        def __init__(self, c):
            self.c = float(c)

        def energy_forces(self, pos_t, forces_t, node_energies):
            forces_t[2] -= self.c * pos_t[2]
            e = 0.5 * self.c * pos_t[2] ** 2
            if node_energies is not None:
                node_energies += e
            return float(e.sum())

        def hessian_blocks(self, positions, blocks):
            blocks[:, 2, 2] += self.c

        def todict(self):
            return self.term_dict(c=self.c)
''')

READ_ROW = """
import json, sys
from ase.db import connect
from ase_sheet import SheetCalculator
from ase_sheet.io import read_row
row = connect(sys.argv[1]).get(id=1)
atoms = read_row(row)
atoms.calc = SheetCalculator.from_parameters(row.calculator_parameters)
print(json.dumps({"energy": atoms.get_potential_energy(),
                  "term": type(atoms.calc.terms[0]).__name__}))
"""

READ_BACK = """
import json, sys
import ase.io
from ase_sheet.analysis.state import load_state
atoms = load_state(ase.io.read(sys.argv[1]))
print(json.dumps({"energy": atoms.get_potential_energy(),
                  "net": atoms.calc.get_term_forces(atoms).tolist(),
                  "term": type(atoms.calc.terms[0]).__name__}))
"""


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "user_terms.py").write_text(USER_TERM)
    monkeypatch.syspath_prepend(str(tmp_path))
    import user_terms

    return user_terms, tmp_path


def _run_fresh(script: str, arg, where, trusted: bool = True):
    """Run ``script`` on ``arg`` in a new interpreter that can import the user's module
    and, if ``trusted``, is told to (ASE_SHEET_MODULES)."""
    import os

    env = {**os.environ, "PYTHONPATH": str(where)}
    env.pop("ASE_SHEET_MODULES", None)
    if trusted:
        env["ASE_SHEET_MODULES"] = "user_terms"
    return subprocess.run([sys.executable, "-c", script, str(arg)], capture_output=True,
                          text=True, env=env)


def _fresh(script: str, arg, where) -> dict:
    out = _run_fresh(script, arg, where)
    assert out.returncode == 0, out.stderr
    return json.loads(out.stdout)


@pytest.mark.slow  # three fresh interpreters (3.5 s): CI's slow tier
def test_a_user_term_reports_its_net_force_and_survives_a_fresh_process(user_module):
    from ase.db import connect
    from ase.io.trajectory import Trajectory

    from ase_sheet.io import write_row

    mod, where = user_module
    atoms = hexagonal_sheet(4)
    atoms.positions[:, 2] = 0.2 * np.cos(atoms.positions[:, 0])
    c = 0.3
    atoms.calc = SheetCalculator(thickness=0.1, potentials=[mod.Tether(c)])
    z = atoms.positions[:, 2]
    net = atoms.calc.get_term_forces(atoms)  # computed by the calculator
    np.testing.assert_allclose(net[0], [0.0, 0.0, -c * z.sum()], atol=1e-14)
    split = atoms.calc.get_energy_split(atoms)
    assert split["potential"] == pytest.approx(0.5 * c * (z**2).sum(), rel=1e-13)
    path = where / "t.traj"
    with Trajectory(path, "w") as traj:
        traj.write(atoms)
    db = where / "t.db"
    write_row(connect(db), atoms)
    for script, source in ((READ_BACK, path), (READ_ROW, db)):
        got = _fresh(script, source, where)
        assert got["term"] == "Tether"
        assert got["energy"] == pytest.approx(atoms.get_potential_energy(), rel=1e-12)
        if script is READ_BACK:
            assert np.allclose(got["net"][0], net[0], atol=1e-14)
    # the control: the same file, the module importable but not named, is refused
    out = _run_fresh(READ_BACK, path, where, trusted=False)
    assert out.returncode != 0 and "'user_terms', which is not imported" in out.stderr


def test_the_contract_is_enforced_and_bad_descriptions_are_named(monkeypatch):
    from ase_sheet import trust

    monkeypatch.setattr(trust, "_ALLOWED", set())
    class Half(ExternalTerm):  # no hessian_blocks, no todict
        def energy_forces(self, pos_t, forces_t, node_energies):
            return 0.0

    with pytest.raises(TypeError, match="abstract"):
        Half()
    with pytest.raises(ValueError, match="'no_such_module', which is not imported"):
        term_from_dict({"name": "X", "module": "no_such_module", "kwargs": {}})
    allow_modules("no_such_module")  # trusted, and then it is looked for
    with pytest.raises(ValueError, match="cannot import its module 'no_such_module'"):
        term_from_dict({"name": "X", "module": "no_such_module", "kwargs": {}})
    with pytest.raises(ValueError, match="defined in a script"):
        term_from_dict({"name": "Gone", "module": "__main__", "kwargs": {}})
    with pytest.raises(ValueError, match="not an ase_sheet term"):
        term_from_dict({"name": "ndarray", "module": "numpy", "kwargs": {}})
    # what was stored before terms named their module still reads back
    old = {"name": "RepulsivePotential", "kwargs": {"center": [0, 0, 1], "amplitude": 1.0}}
    assert type(term_from_dict(old)).__name__ == "RepulsivePotential"


def _shipped():
    from ase_sheet import (
        BodyForce,
        DeadPressure,
        LineSupport,
        PlaneWall,
        PointForce,
        RingSupport,
        SphereIndenter,
    )

    return {
        "PlaneWall": PlaneWall((0.0, 0.0, 0.0), (0.2, 0.1, 1.0), stiffness=3.0),
        "SphereIndenter": SphereIndenter((0.5, 0.3, -1.0), 2.0, stiffness=2.0),
        "RingSupport": RingSupport((0.2, -0.1, -0.3), 2.5, tube=0.6, stiffness=4.0),
        "RingSupport weighted": RingSupport((0.2, -0.1, -0.3), 2.5, tube=0.6, stiffness=4.0,
                                            weights=np.linspace(0.25, 1.0, 61)),
        "BodyForce": BodyForce((0.01, -0.02, -0.03)),
        "PointForce": PointForce([3, 17, 17], (0.02, 0.0, -0.05)),  # node 17 twice
        "LineSupport": LineSupport((0.3, -0.2, -0.2), (1.0, 0.4, 0.1), tube=0.6, stiffness=4.0),
        "DeadPressure": DeadPressure((0.01, -0.02, -0.03), np.linspace(0.2, 1.0, 61)),
    }


@pytest.mark.parametrize("name", list(_shipped()))
def test_shipped_terms_against_finite_differences(name):
    """Forces against central differences of the energy and the Hessian blocks against
    differences of the forces, on a rough sheet that the term touches at some nodes
    only; and the term survives todict/term_from_dict."""
    term = _shipped()[name]
    rng = np.random.default_rng(7)
    atoms = hexagonal_sheet(4)
    atoms.positions[:, 2] = 0.4 * rng.standard_normal(len(atoms))
    atoms.positions[:, :2] += 0.1 * rng.standard_normal((len(atoms), 2))
    atoms.calc = SheetCalculator(k=0.0, J=0.0, potentials=[term])  # the term alone
    e0 = atoms.get_potential_energy()
    f = atoms.get_forces()
    assert e0 != 0.0 and np.abs(f).max() > 0  # it acts on this state
    if name not in ("BodyForce", "DeadPressure"):
        parts = atoms.calc.get_node_energies(atoms)["potential"]
        assert 0 < np.count_nonzero(parts) < len(atoms)  # touching some nodes only
    h = 1e-6
    pos = atoms.positions.copy()
    fd = np.zeros_like(pos)
    hess_fd = np.zeros((len(atoms), 3, 3))
    for c in range(3):
        for sign in (1, -1):
            moved = pos.copy()
            moved[:, c] += sign * h  # one-body: every node at once
            atoms.positions = moved
            fd[:, c] -= sign * atoms.calc.get_node_energies(atoms)["potential"] / (2 * h)
            hess_fd[:, :, c] -= sign * atoms.get_forces() / (2 * h)
    atoms.positions = pos
    scale = max(np.abs(f).max(), 1e-12)
    np.testing.assert_allclose(f, fd, atol=1e-6 * scale)
    H = atoms.calc.get_hessian(atoms).toarray()
    blocks = np.array([H[3 * i:3 * i + 3, 3 * i:3 * i + 3] for i in range(len(atoms))])
    np.testing.assert_allclose(blocks, hess_fd, atol=1e-5 * max(np.abs(hess_fd).max(), 1))
    off = H.copy()
    for i in range(len(atoms)):
        off[3 * i:3 * i + 3, 3 * i:3 * i + 3] = 0.0
    assert np.abs(off).max() == 0.0  # one-body terms couple no nodes
    net = atoms.calc.get_term_forces(atoms)[0]
    np.testing.assert_allclose(net, f.sum(axis=0), atol=1e-12 * max(np.abs(net).max(), 1))
    again = term_from_dict(term.todict())
    assert type(again) is type(term) and again.todict() == term.todict()


def test_sphere_indenter_under_displacement_control_reports_its_force():
    """A clamped disc pressed by a sphere moved down in steps: the force it reports
    grows with the depth, and the sheet's reaction balances it."""
    from ase.constraints import FixAtoms

    from ase_sheet import SphereIndenter
    from ase_sheet.relaxation import relax
    from examples.indenter import disc

    atoms = disc(8.0)
    r = np.linalg.norm(atoms.positions[:, :2], axis=1)
    atoms.set_constraint(FixAtoms(mask=r > 7.0))
    forces = []
    for depth in (0.2, 0.4, 0.6):
        ball = SphereIndenter((0.0, 0.0, 2.0 - depth), 2.0, stiffness=50.0)
        if atoms.calc is None:
            atoms.calc = SheetCalculator(thickness=0.3, potentials=[ball])
        else:
            atoms.calc.set(potentials=[ball])
        res = relax(atoms, fmax=1e-8, net_tol=np.inf, prelude=None, log=None)
        assert res.converged
        fz = atoms.calc.get_term_forces(atoms)[0, 2]
        forces.append(-fz)  # the sheet pushes the indenter up
        # what the indenter pushes, the clamp holds: the free nodes' residual forces
        # (each below fmax) bound the difference
        clamp = atoms.get_forces(apply_constraint=False)[r > 7.0].sum(axis=0)
        assert clamp[2] == pytest.approx(fz, abs=(r <= 7.0).sum() * 1e-8)
    assert 0 < forces[0] < forces[1] < forces[2]


def test_a_node_coupling_term_adds_its_cross_blocks_to_the_hessian():
    """PairSpring couples the two nodes of each pair: the whole Hessian (diagonal and
    cross blocks) against central differences of the forces, node by node.  Negative
    control: the same term without its ``hessian_couplings`` (the one-body contract
    only) misses the cross blocks by their full size."""
    from ase_sheet import PairSpring

    rng = np.random.default_rng(3)
    atoms = hexagonal_sheet(3)
    atoms.positions += 0.2 * rng.standard_normal(atoms.positions.shape)
    pairs = [(0, 7), (3, 12), (7, 18)]  # node 7 in two springs
    term = PairSpring(pairs, rest=[1.5, 2.0, 0.5], stiffness=2.0)
    atoms.calc = SheetCalculator(k=0.0, J=0.0, potentials=[term])
    f = atoms.get_forces()
    assert np.abs(f).max() > 0.1
    np.testing.assert_allclose(atoms.calc.get_term_forces(atoms)[0], 0.0, atol=1e-12)  # internal
    h, pos = 1e-6, atoms.positions.copy()
    n = len(atoms)
    H_fd = np.zeros((3 * n, 3 * n))
    E_fd = np.zeros((n, 3))
    for i in sorted({p for pair in pairs for p in pair}):
        for c in range(3):
            out = []
            for sign in (1, -1):
                moved = pos.copy()
                moved[i, c] += sign * h
                atoms.positions = moved
                out.append((atoms.get_potential_energy(), atoms.get_forces().ravel()))
            E_fd[i, c] = -(out[0][0] - out[1][0]) / (2 * h)
            H_fd[:, 3 * i + c] = -(out[0][1] - out[1][1]) / (2 * h)
    atoms.positions = pos
    np.testing.assert_allclose(f, E_fd, atol=1e-7)
    H = atoms.calc.get_hessian(atoms).toarray()
    np.testing.assert_allclose(H, H_fd, atol=1e-6)
    cross = abs(H[0:3, 21:24]).max()  # nodes 0 and 7
    assert cross > 0.5
    one_body = PairSpring(pairs, rest=[1.5, 2.0, 0.5], stiffness=2.0)
    one_body.hessian_couplings = lambda positions: None
    atoms.calc = SheetCalculator(k=0.0, J=0.0, potentials=[one_body])
    H1 = atoms.calc.get_hessian(atoms).toarray()
    diag = np.kron(np.eye(n), np.ones((3, 3))).astype(bool)
    np.testing.assert_allclose(H1[diag], H_fd[diag], atol=1e-6)  # the node blocks agree
    assert abs(H1 - H_fd).max() == pytest.approx(abs(H_fd[~diag]).max(), abs=1e-6)
    again = term_from_dict(term.todict())
    assert type(again) is PairSpring and again.todict() == term.todict()


def test_the_ring_support_does_not_act_on_its_axis():
    """A node on the ring's axis is R from the circle, not at it: a sheet's centre node
    just below the ring's plane feels nothing (it was pushed away as if it touched the
    rim, which held the centre of a sheet on a ring).  Positive control: a node on
    the rim at the same height is pushed."""
    from ase_sheet import RingSupport

    ring = RingSupport((0.0, 0.0, 0.0), 5.0, tube=0.5, stiffness=10.0)
    pos_t = np.array([[0.0, 5.0], [0.0, 0.0], [-0.3, -0.3]])  # the axis, the rim
    forces_t = np.zeros_like(pos_t)
    e = np.zeros(2)
    ring.energy_forces(pos_t, forces_t, e)
    assert e[0] == 0.0 and np.all(forces_t[:, 0] == 0.0)
    assert e[1] == pytest.approx(0.5 * 10.0 * 0.2**2) and forces_t[2, 1] < 0


def test_a_dead_pressure_carries_the_rest_area_and_ignores_the_shape():
    """DeadPressure.on a flat disc: the nodes' areas sum to the sheet's (its unit
    triangles' sqrt3/4 each) and the force on the sheet
    is traction times that area, flat or bent (a follower load would turn with the
    sheet).  A sheet of another size is refused."""
    from ase_sheet import DeadPressure, Topology, meshes

    atoms = meshes.disc(8.0)
    load = DeadPressure.on(atoms, (0.0, 0.0, -2.0))
    topo = Topology.from_atoms(atoms)
    p, t = atoms.positions, topo.triangles
    area = 0.5 * np.linalg.norm(np.cross(p[t[:, 1]] - p[t[:, 0]], p[t[:, 2]] - p[t[:, 0]]),
                                axis=1).sum()
    assert load.areas.sum() == pytest.approx(area, rel=1e-12)
    assert area == pytest.approx(len(t) * np.sqrt(3.0) / 4.0, rel=1e-12)  # unit triangles
    np.testing.assert_allclose(load.force, load.areas[:, None] * [0.0, 0.0, -2.0])  # per node
    atoms.calc = SheetCalculator(k=0.0, J=0.0, potentials=[load])
    bent = atoms.copy()
    bent.positions[:, 2] = 0.1 * bent.positions[:, 0] ** 2
    bent.calc = SheetCalculator(k=0.0, J=0.0, potentials=[load])
    for a in (atoms, bent):
        np.testing.assert_allclose(a.calc.get_term_forces(a)[0], (0, 0, -2.0 * area),
                                   rtol=1e-12)
    small = hexagonal_sheet(3)
    small.calc = SheetCalculator(J=1.0, potentials=[load])
    with pytest.raises(ValueError, match="areas for"):
        small.get_potential_energy()


def test_a_weighted_ring_acts_per_node_weight():
    """RingSupport(weights=w): each node's energy, force and contact force are w_i
    times the unweighted term's (a graded sheet's per-area contact); a sheet of another
    size is refused."""
    from ase_sheet import RingSupport

    pos_t = np.array([[5.0, 5.1, 0.0], [0.0, 0.0, 0.0], [-0.3, -0.2, 0.0]])
    w = np.array([0.25, 0.5, 1.0])
    plain = RingSupport((0.0, 0.0, 0.0), 5.0, tube=0.5, stiffness=10.0)
    weighted = RingSupport((0.0, 0.0, 0.0), 5.0, tube=0.5, stiffness=10.0, weights=w)
    out = []
    for term in (plain, weighted):
        f, e = np.zeros_like(pos_t), np.zeros(3)
        total = term.energy_forces(pos_t, f, e)
        out.append((total, f, e, term.contact_forces(pos_t.T)))
    assert out[0][2][:2].min() > 0  # both rim nodes touch
    assert np.allclose(out[1][2], w * out[0][2], rtol=1e-14)
    assert np.allclose(out[1][1], w * out[0][1], rtol=1e-14)
    assert np.allclose(out[1][3], w * out[0][3], rtol=1e-14)
    assert out[1][0] == pytest.approx((w * out[0][2]).sum(), rel=1e-14)
    with pytest.raises(ValueError, match="3 weights; the sheet has 4"):
        weighted.check_nodes(4)


def test_a_contact_of_ones_own_derives_from_the_public_base():
    """A contact used to have to subclass the private _Penalty; a floor written on
    ContactPenalty (the gap alone) is PlaneWall's energy, forces and Hessian."""
    import numpy as np

    from ase_sheet import ContactPenalty, PlaneWall, SheetCalculator, hexagonal_sheet

    class Floor(ContactPenalty):
        def gap(self, pos):
            return -pos[:, 2], np.broadcast_to([0.0, 0.0, -1.0], pos.shape)

        def todict(self):
            return self.term_dict(stiffness=self.stiffness)

    results = []
    for term in (Floor(7.0), PlaneWall((0, 0, 0), (0, 0, 1), stiffness=7.0)):
        atoms = hexagonal_sheet(4)
        atoms.positions[:, 2] = 0.1 * np.sin(atoms.positions[:, 0])
        atoms.calc = SheetCalculator(thickness=0.1, potentials=[term])
        results.append((atoms.get_potential_energy(), atoms.get_forces(),
                        atoms.calc.get_hessian(atoms).toarray()))
    (e1, f1, h1), (e2, f2, h2) = results
    assert e1 == e2 > 0 and np.array_equal(f1, f2) and np.array_equal(h1, h2)
