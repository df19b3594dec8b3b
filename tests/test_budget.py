"""No machine exhausted: builders and commands refuse a sheet that cannot fit in
memory within a second, with the estimate and the limit; the limit is the one in
force (ASE_SHEET_MEMORY_GIB, else the memory available), so a small limit refuses a
small sheet (the control that the check is not a fixed size cap)."""

import time

import pytest

from ase_sheet import budget, hexagonal_sheet, meshes
from ase_sheet.budget import SheetTooLarge
from ase_sheet.cli import main


def _quick(f, *args, **kwargs):
    t0 = time.perf_counter()
    with pytest.raises(SheetTooLarge) as info:
        f(*args, **kwargs)
    assert time.perf_counter() - t0 < 1.0
    return str(info.value)


@pytest.mark.parametrize("build", [lambda: meshes.disc(1e5), lambda: hexagonal_sheet(100_000),
                                   lambda: meshes.annulus(10, 1e5),
                                   lambda: meshes.rectangle(1e8, 10),
                                   lambda: meshes.disc(10, spacing=1e-4)])
def test_builders_refuse_a_sheet_that_cannot_fit(build):
    msg = _quick(build)
    assert "nodes needs about" in msg and "GiB available" in msg


def test_the_limit_in_force_decides(monkeypatch):
    assert len(hexagonal_sheet(5)) == 91
    monkeypatch.setenv("ASE_SHEET_MEMORY_GIB", "0.001")  # a disc of 20 a needs ~0.003
    assert "more than the 0.001 GiB available" in _quick(meshes.disc, 20.0)
    monkeypatch.setenv("ASE_SHEET_MEMORY_GIB", "nonsense")
    with pytest.raises(ValueError, match="ASE_SHEET_MEMORY_GIB must be a positive number"):
        budget.available_bytes()


def test_newton_and_first_order_estimates_grow_as_measured():
    n, base = budget.NEWTON_NODES, budget.PROCESS_BYTES
    assert budget.relaxation_bytes(n) == pytest.approx(  # side 120's peak, 10 % above it
        base + 1.1 * (1.52 * 2**30 - base))
    assert (budget.relaxation_bytes(4 * n) - base) / (budget.relaxation_bytes(n) - base) \
        == pytest.approx(4**1.15)
    assert budget.relaxation_bytes(n, "cg") - base < (budget.relaxation_bytes(n) - base) / 5


def test_the_newton_estimate_follows_the_factorisation_backend():
    """The crescent at side 500 (751,501 nodes) is refused under 24 GiB with SuperLU's
    estimate and fits with PARDISO's (the million-node run measured 18.6 GiB at
    1,053,169 nodes); an unknown backend is an error, not a guess."""
    n = budget.hexagon_nodes(500)
    limit = 24 * 2**30
    assert budget.relaxation_bytes(n, "newton", "superlu") > limit
    assert budget.relaxation_bytes(n, "newton", "pardiso") < limit
    assert budget.relaxation_bytes(budget.PARDISO_NODES, "newton", "pardiso") < limit
    with pytest.raises(KeyError):
        budget.relaxation_bytes(n, "newton", "umfpack")


@pytest.mark.parametrize("args", [["crescent", "--side", "100000"],
                                  ["dcone", "--radius", "100000"],
                                  ["crescent", "--side", "2000", "--method", "cg"],
                                  ["study", "mini", "--side", "100000"]])
def test_commands_refuse_within_a_second(args, capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ASE_SHEET_MEMORY_GIB", "16")  # the verdicts whatever the machine
    t0 = time.perf_counter()
    assert main(args) == 2
    assert time.perf_counter() - t0 < 1.0
    err = capsys.readouterr().err
    assert "needs about" in err and "GiB available" in err and "Traceback" not in err
    assert list(tmp_path.iterdir()) == []  # nothing written


def test_a_newton_refusal_says_what_would_fit(capsys, monkeypatch, tmp_path):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setenv("ASE_SHEET_MEMORY_GIB", "4")
    assert main(["crescent", "--side", "300"]) == 2  # 12.4 GiB with Newton, 0.76 with CG
    assert "a first-order method (cg, lbfgs, fire) needs about" in capsys.readouterr().err
