"""Every example runs: at a tiny size in the fast tier, at a small size in the slow one.

The fast runs check that each script's path works end to end and that what it prints
is what it measured (its return value or output files); the slow runs check physics at
sizes where it is meaningful."""

import contextlib
import io
import json

import numpy as np
import pytest
from conftest import SMALL, SMALL_ARGS

from ase_sheet.cli import main as cli


def run(main, argv):
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        out = main(argv)
    return out, buf.getvalue()


def test_indenter_example(tmp_path):
    from examples.indenter import main

    out, text = run(main, ["--radius", "6", "-o", str(tmp_path / "i.traj")])
    assert out["converged"] and out["fmax"] <= 1e-5
    # the indenter pushes the centre down, and the sheet pushes back as hard
    assert out["deflection"] > 0 and out["indenter_force"] < 0
    assert (tmp_path / "i.traj").stat().st_size > 0 and "centre deflection" in text


def test_standard_crescent_example_at_a_small_size(tmp_path, small_relaxed):
    from examples.standard_crescent import main

    traj = tmp_path / "s.traj"
    r, text = run(main, ["-o", str(traj), *SMALL_ARGS, "--markdown"])
    ref, _ = small_relaxed
    # the docs' table is the measurement, as printed
    assert f"| width 1/abs(C_tip) | {r['width']['width']:.2f} a" in text
    assert f"| energy | {r['state']['energy']:.10e} k a²" in text
    # the same scene as the shared one, the same state
    assert r["state"]["energy"] == pytest.approx(ref.get_potential_energy(), rel=1e-10)
    assert r["flags"]["converged"] and r["flags"]["sharp_tip"]
    assert f"width {r['width']['width']:.2f} a" in text
    for name in ("curvature", "stretching", "sheet"):
        assert (tmp_path / f"s_{name}.png").stat().st_size > 1000


def test_crescent_beta_finds_the_amplitude(tmp_path, capsys):
    out = tmp_path / "b.traj"
    target = 2.60  # the small scene has 2.6208 at A = 0.003: A must grow
    code = cli(["crescent", *SMALL_ARGS, "--beta", str(target), "-o", str(out), "--quiet"])
    assert code == 0
    summary = json.loads(out.with_suffix(".json").read_text())
    history = summary["search"]
    assert len(history) >= 2 and summary["search_error"] is None
    beta = summary["measurements"]["beta"]["beta"]
    assert abs(beta - target) <= 0.005  # the beta target's tolerance
    assert summary["scene"]["amplitude"] > SMALL["amplitude"]
    assert f"beta = {beta:.4f}" in capsys.readouterr().out


@pytest.mark.slow  # an end-to-end run (10-15 s): CI's slow tier
def test_lattice_spacing_example_at_a_tiny_size():
    from examples.lattice_spacing import main

    _, text = run(main, ["--side", "20", "--amplitude", str(SMALL["amplitude"])])
    rows = [line.split() for line in text.splitlines() if line.strip().startswith(("20 ", "40 "))]
    assert [r[0] for r in rows] == ["20", "40"]
    betas = [float(r[4]) for r in rows]
    assert abs(betas[1] - betas[0]) <= 0.005  # the doubled scene was matched in beta
    assert "tip curvature in 1/h changes by" in text


@pytest.mark.slow  # an end-to-end run (10-15 s): CI's slow tier
def test_slope_checks_example_at_a_tiny_size(tmp_path):
    from examples.slope_checks import main

    argv = ["lattice", "--side", "20", "--separation", "10", "--amplitude", "0.003",
            "--beta", "2.62", "--thicknesses", "0.102", "0.11", "--db", str(tmp_path / "s.db")]
    code, text = run(main, argv)
    assert code == 0, text
    table = [line.split() for line in text.splitlines() if line.strip().startswith("side")
             and "yes" in line]
    assert len(table) == 4  # two thicknesses on each lattice, every one a sharp tip
    assert all(abs(float(r[-4]) - 2.62) <= 0.001 for r in table)  # beta held
    assert "width ~ h^s on side 20" in text and "width ~ h^s on side 40, a/2" in text
    # a rerun resumes from the store: nothing recomputed, the same report
    code2, text2 = run(main, argv)
    assert code2 == 0 and text2.split("fixed beta")[1] == text.split("fixed beta")[1]


@pytest.mark.slow
def test_examples_at_a_small_size(tmp_path):
    """The examples whose physics means something below side 60, at such a size
    (minutes); slope_checks and reproduce_paper need side 60 (docs/results/paper_study.md has
    their full runs) and run at a tiny size in the fast tier."""
    from examples.indenter import main as indenter
    from examples.lattice_spacing import main as lattice
    from examples.standard_crescent import main as standard

    out, _ = run(indenter, ["-o", str(tmp_path / "i.traj")])  # the default disc
    assert out["converged"] and out["deflection"] > 0
    r, _ = run(standard, ["-o", str(tmp_path / "s30.traj"), "--side", "30",
                          "--separation", "15", "--amplitude", "0.02"])
    assert r["flags"]["converged"] and r["flags"]["sharp_tip"]
    assert r["flags"]["lattice_resolved"]  # 4.3 a wide (measured)
    _, text = run(lattice, ["--side", "30", "--amplitude", "0.02"])
    change = float(text.split("changes by")[1].split("%")[0])
    assert np.isfinite(change)


@pytest.mark.slow  # an end-to-end run (10-15 s): CI's slow tier
def test_paper_solver_example_at_a_tiny_size(tmp_path):
    """The paper's minimiser stopped at each ftol, at side 20, one point per sweep and
    1300 CG iterations (the S point's criterion passes 1e-4 at iteration 1291; an
    iteration budget, not seconds, so the machine's load cannot change the outcome):
    every point stored in the db with its Newton reference, one row per kept state,
    each coming back with its scene and its stored energy; a rerun runs nothing; a
    store of another solver is refused."""
    import ase.db

    from examples.paper_solver import Store, main

    out = tmp_path / "ps.db"
    argv = ["--side", "20", "--ref-amplitude", "0.003", "--budget", "600", "--iterations",
            "1300", "--points", "1", "--workers", "0", "--out", str(out)]
    code, text = run(main, argv)
    assert code == 0
    results = Store(out, 20).results()
    assert sorted(r["sweep"] for r in results) == ["S", "h"]
    assert all(r["newton"]["converged"] for r in results)
    reached = [r for r in results if "0.0001" in r["states"]]
    assert [r["sweep"] for r in reached] == ["S"]  # the loosest stop, at the S point
    assert "not reached" in text
    # a stopped state is not the minimum: its energy lies above it
    for r in reached:
        assert r["states"]["0.0001"]["energy"] > r["newton"]["energy"]
    rows = list(ase.db.connect(str(out)).select())
    assert sorted(r.stop for r in rows if r.sweep == "S") == [
        "it1000", "it500", "newton", "tol 0.0001"]
    for row in rows:
        atoms = Store.state(row)
        assert atoms.get_potential_energy() == pytest.approx(row.e_state, rel=1e-12)
    code, text = run(main, argv)
    assert code == 0 and text.startswith("0 points to run (2 stored)")
    assert run(main, [*argv, "--solver", "scipy"])[0] == 2


@pytest.mark.slow  # an end-to-end run (~20 s): CI's slow tier
def test_paper_solver_neighbour_starts_follow_one_branch(tmp_path):
    """``--start neighbour`` at side 20, two S points: each starts from the other's
    minimum (continuation), the Newton reference from its last CG state is the
    continuation minimum (the same branch), and both come back from the store.  From a
    neighbour's minimum the loosest stop comes within a few hundred iterations; from the
    cone the S point needed 1291 and the h point more than 1300 (the test above: the
    control)."""
    from examples.paper_solver import Store, main

    out = tmp_path / "pn.db"
    argv = ["--side", "20", "--ref-amplitude", "0.003", "--budget", "600", "--iterations",
            "600", "--points", "2", "--sweeps", "S", "--start", "neighbour", "--workers",
            "0", "--out", str(out)]
    code, text = run(main, argv)
    assert code == 0 and "by continuation" in text
    results = sorted(Store(out, 20).results(), key=lambda r: r["S"])
    assert [r["start"] for r in results] == ["neighbour", "neighbour"]
    assert [r["start_from"]["S"] for r in results] == [results[1]["S"], results[0]["S"]]
    for r in results:
        assert r["newton"]["converged"]
        assert r["newton"]["energy"] == pytest.approx(r["continuation"]["energy"], rel=1e-9)
        assert "0.0001" in r["states"] and r["states"]["0.0001"]["iterations"] < 600
    # a rerun runs nothing and does not redo the continuation
    code, text = run(main, argv)
    assert code == 0 and text.startswith("0 points to run (2 stored)")
    assert "by continuation" not in text


def test_paper_solver_json_store_round_trip(tmp_path):
    """``--out *.json`` (the form of docs/results/paper_solver/): measurements appended point by
    point and read back; the positions are not written there."""
    from examples.paper_solver import Store

    store = Store(tmp_path / "ps.json", 20)
    done = store.results()
    r = {"sweep": "h", "h": 0.1, "S": 10.0, "A": 1.0, "states": {}, "cg_wall": 1.0,
         "newton": {"energy": 1.0}, "_positions": {"newton": np.zeros((3, 3))}}
    store.add(r, done)
    back = Store(tmp_path / "ps.json", 20).results()
    assert back == [{k: v for k, v in r.items() if k != "_positions"}]


def test_ridge_example(tmp_path):
    """The ridge's main example at X = 24: converged, prints what it measured, draws."""
    from examples.ridge import main as ridge_main

    r, text = run(ridge_main, ["--length", "24", "-o", str(tmp_path / "r.traj")])
    assert r["converged"] and r["fmax"] <= 1e-9
    assert f"E/kappa = {r['energy_over_kappa']:.5g}" in text
    assert (tmp_path / "r_ridge.png").stat().st_size > 1000


@pytest.mark.slow
def test_ridge_study_small(tmp_path):
    """The ridge study's reduced set run twice (8 s): every state converged, the two
    paths to one state agree, the angle slope is sane, the second run resumes."""
    from examples.ridge_study import main as study_main

    out = tmp_path / "study"
    code, text = run(study_main, ["--small", "--workers", "1", "--out", str(out)])
    assert code == 0
    res = json.loads((out / "results.json").read_text())
    assert res["convergence"]["all_converged"] and res["convergence"]["n"] == 9
    assert res["checks"]["paths"]["relative"] < 1e-10
    assert 2.0 < res["fits"]["E_vs_angle"]["slope"] < 7 / 3
    from ase_sheet.studies.store import StudyStore

    ids = sorted(r.id for r in StudyStore(str(out / "study.db")).rows())
    code, text = run(study_main, ["--small", "--workers", "1", "--out", str(out)])
    assert code == 0 and "9 states, all converged: True" in text
    assert sorted(r.id for r in StudyStore(str(out / "study.db")).rows()) == ids


@pytest.mark.slow
def test_dcone_study_small(tmp_path):
    """The d-cone study's reduced set (spacing 1, 6 states, ~30 s): every state
    converged and one lifted sector, and the second run resumes."""
    from ase_sheet.studies.store import StudyStore
    from examples.dcone_study import main

    out = tmp_path / "dcone"
    code, _ = run(main, ["--small", "--workers", "1", "--out", str(out)])
    res = json.loads((out / "results.json").read_text())
    assert code == 0 and res["convergence"]["all_converged"]
    assert all(60 < r["lifted_angle"] < 180 for rs in res["rows"].values() for r in rs)
    ids = sorted(r.id for r in StudyStore(str(out / "study.db")).rows())
    code, _ = run(main, ["--small", "--workers", "1", "--out", str(out)])
    assert code == 0 and sorted(r.id for r in StudyStore(str(out / "study.db")).rows()) == ids


def test_graded_continuum_example_at_a_tiny_size():
    from examples.graded_continuum import main

    rows, text = run(main, ["--side", "8", "--radius", "4"])
    per_area = rows["potential force, per area"]
    # 2.7e-4 measured (the transition lies within the potential's reach here); per node
    # the graded sheet is pushed ~4x harder, which this tolerance tells apart
    assert per_area["graded"] == pytest.approx(per_area["uniform a/2"], rel=1e-3)
    per_node = rows["potential force, per node"]
    assert per_node["uniform a/2"] > 3 * per_node["uniform a"]  # 4 nodes per area
    # the patch test at 10 %: round-off with the closure membrane, not without it
    force = rows["max interior force, uniform strain 10 %"]
    assert force["graded"] < 1e-12 and force["graded twice"] < 1e-12
    assert force["springs only"] > 1e-3
    assert abs(rows["Y2D / (2k/sqrt3) - 1, interior"]["graded twice"]) < 1e-6
    assert abs(rows["Y2D / (2k/sqrt3) - 1, interior"]["springs only"]) > 1e-3
    assert "| bending, spherical cap R = 20 |" in text


def test_adaptive_crescent_example_on_the_small_scene():
    from examples.adaptive_crescent import main

    levels, text = run(main, ["--side", "20", "--separation", "10", "--amplitude", "0.003",
                              "--thickness", "0.102", "--max-levels", "1"])
    assert len(levels) == 2 and levels[1]["nodes"] > levels[0]["nodes"]
    assert "| 1 | r 6.67 at x" in text and "stopped: 1 refinements made" in text
