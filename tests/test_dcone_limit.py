"""The pure-bending, small-slope d-cone (Cerda & Mahadevan 1998 as the paper cites
it): our solution of its equations gives the cited 139 degrees and 0.69, and a direct
minimisation of the discretised problem finds the same sector and force split."""

import numpy as np
import pytest
from scipy.optimize import minimize

from ase_sheet.analysis.dcone_limit import pure_bending_dcone


def test_the_limit_gives_the_cited_numbers():
    """139 degrees lifted (paper Sec. I) and a take-off point's delta force 0.69 of the
    angle-independent term's total (Sec. III); both points' would be 1.39, one point's
    over the force per radian 2.67 rad: the readings that are not the literature's."""
    d = pure_bending_dcone()
    assert d["residual"] < 1e-10 and d["min_lift"] > -1e-12  # lifted, never through
    assert d["lifted_angle"] == pytest.approx(139.0, abs=0.1)
    assert d["force_point_over_uniform_total"] == pytest.approx(0.69, abs=0.005)
    assert d["force_points_over_uniform_total"] == pytest.approx(
        2 * d["force_point_over_uniform_total"])
    assert abs(d["force_point_over_uniform_per_radian"] - 0.69) > 1.0


@pytest.mark.slow  # a 160-variable SLSQP (~10 s): CI's slow tier
def test_a_direct_minimisation_finds_the_same_cone():
    """min int (g'' + g + 1)^2 subject to int (g'^2 - (1 + g)^2) = 0 and g >= 0 on a
    periodic grid of 160 points, from a lift about theta = 0: the lifted sector within
    three grid steps (6.75 deg) of the solution's, the ring force's split (the
    contact constraints' multipliers) within 5 %."""
    n = 160
    h = 2 * np.pi / n
    t = np.arange(n) * h
    eye = np.eye(n)
    d2 = (np.roll(eye, 1, 0) + np.roll(eye, -1, 0) - 2 * eye) / h**2
    d1 = (np.roll(eye, -1, 0) - eye) / h
    m = d2 + eye

    def energy(g):
        w = m @ g + 1
        return h * w @ w

    def length(g):
        return h * ((d1 @ g) @ (d1 @ g) - ((1 + g) ** 2).sum())

    def d_energy(g):
        return 2 * h * m.T @ (m @ g + 1)

    def d_length(g):
        return h * (2 * d1.T @ (d1 @ g) - 2 * (1 + g))

    r = minimize(energy, np.maximum(0.0, 3 * np.cos(t)), jac=d_energy, method="SLSQP",
                 constraints=[{"type": "eq", "fun": length, "jac": d_length},
                              {"type": "ineq", "fun": lambda g: g, "jac": lambda g: eye}],
                 options={"maxiter": 5000, "ftol": 1e-14})  # SciPy 1.17's SLSQP: 2743
    g = r.x
    assert abs(length(g)) < 1e-8 and g.min() > -1e-8
    lifted = g > 1e-6 * g.max()
    d = pure_bending_dcone()
    assert np.degrees(h * lifted.sum()) == pytest.approx(d["lifted_angle"], abs=6.75)
    # the ring's force: what the contact constraints hold, grad E - mu grad L
    free = g > 1e-3 * g.max()
    ge, gl = d_energy(g), d_length(g)
    mu = (gl[free] @ ge[free]) / (gl[free] @ gl[free])
    force = (ge - mu * gl)[~lifted]
    uniform = np.median(force) * (~lifted).sum()
    point = 0.5 * (force.sum() - uniform)
    assert point / uniform == pytest.approx(d["force_point_over_uniform_total"], rel=0.05)
