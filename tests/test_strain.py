"""Strain, stress and bending moments per triangle (ase_sheet.analysis.strain) against
exact fields: a uniform stretch, a simple shear, Lame's annulus (a non-uniform plane-
stress solution) and a cylinder."""

import warnings

import numpy as np
import pytest
from ase.constraints import FixAtoms, FixCartesian

from ase_sheet import SheetCalculator, hexagonal_sheet, meshes, relax, sheet_from_triangles
from ase_sheet.analysis.strain import plane_stress, triangle_fields
from ase_sheet.material import BENDING_POISSON_RATIO, POISSON_RATIO, young_modulus_2d
from ase_sheet.mesh.lattice import Topology

Y, NU = young_modulus_2d(1.0), POISSON_RATIO


def _sheet():
    a = hexagonal_sheet(6)
    a.calc = SheetCalculator(J=0.5)
    return a, a.positions.copy()


def test_a_uniform_stretch_and_a_simple_shear_are_exact():
    a, X = _sheet()
    eps = 0.01
    a.positions = (1 + eps) * X
    f = triangle_fields(a)
    e = ((1 + eps) ** 2 - 1) / 2
    assert f.global_frame and np.abs(f.strain - e * np.eye(2)).max() < 1e-15
    assert np.abs(f.stress - Y / (1 - NU) * e * np.eye(2)).max() < 1e-15
    g = 0.02
    p = X.copy()
    p[:, 0] += g * X[:, 1]
    a.positions = p
    f = triangle_fields(a)
    E = np.array([[0, g / 2], [g / 2, g * g / 2]])
    assert np.abs(f.strain - E).max() < 1e-15
    lo, hi = np.linalg.eigvalsh(plane_stress(E, Y, NU))
    assert np.allclose(f.stress_principal, [lo, hi], atol=1e-15)
    # a rigid rotation of the stretched sheet leaves the (Green-Lagrange) strain alone
    c, s = np.cos(0.7), np.sin(0.7)
    a.positions = (1 + eps) * X @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]]).T
    assert np.abs(triangle_fields(a).strain - e * np.eye(2)).max() < 1e-14


def test_a_sheet_without_its_flat_rest_gets_each_triangles_own_frame():
    a, X = _sheet()
    tri = Topology.from_atoms(a).triangles
    b = sheet_from_triangles(X, tri)  # keeps no flat positions
    b.calc = SheetCalculator(J=0.5)
    b.positions = 1.01 * X
    f = triangle_fields(b)
    assert not f.global_frame
    assert np.allclose(f.strain_principal, (1.01**2 - 1) / 2, atol=1e-15)
    g = triangle_fields(b, rest=X)  # given, the frame is the sheet's
    assert g.global_frame and np.abs(g.strain - (1.01**2 - 1) / 2 * np.eye(2)).max() < 1e-15
    with pytest.raises(ValueError, match="flat rest positions"):
        triangle_fields(b, rest=X[:5])


def _lame(nu):
    """(stress (T, 2, 2) of the relaxed annulus 4 a < r < 12 a whose inner rim is moved
    as Lame's solution says, rest positions, triangles, the exact stress functions)."""
    inner_r, outer_r, delta = 4.0, 12.0, 0.02
    sheet = meshes.annulus(inner_r, outer_r)
    X = sheet.positions.copy()
    r = np.hypot(X[:, 0], X[:, 1])
    rim = meshes.boundary_nodes(sheet)
    inner = rim[r[rim] < 8.0]
    # plane stress: u = A r + B / r, sigma_r(b) = 0, u(a) = delta (Timoshenko & Goodier)
    B = delta / (inner_r * (1 - nu) / ((1 + nu) * outer_r**2) + 1 / inner_r)
    A = (1 - nu) * B / ((1 + nu) * outer_r**2)
    p = X.copy()
    p[inner, :2] *= (1 + (A + B / r[inner] ** 2))[:, None]
    sheet.positions = p
    others = np.setdiff1d(np.arange(len(sheet)), inner)
    sheet.set_constraint([FixAtoms(indices=inner), FixCartesian(others, [False, False, True])])
    sheet.calc = SheetCalculator(J=1.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        assert relax(sheet, log=None, prelude=None, fmax=1e-12).converged
    c = Y / (1 - nu**2)

    def exact(rr):
        return (c * ((1 + nu) * A - (1 - nu) * B / rr**2),
                c * ((1 + nu) * A + (1 - nu) * B / rr**2))
    return triangle_fields(sheet, rest=X).stress, X, Topology.from_atoms(sheet).triangles, exact


def _bin_errors(stress, X, tri, exact):
    c = X[tri].mean(axis=1)
    rc, th = np.hypot(c[:, 0], c[:, 1]), np.arctan2(c[:, 1], c[:, 0])
    er = np.stack([np.cos(th), np.sin(th)], 1)
    et = np.stack([-np.sin(th), np.cos(th)], 1)
    srr = np.einsum("ti,tij,tj->t", er, stress, er)
    stt = np.einsum("ti,tij,tj->t", et, stress, et)
    ex_r, ex_t = exact(rc)
    worst, peak = 0.0, np.abs(ex_t[rc < 12]).max()
    for lo in (5.5, 7.5, 9.5):  # 2 a wide bins, clear of the jagged rims
        sel = (rc >= lo) & (rc < lo + 2)
        worst = max(worst, abs(srr[sel].mean() - ex_r[sel].mean()),
                    abs(stt[sel].mean() - ex_t[sel].mean()))
    return worst / peak


def test_an_annulus_pushed_out_from_inside_has_lames_stresses():
    """Averaged over 2 a bins the measured sigma_rr and sigma_tt are Lame's to 1.5 % of
    the peak hoop stress (measured; single triangles scatter more, the lattice's own
    texture); control: the exact field with nu = 0 instead of the lattice's 1/3 is 11 %
    off."""
    stress, X, tri, exact = _lame(NU)
    assert _bin_errors(stress, X, tri, exact) < 0.04
    _, _, _, wrong = _lame(0.0)
    assert _bin_errors(stress, X, tri, wrong) > 0.1


def test_a_cylinder_bends_with_the_lattices_moments():
    """A sheet rolled onto a cylinder of radius R: principal moments D / R and
    nu_b D / R (nu_b = -1/3, D = sqrt3 J / 2), to 2 % in the interior (measured 0.06 %;
    the plate's nu_b = +1/3 would be 67 % off the smaller one)."""
    a, X = _sheet()
    R, J = 20.0, 0.5
    a.positions = np.stack([R * np.sin(X[:, 0] / R), X[:, 1], R * (1 - np.cos(X[:, 0] / R))], 1)
    f = triangle_fields(a)
    ok = np.isfinite(f.moment_principal).all(axis=1)
    D = np.sqrt(3) * J / 2
    want = np.sort(np.abs([D / R, BENDING_POISSON_RATIO * D / R]))
    got = np.sort(np.abs(f.moment_principal[ok]), axis=1)
    assert ok.sum() > 50 and np.abs(got - want).max() <= 0.02 * D / R
