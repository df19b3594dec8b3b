"""Which minima coexist at a point of a study: a multi-start search, every state
certified (ase_sheet.modes) and measured.

    python examples/branches.py --db paper_study/study.db \\
        --point h_S30_medium/rule#0 --point S_h0.127/rule#3 [--out branches.md]

For each stored point: its published state (re-certified), cold starts from the
scene's own starts (cone, dents), the published state moved along its lowest mode by
+/- 1 a (largest node) and relaxed, and continuation from both sides (the series'
neighbouring stored states moved to this point's parameters).  Every start is relaxed
by Newton to fmax 1e-9 (leaving saddles) and measured; the table lists each with its
energy (relative to the published state), beta, width, lowest reduced eigenvalue and
verdict, and which distinct minima they are (states within 1e-3 a of each other, or of
each other's image under the forcing's symmetry (x, y, z) -> (-x, y, -z), count as
one).  Any scene whose measurements hold a beta and a width (the crescent's).
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings

import numpy as np

from ase_sheet.mesh.lattice import rest_positions
from ase_sheet.modes import lowest_modes
from ase_sheet.outputs import check_output, write_text
from ase_sheet.relaxation import ConvergenceWarning, relax
from ase_sheet.scenes import cold_relax, scene_class, scene_of
from ase_sheet.studies.store import StudyStore

#: How far a start is moved along the published state's lowest mode (largest node, a).
MODE_STEP = 1.0
#: States closer than this (largest node distance, a) are one minimum.
SAME = 1e-3


def _relaxed(atoms, fmax: float):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return relax(atoms, fmax=fmax, log=None)


def starts(store: StudyStore, series: str, index: int, fmax: float):
    """(label, atoms, RelaxResult) for every start of the point."""
    row = store.find(series, index)
    if row is None:
        raise SystemExit(f"{store.url}: no point {series}#{index}")
    published = store.atoms(row)
    scene = scene_class(row.get("scene", "crescent")).from_dict(store.parameters(row))
    yield "published", published, _relaxed(published, fmax)
    for start in scene.starts:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            atoms, result, *_ = cold_relax(scene, start=start, fmax=fmax, log=None)
        yield f"cold, {start}", atoms, result
    mode = lowest_modes(published, k=1).modes[0]
    for sign in (1.0, -1.0):
        atoms = published.copy()
        atoms.calc = None
        scene.apply(atoms)
        atoms.positions = published.positions + sign * MODE_STEP * mode / np.abs(mode).max()
        yield f"lowest mode {'+' if sign > 0 else '-'}", atoms, _relaxed(atoms, fmax)
    for side, j in (("from below", index - 1), ("from above", index + 1)):
        other = store.find(series, j)
        if other is None:
            continue
        atoms = store.atoms(other)
        scene.apply(atoms)  # this point's parameters, the neighbour's positions
        yield f"continued {side} (#{j})", atoms, _relaxed(atoms, fmax)


def _image(atoms) -> np.ndarray:
    """The state under the forcing's symmetry (x, y, z) -> (-x, y, -z) (the dents
    start has it): node i goes where the node at (-x, y) of the flat sheet sits."""
    flat = rest_positions(atoms.info["ase_sheet"])[:, :2]
    key = {tuple(k): n for n, k in enumerate(np.round(flat, 6).tolist())}
    partner = np.array([key[tuple(k)] for k in np.round(flat * [-1, 1], 6).tolist()])
    return atoms.positions[partner] * [-1.0, 1.0, -1.0]


def _match(found: list, atoms) -> tuple[int | None, bool]:
    """(which found minimum ``atoms`` is, whether as its image), or (None, False)."""
    for mirrored, pos in ((False, atoms.positions), (True, _image(atoms))):
        for k, x in enumerate(found):
            if np.abs(x - pos).max() < SAME:
                return k, mirrored
    return None, False


def table(store: StudyStore, point: str, fmax: float, log) -> list[str]:
    series, index = point.rsplit("#", 1)
    rows, found = [], []
    reference = None
    for label, atoms, result in starts(store, series, int(index), fmax):
        t = result.wall_time
        m = scene_of(atoms).measure(atoms)
        beta = m.get("beta", {}).get("beta", float("nan"))
        width = m.get("width", {}).get("width", float("nan"))
        if reference is None:
            reference = result.energy
        v = result.verdict or {}
        same, image = _match(found, atoms)
        if same is None and result.converged and v.get("kind") == "minimum":
            found.append(atoms.positions.copy())
            same = len(found) - 1
        low = v.get("lowest") or [float("nan")]
        rows.append(f"| {label} | {result.status} | {v.get('kind', '-')} | {low[0]:.3e} | "
                    f"{(result.energy - reference) / abs(reference):+.3e} | {beta:.4f} | "
                    f"{width:.3f} | {'' if same is None else chr(65 + same)}"
                    f"{' (image)' if image else ''} | {t:.1f} |")
        if log:
            log.write(f"{point}: {rows[-1]}\n")
            log.flush()
    head = [f"### {point}", "",
            "| start | status | verdict | lowest eig. (k) | (E - E_published) / E | beta | "
            "width (a) | minimum | s |", "|---|---|---|---|---|---|---|---|---|"]
    return head + rows + ["", f"{len(found)} distinct minimum/minima (nodes within "
                          f"{SAME:g} a count as one; \"image\": the same state under "
                          "(x, y, z) -> (-x, y, -z), the forcing's symmetry, where the "
                          "crescent's measurements look at the wrong side).", ""]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--db", required=True, help="a study store (ase.db)")
    ap.add_argument("--point", action="append", required=True, metavar="SERIES#INDEX")
    ap.add_argument("--fmax", type=float, default=1e-9)
    ap.add_argument("--out", default=None, help="write the tables here (Markdown)")
    ap.add_argument("--overwrite", action="store_true")
    args = ap.parse_args(argv)
    if args.out:
        check_output(args.out, args.overwrite)
    store = StudyStore(args.db, create=False)
    t0 = time.perf_counter()
    lines = []
    for point in args.point:
        lines += table(store, point, args.fmax, sys.stderr)
    lines.append(f"Search time: {time.perf_counter() - t0:.0f} s.")
    text = "\n".join(lines) + "\n"
    print(text)
    if args.out:
        write_text(args.out, text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
