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
import errno
import sys
import warnings

from .. import __version__
from ..faults import SettingError
from ..outputs import OutputMoved, quiet
from ..scenes import load_plugins, registered_scenes
from ..studies.registry import registered_studies, study_factory
from .common import checked, count, margin, positive
from .file_commands import analyze, compare, export
from .scene_command import add_scene_parser, relax_scene_command, scene_from_args
from .study_command import study

#: The commands that are not scenes (a scene may not take their names).
COMMANDS = ("analyze", "study", "export", "compare")

#: ``analyze --modes`` at most: the lowest modes say what a state is; past a hundred the
#: Lanczos basis (2K + 8 vectors of the sheet) and the frames grow without telling more.
MAX_MODES = 100


def parse_args(argv=None) -> argparse.Namespace:
    """The command line, validated (argparse exits with 2 and names a bad option); a
    scene command's namespace holds the built scene (``scene_obj``) and its resolved
    parameters (e.g. the crescent's S = side / 2)."""
    ap = argparse.ArgumentParser(prog="ase-sheet", description="ase_sheet command line")
    ap.add_argument("--version", action="version", version=f"ase-sheet {__version__}")
    try:
        load_plugins()
    except ValueError as exc:
        ap.error(str(exc))
    sub = ap.add_subparsers(dest="command", required=True)
    scene_parsers = {}
    for name, cls in sorted(registered_scenes().items()):
        if name in COMMANDS:
            ap.error(f"scene {name!r} ({cls.__module__}) is named like the command "
                     f"'ase-sheet {name}': rename the scene")
        try:
            scene_parsers[name] = add_scene_parser(sub, cls)
        except argparse.ArgumentError as exc:  # a parameter named like a command option
            ap.error(f"scene {name!r} ({cls.__module__}): {exc}: rename the parameter")
    z = sub.add_parser("analyze", help="measure a state from a .traj with its scene's measurements")
    z.add_argument("trajectory")
    z.add_argument("--frame", type=int, default=-1)
    z.add_argument("--no-figures", action="store_true")
    z.add_argument("--overwrite", action="store_true",
                   help="replace an earlier analysis of this file (its JSON and figures)")
    z.add_argument("--modes", type=checked(int, lambda v: 0 <= v <= MAX_MODES,
                                           f"an integer from 0 to {MAX_MODES}"),
                   default=0, metavar="K",
                   help="also write the K lowest mode shapes as NAME_modes.traj (frame 0 "
                   "the state, then the state moved along each mode; at most "
                   f"{MAX_MODES}: each costs a Lanczos vector and a frame of the sheet)")
    z.add_argument("--tip-margin", type=margin, default=4.0, help="a, left out of the beta fits")
    z.add_argument("--dent-margin", type=margin, default=4.0, help="a, around the potentials")
    st = sub.add_parser("study", help="run a stored, resumable study and write its report")
    st.add_argument("name", choices=sorted(registered_studies()),
                    help="a registered study (entry point group ase_sheet.studies)")
    st.add_argument("--db", default=None, help="ase.db file or URL (default OUT/study.db)")
    st.add_argument("--out", default=None, help="report folder (default NAME_study)")
    st.add_argument("--side", type=count, default=None, help="override the sheet side")
    st.add_argument("--workers", type=count, default=None, help="processes (default: cores)")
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
    cmp_.add_argument("--energy-tol", type=positive, default=None,
                      help="relative energy difference allowed (default: none, bit for bit)")
    cmp_.add_argument("--position-tol", type=positive, default=None,
                      help="node displacement allowed, a (default: none, bit for bit)")
    given = sys.argv[1:] if argv is None else list(argv)
    first = next((a for a in given if not a.startswith("-")), None)
    if first is not None and first not in sub.choices:  # before argparse's "invalid choice"
        ap.error(f"{first!r} is no command or scene; the scenes here: "
                 f"{', '.join(sorted(scene_parsers)) or 'none'}.  A scene of your own is "
                 "offered once its module is imported: name it in ASE_SHEET_MODULES "
                 "(comma-separated), or by an entry point of group ase_sheet.scenes")
    args = ap.parse_args(argv)
    if args.command in scene_parsers:
        scene_from_args(scene_parsers[args.command], args)
    if args.command == "study":
        try:
            args.plan = study_factory(args.name)(**({"side": args.side} if args.side else {}))
        except ValueError as exc:  # a side the study's scene refuses
            st.error(f"argument --side: {exc}")
    return args


def main(argv=None) -> int:
    """Run one command; its exit status (0 done, 1 done but not converged or checked,
    2 refused, 130 interrupted).  Progress output to a reader that has gone stops
    quietly and the work goes on; a full disk or a file-size limit is one line."""
    streams = sys.stdout, sys.stderr
    sys.stdout, sys.stderr = quiet(sys.stdout), quiet(sys.stderr)
    command = "ase-sheet"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("always", OutputMoved)
            show = warnings.showwarning
            warnings.showwarning = _one_line(show)
            args = parse_args(argv)
            command = f"ase-sheet {args.command}"
            return _dispatch(args)
    except SettingError as exc:  # an environment variable, met wherever it is read
        print(f"{command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"\n{command}: interrupted (finished files are kept; a study resumes "
              "from its store)", file=sys.stderr)
        return 130
    except OSError as exc:
        if exc.errno not in _WRITE_ERRORS:
            raise
        where = f" {exc.filename}" if exc.filename else ""
        print(f"{command}: error: cannot write{where}: {exc.strerror} (files written "
              "before are kept; a study resumes from its store)", file=sys.stderr)
        return 2
    finally:
        sys.stdout.flush()
        sys.stdout, sys.stderr = streams


#: errno values of a write the machine refuses: the disk full, a quota, a file-size limit
#: (``ulimit -f``), a read-only file system
_WRITE_ERRORS = {errno.ENOSPC, errno.EDQUOT, errno.EFBIG, errno.EROFS}


def _one_line(show):
    def showwarning(message, category, filename, lineno, file=None, line=None):
        if issubclass(category, OutputMoved):
            print(f"ase-sheet: warning: {message}", file=sys.stderr)
        else:
            show(message, category, filename, lineno, file, line)

    return showwarning


def _dispatch(args) -> int:
    if args.command == "study":
        return study(args)
    if getattr(args, "scene_class", None) is not None:
        return relax_scene_command(args)
    if args.command == "analyze":
        return analyze(args)
    if args.command == "compare":
        return compare(args)
    if args.command == "export":
        return export(args)
    return 2  # pragma: no cover
