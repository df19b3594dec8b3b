"""The follower pressure (ase_sheet.bonded.pressure): exact derivatives, the load it
means, and a clamped plate under it against Timoshenko & Woinowsky-Krieger."""

import numpy as np
import pytest
from ase.constraints import FixAtoms

from ase_sheet import SheetCalculator, meshes, relax


def _wavy_disc(radius=6.0):
    a = meshes.disc(radius)
    x, y = a.positions[:, 0], a.positions[:, 1]
    a.positions[:, 2] = 0.3 * np.cos(0.5 * x) * np.sin(0.4 * y) + 0.05 * x
    return a


def test_forces_and_hessian_are_the_derivatives_of_minus_p_v():
    a = _wavy_disc()
    a.calc = SheetCalculator(J=0.5, pressure=0.02)
    f = a.get_forces()
    h, x0 = 1e-6, a.positions.copy()
    for i, c in ((0, 2), (7, 0), (len(a) // 2, 1)):
        for s in (1, -1):
            x = x0.copy()
            x[i, c] += s * h
            a.positions = x
            if s == 1:
                ep = a.get_potential_energy()
            else:
                em = a.get_potential_energy()
        a.positions = x0
        assert f[i, c] == pytest.approx(-(ep - em) / (2 * h), abs=1e-8)
    H = a.calc.get_hessian(a)
    v = np.random.default_rng(1).normal(size=3 * len(a))
    a.positions = x0 + 1e-6 * v.reshape(-1, 3)
    f1 = a.get_forces().ravel()
    a.positions = x0 - 1e-6 * v.reshape(-1, 3)
    f2 = a.get_forces().ravel()
    a.positions = x0
    fd = -(f1 - f2) / 2e-6
    assert np.abs(H @ v - fd).max() <= 1e-7 * np.abs(fd).max()
    assert abs(H - H.T).max() <= 1e-14


def test_an_interior_node_carries_a_third_of_each_triangles_pressure():
    """The follower load: at a node whose ring is closed, p/3 times the sum of its
    triangles' area vectors (control: the rim nodes do not, the origin enters there)."""
    a = _wavy_disc()
    p = 0.02
    a.calc = SheetCalculator(J=0.0, k=0.0, pressure=p)
    got = a.get_forces()
    tri = a.calc.topology.triangles
    r = a.positions
    area_vec = 0.5 * np.cross(r[tri[:, 1]] - r[tri[:, 0]], r[tri[:, 2]] - r[tri[:, 0]])
    want = np.zeros_like(r)
    for m in range(3):
        np.add.at(want, tri[:, m], p / 3.0 * area_vec)
    rim = meshes.boundary_nodes(a)
    inner = np.setdiff1d(np.arange(len(a)), rim)
    assert np.abs(got[inner] - want[inner]).max() <= 1e-14
    assert np.abs(got[rim] - want[rim]).max() > 1e-4


def _clamped_plate(radius: float, p: float):
    """A disc with its two outer rows fixed (a clamped edge acting at about the rim's
    smallest radius), J = 1, relaxed under pressure ``p``: (centre deflection, R)."""
    a = meshes.disc(radius)
    r = np.hypot(a.positions[:, 0], a.positions[:, 1])
    r_rim = r[meshes.boundary_nodes(a)].min()
    a.set_constraint(FixAtoms(indices=np.flatnonzero(r > r_rim - 0.9)))
    a.calc = SheetCalculator(J=1.0, pressure=p)
    assert relax(a, fmax=1e-12, log=None, prelude=None).converged
    return float(a.positions[np.argmin(r), 2]), r_rim


def test_a_clamped_plate_deflects_as_timoshenko_says():
    """w0 = p R^4 / (64 D), D = sqrt3 J / 2 (Timoshenko & Woinowsky-Krieger, Sec. 15,
    small deflection; h = 2.8 a here, w0 ~ 0.05 a): 0.983 at R = 16 a.  The pressure
    pushes the side the normals point to (+z on a flat sheet); -p pushes back."""
    p, D = 1e-4, np.sqrt(3.0) / 2.0
    w0, R = _clamped_plate(16.0, p)
    assert w0 / (p * R**4 / (64 * D)) == pytest.approx(1.0, abs=0.03)
    w_back, _ = _clamped_plate(16.0, -p)
    assert w_back == pytest.approx(-w0, rel=1e-6)


def test_a_disc_on_a_ring_under_a_point_load_is_simply_supported():
    """A disc resting on a RingSupport of radius R = 20 a (mirror-symmetric, pinned),
    pushed down at its centre: Newton from the flat start converges (it used to reject
    every step: the sheet may lift off the ring, a direction the preconditioner barely
    resists, so only maxstep bounded the step), and the centre sinks below the ring by
    (3 + nu_b) / (1 + nu_b) P R^2 / (16 pi D) = 4 P R^2 / (16 pi D) (Timoshenko &
    Woinowsky-Krieger; nu_b = -1/3): 0.975 of it.  The plate's nu = 1/3 would predict
    2.5 P R^2 / (16 pi D), 36 % below the measured sag."""
    from ase_sheet import MirrorSymmetry, PointForce, RingSupport

    R, P, J = 20.0, 1e-3, 1.0
    a = meshes.disc(R + 1.0)
    a.set_constraint(MirrorSymmetry.from_atoms(a, pin="center"))
    r = np.hypot(a.positions[:, 0], a.positions[:, 1])
    c = int(np.argmin(r))
    a.calc = SheetCalculator(J=J, potentials=[
        PointForce(c, (0, 0, -P)), RingSupport((0, 0, -0.5), R, tube=0.5, stiffness=50.0)])
    assert relax(a, log=None, fmax=1e-11, prelude=None).converged
    sag = a.positions[np.abs(r - R) < 0.5, 2].mean() - a.positions[c, 2]
    D = np.sqrt(3.0) / 2.0 * J
    assert sag / (4 * P * R**2 / (16 * np.pi * D)) == pytest.approx(1.0, abs=0.05)
    assert sag / (2.5 * P * R**2 / (16 * np.pi * D)) > 1.5
