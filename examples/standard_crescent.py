"""The paper's standard crescent (side 60, h = 0.102 a, S = 30 a, A = 1), relaxed and
measured: the Python version of ``ase-sheet crescent && ase-sheet analyze``.

    python examples/standard_crescent.py [-o standard.traj]
    python examples/standard_crescent.py --side 20 --separation 10 --amplitude 0.003  # seconds
    python examples/standard_crescent.py --state crescent.traj --markdown   # measure only

About 2 minutes on 2 cores.  Writes the trajectory, ``standard_analysis.json`` and the
three figures next to it, and prints the measurements with the state's convergence;
``--markdown`` prints them as the table of docs/results/standard_crescent.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from ase_sheet import crescent, relax
from ase_sheet.analysis.state import to_json
from ase_sheet.outputs import OutputError, check_outputs, write_text
from ase_sheet.relaxation import Recording
from ase_sheet.scenes.crescent import analyze, write_figures

#: The paper's values where it gives them (Sec. IV.A; beta of the medium series).
PAPER = {"beta": "2.743 (medium series)", "top3": "~75 %", "fit": "<= 1e-2"}


def markdown(r: dict) -> str:
    """The measurements of ``analyze`` as a Markdown table beside the paper's."""
    w, b, s = r["width"], r["beta"], r["state"]
    rc = " / ".join(f"{v:.2f}" for v in r["crescent_radius"].values())
    one = " / ".join("yes" if v else "no" for v in r["flags"]["crescent_line_one_sided"].values())
    split = ", ".join(f"{k} {v:.4e}" for k, v in s["energy_split"].items())
    rows = [
        ("state", f"{'converged' if r['flags']['converged'] else 'NOT converged'}: fmax "
                  f"{s['fmax']:.1e} k a, net force {s['net_force']:.1e}", "—"),
        ("energy", f"{s['energy']:.10e} k a² ({split})", "—"),
        ("deformation angle beta", f"{b['beta']:.4f} rad (fit residuals "
         f"{b['residual_concave']:.3f} a concave, {b['residual_convex']:.3f} a convex)",
         PAPER["beta"]),
        ("tip curvature", f"{w['tip_curvature']:.4f} /a = {w['tip_curvature_h']:.5f} /h",
         "— (Fig. 4)"),
        ("width 1/abs(C_tip)", f"{w['width']:.2f} a = {w['width_h']:.1f} h", "—"),
        ("sharp tip (abs(C_tip) / median abs(C_par))", f"{w['tip_prominence']:.0f}", "—"),
        ("R_c, " + " / ".join(r["crescent_radius"]), f"{rc} a (one-sided: {one})", "—"),
        ("stretching share of the top 3 % of nodes",
         f"{100 * r['stretching']['top3_share']:.1f} %", PAPER["top3"]),
        ("max abs(b2), abs(b3) of the curvature fits", f"{w['fit_quality_max_b2_b3']:.1e}",
         PAPER["fit"]),
    ]
    lines = ["| quantity | ours | paper |", "|---|---|---|"]
    lines += [f"| {q} | {o} | {p} |" for q, o, p in rows]
    return "\n".join(lines)


def main(argv=None) -> dict:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("-o", "--output", default="standard.traj")
    ap.add_argument("--side", type=int, default=60)
    ap.add_argument("--separation", type=float, default=30.0, help="S (a)")
    ap.add_argument("--amplitude", type=float, default=1.0, help="A (k a^10)")
    ap.add_argument("--state", default=None, help="measure this .traj instead of relaxing")
    ap.add_argument("--markdown", action="store_true", help="print the table of the docs")
    ap.add_argument("--overwrite", action="store_true", help="replace existing outputs")
    args = ap.parse_args(argv)
    path = args.state
    stem = Path(path or args.output).with_suffix("")
    try:  # before any work: the trajectory (when relaxing) and the analysis
        check_outputs(([] if path else [args.output])
                      + [stem.with_name(stem.name + "_analysis.json")], args.overwrite)
    except OutputError as exc:
        ap.error(str(exc))
    if path is None:
        # default: side 60, h = 0.102, S = 30, A = 1 (beta ~ 2.74)
        atoms = crescent(side=args.side, separation=args.separation, amplitude=args.amplitude)
        rec = Recording(args.output, overwrite=args.overwrite)
        result = relax(atoms, fmax=1e-9, trajectory=rec)
        print(f"relaxed: converged {result.converged}, fmax {result.fmax:.1e}, "
              f"{result.wall_time:.0f} s")
        path = args.output
    r = analyze(path)
    write_text(stem.with_name(stem.name + "_analysis.json"), to_json(r))
    figures = write_figures(r, stem)
    if args.markdown:
        print(markdown(r))
    w = r["width"]
    print(
        f"beta {r['beta']['beta']:.4f} rad, tip curvature {w['tip_curvature']:.4f}/a "
        f"({w['tip_curvature_h']:.4f}/h), width {w['width']:.2f} a"
    )
    print("R_c: " + ", ".join(f"{k} {v:.2f} a" for k, v in r["crescent_radius"].items()))
    print(f"top 3 % of nodes: {100 * r['stretching']['top3_share']:.1f} % of stretching energy")
    print("figures: " + ", ".join(figures))
    return r


if __name__ == "__main__":
    main()
