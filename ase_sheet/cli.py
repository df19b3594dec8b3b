"""Command line: ``ase-sheet crescent`` (relax a crescent scene) and
``ase-sheet analyze run.traj`` (measure it: JSON and PNG figures next to the file),
``ase-sheet study paper`` (the scaling study: store, fits, figures, report),
``ase-sheet compare a.db b.db`` (two stores state by state), ``ase-sheet export
state.traj state.vtu`` (the sheet and its fields for ParaView).

    ase-sheet crescent [--side 60 --thickness 0.102 --separation side/2]
                       [--amplitude A] [--beta B] [--method newton] [--fmax 1e-9]
                       [--start cone] [-o crescent.traj] [--quiet]

Writes the trajectory and a JSON summary next to it (``crescent.json``), prints beta,
the energy and the convergence status; exits with 1 if the relaxation did not converge
or no crescent formed (the results are still written).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
from pathlib import Path


def _crescent(args) -> int:
    import warnings

    from . import __version__
    from .analysis.crescent import has_sharp_tip
    from .analysis.profile import deformation_angle
    from .relaxation import ConvergenceWarning, relax
    from .scenes.crescent import check_crescent, crescent, find_amplitude

    out = Path(args.output)
    log = None if args.quiet else sys.stdout
    atoms = crescent(
        side=args.side,
        thickness=args.thickness,
        separation=args.separation,
        amplitude=args.amplitude,
        start=args.start,
    )
    scene = atoms.info["crescent"]
    if log:
        log.write(
            f"crescent: side {args.side} ({len(atoms)} nodes), h = {args.thickness} a, "
            f"S = {args.separation} a, A = {scene['amplitude']:.5g}, method {args.method}\n"
        )
    history, search_error = None, None
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # reported below instead
        if args.beta is not None:
            if log:
                log.write(f"finding A for beta = {args.beta} rad by continuation\n")
            try:
                amp, history = find_amplitude(
                    atoms, args.beta, fmax=max(args.fmax, 1e-7), method=args.method, log=log
                )
            except RuntimeError as exc:  # reported; the state reached is still written
                search_error = str(exc)
        result = relax(
            atoms, method=args.method, fmax=args.fmax, trajectory=str(out), quiet=args.quiet
        )
    check = check_crescent(atoms)
    if check.found and not has_sharp_tip(atoms):
        # the same test as ``analyze``'s sharp_tip flag, so the two never disagree
        check.found = False
        check.message = ("no crescent: the state is asymmetric but its line of symmetry "
                         "has no sharp tip (a smoothly bent sheet)")
    beta, beta_error = None, None
    if check.found:
        try:
            beta = deformation_angle(atoms)
        except ValueError as exc:  # reported, and the results are still written
            beta_error = str(exc)
    summary = {
        "ase_sheet": __version__,
        "scene": atoms.info["crescent"],
        "relaxation": result.todict(),
        "crescent": check.todict(),
        "beta": None if beta is None else beta.todict(),
        "beta_error": beta_error,
        "energy_split": atoms.calc.get_energy_split(atoms),
        "amplitude_search": history,
        "amplitude_search_error": search_error,
        "trajectory": str(out),
    }
    json_path = out.with_suffix(".json")
    json_path.write_text(json.dumps(summary, indent=2))
    status = "converged" if result.converged else f"NOT converged ({result.message})"
    print(
        f"status: {status}: fmax {result.fmax:.2e} (target {result.target_fmax:.0e}), "
        f"net force {max(abs(v) for v in result.net_force):.2e}, "
        f"{result.steps} steps, {result.wall_time:.1f} s"
    )
    if search_error:
        print(f"amplitude search failed: {search_error}")
    print(f"crescent: {check.message}")
    if beta is not None:
        print(f"beta = {beta.beta:.4f} rad (tip at x = {beta.tip_x:.2f} a)")
    elif beta_error:
        print(f"beta not measured: {beta_error}")
    split = summary["energy_split"]
    print(
        f"energy = {result.energy:.10e} k a^2 (stretching {split['stretching']:.6e}, "
        f"bending {split['bending']:.6e}, potential {split['potential']:.6e})"
    )
    print(f"wrote {out} and {json_path}")
    return 0 if (result.converged and check.found and not search_error) else 1


def _analyze(args) -> int:
    from .analysis.report import StateError, analyze, to_json, write_figures

    path = Path(args.trajectory)
    if not path.exists():
        print(f"no such file: {path}", file=sys.stderr)
        return 2
    try:
        result = analyze(
            path, frame=args.frame, tip_margin=args.tip_margin, dent_margin=args.dent_margin
        )
    except StateError as exc:
        print(f"ase-sheet analyze: {exc}", file=sys.stderr)
        return 2
    stem = path.with_suffix("")
    if args.frame != -1:
        stem = stem.with_name(f"{stem.name}_frame{args.frame}")
    json_path = stem.with_name(stem.name + "_analysis.json")
    json_path.write_text(to_json(result))
    figures = [] if args.no_figures else write_figures(result, stem)
    flags = result["flags"]
    state = result["state"]
    print(
        f"state: fmax {state['fmax']:.2e}, net force {state['net_force']:.2e}, "
        f"{'converged' if flags['converged'] else 'NOT converged'} ({flags['converged_note']})"
    )
    print(f"crescent: {flags['crescent_message']}")
    if "measurement_error" in flags:
        print(f"measurement failed: {flags['measurement_error']}")
    elif flags["crescent_found"]:
        w, b = result["width"], result["beta"]
        print(
            f"beta = {b['beta']:.4f} rad; tip curvature {w['tip_curvature']:.4f} /a, "
            f"width {w['width']:.3f} a; max |b2|,|b3| = {w['fit_quality_max_b2_b3']:.1e}"
        )
        if not flags.get("sharp_tip", True):
            print(
                f"warning: no sharp tip (|C_tip| is {w['tip_prominence']:.1f}x the median "
                "|C_par| along the line): this converged state is not a crescent, and its "
                "'width' and R_c measure nothing"
            )
        if not flags.get("lattice_resolved", True):
            print(
                f"warning: the crescent is {w['width']:.2f} lattice spacings wide: the tip "
                "curvature approaches 1/a and the lattice no longer acts as a continuum"
            )
        mixed = [k for k, ok in flags.get("crescent_line_one_sided", {}).items() if not ok]
        if mixed:
            print(
                "warning: R_c " + ", ".join(mixed) + ": the chosen stretching maxima lie on "
                "both sides of the tip (a row's maximum jumped across the plateau): "
                "that R_c is not a circle's radius"
            )
        rc = ", ".join(f"{k}: {v:.3f}" for k, v in result["crescent_radius"].items())
        print(
            f"R_c [a] ({rc}); top 3 % of nodes hold "
            f"{100 * result['stretching']['top3_share']:.1f} % of the stretching energy"
        )
    print("wrote " + ", ".join([str(json_path), *figures]))
    ok = (flags["converged"] and flags["crescent_found"] and "measurement_error" not in flags
          and flags.get("sharp_tip", True))
    return 0 if ok else 1


def _export(args) -> int:
    from .analysis.fields import write_fields
    from .analysis.report import StateError, load_state

    if not Path(args.trajectory).exists():
        print(f"no such file: {args.trajectory}", file=sys.stderr)
        return 2
    try:
        atoms = load_state(args.trajectory, args.frame)
        out = write_fields(args.output, atoms)
    except (StateError, ImportError) as exc:
        print(f"ase-sheet export: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {out} ({len(atoms)} nodes; point data: energies and densities, cell "
          "data: curvatures)")
    return 0


def _compare(args) -> int:
    from .studies.compare import compare_stores, format_comparison

    for url in (args.a, args.b):
        if "://" not in url and not Path(url).exists():
            print(f"ase-sheet compare: no such store: {url}", file=sys.stderr)
            return 2
    c = compare_stores(args.a, args.b)
    print(format_comparison(c, args.a, args.b))
    if args.energy_tol is None and args.position_tol is None:
        return 0 if c.identical() else 1
    ok = c.within(args.energy_tol or 0.0, args.position_tol or 0.0)
    print(f"within energy {args.energy_tol or 0:g} and position {args.position_tol or 0:g} a: {ok}")
    return 0 if ok else 1


def _study(args) -> int:
    from .studies.paper import STUDIES, run
    from .studies.report import write_report

    study = STUDIES[args.name](**({"side": args.side} if args.side else {}))
    out = Path(args.out or f"{args.name}_study")
    db = args.db or str(out / "study.db")
    out.mkdir(parents=True, exist_ok=True)
    executor, cluster, client = None, None, None
    if args.dask:
        try:
            import distributed
        except ImportError:
            print("--dask needs the optional extra: pip install 'ase_sheet[dask]'", file=sys.stderr)
            return 2
        if args.dask == "local":
            cluster = distributed.LocalCluster(
                n_workers=args.workers, threads_per_worker=1, processes=True
            )
            client = distributed.Client(cluster)
        else:
            client = distributed.Client(args.dask)
        executor = client.get_executor()
    elif args.workers:
        from .studies.run import process_pool

        executor = process_pool(args.workers)
    times = None
    times_file = out / "run_times.json"
    try:
        if not args.report_only:
            print(f"study {args.name!r}: side {study.side}, results in {db}", flush=True)
            try:
                times = run(study, db, executor=executor)
            except RuntimeError as exc:  # a point not reached, or a store of another study
                print(f"study stopped: {exc}\n(every point finished is stored in {db})",
                      file=sys.stderr)
                return 1
            times["workers"] = (
                f"Dask ({args.dask})" if args.dask else (args.workers or os.cpu_count())
            )
            times_file.write_text(json.dumps(times))
        elif times_file.exists():  # the last run's wall time, kept for the report
            times = json.loads(times_file.read_text())
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
        elif executor is not None and not args.dask:
            executor.shutdown()
    results = write_report(study, db, out, times=times)
    conv = results["convergence"]
    print(f"wrote {out / 'report.md'}, {out / 'results.json'} and {len(results['figures'])} "
          f"figures; {conv['n']} states, all converged: {conv['all_converged']}")
    return 0 if conv["all_converged"] else 1


#: Smallest hexagon side the CLI accepts: below it the six potentials (xi = 1 a) and
#: the measurement margins (4 a) leave no crescent to measure.
MIN_SIDE = 10


def _checked(kind, test, what):
    """An argparse ``type``: ``kind(text)``, refused (exit 2, option named) unless
    ``test(value)``."""

    def parse(text: str):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
        if not test(value):
            raise argparse.ArgumentTypeError(f"must be {what}, got {text}")
        return value

    parse.__name__ = kind.__name__
    return parse


_positive = _checked(float, lambda v: math.isfinite(v) and v > 0, "a positive number")
_side = _checked(int, lambda v: v >= MIN_SIDE, f"an integer >= {MIN_SIDE}")
_count = _checked(int, lambda v: v >= 1, "an integer >= 1")
_margin = _checked(float, lambda v: math.isfinite(v) and v >= 0, "a length >= 0 (a)")
_beta = _checked(float, lambda v: 0 < v < math.pi, "an angle in (0, pi) rad")


def parse_args(argv=None) -> argparse.Namespace:
    """The command line, validated (argparse exits with 2 and names a bad option) and
    with the crescent's defaults filled in (S = side / 2)."""
    ap = argparse.ArgumentParser(prog="ase-sheet", description="ase_sheet command line")
    sub = ap.add_subparsers(dest="command", required=True)
    c = sub.add_parser("crescent", help="relax the isolated-crescent scene (paper Sec. III)")
    c.add_argument("--side", type=_side, default=60, help="hexagon side in lattice spacings")
    c.add_argument("--thickness", type=_positive, default=0.102, help="h in lattice units")
    c.add_argument("--separation", type=_positive, default=None,
                   help="S in lattice units, 0 < S < side (default side/2: the paper's 30 "
                   "at side 60)")
    c.add_argument("--amplitude", type=_positive, default=None,
                   help="A in k a^10 (default: the paper's rules, A = h^2/0.102^2 * 30/S); "
                   "with --beta, where the search starts")
    c.add_argument("--beta", type=_beta, default=None,
                   help="find A for this beta (rad) by continuation")
    c.add_argument("--method", default="newton", choices=["newton", "cg", "lbfgs", "fire"])
    c.add_argument("--fmax", type=_positive, default=1e-9, help="force tolerance (k a)")
    c.add_argument("--start", default="cone", choices=["cone", "dents"])
    c.add_argument("-o", "--output", default="crescent.traj")
    c.add_argument("--quiet", action="store_true")
    z = sub.add_parser("analyze", help="measure a crescent state from a .traj (Sec. IV.A)")
    z.add_argument("trajectory")
    z.add_argument("--frame", type=int, default=-1)
    z.add_argument("--no-figures", action="store_true")
    z.add_argument("--tip-margin", type=_margin, default=4.0, help="a, left out of the beta fits")
    z.add_argument("--dent-margin", type=_margin, default=4.0, help="a, around the potentials")
    st = sub.add_parser("study", help="run a stored, resumable study and write its report")
    st.add_argument("name", choices=["paper", "mini"], help="paper: Secs. IV.B-C; mini: CI size")
    st.add_argument("--db", default=None, help="ase.db file or URL (default OUT/study.db)")
    st.add_argument("--out", default=None, help="report folder (default NAME_study)")
    st.add_argument("--side", type=_side, default=None, help="override the sheet side")
    st.add_argument("--workers", type=_count, default=None, help="processes (default: cores)")
    st.add_argument("--dask", default=None, help="scheduler address, or 'local' (LocalCluster)")
    st.add_argument("--report-only", action="store_true", help="only fit and draw the store")
    ex = sub.add_parser("export", help="write a sheet and its fields for ParaView (meshio)")
    ex.add_argument("trajectory")
    ex.add_argument("output", help="file to write; the suffix picks the format (.vtu, .xdmf)")
    ex.add_argument("--frame", type=int, default=-1)
    cmp_ = sub.add_parser("compare", help="compare two study stores state by state")
    cmp_.add_argument("a", help="ase.db file or URL")
    cmp_.add_argument("b", help="ase.db file or URL")
    cmp_.add_argument("--energy-tol", type=_positive, default=None,
                      help="relative energy difference allowed (default: none, bit for bit)")
    cmp_.add_argument("--position-tol", type=_positive, default=None,
                      help="node displacement allowed, a (default: none, bit for bit)")
    args = ap.parse_args(argv)
    if args.command == "crescent":
        if args.separation is None:
            args.separation = args.side / 2
        elif not args.separation < args.side:
            c.error(f"argument --separation: must lie inside the sheet (S < side = "
                    f"{args.side}), got {args.separation:g}")
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.command == "study":
        return _study(args)
    if args.command == "crescent":
        return _crescent(args)
    if args.command == "analyze":
        return _analyze(args)
    if args.command == "compare":
        return _compare(args)
    if args.command == "export":
        return _export(args)
    return 2  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
