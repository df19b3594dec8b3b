"""``ase-sheet <scene>``: a registered scene built from its options, relaxed (holding a
target quantity if asked), checked, measured, and written as a trajectory and a JSON
summary beside it."""

from __future__ import annotations

import argparse
import json
import math
import sys
import warnings
from pathlib import Path

from .. import __version__
from ..budget import SheetTooLarge, require_relaxation
from ..convergence import DEFAULT_FMAX
from ..factorization import default_backend
from ..modes import verdict_line
from ..outputs import OutputError, check_output, check_outputs, write_text
from ..relaxation import METHODS, ConvergenceWarning, Recording
from ..scenes import ParameterError, hold, scene_of
from ..scenes.multilevel import ColdStartStopped, cold_relax, levels_of
from .common import checked, finite, nonnegative, positive, refused


def relax_scene_command(args) -> int:
    """Build a registered scene from its options, relax it (holding a target quantity
    if asked), check, measure, and write the trajectory and a JSON summary."""
    scene = args.scene_obj
    try:  # before any work: a relaxation must never end on a path it cannot write
        out = check_output(args.output, args.overwrite, suffixes=(".traj",))
        out, json_path = check_outputs([out, out.with_suffix(".json")], args.overwrite)
    except OutputError as exc:
        return refused(scene.name, exc)
    nodes = scene.estimated_nodes()
    try:
        if nodes is not None:
            require_relaxation(nodes, args.method, f"the {scene.name}'s sheet",
                               default_backend())
        return _relax_scene(args, scene, out, json_path)
    except SheetTooLarge as exc:  # the estimate above, or a mesh builder's own
        return refused(scene.name, exc)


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
        try:
            atoms, result, check, coarse, (history, search_error) = cold_relax(
                scene, levels, args.start, prepare=prepare, log=log, method=args.method,
                fmax=args.fmax, stop_on_escape=True,
                trajectory=Recording(str(out), overwrite=args.overwrite, checked=True))
        except ColdStartStopped as exc:  # the fine sheet would end the same way
            advice = scene.advice()
            print(f"ase-sheet {scene.name}: {exc}; nothing written"
                  + (f"\n{advice}" if advice else ""), file=sys.stderr)
            return 1
    scene = scene_of(atoms)  # a held quantity moved a parameter
    measurements, error = None, None
    if check.ok or check.branch:
        try:
            measurements = scene.measure(atoms)
        except (ValueError, RuntimeError) as exc:  # reported; the results are written
            error = str(exc)
    clean = None if measurements is None else {
        k: v for k, v in measurements.items() if not k.startswith("_")}
    if result.trajectory and Path(result.trajectory) != out:  # another run took the path
        out = Path(result.trajectory)
        json_path = out.with_suffix(".json")
    summary = _summary(scene, atoms, result, check, coarse, clean, error, history,
                       search_error, out)
    json_path = write_text(json_path, json.dumps(summary, indent=2), args.overwrite)
    _print_outcome(scene, result, check, coarse, measurements, error, held, search_error,
                   summary)
    print(f"wrote {out} and {json_path}")
    return 0 if (result.converged and check.ok and not search_error and not error) else 1


def _summary(scene, atoms, result, check, coarse, clean, error, history, search_error,
             out: Path) -> dict:
    """The JSON summary written beside the trajectory."""
    return {
        "ase_sheet": __version__,
        "scene": {"name": scene.name, **scene.todict()},
        "relaxation": result.todict(),
        "verdict": result.verdict,  # what relax() certified (None: criteria not met)
        "coarse_levels": coarse,
        "check": check.todict(),
        "measurements": clean,
        "measurement_error": error,
        "energy_split": atoms.calc.get_energy_split(atoms),
        "search": history,
        "search_error": search_error,
        "trajectory": str(out),
    }


def _print_outcome(scene, result, check, coarse, measurements, error, held, search_error,
                   summary: dict) -> None:
    """What the run reached, in a few lines: status, verdict, check, measurements."""
    verdict = result.verdict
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
    if not (check.ok or check.branch) and scene.advice():
        print(f"note: {scene.advice()}")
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


def _parameter_type(name: str, kind, meta: dict):
    """The argparse ``type`` of a scene parameter: its kind (int, float, str),
    refused below its declared minimum."""
    lo, excl = meta.get("minimum"), meta.get("exclusive", True)
    if kind not in (int, float):
        return kind
    if lo is None:
        return checked(kind, lambda v: math.isfinite(v), "a finite number")
    rel = ">" if excl else ">="
    return checked(kind, (lambda v: math.isfinite(v) and v > lo) if excl else
                    (lambda v: math.isfinite(v) and v >= lo), f"a number {rel} {lo:g}")


def _base_kind(hint):
    """int, float, str or bool from a field's type hint (``float | None`` -> float)."""
    import typing

    args = [a for a in typing.get_args(hint) if a is not type(None)] or [hint]
    kind = args[0]
    return kind if kind in (int, float, str, bool) else str


def add_scene_parser(sub, cls) -> argparse.ArgumentParser:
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
            kind = finite
        else:
            lo, hi = spec.bounds
            kind = checked(float, lambda v, lo=lo, hi=hi: lo < v < hi,
                            f"a value in ({lo:g}, {hi:g})")
        c.add_argument(f"--{q.replace('_', '-')}", dest=f"hold_{q}", type=kind, default=None,
                       metavar=q.upper(),
                       help=f"hold {q} at this value by adjusting {spec.parameter} "
                       f"(tolerance {spec.tol:g}){': ' + spec.help if spec.help else ''}")
    c.add_argument("--coarse-levels", type=nonnegative, default=None, metavar="N",
                   help="relax the scene's N coarser levels first (a multilevel start: "
                   "the same physical scene on coarser lattices; default: as many as "
                   f"the scene offers, up to {cls.coarse_levels}; 0: the start state "
                   "itself)")
    c.add_argument("--method", default="newton", choices=list(METHODS))
    c.add_argument("--fmax", type=positive, default=DEFAULT_FMAX, help="force tolerance (k a)")
    c.add_argument("-o", "--output", default=f"{cls.name}.traj",
                   help=f"trajectory (.traj); the summary goes beside it as .json "
                   f"(default {cls.name}.traj)")
    c.add_argument("--overwrite", action="store_true",
                   help="replace existing outputs (each once its new file is complete)")
    c.add_argument("--quiet", action="store_true")
    c.set_defaults(scene_class=cls)
    return c


def scene_from_args(parser: argparse.ArgumentParser, args) -> None:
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
