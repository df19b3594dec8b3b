"""analyze(): every crescent measurement of one state (paper Sec. IV.A), as a
JSON-ready dict, plus the figures.  The state is read by
:func:`ase_sheet.analysis.state.load_state` (an Atoms or a ``.traj`` frame).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from ase import Atoms

from ...analysis.state import load_state
from ...convergence import convergence_of
from ...mesh.lattice import Topology
from ...outputs import save_figure
from .measure import (
    TIP_PROMINENCE,
    check_crescent,
    crescent_radius,
    curvature_profile,
    node_areas,
    tip_prominence,
    top_share,
)
from .profile import deformation_angle

#: Width (in lattice spacings at the tip) below which a crescent is flagged as
#: lattice-limited.
LATTICE_WIDTH = 3.0


def _state_record(atoms: Atoms, check) -> dict:
    """The units, the scene, how converged the state is, its energy and the check."""
    conv = convergence_of(atoms)
    return {
        "units": {"length": "a", "curvature": "1/a", "energy": "k a^2", "angle": "rad"},
        "scene": atoms.info.get("crescent", {}),
        "state": {
            "fmax": conv["fmax"],
            "net_force": conv["net_force"],
            "target_fmax": conv["target_fmax"],
            "target_net": conv["target_net"],
            "energy": float(atoms.get_potential_energy()),
            "energy_split": atoms.calc.get_energy_split(atoms),
            "relaxation": atoms.info.get("relaxation"),
        },
        "flags": {
            "converged": conv["converged"],
            "converged_note": conv["note"],
            "crescent_found": check.found,
            "crescent_message": check.message,
        },
    }


def analyze(source, frame: int = -1, tip_margin: float = 4.0, dent_margin: float = 4.0,
            row_spacing: float | None = None) -> dict:
    """All Sec. IV.A measurements of a crescent state; lengths in lattice units (a),
    curvatures in 1/a, energies in k a^2, angles in rad.  Also ``*_h`` values in units
    of the thickness h, as the paper plots them.  ``row_spacing``: the lattice whose
    rows R_c's point choices count (default: the sheet's spacing, or the one a graded
    sheet was refined from: the same points at any depth; give a finer one to compare
    with a finer uniform sheet's rows)."""
    atoms = load_state(source, frame)
    h = atoms.info.get("crescent", {}).get("thickness")
    check = check_crescent(atoms)
    out = _state_record(atoms, check)
    if not check.found:
        return out
    try:
        prof = curvature_profile(atoms, exclude=dent_margin)
        beta = deformation_angle(atoms, tip_margin=tip_margin, dent_margin=dent_margin)
        stretching = atoms.calc.get_stretching_energies(atoms)
        areas = node_areas(atoms)  # None on the uniform lattice: per node, as the paper
        density = stretching if areas is None else stretching / areas
        radii = crescent_radius(atoms, density, tip_x=float(prof.x[prof.tip]),
                                row_spacing=row_spacing)
    except (ValueError, np.linalg.LinAlgError) as exc:
        # an unrelaxed or unusual state: say what failed instead of a wrong number
        out["flags"]["measurement_error"] = str(exc)
        return out
    prominence = tip_prominence(prof)
    out["width"] = {
        "tip_curvature": prof.c_tip,
        "width": prof.width,
        "tip_x": float(prof.x[prof.tip]),
        "fit_quality_max_b2_b3": prof.quality,
        "tip_prominence": prominence,
        "tip_spacing": prof.tip_spacing,
        "tip_flat_x": prof.tip_flat_x,
    }
    out["beta"] = beta.todict()
    out["stretching"] = {
        "top3_share": top_share(stretching, 0.03, areas),
        "total": float(stretching.sum()),
    }
    out["crescent_radius"] = {r.choice: r.radius for r in radii}
    out["crescent_radius_points"] = {
        r.choice: {"points": r.points, "origin": r.origin, "direction": r.direction,
                   "one_sided": r.one_sided}
        for r in radii
    }
    out["flags"]["fit_quality_ok"] = bool(prof.quality <= 1e-2)
    # the lattice is a continuum only for curvatures << 1/a (paper Sec. III); below a
    # width of LATTICE_WIDTH spacings the tip is resolved by a handful of triangles
    out["flags"]["lattice_resolved"] = bool(prof.width >= LATTICE_WIDTH * prof.tip_spacing)
    out["flags"]["sharp_tip"] = bool(prominence >= TIP_PROMINENCE)
    out["flags"]["crescent_line_one_sided"] = {r.choice: r.one_sided for r in radii}
    if h:
        out["width"]["width_h"] = prof.width / h
        out["width"]["tip_curvature_h"] = prof.c_tip * h
    out["_profile"] = prof  # for figures; dropped from JSON
    out["_atoms"] = atoms
    out["_stretching"] = density
    return out


def write_figures(result: dict, stem: str | Path) -> list[str]:
    """PNG figures (Agg): curvature profiles (Fig. 4), log stretching map with the
    fitted circle (Figs. 5-6), and the relaxed sheet with the six forces (Fig. 2)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    stem = Path(stem)
    files: list[str] = []
    atoms = result.get("_atoms")
    if atoms is None:  # nothing measured (no crescent, or the measurement failed)
        return files
    h = result["scene"].get("thickness") or 1.0
    conv = "converged" if result["flags"]["converged"] else "NOT converged"
    tag = f"fmax {result['state']['fmax']:.1e}, {conv}"
    prof = result["_profile"]

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    ax.plot(prof.s / h, prof.c_par * h, "o", mfc="none", ms=4, label="parallel to the line")
    ax.plot(prof.s / h, prof.c_perp * h, "^", mfc="none", ms=4, label="perpendicular")
    ax.axhline(0, color="0.7", lw=0.8)
    ax.set_xlabel("distance from the tip / h")
    ax.set_ylabel("curvature × h")
    ax.set_title(f"curvature along the line of symmetry\n({tag})", fontsize=9)
    ax.legend(fontsize=8)
    fig.tight_layout()
    path = stem.with_name(stem.name + "_curvature.png")
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    files.append(str(path))

    topo = Topology.from_atoms(atoms)
    p = atoms.positions
    e = np.maximum(result["_stretching"], 1e-300)
    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    tpc = ax.tripcolor(p[:, 0], p[:, 1], np.log10(e), triangles=topo.triangles,
                       shading="gouraud", cmap="gray")
    per = "node (k a^2)" if atoms.info["ase_sheet"].get("lattice") == "hexagonal" else \
        "lattice node's area (sqrt3/2 a^2)"
    fig.colorbar(tpc, ax=ax, label=f"log10 stretching energy per {per}")
    choice, rec = next(iter(result["crescent_radius_points"].items()))
    r = result["crescent_radius"][choice]
    pts = np.array(rec["points"])
    (x0, y0), sgn = rec["origin"], rec["direction"]
    # tip frame -> sheet: x = x0 + sgn * Y (along the line), y = y0 + X (across)
    ax.plot(x0 + sgn * pts[:, 1], y0 + pts[:, 0], "r+", ms=9, label=f"points ({choice})")
    t = np.linspace(0, 2 * math.pi, 200)
    ax.plot(
        x0 + sgn * (r - r * np.cos(t)), y0 + r * np.sin(t), "r-", lw=1, label=f"fit R_c = {r:.2f} a"
    )
    ax.set_aspect("equal")
    ax.set_xlabel("x / a")
    ax.set_ylabel("y / a")
    ax.set_title(f"stretching map ({tag})", fontsize=9)
    ax.legend(fontsize=8, loc="lower left")
    fig.tight_layout()
    path = stem.with_name(stem.name + "_stretching.png")
    save_figure(fig, path, dpi=120)
    plt.close(fig)
    files.append(str(path))

    # the surface coloured by the stretching energy, so that the crescent, where it
    # concentrates, shows; the z axis is stretched by matplotlib's box
    fig = plt.figure(figsize=(7.2, 5.4))
    ax = fig.add_subplot(projection="3d")
    surf = ax.plot_trisurf(p[:, 0], p[:, 1], p[:, 2], triangles=topo.triangles, lw=0,
                           cmap="magma")
    shade = np.log10(np.maximum(e, 1e-6 * e.max()))[topo.triangles].mean(axis=1)
    surf.set_array(shade)  # six decades below the largest, as the map's gray scale
    surf.set_clim(float(shade.min()), float(shade.max()))
    fig.colorbar(surf, ax=ax, shrink=0.7, pad=0.1,
                 label=f"log10 stretching energy per {per}")
    fz = atoms.calc.get_term_forces(atoms)
    arrow = 0.15 * float(np.ptp(p[:, 0]))
    for term, f in zip(atoms.calc.terms, fz, strict=True):
        c = term.center
        ax.quiver(c[0], c[1], c[2], 0, 0, arrow * np.sign(f[2]), color="tab:cyan", lw=2)
    ax.set_title(f"relaxed sheet and the six forces (arrows: directions only; z not to "
                 f"scale)\n({tag})", fontsize=9)
    ax.set_xlabel("x / a")
    ax.set_ylabel("y / a")
    ax.set_zlabel("z / a")
    path = stem.with_name(stem.name + "_sheet.png")
    save_figure(fig, path, dpi=110)
    plt.close(fig)
    files.append(str(path))
    return files


def levels_table(levels: list[dict]) -> list[str]:
    """Markdown rows of :func:`~ase_sheet.scenes.adaptive.adapt`'s levels of a crescent:
    its tip disc, nodes, wall time, Newton steps, fmax, the spacing at the tip, the width
    in a and in tip spacings, beta, R_c rows 2-4 (when adapted on "Rc2"), the energy,
    and the largest relative change from the level before."""
    rc = any("Rc2" in lv["values"] for lv in levels)
    head = ("| level | tip disc | nodes | wall s | Newton steps | fmax | tip spacing (a) | "
            "width (a) | width / spacing | beta | " + ("R_c rows 2-4 (a) | " if rc else "")
            + "E (k a^2) | largest change |")
    out = [head, "|---" * (head.count("|") - 1) + "|"]
    nan = float("nan")
    for k, lv in enumerate(levels):
        sc = lv["scene"]
        radii = (f"{sc['tip_radius']:g}-{sc['tip_inner']:g}" if sc.get("tip_inner")
                 else f"{sc.get('tip_radius', 0):g}")
        disc = (f"r {radii} at x {sc['tip_at']:g}, {sc['tip_levels']} level(s)"
                if sc.get("tip_radius") else "uniform")
        v = lv["values"]
        sp = lv["measurements"].get("width", {}).get("tip_spacing", nan)
        ch = lv.get("changes")
        big = max(ch.items(), key=lambda kv: kv[1]) if ch else None
        out.append(
            f"| {k} | {disc} | {lv['nodes']} | {lv['wall_time']:.1f} | {lv['steps']} | "
            f"{lv['fmax']:.1e} | {sp:.4g} | {v.get('width', nan):.4f} | "
            f"{v.get('width', nan) / sp:.1f} | {v.get('beta', nan):.4f} | "
            + (f"{v.get('Rc2', nan):.4f} | " if rc else "")
            + f"{v['energy']:.8e} | " + (f"{big[0]} {big[1]:.1e}" if big else "-") + " |")
    return out
