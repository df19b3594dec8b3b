"""Command line: one subcommand per registered scene (``ase-sheet crescent``, and any
scene a package or ``ASE_SHEET_MODULES`` offers), ``ase-sheet analyze run.traj``
(measure a state with its scene's measurements: JSON and PNG figures next to the
file), ``ase-sheet study paper`` (the scaling study: store, fits, figures, report),
``ase-sheet compare a.db b.db`` (two stores state by state), ``ase-sheet export
state.traj state.vtu`` (the sheet and its fields for ParaView).

    ase-sheet crescent [--side 60 --thickness 0.102 --separation side/2]
                       [--amplitude A] [--beta B] [--method newton] [--fmax 1e-9]
                       [--start cone] [-o crescent.traj] [--overwrite] [--quiet]

A scene command's options come from the scene's parameters.  It writes the trajectory
and a JSON summary next to it (``crescent.json``), prints the check, the scene's
measurements, the energy and the convergence status; exits with 1 if the relaxation
did not converge or the check failed (the results are still written).  Every command
checks its outputs, stores and the sheet's memory before any work, and a bad path,
store or option exits with 2 naming it (:mod:`ase_sheet.outputs`,
:mod:`ase_sheet.budget`); outputs replace existing files only with ``--overwrite``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import warnings
from pathlib import Path

# parse_args builds one subcommand per registered scene, so every command imports the
# scenes (and with them the calculator, relaxation and state loading) anyway: these
# are not worth hiding in functions.  The studies stay lazy, but for the store's
# checks (4 ms: nothing the scenes have not imported).
from . import __version__
from .analysis.fields import EXPORT_SUFFIXES, write_fields
from .analysis.mode_shapes import write_mode_shapes
from .analysis.state import StateError, load_state, state_summary, to_json
from .budget import SheetTooLarge, require_relaxation
from .convergence import DEFAULT_FMAX
from .modes import lowest_modes, verdict_line
from .outputs import OutputError, check_output, check_outputs, publish, staged, write_text
from .relaxation import METHODS, ConvergenceWarning, Recording
from .scenes import (
    ParameterError,
    hold,
    load_plugins,
    registered_scenes,
    scene_class,
    scene_of,
)
from .scenes.crescent import MIN_SIDE
from .scenes.multilevel import cold_relax, levels_of
from .studies.store import StoreError, check_store
from .trust import UntrustedModule


def _scene(args) -> int:
    """Build a registered scene from its options, relax it (holding a target quantity
    if asked), check, measure, and write the trajectory and a JSON summary."""
    scene = args.scene_obj
    try:  # before any work: a relaxation must never end on a path it cannot write
        out = check_output(args.output, args.overwrite, suffixes=(".traj",))
        out, json_path = check_outputs([out, out.with_suffix(".json")], args.overwrite)
    except OutputError as exc:
        return _refused(scene.name, exc)
    nodes = scene.estimated_nodes()
    try:
        if nodes is not None:
            require_relaxation(nodes, args.method, f"the {scene.name}'s sheet")
        return _relax_scene(args, scene, out, json_path)
    except SheetTooLarge as exc:  # the estimate above, or a mesh builder's own
        return _refused(scene.name, exc)


def _relax_scene(args, scene, out: Path, json_path: Path) -> int:
    log = None if args.quiet else sys.stdout
    levels = args.coarse_levels
    if levels is None:  # the scene's default, where this scene has that many
        levels = len(levels_of(scene, scene.coarse_levels, at_most=True)) - 1
    if log:
        shown = ", ".join(f"{k} = {v:.5g}" if isinstance(v, float) else f"{k} = {v}"
                          for k, v in scene.todict().items() if v is not None)
        log.write(f"{scene.name}: {shown}, method {args.method}, coarse levels {levels}\n")
    try:
        levels_of(scene, levels)
    except ValueError as exc:  # more levels than the scene offers
        print(f"ase-sheet {scene.name}: error: --coarse-levels: {exc}", file=sys.stderr)
        return 2
    held = {q: getattr(args, f"hold_{q}") for q in scene.targets}
    held = {q: v for q, v in held.items() if v is not None}

    def prepare(atoms):
        """Hold the asked quantities before the final relaxation: (history, error)."""
        if log:
            log.write(f"{scene.name}: {len(atoms)} nodes\n")
        history, search_error = None, None
        for q, value in held.items():
            spec = scene.targets[q]
            if log:
                log.write(f"holding {q} = {value} by adjusting {spec.parameter}\n")
            try:
                _, history = hold(atoms, q, value, spec.tol, fmax=max(args.fmax, 1e-7),
                                  log=log, method=args.method)
            except RuntimeError as exc:  # reported; the state reached is still written
                search_error = str(exc)
        return history, search_error

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)  # reported below instead
        atoms, result, check, coarse, (history, search_error) = cold_relax(
            scene, levels, args.start, prepare=prepare, log=log, method=args.method,
            fmax=args.fmax, trajectory=Recording(str(out), overwrite=args.overwrite))
    scene = scene_of(atoms)  # a held quantity moved a parameter
    measurements, error = None, None
    if check.ok or check.branch:
        try:
            measurements = scene.measure(atoms)
        except (ValueError, RuntimeError) as exc:  # reported; the results are written
            error = str(exc)
    clean = None if measurements is None else {
        k: v for k, v in measurements.items() if not k.startswith("_")}
    verdict = result.verdict  # what relax() certified (None: the criteria were not met)
    summary = {
        "ase_sheet": __version__,
        "scene": {"name": scene.name, **scene.todict()},
        "relaxation": result.todict(),
        "verdict": verdict,
        "coarse_levels": coarse,
        "check": check.todict(),
        "measurements": clean,
        "measurement_error": error,
        "energy_split": atoms.calc.get_energy_split(atoms),
        "search": history,
        "search_error": search_error,
        "trajectory": str(out),
    }
    write_text(json_path, json.dumps(summary, indent=2))
    status = "converged" if result.converged else f"NOT converged ({result.status})"
    before = ""
    if coarse:  # coarsest first, as they ran
        before = " after " + ", then ".join(f"{c['wall_time']:.1f} s on {c['nodes']} nodes"
                                            for c in coarse)
    if coarse and ("dropped" in coarse[-1] or "fine_check" in coarse[-1]):
        before += " (not used)"
    print(
        f"status: {status}: fmax {result.fmax:.2e} (target {result.target_fmax:.0e}), "
        f"net force {max(abs(v) for v in result.net_force):.2e}, "
        f"{result.steps} steps, {result.wall_time:.1f} s{before}"
    )
    if verdict is not None:
        print(f"stationary point: {verdict_line(verdict)} ({verdict['wall_time']:.1f} s)")
    elif not result.converged:
        print(f"why: {result.message}")
    if search_error:
        print(f"holding {', '.join(held)} failed: {search_error}")
    print(f"{scene.name}: {check.message}")
    if coarse and "fine_check" in coarse[-1]:
        print(f"(relaxed from the start state: from the coarser level the state failed the "
              f"check: {coarse[-1]['fine_check']})")
    if measurements is not None:
        for line in scene.describe(measurements):
            print(line)
    elif error:
        print(f"not measured: {error}")
    split = summary["energy_split"]
    print(f"energy = {result.energy:.10e} k a^2 (" + ", ".join(
        f"{k} {v:.6e}" for k, v in split.items()) + ")")
    print(f"wrote {out} and {json_path}")
    return 0 if (result.converged and check.ok and not search_error and not error) else 1


def _refused(command: str, exc: Exception) -> int:
    """Say why a command cannot run (no traceback) and return its exit status, 2."""
    print(f"ase-sheet {command}: error: {exc}", file=sys.stderr)
    return 2


def _analyze(args) -> int:
    path = Path(args.trajectory)
    if not path.is_file():
        return _refused("analyze", f"no such file: {path}")
    stem = path.with_suffix("")
    if args.frame != -1:
        stem = stem.with_name(f"{stem.name}_frame{args.frame}")
    json_path = stem.with_name(stem.name + "_analysis.json")
    modes_path = stem.with_name(stem.name + "_modes.traj")
    try:
        check_outputs([json_path, *([modes_path] if args.modes else [])], args.overwrite)
    except OutputError as exc:
        return _refused("analyze", exc)
    try:
        atoms = load_state(path, frame=args.frame)
    except StateError as exc:
        print(f"ase-sheet analyze: {exc}", file=sys.stderr)
        return 2
    try:
        scene = scene_of(atoms)
    except UntrustedModule as exc:  # refused, not measured as if it had no scene
        return _refused("analyze", f"{path}: {exc}")
    except ValueError as exc:  # a sheet built by hand: the generic measurements only
        print(f"note: {exc}; generic measurements only (energies, convergence)")
        scene = None
    options = {"tip_margin": args.tip_margin, "dent_margin": args.dent_margin}
    result = (scene.measure(atoms, **options) if scene is not None
              else state_summary(atoms))
    verdict = lowest_modes(atoms, k=max(args.modes, 4))
    result["verdict"] = verdict.todict()
    if args.no_figures or scene is None:
        figures = []
    else:  # drawn aside, then moved beside the file only if none replaces one unasked
        try:
            with staged(stem.parent) as aside:
                drawn = scene.figures(result, aside / stem.name)
                figures = [str(f) for f in publish(drawn, stem.parent, args.overwrite)]
        except OutputError as exc:
            return _refused("analyze", exc)
    if args.modes and verdict.modes is not None:
        verdict.modes, verdict.lowest = verdict.modes[:args.modes], verdict.lowest[:args.modes]
        figures.append(str(write_mode_shapes(modes_path, atoms, verdict, args.overwrite)))
    write_text(json_path, to_json(result))
    flags = result["flags"]
    state = result["state"]
    print(
        f"state: fmax {state['fmax']:.2e}, net force {state['net_force']:.2e}, "
        f"{'converged' if flags['converged'] else 'NOT converged'} ({flags['converged_note']})"
    )
    print(f"stationary point: {verdict.line()}")
    if scene is not None:
        print(f"{scene.name}: {scene.check(atoms).message}")
        for line in scene.describe(result):
            print(line)
    print("wrote " + ", ".join([str(json_path), *figures]))
    ok = flags["converged"] and verdict.kind == "minimum" and (scene is None
                                                                or scene.ok(result))
    return 0 if ok else 1


def _export(args) -> int:
    source = Path(args.trajectory)
    if not source.is_file():
        return _refused("export", f"no such file: {source}")
    try:  # before reading anything
        out = check_output(args.output, args.overwrite, suffixes=EXPORT_SUFFIXES)
        if out.exists() and out.resolve() == source.resolve():
            raise OutputError(out, f"{out} is the file being exported: name another")
        atoms = load_state(source, args.frame)
        out = write_fields(out, atoms, overwrite=args.overwrite)
    except (OutputError, StateError, ImportError) as exc:
        return _refused("export", exc)
    print(f"wrote {out} ({len(atoms)} nodes; point data: energies and densities, cell "
          "data: curvatures)")
    return 0


def _compare(args) -> int:
    from .studies.compare import compare_stores, format_comparison

    try:
        c = compare_stores(args.a, args.b)
    except StoreError as exc:
        return _refused("compare", exc)
    if not (c.n_common or c.only_a or c.only_b):
        return _refused("compare", f"{args.a} and {args.b} hold no points: nothing to "
                        "compare")
    print(format_comparison(c, args.a, args.b))
    if args.energy_tol is None and args.position_tol is None:
        return 0 if c.identical() else 1
    ok = c.within(args.energy_tol or 0.0, args.position_tol or 0.0)
    print(f"within energy {args.energy_tol or 0:g} and position {args.position_tol or 0:g} a: {ok}")
    return 0 if ok else 1


#: Seconds to reach a Dask scheduler before the study is refused.
DASK_TIMEOUT = 10


def _study(args) -> int:
    from .studies.paper import STUDIES

    study = STUDIES[args.name](**({"side": args.side} if args.side else {}))
    out = Path(args.out or f"{args.name}_study")
    db = args.db or str(out / "study.db")
    try:  # every path, the store and the memory before any work
        if out.exists() and not out.is_dir():
            raise OutputError(out, f"--out {out}: a file of that name exists; name a folder")
        if not out.parent.is_dir():
            raise OutputError(out, f"--out {out}: its folder {out.parent} does not exist")
        check_store(db, create=not args.report_only, folder=out)
        if not args.report_only:
            _check_study_memory(study, args.workers)
    except (OutputError, StoreError, SheetTooLarge) as exc:
        return _refused("study", exc)
    out.mkdir(exist_ok=True)
    return _run_study(args, study, out, db)


def _check_study_memory(study, workers: int | None) -> None:
    """Every worker relaxes a sheet of the study's size at once."""
    scene = scene_class("crescent").create(side=study.side, **study.sheet)
    n = min(workers or os.cpu_count() or 1, len(study.all_series()))
    require_relaxation(n * scene.estimated_nodes(), "newton",
                       f"{n} study workers' sheets (side {study.side})")


def _run_study(args, study, out: Path, db: str) -> int:
    from .studies.paper import run
    from .studies.report import write_report

    executor, cluster, client = None, None, None
    if args.dask:
        try:
            import distributed
        except ImportError:
            return _refused("study", "--dask needs the optional extra: "
                            "pip install 'ase_sheet[dask]'")
        if args.dask == "local":
            cluster = distributed.LocalCluster(
                n_workers=args.workers, threads_per_worker=1, processes=True
            )
            client = distributed.Client(cluster)
        else:
            try:
                client = distributed.Client(args.dask, timeout=DASK_TIMEOUT)
            except (OSError, TimeoutError) as exc:
                return _refused("study", f"--dask {args.dask}: no scheduler answered within "
                                f"{DASK_TIMEOUT} s ({type(exc).__name__}: {exc})")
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
            except StoreError as exc:  # another study's store: nothing was run
                return _refused("study", exc)
            except RuntimeError as exc:  # a point not reached
                print(f"study stopped: {exc}\n(every point finished is stored in {db})",
                      file=sys.stderr)
                return 1
            times["workers"] = (
                f"Dask ({args.dask})" if args.dask else (args.workers or os.cpu_count())
            )
            write_text(times_file, json.dumps(times))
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
_levels = _checked(int, lambda v: v >= 0, "an integer >= 0")
_count = _checked(int, lambda v: v >= 1, "an integer >= 1")
_margin = _checked(float, lambda v: math.isfinite(v) and v >= 0, "a length >= 0 (a)")
_finite = _checked(float, math.isfinite, "a finite number")


def _parameter_type(name: str, kind, meta: dict):
    """The argparse ``type`` of a scene parameter: its kind (int, float, str),
    refused below its declared minimum."""
    lo, excl = meta.get("minimum"), meta.get("exclusive", True)
    if kind not in (int, float):
        return kind
    if lo is None:
        return _checked(kind, lambda v: math.isfinite(v), "a finite number")
    rel = ">" if excl else ">="
    return _checked(kind, (lambda v: math.isfinite(v) and v > lo) if excl else
                    (lambda v: math.isfinite(v) and v >= lo), f"a number {rel} {lo:g}")


def _base_kind(hint):
    """int, float, str or bool from a field's type hint (``float | None`` -> float)."""
    import typing

    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    kind = args[0]
    return kind if kind in (int, float, str, bool) else str


def _add_scene_parser(sub, cls) -> argparse.ArgumentParser:
    """``ase-sheet <scene>``: one validated option per parameter, the start, a
    ``--<quantity>`` per target, and the relaxation's options."""
    c = sub.add_parser(cls.name, help=cls.summary, description=(cls.__doc__ or "").strip())
    for name, (hint, default, meta) in cls.parameters().items():
        kind = _base_kind(hint)
        flag = "--" + name.replace("_", "-")
        text = meta.get("default_text") or (None if default is None else str(default))
        shown = "" if text is None else f" (default {text})"
        if kind is bool:
            c.add_argument(flag, action=argparse.BooleanOptionalAction, default=None,
                           help=meta.get("help", "") + shown)
            continue
        c.add_argument(flag, dest=name, type=_parameter_type(name, kind, meta), default=None,
                       choices=meta.get("choices"), metavar=name.upper(),
                       help=meta.get("help", "") + shown)
    c.add_argument("--start", default=None, choices=list(cls.starts),
                   help=f"start state (default {cls.starts[0]})")
    for q, spec in cls.targets.items():
        if spec.bounds is None:
            kind = _finite
        else:
            lo, hi = spec.bounds
            kind = _checked(float, lambda v, lo=lo, hi=hi: lo < v < hi,
                            f"a value in ({lo:g}, {hi:g})")
        c.add_argument(f"--{q.replace('_', '-')}", dest=f"hold_{q}", type=kind, default=None,
                       metavar=q.upper(),
                       help=f"hold {q} at this value by adjusting {spec.parameter} "
                       f"(tolerance {spec.tol:g}){': ' + spec.help if spec.help else ''}")
    c.add_argument("--coarse-levels", type=_levels, default=None, metavar="N",
                   help="relax the scene's N coarser levels first (a multilevel start: "
                   "the same physical scene on coarser lattices; default: as many as "
                   f"the scene offers, up to {cls.coarse_levels}; 0: the start state "
                   "itself)")
    c.add_argument("--method", default="newton", choices=list(METHODS))
    c.add_argument("--fmax", type=_positive, default=DEFAULT_FMAX, help="force tolerance (k a)")
    c.add_argument("-o", "--output", default=f"{cls.name}.traj",
                   help=f"trajectory (.traj); the summary goes beside it as .json "
                   f"(default {cls.name}.traj)")
    c.add_argument("--overwrite", action="store_true",
                   help="replace existing outputs (each once its new file is complete)")
    c.add_argument("--quiet", action="store_true")
    c.set_defaults(scene_class=cls)
    return c


def _scene_from_args(parser: argparse.ArgumentParser, args) -> None:
    """Build the scene (its own defaults and cross-checks); a bad value exits 2 naming
    the option, and the namespace gets every resolved parameter."""
    cls = args.scene_class
    given = {name: getattr(args, name) for name in cls.parameters()}
    try:
        scene = cls.create(**given)
    except ParameterError as exc:
        parser.error(f"argument --{exc.parameter.replace('_', '-')}: {exc}")
    except ValueError as exc:
        parser.error(str(exc))
    for name in cls.parameters():
        setattr(args, name, getattr(scene, name))
    args.scene_obj = scene


def parse_args(argv=None) -> argparse.Namespace:
    """The command line, validated (argparse exits with 2 and names a bad option); a
    scene command's namespace holds the built scene (``scene_obj``) and its resolved
    parameters (e.g. the crescent's S = side / 2)."""
    ap = argparse.ArgumentParser(prog="ase-sheet", description="ase_sheet command line")
    try:
        load_plugins()
    except ValueError as exc:
        ap.error(str(exc))
    sub = ap.add_subparsers(dest="command", required=True)
    scene_parsers = {}
    for name, cls in sorted(registered_scenes().items()):
        try:
            scene_parsers[name] = _add_scene_parser(sub, cls)
        except argparse.ArgumentError as exc:  # a parameter named like a command option
            ap.error(f"scene {name!r} ({cls.__module__}): {exc}: rename the parameter")
    z = sub.add_parser("analyze", help="measure a crescent state from a .traj (Sec. IV.A)")
    z.add_argument("trajectory")
    z.add_argument("--frame", type=int, default=-1)
    z.add_argument("--no-figures", action="store_true")
    z.add_argument("--overwrite", action="store_true",
                   help="replace an earlier analysis of this file (its JSON and figures)")
    z.add_argument("--modes", type=_levels, default=0, metavar="K",
                   help="also write the K lowest mode shapes as NAME_modes.traj (frame 0 "
                   "the state, then the state moved along each mode)")
    z.add_argument("--tip-margin", type=_margin, default=4.0, help="a, left out of the beta fits")
    z.add_argument("--dent-margin", type=_margin, default=4.0, help="a, around the potentials")
    st = sub.add_parser("study", help="run a stored, resumable study and write its report")
    st.add_argument("name", choices=["paper", "mini", "graded_large"],
                    help="paper: Secs. IV.B-C; mini: CI size; graded_large: the beta 2.635 "
                    "thickness sweep on a sheet graded to a/8 at the tip")
    st.add_argument("--db", default=None, help="ase.db file or URL (default OUT/study.db)")
    st.add_argument("--out", default=None, help="report folder (default NAME_study)")
    st.add_argument("--side", type=_checked(int, lambda v: v >= MIN_SIDE,
                                            f"an integer >= {MIN_SIDE}"),
                    default=None, help="override the sheet side")
    st.add_argument("--workers", type=_count, default=None, help="processes (default: cores)")
    st.add_argument("--dask", default=None, help="scheduler address, or 'local' (LocalCluster)")
    st.add_argument("--report-only", action="store_true", help="only fit and draw the store")
    ex = sub.add_parser("export", help="write a sheet and its fields for ParaView (meshio)")
    ex.add_argument("trajectory")
    ex.add_argument("output", help="file to write; the suffix picks the format (.vtu, "
                    ".vtk, .xdmf)")
    ex.add_argument("--overwrite", action="store_true", help="replace an existing output")
    ex.add_argument("--frame", type=int, default=-1)
    cmp_ = sub.add_parser("compare", help="compare two study stores state by state")
    cmp_.add_argument("a", help="ase.db file or URL")
    cmp_.add_argument("b", help="ase.db file or URL")
    cmp_.add_argument("--energy-tol", type=_positive, default=None,
                      help="relative energy difference allowed (default: none, bit for bit)")
    cmp_.add_argument("--position-tol", type=_positive, default=None,
                      help="node displacement allowed, a (default: none, bit for bit)")
    args = ap.parse_args(argv)
    if args.command in scene_parsers:
        _scene_from_args(scene_parsers[args.command], args)
    return args


def main(argv=None) -> int:
    args = parse_args(argv)
    if args.command == "study":
        return _study(args)
    if getattr(args, "scene_class", None) is not None:
        return _scene(args)
    if args.command == "analyze":
        return _analyze(args)
    if args.command == "compare":
        return _compare(args)
    if args.command == "export":
        return _export(args)
    return 2  # pragma: no cover


if __name__ == "__main__":
    sys.exit(main())
