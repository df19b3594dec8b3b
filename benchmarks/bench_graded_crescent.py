"""The standard crescent on graded sheets (issue 14) against the uniform a/2 sheet, side
by side in one run.

    python benchmarks/bench_graded_crescent.py [--radii 7 10 14 20] [--levels 1 2 3]
        [--level-radius 20] [--far 28 28,20 28,24 28,24,20 28,25.5,23]
        [--no-side-120] [--side-240] [--chart PNG] [--out MD]

One cold start of the standard scene (side 60, h 0.102, S 30, A 1; its multilevel
path), then from that state, each relaxed by Newton to fmax 1e-9:

* the same physical scene on the uniform a/2 lattice: side 120 with h, S, xi doubled in
  its lattice units and A x 256 (the exact similarity; its coarser level is the
  standard scene), prolonged from the side-60 state (``CrescentScene.prolong``:
  quadratically since 68b2fe8, linear midpoints before; the graded sheets always by
  the quadratic since dc71903);
* graded sheets: the disc of radius r (a) about x = 0.73 S refined once (a/2), for each
  ``--radii``; and at ``--level-radius`` refined 1, 2, 3 times (a/2, a/4, a/8 at the
  tip, each level inside half the previous radius), for the width's convergence in the
  spacing with a Richardson extrapolation;
* graded sheets with every ring far from the tip (``--far``: each level's radius, the
  outermost first, evenly spaced: ``tip_inner``), the width by tip spacing beside the
  uniform sheets'.

Every state is measured as the paper study does (margins 4 a); R_c counts rows of a/2
on every sheet (``row_spacing`` 0.5: the side-120 rows), so that the points are the
same.  Printed: nodes, the fine level's wall time and Newton steps, E (k a^2, physical
units: side 120's divided by 4), beta, width/h, R_c/S for the three point choices,
fmax; then each row against side 120.
"""

from __future__ import annotations

import argparse
import math
import sys
import time

from _out import Lines

from ase_sheet.relaxation import relax
from ase_sheet.scenes import cold_relax
from ase_sheet.scenes.crescent import CrescentScene

#: The published side-120 row of docs/benchmarks/speed_accuracy.md (its lattice axis keeps xi = 1
#: in each lattice's units, i.e. 0.5 a here, and matches beta by A): quoted, not rerun.
PUBLISHED_120 = {"beta": 2.7423, "width_h": 53.531, "rc_s": (0.1744, 0.1770, 0.1830)}


def _row(label: str, scene, atoms, res, wall: float, scale: float,
         rows_of_a: bool = False) -> dict:
    """Measurements in physical units (``scale``: the lattice unit in a); R_c's rows
    of a/2, or of a on the uniform a sheet (``rows_of_a``: it has no others)."""
    m = scene.measure(atoms, tip_margin=4.0 / scale, dent_margin=4.0 / scale,
                      row_spacing=None if rows_of_a else 0.5 / scale)
    S = scene.separation
    m_a = scene.measure(atoms, tip_margin=4.0 / scale, dent_margin=4.0 / scale,
                        row_spacing=1.0 / scale)
    return {
        "rc_s_a": tuple(v / S for v in m_a["crescent_radius"].values()),
        "label": label, "nodes": len(atoms), "wall": wall, "steps": res.steps,
        "energy": res.energy * scale**2, "fmax": res.fmax,
        "beta": m["beta"]["beta"], "width_h": m["width"]["width_h"],
        "rc_s": tuple(v / S for v in m["crescent_radius"].values()),
        "tip_x": m["width"]["tip_x"] * scale, "ok": scene.ok(m),
    }


def chart(rows: list[dict], path: str) -> None:
    """Width/h and energy, relative to the most resolved sheet (the last uniform one if
    side 240 ran, else the deepest graded one), against nodes and against wall time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ref = next((q for q in rows if q["label"].startswith("uniform a/4")), rows[-1])
    fig, axes = plt.subplots(1, 2, figsize=(10, 4.2))
    for ax, xkey, xlabel in ((axes[0], "nodes", "nodes"),
                             (axes[1], "wall", "wall s (the fine level's Newton)")):
        for key, mark in (("width_h", "o"), ("energy", "s")):
            for q in rows:
                if q is ref:
                    continue
                err = abs(q[key] / ref[key] - 1)
                c = "C0" if q["label"].startswith("uniform") else "C1"
                ax.plot(q[xkey], max(err, 1e-6), mark, color=c, mfc="none" if key ==
                        "energy" else c)
                ax.annotate(q["label"].split(" (")[0].replace("graded, ", ""),
                            (q[xkey], max(err, 1e-6)), fontsize=6, xytext=(3, 2),
                            textcoords="offset points")
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel(xlabel)
        ax.set_ylabel(f"|relative error| against {ref['label']}")
    axes[0].plot([], [], "o", color="C0", label="uniform, width/h")
    axes[0].plot([], [], "o", color="C1", label="graded, width/h")
    axes[0].plot([], [], "s", color="k", mfc="none", label="energy")
    axes[0].legend(fontsize=7)
    fig.suptitle("the standard crescent: resolution against cost (every state at fmax "
                 "<= 1e-9)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--radii", type=float, nargs="+", default=[7.0, 10.0, 14.0, 20.0])
    ap.add_argument("--levels", type=int, nargs="+", default=[1, 2, 3])
    ap.add_argument("--level-radius", type=float, default=20.0)
    ap.add_argument("--far", nargs="*", default=["28", "28,20", "28,24", "28,24,20",
                                                  "28,25.5,23"],
                    help="graded sheets by their levels' radii (a), outermost first")
    ap.add_argument("--no-side-120", action="store_true")
    ap.add_argument("--side-240", action="store_true",
                    help="also the uniform a/4 sheet (side 240, from side 120's state)")
    ap.add_argument("--chart", help="PNG: width and energy error against nodes and time")
    ap.add_argument("--out", help="also write the table to this file")
    args = ap.parse_args(argv)
    say = Lines()

    standard = CrescentScene.create()
    t = time.perf_counter()
    base, res, check, _, _ = cold_relax(standard, fmax=1e-9, log=None)
    cold = time.perf_counter() - t
    if not check.ok:
        raise SystemExit(f"the standard scene's cold start failed its check: {check.message}")
    print(f"standard scene cold: {cold:.1f} s", file=sys.stderr)
    rows = [_row("uniform a (side 60; R_c rows of a)", standard, base, res, cold, 1.0,
                 rows_of_a=True)]

    def fine(label: str, scene, scale: float = 1.0, source=None):
        t = time.perf_counter()
        atoms = scene.prolong(base if source is None else source)
        r = relax(atoms, fmax=1e-9, prelude=None, log=None)
        wall = time.perf_counter() - t
        rows.append(_row(label, scene, atoms, r, wall, scale))
        print(f"{label}: {wall:.1f} s, {r.steps} steps, {r.status}", file=sys.stderr)
        return atoms

    if not args.no_side_120 or args.side_240:
        s120 = standard.replace(side=120, thickness=0.204, separation=60.0, amplitude=256.0,
                                xi=2.0)
        if s120.coarser() != standard:
            raise SystemExit("side 120's coarser level is not the standard scene")
        a120 = fine("uniform a/2 (side 120)", s120, scale=0.5)
        if args.side_240:
            s240 = s120.replace(side=240, thickness=0.408, separation=120.0,
                                amplitude=256.0**2, xi=4.0)
            if s240.coarser() != s120:
                raise SystemExit("side 240's coarser level is not side 120")
            fine("uniform a/4 (side 240)", s240, scale=0.25, source=a120)
    for r in args.radii:
        fine(f"graded, r = {r:g}, a/2", standard.replace(tip_radius=r))
    for n in args.levels:
        if n == 1 and args.level_radius in args.radii:
            continue
        fine(f"graded, r = {args.level_radius:g}, a/{2**n}",
             standard.replace(tip_radius=args.level_radius, tip_levels=n))

    far = []
    for spec in args.far:
        radii = [float(x) for x in spec.split(",")]
        scene = standard.replace(tip_radius=radii[0], tip_levels=len(radii),
                                 tip_inner=radii[-1] if len(radii) > 1 else None)
        if any(abs(a - b) > 1e-9 for a, b in zip(scene.tip_radii, radii, strict=True)):
            raise SystemExit(f"--far {spec}: the radii must be evenly spaced")
        fine(f"graded, r = {spec.replace(',', '/')}, a/{2 ** len(radii)}", scene)
        far.append(rows[-1])

    say("| sheet | nodes | wall s | Newton steps | E (k a^2) | beta | width/h | "
        "R_c/S (rows 1-3; rows 2-4; rows 1,3,5) | fmax | crescent |")
    say("|---|---|---|---|---|---|---|---|---|---|")
    for q in rows:
        rc = "; ".join(f"{v:.4f}" for v in q["rc_s"])
        say(f"| {q['label']} | {q['nodes']} | {q['wall']:.1f} | {q['steps']} | "
            f"{q['energy']:.10e} | {q['beta']:.4f} | {q['width_h']:.3f} | {rc} | "
            f"{q['fmax']:.1e} | {'yes' if q['ok'] else 'NO'} |")
    say()
    say("(the first row's wall time is its cold start; every other row's is its own "
        "Newton from the side-60 state, prolonged; side 240's from side 120's)")
    say()
    say("R_c/S on rows of a (the paper's points on every sheet):")
    say()
    say("| sheet | rows 1-3 | rows 2-4 | rows 1,3,5 |")
    say("|---|---|---|---|")
    for q in rows:
        say(f"| {q['label']} | " + " | ".join(f"{v:.4f}" for v in q["rc_s_a"]) + " |")
    refs = [(q["label"], q) for q in rows if q["label"].startswith("uniform a/2")]
    refs.append(("docs/benchmarks/speed_accuracy.md side 120 (xi 0.5 a, beta matched; quoted)",
                 PUBLISHED_120))
    for name, ref in refs:
        say()
        say(f"Against {name}:")
        say()
        say("| sheet | nodes / side 120's | width/h | R_c/S rows 1-3 | rows 2-4 | rows 1,3,5 |")
        say("|---|---|---|---|---|---|")
        n120 = next((q["nodes"] for q in rows if q["label"].startswith("uniform a/2")),
                    3 * 120 * 121 + 1)
        for q in rows:
            if q is ref:
                continue
            d = [100 * (a / b - 1) for a, b in zip(q["rc_s"], ref["rc_s"], strict=True)]
            say(f"| {q['label']} | {q['nodes'] / n120:.2f} | "
                f"{100 * (q['width_h'] / ref['width_h'] - 1):+.2f} % | "
                + " | ".join(f"{x:+.2f} %" for x in d) + " |")
    levels = [q for q in rows if q["label"].startswith(f"graded, r = {args.level_radius:g}, a/")]
    levels.sort(key=lambda q: int(q["label"].rsplit("/", 1)[1]))
    if len(levels) >= 3:
        w = [q["width_h"] for q in levels[-3:]]
        say()
        d1, d2 = w[0] - w[1], w[1] - w[2]
        tips = ", ".join(q["label"].rsplit(", ", 1)[1] for q in levels[-3:])
        if d1 * d2 > 0 and abs(d2) < abs(d1):
            p = math.log2(d1 / d2)
            ext = w[2] - d2 / (2**p - 1)
            say(f"width/h at the tip spacings {tips}: " + ", ".join(f"{x:.3f}" for x in w)
                + f"; observed order {p:.2f}, Richardson extrapolation {ext:.3f} "
                f"(|extrapolated - finest| = {abs(ext - w[2]):.3f}; the last step "
                f"changed it by {abs(d2):.3f})"
                + ("; an order this far above the discretisation's 2 says the finest two "
                   "agree, not that the error falls that fast" if p > 4 else ""))
        else:
            say("width/h at the three finest tip spacings: "
                + ", ".join(f"{x:.3f}" for x in w) + ": not monotonically converging, "
                "no extrapolation")
    if far:
        say()
        say("width/h by the spacing at the tip, sheets with every ring at least "
            f"{min(min(float(x) for x in spec.split(',')) for spec in args.far):g} a from "
            "the disc centre (and the uniform sheets):")
        say()
        say("| tip spacing | uniform | graded, rings far | mean of all | spread |")
        say("|---|---|---|---|---|")
        for n in (1, 2, 3, 4):
            uni = [q["width_h"] for q in rows if q["label"].startswith(f"uniform a/{2**n} ")]
            gr = [q["width_h"] for q in far if q["label"].endswith(f"a/{2**n}")]
            allw = uni + gr
            if allw:
                say(f"| a/{2**n} | " + (", ".join(f"{w:.3f}" for w in uni) or "-") + " | "
                    + (", ".join(f"{w:.3f}" for w in gr) or "-") + f" | "
                    f"{sum(allw) / len(allw):.3f} | {max(allw) - min(allw):.3f} |")
    if args.chart:
        chart(rows, args.chart)
        say()
        say(f"chart: {args.chart}")
    say.write(args.out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
