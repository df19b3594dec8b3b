"""Where methods fail, the failure is detected and reported (docs/stability.md).

The cheap conditions of ``benchmarks/stability_map.py``, on the small scene."""

import warnings

import numpy as np
import pytest

from ase_sheet.analysis.report import analyze
from ase_sheet.relaxation import ConvergenceWarning, relax
from ase_sheet.scenes import crescent
from ase_sheet.scenes.crescent import check_crescent

SMALL = {"side": 20, "separation": 10.0, "amplitude": 0.1}


def _relax(atoms, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return relax(atoms, quiet=True, **kw)


def test_a_run_that_blows_up_stops_at_once_with_a_message():
    atoms = crescent(**SMALL)
    with pytest.warns(ConvergenceWarning, match="diverged"):
        r = relax(atoms, method="fire", fmax=1e-6, steps=100000, quiet=True,
                  dt=1e4, maxstep=1e9)
    assert not r.converged and "diverged" in r.message
    assert r.steps <= 3  # stopped at once, not run to the step limit


def test_non_finite_positions_are_refused():
    atoms = crescent(**SMALL)
    atoms.positions[5, 2] = np.nan
    with pytest.raises(ValueError, match="NaN or inf at nodes \\[5\\]"):
        relax(atoms, quiet=True)


def test_fire_with_a_step_far_too_large_is_reported():
    atoms = crescent(**SMALL)
    r = _relax(atoms, method="fire", fmax=1e-6, steps=3000, dt=50.0, maxstep=1e3)
    # FIRE's velocity resets keep it finite, but it does not converge; the result
    # says so (a diverged run would say "diverged"): never a silent "converged"
    assert not r.converged
    assert "step limit" in r.message or "diverged" in r.message


def test_cg_asked_for_less_than_round_off_says_why_it_stopped():
    atoms = crescent(**SMALL)
    _relax(atoms, fmax=1e-10)
    r = _relax(atoms, method="cg", fmax=1e-16)
    assert not r.converged
    assert "line search" in r.message or "step limit" in r.message


def test_a_separation_outside_the_sheet_range_is_caught():
    with pytest.raises(ValueError, match="inside the sheet"):
        crescent(side=20, separation=25.0)


def test_a_thin_sheet_is_flagged_as_lattice_limited():
    atoms = crescent(**{**SMALL, "thickness": 0.02})
    r = _relax(atoms, fmax=1e-9)
    assert r.converged
    m = analyze(atoms, dent_margin=1.0, tip_margin=2.0)
    assert m["flags"]["crescent_found"]
    assert m["width"]["width"] < 3.0 and m["flags"]["lattice_resolved"] is False
    # the standard small scene is wider only by a little; the flag follows the width
    atoms = crescent(**SMALL)
    _relax(atoms, fmax=1e-9)
    m = analyze(atoms, dent_margin=1.0, tip_margin=2.0)
    assert m["flags"]["lattice_resolved"] == (m["width"]["width"] >= 3.0)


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
