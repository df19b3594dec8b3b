"""``ase-sheet analyze``, ``export`` and ``compare``: commands on stored states."""

from __future__ import annotations

import sys
from pathlib import Path

from ..analysis.fields import EXPORT_SUFFIXES, write_fields
from ..analysis.mode_shapes import write_mode_shapes
from ..analysis.state import StateError, load_state, state_summary, to_json
from ..modes import lowest_modes
from ..outputs import OutputError, check_output, check_outputs, publish, staged, write_text
from ..scenes import scene_of
from ..studies.compare import compare_stores, format_comparison
from ..studies.store import StoreError
from ..trust import UntrustedModule
from .common import refused


def analyze(args) -> int:
    path = Path(args.trajectory)
    if not path.is_file():
        return refused("analyze", f"no such file: {path}")
    stem = path.with_suffix("")
    if args.frame != -1:
        stem = stem.with_name(f"{stem.name}_frame{args.frame}")
    json_path = stem.with_name(stem.name + "_analysis.json")
    modes_path = stem.with_name(stem.name + "_modes.traj")
    try:
        check_outputs([json_path, *([modes_path] if args.modes else [])], args.overwrite)
    except OutputError as exc:
        return refused("analyze", exc)
    try:
        atoms = load_state(path, frame=args.frame)
    except StateError as exc:
        print(f"ase-sheet analyze: {exc}", file=sys.stderr)
        return 2
    try:
        scene = scene_of(atoms)
    except UntrustedModule as exc:  # refused, not measured as if it had no scene
        return refused("analyze", f"{path}: {exc}")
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
            return refused("analyze", exc)
    if args.modes and verdict.modes is not None:
        verdict.modes, verdict.lowest = verdict.modes[:args.modes], verdict.lowest[:args.modes]
        figures.append(str(write_mode_shapes(modes_path, atoms, verdict, args.overwrite)))
    json_path = write_text(json_path, to_json(result), args.overwrite)
    flags = result["flags"]
    state = result["state"]
    print(
        f"state: fmax {state['fmax']:.2e}, net force {state['net_force']:.2e}, "
        f"{'converged' if flags['converged'] else 'NOT converged'} ({flags['converged_note']})"
    )
    print(f"stationary point: {verdict.line()}")
    curv = result.get("curvature")
    if curv and not flags.get("lattice_continuum", True):
        print(f"warning: {curv['beyond_lattice']} triangles curve beyond their lattice spacing "
              f"(|k| up to {curv['max_abs']:.3g} / a): there the lattice is no continuum")
    if scene is not None:
        print(f"{scene.name}: {scene.check(atoms).message}")
        for line in scene.describe(result):
            print(line)
    print("wrote " + ", ".join([str(json_path), *figures]))
    ok = flags["converged"] and verdict.kind == "minimum" and (scene is None
                                                                or scene.ok(result))
    return 0 if ok else 1


def export(args) -> int:
    source = Path(args.trajectory)
    if not source.is_file():
        return refused("export", f"no such file: {source}")
    try:  # before reading anything
        out = check_output(args.output, args.overwrite, suffixes=EXPORT_SUFFIXES)
        if out.exists() and out.resolve() == source.resolve():
            raise OutputError(out, f"{out} is the file being exported: name another")
        atoms = load_state(source, args.frame)
        out = write_fields(out, atoms, overwrite=args.overwrite)
    except (OutputError, StateError, ImportError) as exc:
        return refused("export", exc)
    print(f"wrote {out} ({len(atoms)} nodes; point data: energies, densities and the "
          "displacement where the rest state is kept; cell data: curvatures, strain, stress "
          "and bending moments)")
    return 0


def compare(args) -> int:
    try:
        c = compare_stores(args.a, args.b)
    except StoreError as exc:
        return refused("compare", exc)
    if not (c.n_common or c.only_a or c.only_b):
        return refused("compare", f"{args.a} and {args.b} hold no points: nothing to "
                        "compare")
    print(format_comparison(c, args.a, args.b))
    if args.energy_tol is None and args.position_tol is None:
        return 0 if c.identical() else 1
    ok = c.within(args.energy_tol or 0.0, args.position_tol or 0.0)
    print(f"within energy {args.energy_tol or 0:g} and position {args.position_tol or 0:g} a: {ok}")
    return 0 if ok else 1
