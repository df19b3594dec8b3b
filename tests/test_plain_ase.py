"""Every frame and row the package writes reads in ASE without ase_sheet installed:
positions, energies, forces and info, in a venv of its own (ase alone), while
ase_sheet's readers still restore the MirrorSymmetry."""

import json
import os
import subprocess
import venv

import ase
import numpy as np
import pytest

READ = """
import json, sys
import ase.io
from ase.db import connect
out = {}
for path in sys.argv[1:]:
    if path.endswith(".db"):
        rows = list(connect(path).select())
        frames = [r.toatoms(add_additional_information=True) for r in rows]
    else:
        frames = ase.io.read(path, ":")
    out[path] = [{"n": len(a), "sheet": "ase_sheet" in {**a.info, **a.info.get("data", {})},
                  "energy": a.get_potential_energy() if a.calc else None,
                  "fmax": float(abs(a.get_forces()).max()) if a.calc else None}
                 for a in frames]
try:
    import ase_sheet  # noqa: F401
    out["ase_sheet"] = True
except ImportError:
    out["ase_sheet"] = False
print(json.dumps(out))
"""


@pytest.fixture(scope="module")
def plain_python(tmp_path_factory):
    """A venv with ASE (this version) and nothing of ours."""
    where = tmp_path_factory.mktemp("plain")
    venv.create(where, with_pip=True)
    py = where / "bin" / "python"
    subprocess.run([str(py), "-m", "pip", "install", "-q", f"ase=={ase.__version__}"],
                   check=True, capture_output=True)
    return py


def _plain(python, files, where):
    """READ in the plain venv, from a folder with nothing of ours in it (a checkout's
    egg-info in the working folder would offer our ASE plugin)."""
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV")}
    return subprocess.run([str(python), "-c", READ, *map(str, files)], cwd=where, env=env,
                          capture_output=True, text=True)


def _written(tmp_path):
    """A relaxation's trajectory, its mode shapes and a store row, all of a
    mirror-symmetric crescent (MirrorSymmetry with a pin)."""
    from ase.db import connect

    from ase_sheet import crescent, relax
    from ase_sheet.analysis.mode_shapes import write_mode_shapes
    from ase_sheet.io import write_row
    from ase_sheet.modes import lowest_modes

    atoms = crescent(side=20, separation=10.0, amplitude=0.003)
    traj = tmp_path / "run.traj"
    assert relax(atoms, log=None, trajectory=str(traj)).converged
    modes = write_mode_shapes(tmp_path / "modes.traj", atoms, lowest_modes(atoms, k=2))
    db = tmp_path / "rows.db"
    write_row(connect(db), atoms)
    return atoms, [traj, modes, db]


@pytest.mark.slow  # a venv with ASE installed (~15 s): CI's slow tier
def test_plain_ase_reads_every_frame_the_package_writes(plain_python, tmp_path):
    from ase_sheet.analysis.state import load_state
    from ase_sheet.constraints import MirrorSymmetry

    atoms, files = _written(tmp_path)
    run = _plain(plain_python, files, tmp_path)
    assert run.returncode == 0, run.stderr
    got = json.loads(run.stdout)
    assert got["ase_sheet"] is False  # the venv really is without us
    for path in files:
        frames = got[str(path)]
        assert frames and all(f["n"] == len(atoms) and f["sheet"] for f in frames)
    for path in (files[0], files[2]):  # the relaxation's frames and the row carry results
        assert all(f["energy"] is not None and f["fmax"] is not None for f in got[str(path)])
    assert got[str(files[0])][-1]["energy"] == pytest.approx(
        atoms.get_potential_energy(), rel=1e-12)
    assert got[str(files[2])][0]["energy"] == pytest.approx(
        atoms.get_potential_energy(), rel=1e-12)
    back = load_state(files[0])  # and ase_sheet restores the symmetry
    assert isinstance(back.constraints[0], MirrorSymmetry)
    assert back.constraints[0].pin == atoms.constraints[0].pin
    assert np.abs(back.get_forces()).max() <= 1e-9


@pytest.mark.slow
def test_a_frame_with_the_constraint_itself_fails_in_plain_ase(plain_python, tmp_path):
    """Control: what the package wrote before, a frame whose constraints hold the
    MirrorSymmetry, is unreadable there (ASE's dict2constraint: ValueError)."""
    from ase.io.trajectory import Trajectory

    from ase_sheet import crescent

    atoms = crescent(side=12, separation=6.0, amplitude=0.003)
    atoms.get_potential_energy()
    path = tmp_path / "old.traj"
    with Trajectory(path, "w") as t:
        t.write(atoms)
    run = _plain(plain_python, [path], tmp_path)
    assert run.returncode != 0 and "ValueError" in run.stderr
