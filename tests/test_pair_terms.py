"""Terms that couple nodes that are not neighbours on the sheet, and whose Hessian
pattern changes with the state: the seam self-contact needs.  Two stacked discs (one
sheet of two components) held apart by springs between facing nodes relax by Newton
with the exact Hessian; a contact between them that acts only in compression changes
the pattern as the discs touch, and the factorisation is analysed again exactly when a
Hessian has entries outside the last analysis's pattern (recycled when it has the same
or fewer)."""

import numpy as np
import pytest
from ase.constraints import FixAtoms

from ase_sheet import PairSpring, PointForce, SheetCalculator, meshes, relax, sheet_from_triangles
from ase_sheet import newton as newton_module
from ase_sheet.mesh.lattice import Topology
from ase_sheet.terms import node_block_triplets


class FacingContact(PairSpring):
    """A PairSpring that acts only in compression (closer than ``rest``): its Hessian
    holds just the pairs in touch, so it declares a changing pattern."""

    changing_pattern = True

    def _stretch(self, pos):
        d, L, x = super()._stretch(pos)
        return d, L, np.minimum(x, 0.0)

    def _blocks(self, positions):
        K = super()._blocks(positions)
        K[self._stretch(positions)[2] == 0.0] = 0.0
        return K

    def hessian_couplings(self, positions):
        on = self._stretch(positions)[2] < 0
        K = self._blocks(positions)[on]
        i, j = self._p[on, 0], self._p[on, 1]
        r1, c1, v1 = node_block_triplets(i, j, -K)
        r2, c2, v2 = node_block_triplets(j, i, -K)
        return np.concatenate([r1, r2]), np.concatenate([c1, c2]), np.concatenate([v1, v2])


def _stacked(radius=5.0, gap=1.0):
    lower = meshes.disc(radius)
    n = len(lower)
    tri = Topology.from_atoms(lower).triangles
    sheet = sheet_from_triangles(np.concatenate([lower.positions,
                                                 lower.positions + [0, 0, gap]]),
                                 np.concatenate([tri, tri + n]))
    rim = meshes.boundary_nodes(lower)
    sheet.set_constraint(FixAtoms(indices=np.concatenate([rim, rim + n])))
    centre = int(np.argmin(np.linalg.norm(lower.positions[:, :2], axis=1)))
    return sheet, n, centre


def test_two_stacked_discs_held_apart_by_springs_between_facing_nodes():
    sheet, n, c = _stacked()
    r = np.linalg.norm(sheet.positions[:n, :2], axis=1)
    inner = np.flatnonzero(r < 3.0)
    springs = PairSpring(np.stack([inner, inner + n], axis=1), rest=1.5, stiffness=0.02)
    sheet.calc = SheetCalculator(k=1.0, J=1.0, potentials=[springs])
    result = relax(sheet, log=None, fmax=1e-10)
    assert result.converged and result.verdict["kind"] == "minimum"
    z = sheet.positions[:, 2]
    assert z[c] < -0.1 and z[c + n] - 1.0 == pytest.approx(-z[c], rel=1e-8)  # mirror bulges
    # the coupling block between the two centres is the exact d2E/dr_c dr_c'
    H = sheet.calc.get_hessian(sheet)
    block = H[3 * c:3 * c + 3, 3 * (c + n):3 * (c + n) + 3].toarray()
    h, fd = 1e-6, np.zeros((3, 3))
    for k in range(3):
        for s in (1, -1):
            moved = sheet.copy()
            moved.calc = sheet.calc
            moved.positions[c + n, k] += s * h
            fd[:, k] -= s * moved.get_forces(apply_constraint=False)[c] / (2 * h)
    assert np.abs(block).max() > 1e-3 and np.abs(block - fd).max() < 1e-8


def test_a_contact_whose_pattern_changes_is_analysed_again_only_then(monkeypatch):
    sheet, n, c = _stacked(radius=6.0)
    contact = FacingContact(np.stack([np.arange(n), np.arange(n) + n], axis=1), rest=0.8,
                            stiffness=1.0)
    push = PointForce(c + n, (0, 0, -0.3))
    sheet.calc = SheetCalculator(k=1.0, J=1.0, potentials=[contact, push])
    result = relax(sheet, log=None, fmax=1e-10, prelude=None)
    touching = int((contact._stretch(sheet.positions)[2] < 0).sum())
    assert result.converged and result.verdict["kind"] == "minimum" and touching > 0
    from ase_sheet.analysis.reactions import reactions

    assert np.abs(sheet.calc.get_term_forces(sheet)[0]).max() < 1e-12  # internal
    held = reactions(sheet)["held"]  # the clamps: the lower one takes what the contact
    lower, upper = held[:n, 2].sum(), held[n:, 2].sum()  # passes down
    assert lower > 0.01 and lower + upper == pytest.approx(0.3, abs=1e-9)
    # the analyses, counted: a pattern outside the last one's is analysed again, the
    # same pattern or a part of it recycles the analysis (PARDISO's: SuperLU keeps no
    # analysis, every factorisation is its own)
    from ase_sheet.factorization import default_backend

    if default_backend() != "pardiso":
        return
    analyses = []
    real = newton_module.factorizer_for
    monkeypatch.setattr(newton_module, "factorizer_for",
                        lambda *a, **k: analyses.append(1) or real(*a, **k))
    start, _, _ = _stacked(radius=6.0)
    start.calc = SheetCalculator(k=1.0, J=1.0, potentials=[contact, push])
    opt = newton_module.SheetNewton(start, logfile=None)

    def refactor_at(positions):
        start.positions = positions
        opt._refactor(opt._reduce(start.calc.get_hessian(start)))
        return len(analyses)

    apart = start.positions.copy()
    assert refactor_at(apart) == 1  # no pair in touch: the sheets' own pattern
    assert refactor_at(sheet.positions.copy()) == 2  # pairs in touch: a new pattern
    assert refactor_at(sheet.positions.copy()) == 2  # the same pattern: recycled
    assert refactor_at(apart) == 2  # fewer entries: the analysis serves them


def test_a_term_is_held_to_its_declarations():
    """The controls: a contact whose pattern changes without saying so, and springs
    between nodes that share no bond without saying so, are refused at the Hessian."""
    from ase_sheet.terms import TermError

    class Undeclared(FacingContact):
        changing_pattern = False

    class Near(PairSpring):
        couples_distant = False

    sheet, n, c = _stacked()
    pairs = np.stack([np.arange(n), np.arange(n) + n], axis=1)
    sheet.calc = SheetCalculator(k=1.0, J=1.0, potentials=[Undeclared(pairs, rest=0.8)])
    sheet.calc.get_hessian(sheet)  # apart: no pair in touch, an empty pattern
    sheet.positions[c + n, 2] = 0.5  # one pair in touch: a new pattern
    with pytest.raises(TermError, match="declare changing_pattern = True"):
        sheet.calc.get_hessian(sheet)
    sheet, n, c = _stacked()
    sheet.calc = SheetCalculator(k=1.0, J=1.0, potentials=[Near([[c, c + n]], rest=1.0)])
    with pytest.raises(TermError, match="share no bond: declare couples_distant"):
        sheet.calc.get_hessian(sheet)
    bond = Topology.from_atoms(sheet).bonds[0]  # the control: a bond's two ends may be
    sheet.calc = SheetCalculator(k=1.0, J=1.0, potentials=[Near([bond], rest=1.0)])
    assert sheet.calc.get_hessian(sheet).shape == (6 * n, 6 * n)

