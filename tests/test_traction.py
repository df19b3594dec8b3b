"""A traction on the rim against Lamé's annulus (Timoshenko & Goodier, Theory of
Elasticity, Sec. 28): an annulus pulled outward at its outer rim by T per length, its
inner rim free, has sigma_rr = A - B/r^2 and sigma_tt = A + B/r^2, with A = T b^2/(b^2 -
a^2) and B = A a^2.  On the lattice (spacing 1, a = 8, b = 24, T = 1e-3 k, linear
regime) the measured stresses, binned by radius away from the rims, have the Lamé form:
their trace constant (0.2 % here) and (sigma_tt - sigma_rr) r^2 constant (1.2 %); the
radius they put the free rim at, sqrt(B/A), lies within the inner rim's zigzag; and
sigma_rr at the outer rim's nodes is T within 1.5 % (1.0 % here).  The control: the
same traction on both rims gives a uniform stress (B ~ 0), which the free-rim check
refuses."""

import numpy as np
import pytest
from ase.constraints import FixCartesian

from ase_sheet import RimTraction, SheetCalculator, meshes, relax
from ase_sheet.analysis.strain import triangle_fields
from ase_sheet.mesh.lattice import Topology

INNER, OUTER, T = 8.0, 24.0, 1e-3


def _pulled_annulus(both_rims: bool):
    sheet = meshes.annulus(INNER, OUTER)
    rest = sheet.get_positions()
    r = np.hypot(rest[:, 0], rest[:, 1])
    where = None if both_rims else (lambda p: np.hypot(p[:, 0], p[:, 1]) > OUTER - 1.5)
    load = RimTraction.on(sheet, T, where=where)
    # in the plane; in-plane rigid motions held by constraints that take no reaction
    # from a radial expansion (y of the nodes on the x axis, x of the one on the y axis)
    on_x = [int(np.argmin(np.hypot(rest[:, 0] - s * r.max(), rest[:, 1]))) for s in (1, -1)]
    on_y = int(np.argmin(np.hypot(rest[:, 0], rest[:, 1] - r.max())))
    sheet.set_constraint([FixCartesian(range(len(sheet)), (False, False, True)),
                          FixCartesian(on_x, (False, True, False)),
                          FixCartesian(on_y, (True, False, False))])
    sheet.calc = SheetCalculator(k=1.0, thickness=0.5, potentials=[load])
    result = relax(sheet, log=None, fmax=1e-10)
    assert result.converged and result.verdict["kind"] == "minimum"
    return sheet, rest, load


def _lame_fit(sheet, rest):
    """(r, A(r), B(r)) per radial band between the rims: A = (s_rr + s_tt)/2 and
    B = (s_tt - s_rr) r^2 / 2, which Lamé's solution makes constants."""
    fields = triangle_fields(sheet, rest=rest)
    c = rest[Topology.from_atoms(sheet).triangles].mean(axis=1)[:, :2]
    rc = np.hypot(c[:, 0], c[:, 1])
    er = c / rc[:, None]
    et = np.stack([-er[:, 1], er[:, 0]], axis=1)
    srr = np.einsum("ti,tij,tj->t", er, fields.stress, er)
    stt = np.einsum("ti,tij,tj->t", et, fields.stress, et)
    out = []
    for lo in np.arange(10.0, 22.0, 2.0):
        m = (rc >= lo) & (rc < lo + 2.0)
        out.append((rc[m].mean(), np.mean(srr[m] + stt[m]) / 2,
                    np.mean((stt[m] - srr[m]) * rc[m] ** 2) / 2))
    return np.array(out)


def test_an_outer_rim_traction_gives_lames_annulus():
    sheet, rest, load = _pulled_annulus(both_rims=False)
    assert np.abs(load.forces.sum(axis=0)).max() < 1e-15  # a closed rim: balanced
    r, A, B = _lame_fit(sheet, rest).T
    assert np.ptp(A) / A.mean() < 0.005 and np.ptp(B) / B.mean() < 0.03
    rim_radii = np.hypot(rest[:, 0], rest[:, 1])
    inner_rim = rim_radii[rim_radii < INNER + 1.0]
    a_eff = np.sqrt(B.mean() / A.mean())
    assert inner_rim.min() <= a_eff <= inner_rim.max()  # the free rim where it is
    b_nodes = np.hypot(rest[load.nodes, 0], rest[load.nodes, 1]).mean()
    assert A.mean() - B.mean() / b_nodes**2 == pytest.approx(T, rel=0.015)  # 1.0 % here


def test_both_rims_pulled_is_not_an_annulus_with_a_free_rim():
    """The control: loaded on both rims the stress is uniform (Lamé with equal
    tractions: A = T, B = 0), and the free-rim check of the test above fails."""
    sheet, rest, _ = _pulled_annulus(both_rims=True)
    r, A, B = _lame_fit(sheet, rest).T
    assert A.mean() == pytest.approx(T, rel=0.02)
    assert np.sqrt(abs(B.mean()) / A.mean()) < INNER - 2.0


def test_the_traction_is_stored_and_rebuilt():
    from ase_sheet.terms import term_from_dict

    sheet = meshes.annulus(INNER, OUTER)
    load = RimTraction.on(sheet, T)
    back = term_from_dict(load.todict())
    assert np.array_equal(back.nodes, load.nodes) and np.array_equal(back.forces, load.forces)
    with pytest.raises(ValueError, match="no boundary edge is chosen"):
        RimTraction.on(sheet, T, where=lambda p: p[:, 0] > 1e9)
