import numpy as np
import pytest

from ase_sheet import RepulsivePotential, SheetCalculator, hexagonal_sheet


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


def random_state(atoms, rng, amplitude=0.15):
    """A non-flat, non-symmetric state: smooth bump plus random jitter."""
    p = atoms.positions
    p[:, 2] += 0.3 * np.sin(p[:, 0] / 2.0) * np.cos(p[:, 1] / 3.0)
    p += rng.normal(scale=amplitude, size=p.shape)
    atoms.positions = p
    return atoms


@pytest.fixture
def small_loaded(rng):
    """side-4 sheet in a random state with two potentials."""
    atoms = random_state(hexagonal_sheet(4), rng)
    pots = [
        RepulsivePotential((0.5, 0.3, 0.9), 0.7, xi=1.0),
        RepulsivePotential((-1.2, 0.4, -0.8), 0.4, xi=1.3),
    ]
    atoms.calc = SheetCalculator(k=1.3, J=0.4, potentials=pots)
    return atoms


@pytest.fixture(scope="session")
def small_crescent_run(tmp_path_factory):
    """``ase-sheet crescent`` on the small scene (side 20, S = 10, A = 0.1), once per
    session: (trajectory path, exit code, printed text)."""
    import contextlib
    import io

    from ase_sheet.cli import main

    out = tmp_path_factory.mktemp("cres") / "c.traj"
    args = ["crescent", "--side", "20", "--separation", "10", "--amplitude", "0.1"]
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main([*args, "-o", str(out), "--quiet"])
    return out, code, buf.getvalue()
