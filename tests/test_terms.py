"""The external-term contract: a user's term, written to the base class's docstring,
works in the calculator, reports its net force, and comes back from a .traj in a
fresh process without any registration call."""

import json
import subprocess
import sys
import textwrap

import numpy as np
import pytest

from ase_sheet import ExternalTerm, SheetCalculator, hexagonal_sheet
from ase_sheet.terms import term_from_dict

BODY_FORCE = textwrap.dedent('''
    import numpy as np
    from ase_sheet import ExternalTerm

    class BodyForce(ExternalTerm):
        """U = -f . sum_i r_i: the same force f (3,) on every node (gravity)."""

        def __init__(self, force):
            self.force = np.asarray(force, dtype=float)

        def energy_forces(self, pos_t, forces_t, node_energies):
            forces_t += self.force[:, None]
            e = -(self.force @ pos_t)
            if node_energies is not None:
                node_energies += e
            return float(e.sum())

        def hessian_blocks(self, positions, blocks):
            pass  # linear in positions

        def todict(self):
            return self.term_dict(force=self.force.tolist())
''')

READ_BACK = """
import json, sys
import ase.io
from ase_sheet.analysis.report import load_state
atoms = load_state(ase.io.read(sys.argv[1]))
print(json.dumps({"energy": atoms.get_potential_energy(),
                  "net": atoms.calc.get_term_forces(atoms).tolist(),
                  "term": type(atoms.calc.terms[0]).__name__}))
"""


@pytest.fixture
def user_module(tmp_path, monkeypatch):
    (tmp_path / "user_terms.py").write_text(BODY_FORCE)
    monkeypatch.syspath_prepend(str(tmp_path))
    import user_terms

    return user_terms, tmp_path


def test_a_user_term_reports_its_net_force_and_survives_a_fresh_process(user_module):
    from ase.io.trajectory import Trajectory

    mod, where = user_module
    atoms = hexagonal_sheet(4)
    f = np.array([0.0, 0.0, -1e-3])
    atoms.calc = SheetCalculator(thickness=0.1, potentials=[mod.BodyForce(f)])
    net = atoms.calc.get_term_forces(atoms)
    np.testing.assert_allclose(net[0], len(atoms) * f, rtol=1e-12)  # computed by the calculator
    e = atoms.get_potential_energy()
    assert e == pytest.approx(-(f @ atoms.positions.sum(axis=0)), abs=1e-15)
    atoms.positions[:, 2] += 0.5  # lifting the sheet against the force costs N f_z dz
    assert atoms.get_potential_energy() - e == pytest.approx(-len(atoms) * f[2] * 0.5)
    path = where / "t.traj"
    with Trajectory(path, "w") as traj:
        traj.write(atoms)
    env = {"PYTHONPATH": str(where)}
    import os

    out = subprocess.run([sys.executable, "-c", READ_BACK, str(path)], capture_output=True,
                         text=True, env={**os.environ, **env})
    assert out.returncode == 0, out.stderr
    got = json.loads(out.stdout)
    assert got["term"] == "BodyForce"
    assert got["energy"] == pytest.approx(atoms.get_potential_energy(), rel=1e-12)
    np.testing.assert_allclose(got["net"][0], len(atoms) * f, rtol=1e-12)


def test_the_contract_is_enforced_and_bad_descriptions_are_named():
    class Half(ExternalTerm):  # no hessian_blocks, no todict
        def energy_forces(self, pos_t, forces_t, node_energies):
            return 0.0

    with pytest.raises(TypeError, match="abstract"):
        Half()
    with pytest.raises(ValueError, match="cannot import its module 'no_such_module'"):
        term_from_dict({"name": "X", "module": "no_such_module", "kwargs": {}})
    with pytest.raises(ValueError, match="defined in a script"):
        term_from_dict({"name": "Gone", "module": "__main__", "kwargs": {}})
    with pytest.raises(ValueError, match="not an ase_sheet term"):
        term_from_dict({"name": "ndarray", "module": "numpy", "kwargs": {}})
    # what session 3 stored (no "module") still reads back
    old = {"name": "RepulsivePotential", "kwargs": {"center": [0, 0, 1], "amplitude": 1.0}}
    assert type(term_from_dict(old)).__name__ == "RepulsivePotential"
