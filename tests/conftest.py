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


#: The shared small scene: side 20, S = 10 a, A = 0.003 (h = 0.102): a crescent with a
#: sharp tip 3.4 a from the nearest centre, 3.9 a wide, relaxed in ~1.5 s; every
#: analysis default applies to it.
SMALL = dict(side=20, separation=10.0, amplitude=0.003)
SMALL_ARGS = ["--side", "20", "--separation", "10", "--amplitude", "0.003"]


@pytest.fixture(scope="package")
def small_crescent_run(tmp_path_factory):
    """``ase-sheet crescent`` on the small scene, once per test run: (trajectory path,
    exit code, printed text).  Its last frame is the test run's one cold relaxation of
    the small scene: :func:`small_relaxed` reads it back."""
    import contextlib
    import io

    from ase_sheet.cli import main

    out = tmp_path_factory.mktemp("cres") / "c.traj"
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        code = main(["crescent", *SMALL_ARGS, "-o", str(out), "--quiet"])
    return out, code, buf.getvalue()


@pytest.fixture(scope="package")
def _small_relaxed_state(small_crescent_run):
    out, code, _ = small_crescent_run
    assert code == 0
    import json

    from ase_sheet.analysis.state import load_state

    return load_state(out), json.loads(out.with_suffix(".json").read_text())["relaxation"]


@pytest.fixture
def small_relaxed(_small_relaxed_state):
    """A fresh copy of the relaxed small scene with a live calculator, and its
    relaxation summary (a dict of :class:`~ase_sheet.relaxation.RelaxResult`)."""
    from ase_sheet.analysis.state import load_state

    atoms, record = _small_relaxed_state
    return load_state(atoms), dict(record)
