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
