"""Crescent analysis (paper Sec. IV.A) on surfaces whose answer is known, and on a
relaxed small crescent."""

import json
import subprocess
import sys

import numpy as np
import pytest

from ase_sheet import SheetCalculator, hexagonal_sheet
from ase_sheet.analysis.curvature import triangle_curvatures
from ase_sheet.scenes.crescent import deformation_angle
from ase_sheet.scenes.crescent.measure import fit_circle_tangent, top_share


def cylinder_sheet(R, phi, side=8):
    atoms = hexagonal_sheet(side)
    f = atoms.positions.copy()
    c, s = np.cos(phi), np.sin(phi)
    xr, yr = c * f[:, 0] + s * f[:, 1], -s * f[:, 0] + c * f[:, 1]
    X, Z = R * np.sin(xr / R), R * (1 - np.cos(xr / R))  # isometric: bends along xr
    atoms.positions = np.stack([c * X - s * yr, s * X + c * yr, Z], axis=1)
    return atoms


@pytest.mark.parametrize("R", [10.0, 20.0, 40.0])
@pytest.mark.parametrize("phi", [0.0, 0.3, np.pi / 4, np.pi / 2])
def test_cylinder_gives_1_over_R_along_and_0_across(R, phi):
    k = triangle_curvatures(cylinder_sheet(R, phi))
    v = k.valid
    assert v.sum() > 100
    assert np.abs(k.k1[v] - 1 / R).max() <= 1e-3
    assert np.abs(k.k2[v]).max() <= 1e-3
    # the fitted frame is the tangent plane: linear terms vanish with curvature
    assert k.quality() <= 0.2 / R
    assert np.all(np.isnan(k.k1[~v]))  # boundary triangles: no fit, documented NaN


def test_sphere_gives_1_over_R_twice():
    R = 20.0
    atoms = hexagonal_sheet(8)
    f = atoms.positions
    r, ph = np.hypot(f[:, 0], f[:, 1]), np.arctan2(f[:, 1], f[:, 0])
    th = r / R
    atoms.positions = np.stack(
        [R * np.sin(th) * np.cos(ph), R * np.sin(th) * np.sin(ph), R * (1 - np.cos(th))], axis=1
    )
    k = triangle_curvatures(atoms)
    v = k.valid
    assert np.abs(k.k1[v] - 1 / R).max() <= 1e-3
    assert np.abs(k.k2[v] - 1 / R).max() <= 1e-3
    assert np.abs(k.gaussian[v] - 1 / R**2).max() <= 1e-4


def test_saddle_gives_plus_and_minus_1_over_R():
    R = 20.0
    atoms = hexagonal_sheet(8)
    f = atoms.positions.copy()
    f[:, 2] = (f[:, 0] ** 2 - f[:, 1] ** 2) / (2 * R)
    atoms.positions = f
    k = triangle_curvatures(atoms)
    near = k.valid & (np.linalg.norm(k.centroid[:, :2], axis=1) < 2.0)
    assert near.sum() >= 6
    assert np.abs(k.k1[near] - 1 / R).max() <= 1e-3
    assert np.abs(k.k2[near] + 1 / R).max() <= 1e-3
    # in the x-aligned frame the tensor is diagonal: C_uu = +1/R, C_vv = -1/R
    assert np.abs(k.c_uu[near] - 1 / R).max() <= 1e-3
    assert np.abs(k.c_uv[near]).max() <= 1e-3


def test_circle_fit_is_exact_on_a_circle():
    R = 3.7
    t = np.array([0.2, 0.5, 0.9, -0.2, -0.5, -0.9])
    x, y = R * np.sin(t), R - R * np.cos(t)
    assert fit_circle_tangent(x, y) == pytest.approx(R, rel=1e-12)


@pytest.mark.parametrize("a1,a2", [(0.1, 0.2), (0.3, 0.05), (0.25, 0.25)])
def test_beta_of_two_planes(a1, a2):
    atoms = hexagonal_sheet(12)
    p = atoms.positions.copy()
    x0 = 1.3
    left = p[:, 0] < x0
    p[left, 2] = np.tan(a1) * (p[left, 0] - x0)
    p[~left, 2] = -np.tan(a2) * (p[~left, 0] - x0)
    atoms.positions = p
    d = deformation_angle(atoms, separation=1000.0, tip_margin=1.5)
    assert d.beta == pytest.approx(np.pi - a1 - a2, abs=1e-10)
    assert d.tip_x == pytest.approx(x0, abs=1e-9)
    assert d.residual_concave < 1e-10 and d.residual_convex < 1e-10


def test_top_share_on_a_synthetic_field():
    e = np.ones(1000)
    e[:30] = 97.0  # 3 % of nodes
    assert top_share(e, 0.03) == pytest.approx(30 * 97 / (30 * 97 + 970))
    rng = np.random.default_rng(0)
    assert top_share(rng.permutation(e), 0.03) == pytest.approx(top_share(e, 0.03))


def test_tip_prominence_tells_a_sharp_tip_from_a_smooth_bend():
    from ase_sheet.scenes.crescent.measure import TIP_PROMINENCE, CurvatureProfile, tip_prominence

    s = np.linspace(-30, 30, 61)

    def prof(c):
        tip = int(np.argmin(c))
        return CurvatureProfile(s, s, c, c * 0, c * 0, tip, float(c[tip]), 1 / abs(c[tip]), 0.0)

    w = 5.0  # a crescent: a Lorentzian peak of width w on a 1/r background
    sharp = -1 / w / (1 + (s / w) ** 2) - 0.01 / (1 + np.abs(s))
    smooth = -0.01 * (1 + 0.5 * np.cos(s / 20))  # a gently bent sheet, no tip
    assert tip_prominence(prof(sharp)) > TIP_PROMINENCE > tip_prominence(prof(smooth))
    assert tip_prominence(prof(smooth)) == pytest.approx(1.5 / 1.36, rel=0.1)


def test_crescent_radius_of_a_known_ridge_and_a_row_that_jumps_sides():
    """A stretching map whose ridge is the circle x = x0 - (R - sqrt(R^2 - y^2))
    (Gaussian across it, so the parabolic refinement of log e is exact) gives R; a
    brighter spot on the far side of the tip in row 2 moves that row's maximum there,
    which the fit (|x - x0|) cannot see, so those choices say they are not one-sided."""
    from ase_sheet.scenes.crescent.measure import crescent_radius

    atoms = hexagonal_sheet(20)
    x, y = atoms.positions[:, 0], atoms.positions[:, 1]
    R, x0 = 12.0, 3.0
    ridge = x0 - (R - np.sqrt(R**2 - np.minimum(y**2, R**2)))
    e = np.exp(-((x - ridge) ** 2) / 2.0)
    radii = {r.choice: r for r in crescent_radius(atoms, e, tip_x=x0)}
    for r in radii.values():
        assert r.radius == pytest.approx(R, rel=1e-6) and r.one_sided and r.direction == -1
    row2 = np.abs(y - 2 * np.sqrt(3) / 2) < 1e-6
    spot = row2 & (np.abs(x - (x0 + 2.0)) < 0.6)
    jumped = e.copy()
    jumped[spot] = 2.0
    radii = {r.choice: r for r in crescent_radius(atoms, jumped, tip_x=x0)}
    assert not radii["rows 1-3"].one_sided and not radii["rows 2-4"].one_sided
    assert radii["rows 1,3,5"].one_sided  # row 2 is not among its points
    assert radii["rows 1,3,5"].radius == pytest.approx(R, rel=1e-6)


@pytest.fixture
def small_traj(small_crescent_run):
    out, code, _ = small_crescent_run
    assert code == 0
    return out


def test_relaxed_small_crescent_measurements(small_traj):
    from ase_sheet.scenes.crescent import analyze

    r = analyze(small_traj)
    assert r["flags"]["converged"] and r["flags"]["crescent_found"]
    w = r["width"]
    assert 0 < w["width"] < 20 and w["tip_curvature"] < 0
    # the tip is on the line of symmetry, between the two sets of potentials, and the
    # beta fit's kink agrees with the curvature tip to within the tip region
    assert -10.0 < w["tip_x"] < 10.0
    assert abs(w["tip_x"] - r["beta"]["tip_x"]) < 2.0
    assert r["flags"]["sharp_tip"] and r["width"]["tip_prominence"] >= 10
    for v in r["crescent_radius"].values():
        assert np.isfinite(v) and v > 0
    assert len(r["crescent_radius"]) >= 3
    assert np.isfinite(w["fit_quality_max_b2_b3"])
    assert 0 < r["stretching"]["top3_share"] < 1
    assert 0 < r["beta"]["beta"] < np.pi


@pytest.mark.slow  # two fresh interpreters drawing figures (5 s): CI's slow tier
def test_cli_analyze_in_a_fresh_process(small_traj):
    cmd = [
        sys.executable,
        "-m",
        "ase_sheet.cli",
        "analyze",
        str(small_traj),
    ]
    out = subprocess.run(cmd, capture_output=True, text=True)
    assert out.returncode == 0, out.stdout + out.stderr
    data = json.loads(small_traj.with_name("c_analysis.json").read_text())
    assert data["flags"]["converged"] is True
    assert data["units"]["length"] == "a"
    for name in ("curvature", "stretching", "sheet"):
        assert small_traj.with_name(f"c_{name}.png").stat().st_size > 1000
    # an intermediate frame is analysed too, and flagged as not converged
    out = subprocess.run(cmd + ["--frame", "1", "--no-figures"], capture_output=True, text=True)
    assert out.returncode == 1
    data = json.loads(small_traj.with_name("c_frame1_analysis.json").read_text())
    assert data["flags"]["converged"] is False
    assert "NOT converged" in out.stdout


def test_a_crumpled_state_is_flagged_as_beyond_the_lattice():
    """A gentle wave (radius of curvature 32 a) is a continuum; a sheet crumpled at the
    lattice scale (random z of 0.8 a: curvatures up to ~1e2-1e3 / a) is flagged, with how
    many triangles curve beyond their own spacing."""
    from ase_sheet.analysis.state import state_summary

    smooth = hexagonal_sheet(8)
    smooth.calc = SheetCalculator(J=1.0)
    smooth.positions[:, 2] = 0.5 * np.cos(smooth.positions[:, 0] / 4.0)
    s = state_summary(smooth)
    assert s["flags"]["lattice_continuum"] and s["curvature"]["beyond_lattice"] == 0
    assert s["curvature"]["max_abs"] == pytest.approx(0.5 / 16, rel=0.01)
    rough = hexagonal_sheet(8)
    rough.calc = SheetCalculator(J=1.0)
    rough.positions[:, 2] = 0.8 * np.random.default_rng(0).standard_normal(len(rough))
    r = state_summary(rough)
    assert not r["flags"]["lattice_continuum"] and r["curvature"]["beyond_lattice"] > 100
    assert r["curvature"]["max_abs"] > 10
