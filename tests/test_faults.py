"""Faults a new user met: each gives a clear error or an honest status."""

import os
import signal
import subprocess
import sys
import time

import ase.io
import numpy as np
import pytest
from ase.constraints import FixAtoms

from ase_sheet import RepulsivePotential, SheetCalculator, hexagonal_sheet
from ase_sheet.analysis.state import StateError
from ase_sheet.cli import main, parse_args
from ase_sheet.convergence import convergence_of
from ase_sheet.relaxation import ConvergenceWarning, Log, Prelude, relax
from ase_sheet.scenes.crescent import analyze


# ----------------------------------------------------------------- convergence
def test_analyze_judges_convergence_from_the_state_not_a_stale_record(small_relaxed):
    atoms, _ = small_relaxed
    assert atoms.info["relaxation"]["converged"]
    atoms.positions[100, 2] += 0.05  # the record rides along, no longer true
    r = analyze(atoms)
    assert r["flags"]["converged"] is False
    assert r["state"]["fmax"] > 1e-3
    assert "stale" in r["flags"]["converged_note"]


def test_a_state_relaxed_by_plain_ase_is_converged(small_relaxed):
    from ase_sheet.newton import SheetNewton

    atoms, _ = small_relaxed
    del atoms.info["relaxation"]
    SheetNewton(atoms, logfile=None).run(fmax=1e-12, steps=20)  # ASE's own run()
    assert np.abs(atoms.get_forces()).max() <= 1e-12
    conv = convergence_of(atoms)
    assert conv["converged"] and "no relaxation record" in conv["note"]
    assert analyze(atoms)["flags"]["converged"] is True


# ----------------------------------------------------------------- CLI options
@pytest.mark.parametrize(
    "args,option",
    [
        (["--separation", "0"], "--separation"),
        (["--thickness", "0"], "--thickness"),
        (["--side", "3"], "--side"),
        (["--side", "0"], "--side"),
        (["--fmax", "0"], "--fmax"),
        (["--fmax", "abc"], "--fmax"),
        (["--amplitude", "-1"], "--amplitude"),
        (["--beta", "4"], "--beta"),
        (["--side", "20", "--separation", "25"], "--separation"),
    ],
)
def test_bad_crescent_options_exit_2_naming_the_option(args, option, capsys):
    with pytest.raises(SystemExit) as exc:
        parse_args(["crescent", *args])
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert f"argument {option}" in err and "Traceback" not in err


def test_bad_study_and_analyze_options_exit_2(capsys):
    for args in (["study", "mini", "--workers", "0"], ["study", "mini", "--side", "2"],
                 ["analyze", "x.traj", "--tip-margin", "-1"],
                 ["analyze", "x.traj", "--dent-margin", "nan"]):
        with pytest.raises(SystemExit) as exc:
            parse_args(args)
        assert exc.value.code == 2
        assert f"argument {args[2]}" in capsys.readouterr().err


def test_the_separation_default_scales_with_the_side():
    assert parse_args(["crescent"]).separation == 30.0  # the paper's scene
    assert parse_args(["crescent", "--side", "20"]).separation == 10.0


def test_crescent_and_analyze_agree_on_the_small_scene(small_crescent_run):
    """The README's quick scene: what `crescent` calls a crescent, `analyze` does too."""
    out, code, printed = small_crescent_run
    assert code == 0 and "crescent: crescent found" in printed
    r = analyze(out)
    assert r["flags"]["crescent_found"] and r["flags"]["sharp_tip"]


def test_a_tipless_state_is_not_called_a_crescent(tmp_path, capsys):
    """The old quick scene (A = 0.1) relaxes to an asymmetric sheet with no sharp tip
    at the default margins: both commands now say so."""
    out = tmp_path / "t.traj"
    code = main(["crescent", "--side", "20", "--separation", "10", "--amplitude", "0.1",
                 "-o", str(out), "--quiet"])
    printed = capsys.readouterr().out
    assert code == 1 and "no sharp tip" in printed
    assert analyze(out)["flags"]["sharp_tip"] is False


# ----------------------------------------------------------------- keywords and values
def test_unknown_keywords_are_type_errors():
    with pytest.raises(TypeError, match="foo"):
        SheetCalculator(thickness=0.1, foo=1)
    with pytest.raises(TypeError, match="bogus_option"):
        relax(hexagonal_sheet(3), bogus_option=42)
    with pytest.raises(TypeError, match="dt"):
        relax(hexagonal_sheet(3), method="lbfgs", dt=0.1)  # FIRE's, not L-BFGS's


def test_bad_values_get_clear_messages():
    with pytest.raises(ValueError, match="k > 0"):
        SheetCalculator(k=0, thickness=0.1)
    with pytest.raises(ValueError, match="thickness must be a positive number"):
        SheetCalculator(thickness="0.1")
    with pytest.raises(ValueError, match="k must be a number"):
        SheetCalculator(k="x", J=1.0)
    with pytest.raises(ValueError, match="amplitude must be finite and >= 0"):
        RepulsivePotential((0, 0, 1), -1.0)
    assert SheetCalculator(k=0, J=1.0).parameters["k"] == 0  # k = 0 with J: pure bending
    from ase_sheet.scenes import crescent

    for kw, what in ((dict(separation=0), "separation"), (dict(thickness=0), "thickness"),
                     (dict(thickness="0.1"), "thickness"), (dict(start="bogus"), "dents"),
                     (dict(start="coarse"), "withdrawn")):
        with pytest.raises(ValueError, match=what):
            crescent(side=20, **{"separation": 10.0, **kw})
    sheet = hexagonal_sheet(3)
    sheet.calc = SheetCalculator(thickness=0.1)
    for kw, what in ((dict(fmax="1e-9"), "fmax"), (dict(fmax=0), "fmax"),
                     (dict(net_tol=-1.0), "net_tol"), (dict(steps=-1), "steps"),
                     (dict(steps=2.5), "steps"), (dict(prelude="bfgs"), "prelude")):
        with pytest.raises(ValueError, match=what):
            relax(sheet, log=None, **kw)


# ----------------------------------------------------------------- stalls, degeneracy
def test_a_run_without_progress_stops_as_stalled(small_relaxed):
    atoms, _ = small_relaxed
    with pytest.warns(ConvergenceWarning, match="stalled"):
        r = relax(atoms, method="lbfgs", fmax=1e-20, stall_window=30, log=None)
    assert r.status == "stalled" and not r.converged
    assert r.steps < 200  # not the 10^6-step limit


def test_coincident_nodes_are_named():
    atoms = hexagonal_sheet(3)
    atoms.calc = SheetCalculator(thickness=0.1)
    atoms.positions[5] = atoms.positions[6]
    with pytest.raises(FloatingPointError, match=r"coincident nodes \[\[5, 6\]\]"):
        atoms.get_potential_energy()
    with pytest.raises(ValueError, match=r"start state is degenerate.*\[\[5, 6\]\]"):
        relax(atoms, log=None)


def _relax_broken_at(monkeypatch, step: int, damage):
    """relax() (L-BFGS) on a bent side-4 sheet whose optimiser applies ``damage`` to
    the positions (N, 3) after its ``step``-th step: a run meeting a bad state."""
    import ase_sheet.relaxation.run as rel

    make = rel.make_optimizer

    def breaking(method, atoms, **kw):
        opt = make(method, atoms, **kw)
        run_step = opt.step

        def bad_step(*a):
            run_step(*a)
            if opt.nsteps == step:
                p = atoms.positions
                damage(p)
                atoms.positions = p

        opt.step = bad_step
        return opt

    monkeypatch.setattr(rel, "make_optimizer", breaking)
    atoms = hexagonal_sheet(4)
    atoms.positions[:, 2] = 0.1 * np.sin(atoms.positions[:, 0])
    atoms.calc = SheetCalculator(thickness=0.1)
    return atoms, relax(atoms, method="lbfgs", fmax=1e-9, log=None)


def test_a_triangle_collapsing_during_relax_is_a_status(monkeypatch):
    """A step that lands on coincident nodes ends the run with status "degenerate",
    the last finite state kept, instead of a FloatingPointError from deep inside."""

    def collapse(p):
        p[5] = p[6]

    with pytest.warns(ConvergenceWarning, match="degenerate"):
        atoms, r = _relax_broken_at(monkeypatch, 3, collapse)
    assert r.status == "degenerate" and "coincident nodes [[5, 6]]" in r.message
    assert np.isfinite(atoms.get_potential_energy())  # the last finite state


def test_nan_positions_during_relax_are_a_diverged_status(monkeypatch):
    """A step that produces NaN positions ends the run as "diverged", the last finite
    state kept (the calculator refuses NaN positions with a ValueError)."""

    def poison(p):
        p[4, 2] = np.nan

    with pytest.warns(ConvergenceWarning, match="diverged"):
        atoms, r = _relax_broken_at(monkeypatch, 2, poison)
    assert r.status == "diverged" and "NaN or inf at nodes [4]" in r.message
    assert np.isfinite(atoms.positions).all()


# ----------------------------------------------------------------- damaged files
@pytest.fixture
def damaged(small_crescent_run, tmp_path):
    out = small_crescent_run[0]
    raw = out.read_bytes()
    files = {"truncated": raw[: len(raw) // 2]}
    atoms = ase.io.read(out)
    i = raw.rfind(atoms.positions.tobytes())  # the last frame's positions
    bad = bytearray(raw)
    bad[i + 800 : i + 880] = b"\x7f" * 80  # decodes to ~1.4e306
    files["corrupted"] = bytes(bad)
    files["junk"] = b"not a trajectory\n"
    paths = {}
    for name, data in files.items():
        paths[name] = tmp_path / f"{name}.traj"
        paths[name].write_bytes(data)
    from ase.build import molecule

    paths["molecule"] = tmp_path / "h2o.traj"
    ase.io.write(paths["molecule"], molecule("H2O"))
    return paths


@pytest.mark.parametrize(
    "name,message",
    [
        ("truncated", "cannot read"),
        ("corrupted", "rest length: the frame is corrupted"),
        ("junk", "cannot read"),
        ("molecule", "not an ase_sheet sheet"),
    ],
)
def test_damaged_files_are_refused_with_file_and_frame(damaged, name, message, capsys):
    path = damaged[name]
    assert np.abs(ase.io.read(path).positions).max() > 1e300 if name == "corrupted" else True
    with pytest.raises(StateError, match=message) as exc:
        analyze(path)
    assert str(path) in str(exc.value) and "frame -1" in str(exc.value)
    assert main(["analyze", str(path)]) == 2
    err = capsys.readouterr().err
    assert message in err and str(path) in err


# ----------------------------------------------------------------- Newton, small loads
def test_newton_converges_in_a_few_steps_at_any_small_deflection():
    """A disc (radius 20 a, h = 0.1) clamped at its rim, its centre node held at z = -d:
    Newton needs a handful of steps at every d from 1e-6 to 0.1 a, and in the linear
    regime E / d^2 is one number.  At d <= 3e-3 it had stopped after ~235 steps with
    "no acceptable step": energy differences were below round-off.  Force target:
    1e-7 of the start's, but not below 1e-13 k a (coordinates ~20 a carry ~4e-15 a of
    rounding, so forces under ~1e-14 are noise)."""
    from examples.indenter import disc

    stiffness = {}
    for d in (1e-6, 1e-5, 1e-4, 1e-3, 3e-3, 1e-2, 1e-1):
        atoms = disc(20.0)
        r = np.linalg.norm(atoms.positions[:, :2], axis=1)
        atoms.positions[np.argmin(r), 2] = -d
        atoms.set_constraint(FixAtoms(mask=(r > 19.0) | (r == r.min())))
        atoms.calc = SheetCalculator(thickness=0.1)
        f0 = np.abs(atoms.get_forces()).max()
        res = relax(atoms, fmax=max(1e-7 * f0, 1e-13), net_tol=np.inf, prelude=None,
                    log=None)
        assert res.converged and res.steps <= 8, (d, res.steps, res.message)
        stiffness[d] = res.energy / d**2
    linear = [stiffness[d] for d in (1e-6, 1e-5, 1e-4, 1e-3)]
    np.testing.assert_allclose(linear, linear[-1], rtol=1e-4)
    assert stiffness[1e-1] != pytest.approx(linear[-1], rel=1e-2)  # 0.1 a is not linear


# ----------------------------------------------------------------- orphaned workers
ORPHAN = """
import os, sys, time
from ase_sheet.studies.run import process_pool

def sleeper(path):
    open(path, "w").write(str(os.getpid()))
    time.sleep(120)

if __name__ == "__main__":
    pool = process_pool(1)
    pool.submit(sleeper, sys.argv[1])
    time.sleep(120)
"""


@pytest.mark.slow  # a process pool killed with its parent (2.5 s): CI's slow tier
def test_workers_exit_when_their_parent_is_killed(tmp_path):
    script = tmp_path / "orphan.py"
    script.write_text(ORPHAN)
    pidfile = tmp_path / "worker.pid"
    parent = subprocess.Popen([sys.executable, str(script), str(pidfile)])
    try:
        for _ in range(200):
            if pidfile.exists() and pidfile.read_text():
                break
            time.sleep(0.05)
        worker = int(pidfile.read_text())
        os.kill(parent.pid, signal.SIGKILL)
        parent.wait()
        for _ in range(100):
            try:
                os.kill(worker, 0)
            except ProcessLookupError:
                break
            time.sleep(0.05)
        else:
            os.kill(worker, signal.SIGKILL)
            pytest.fail("the worker outlived its killed parent by 5 s")
    finally:
        if parent.poll() is None:
            parent.kill()


def test_a_prelude_that_goes_uphill_is_abandoned_for_newton_from_the_start():
    """ASE's L-BFGS has no line search: on a flat thick disc on a ring under a small
    load it climbs (E 0 -> 19 in 300 steps, measured; the failure a new user met with
    a point-loaded disc).  relax() stops such a prelude as soon as the energy rises
    above its start and lets Newton run from the start itself: the same minimum as
    Newton alone, and the stage record says what happened."""
    import warnings

    from ase.constraints import FixCartesian

    from ase_sheet import BodyForce, RingSupport, SheetCalculator, meshes, relax

    disc = meshes.disc(8.0)
    centre = int(np.argmin(np.linalg.norm(disc.positions, axis=1)))
    rim = int(np.argmax(disc.positions[:, 0]))

    def fresh():
        atoms = disc.copy()
        atoms.set_constraint([FixCartesian(centre, (True, True, False)),
                              FixCartesian(rim, (False, True, False))])
        atoms.calc = SheetCalculator(thickness=2.0, potentials=[
            RingSupport((0, 0, -0.5), 7.0, tube=0.5), BodyForce((0, 0, -2e-4))])
        return atoms

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        climb = relax(fresh(), method="lbfgs", fmax=1e-6, steps=300, log=None)
    assert climb.energy > 1.0  # the failure mode is real (start energy ~1e-29)
    alone = relax(fresh(), prelude=None, log=None)
    guarded = relax(fresh(), prelude=Prelude(fmax=1e-7), log=None)  # make the prelude run
    assert guarded.converged and guarded.stages[0]["stopped"].startswith("uphill")
    assert guarded.energy == pytest.approx(alone.energy, rel=1e-10) and alone.energy < 0


def test_progress_lines_count_the_steps_the_status_reports(small_relaxed):
    """The progress log numbers its lines by the optimiser's steps: the last line of
    each stage carries the stage's step count (it once ran two ahead: the observer's
    call before the first step and the final forced line were counted too), each step
    once, and the verdict follows."""
    import io
    import re

    atoms, _ = small_relaxed
    atoms.positions[:, 2] += 0.05 * np.cos(atoms.positions[:, 0] / 3.0)
    log = io.StringIO()
    result = relax(atoms, fmax=1e-8, log=Log(log, every=0.0))
    assert result.converged
    lines = log.getvalue().splitlines()
    for stage in result.stages:
        numbers = [int(m.group(1)) for line in lines
                   if (m := re.match(rf"\s*{stage['method']} step\s+(\d+)", line))]
        # every step once: the last is not printed again by the closing line, nor a
        # stage that ends at its first step twice (the log's first lines were doubled)
        assert stage["steps"] > 1 and numbers == list(range(stage["steps"] + 1))
    assert lines[-1].startswith("verdict: minimum")
