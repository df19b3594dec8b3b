"""Where methods fail, the failure is detected and reported (docs/guide/stability.md).

The cheap conditions of ``benchmarks/stability_map.py``, on the small scene."""

import warnings

import numpy as np
import pytest
from conftest import SMALL

from ase_sheet.relaxation import ConvergenceWarning, relax
from ase_sheet.scenes import crescent
from ase_sheet.scenes.crescent import analyze, check_crescent


def _relax(atoms, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return relax(atoms, log=None, **kw)


def test_a_run_that_blows_up_stops_at_once_with_a_message():
    atoms = crescent(**SMALL)
    with pytest.warns(ConvergenceWarning, match="diverged"):
        r = relax(atoms, method="fire", fmax=1e-6, steps=100000, log=None,
                  dt=1e4, maxstep=1e9)
    assert not r.converged and "diverged" in r.message
    assert r.steps <= 3  # stopped at once, not run to the step limit


def test_non_finite_positions_are_refused():
    atoms = crescent(**SMALL)
    atoms.positions[5, 2] = np.nan
    with pytest.raises(ValueError, match="NaN or inf at nodes \\[5\\]"):
        relax(atoms, log=None)


def test_fire_with_a_step_far_too_large_is_reported():
    atoms = crescent(**SMALL)
    r = _relax(atoms, method="fire", fmax=1e-6, steps=3000, dt=50.0, maxstep=1e3)
    # FIRE's velocity resets keep it finite, but it does not converge; the result
    # says so (a diverged run would say "diverged"): never a silent "converged"
    assert not r.converged
    assert "step limit" in r.message or "diverged" in r.message


def test_cg_asked_for_less_than_round_off_says_why_it_stopped(small_relaxed):
    atoms, _ = small_relaxed
    r = _relax(atoms, method="cg", fmax=1e-16)
    assert not r.converged and r.status in ("line search", "stalled", "step limit")
    assert "line search" in r.message or "stalled" in r.message or "step limit" in r.message


def test_a_separation_outside_the_sheet_range_is_caught():
    with pytest.raises(ValueError, match="inside the sheet"):
        crescent(side=20, separation=25.0)


@pytest.mark.slow  # a thin or sliding sheet takes hundreds of Newton steps (6-7 s): CI's slow tier
def test_a_thin_sheet_is_flagged_as_lattice_limited(small_relaxed):
    """Negative control: h = 0.02 a makes a crescent well under 3 a wide (the width
    goes like h: measured 0.49 a); positive control: the shared small scene (h = 0.102 a) is
    3.9 a wide, and its measured tip region spans several triangles."""
    atoms = crescent(**{**SMALL, "thickness": 0.02})
    r = _relax(atoms, fmax=1e-9)
    assert r.converged
    m = analyze(atoms)
    assert m["flags"]["crescent_found"] and m["flags"]["sharp_tip"]
    assert m["width"]["width"] < 1.5 and m["flags"]["lattice_resolved"] is False
    wide, _ = small_relaxed
    m = analyze(wide)
    assert 3.5 < m["width"]["width"] < 4.5 and m["flags"]["lattice_resolved"] is True


@pytest.mark.slow  # a thin or sliding sheet takes hundreds of Newton steps (6-7 s): CI's slow tier
def test_an_unpinned_sheet_that_slides_away_is_caught_by_the_check():
    """Without the x pin Newton follows the soft translation: the sheet slides off
    the potentials.  The relaxation converges, so only check_crescent can say it."""
    atoms = crescent(**SMALL, pin=False)
    x0 = atoms.positions[:, 0].mean()
    r = _relax(atoms, fmax=1e-9)
    drift = atoms.positions[:, 0].mean() - x0
    check = check_crescent(atoms)
    assert abs(drift) > 1.0  # it moved by lattice spacings, not round-off
    assert r.converged and not check.found and "escaped" in check.message
