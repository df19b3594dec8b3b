"""Crescent measurements (paper Sec. IV.A): whether a state is a crescent at all
(:func:`check_crescent`), width from the tip curvature, the stretching map and its
top-3 % share, and the crescent radius R_c.

All lengths in lattice units; the paper plots distances in h and curvatures in 1/h.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from ase import Atoms

from ...analysis.curvature import triangle_curvatures
from ...mesh.lattice import Topology, rest_positions
from ...mesh.refinement import area_weights, closure_triangles

#: +1 where the potential pushes +z, -1 for -z, in the paper's order 1..6 (Sec. III).
PUSH = (-1, +1, -1, +1, -1, +1)

#: A crescent's tip is a sharp curvature peak on the line of symmetry: |C_tip| over the
#: median |C_par| along the line was 27-816 for the 87 crescent states of the paper
#: study (27 for the broadest, width 36 a) and 1.9-3.0 for converged states without a
#: tip (cold starts at S = 41 and on a side-90 sheet, a side-20 fixed-beta step).
#: Below this the "width" is not a crescent's.
TIP_PROMINENCE = 10.0


@dataclass
class CurvatureProfile:
    """Principal curvatures along the line of symmetry (Fig. 4).

    ``s``: signed distance of each triangle centroid from the tip along the line,
    negative in the concave region (the side of force 5); ``c_par``, ``c_perp``:
    curvature parallel / perpendicular to the line, negative in the convex region
    (the side of force 2); ``tip``: index of the most negative c_par; ``c_tip`` its
    value; ``width`` = 1/|c_tip|; ``x``: centroid x.
    """

    s: np.ndarray
    x: np.ndarray
    c_par: np.ndarray
    c_perp: np.ndarray
    c_cross: np.ndarray
    tip: int
    c_tip: float
    width: float
    quality: float
    tip_spacing: float = 1.0  # the tip triangle's shortest flat side (a)
    tip_flat_x: float = float("nan")  # the tip triangle's flat centroid x (a)


def curvature_profile(atoms: Atoms, exclude: float = 4.0) -> CurvatureProfile:
    """The profile along the row of triangles touching y = 0 on the y > 0 side.

    The tip is searched away from the potential dents (``exclude`` lattice spacings
    around x = +-S) and the rim.  Sign conventions as in the paper (Fig. 4 caption):
    with the sheet's normal oriented so that the concave side (force 5) has positive
    parallel curvature, the convex side's curvature is negative.
    """
    flat, _ = flat_lattice(atoms)
    curv = triangle_curvatures(atoms)
    topo = Topology.from_atoms(atoms)
    fc = flat[topo.triangles].mean(axis=1)
    # triangles with a side on y = 0 and their third node above it (on a hexagonal
    # sheet: centroid y = sqrt3/6 a; on a graded one, every level's)
    ty = flat[topo.triangles, 1]
    row = np.flatnonzero(((ty == 0.0).sum(axis=1) == 2) & (ty.max(axis=1) > 0.0))
    row = row[curv.valid[row]]
    row = row[np.argsort(fc[row, 0])]
    cpar, cperp, ccross = curv.c_uu[row], curv.c_vv[row], curv.c_uv[row]
    # orient: the paper's convex region (force 2, x > 0 side of the crescent) is negative
    if np.nanmedian(cperp[fc[row, 0] < 0]) < 0:
        cpar, cperp, ccross = -cpar, -cperp, -ccross
    x = curv.centroid[row, 0]
    sep = atoms.info.get("crescent", {}).get("separation", np.inf)
    xf = fc[row, 0]
    search = (np.abs(np.abs(xf) - sep) > exclude) & (np.abs(xf) < np.abs(xf).max() - exclude)
    cand = np.where(search, cpar, np.inf)
    tip = int(np.argmin(cand))
    # signed arc length along the deformed line, from the tip
    seg = np.linalg.norm(np.diff(curv.centroid[row], axis=0), axis=1)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    s = arc - arc[tip]
    return CurvatureProfile(
        s=s,
        x=x,
        c_par=cpar,
        c_perp=cperp,
        c_cross=ccross,
        tip=tip,
        c_tip=float(cpar[tip]),
        width=float(1.0 / abs(cpar[tip])),
        quality=curv.quality(),
        tip_spacing=float(np.min(np.linalg.norm(
            flat[topo.triangles[row[tip]]] - flat[np.roll(topo.triangles[row[tip]], 1)],
            axis=1))),
        tip_flat_x=float(xf[tip]),
    )


def flat_lattice(atoms: Atoms) -> tuple[np.ndarray, float]:
    """(flat rest positions (N, 3), the lattice spacing R_c's rows count in): a
    hexagonal sheet's spacing, or the spacing a graded sheet was refined from (its
    longest bond), so that R_c's points are the same physical points at any depth of
    refinement (lattice units)."""
    desc = atoms.info.get("ase_sheet", {})
    flat = rest_positions(desc)
    if desc.get("lattice") == "hexagonal":
        return flat, float(desc["spacing"])
    return flat, float(Topology.from_atoms(atoms).rest_lengths.max())


def tip_prominence(prof: CurvatureProfile) -> float:
    """|C_tip| over the median |C_par| along the line of symmetry: large for a crescent
    (a sharp curvature peak at the tip), of order 1 for a smoothly bent sheet."""
    c = np.abs(prof.c_par[np.isfinite(prof.c_par)])
    return float(abs(prof.c_tip) / np.median(c)) if len(c) else float("nan")


def has_sharp_tip(atoms: Atoms, exclude: float = 4.0) -> bool:
    """Whether a relaxed sheet's symmetry line has a crescent tip (``tip_prominence``
    >= TIP_PROMINENCE); ``exclude``: the dent margin (a) of :func:`curvature_profile`."""
    try:
        return tip_prominence(curvature_profile(atoms, exclude=exclude)) >= TIP_PROMINENCE
    except (ValueError, np.linalg.LinAlgError):
        return False


def top_share(energies: np.ndarray, fraction: float = 0.03,
              areas: np.ndarray | None = None) -> float:
    """Share of the total held by the top ``fraction`` of nodes (paper: ~75 % for 3 %);
    with node ``areas`` (a graded sheet), by the top ``fraction`` of the area, the
    densest first."""
    energies = np.asarray(energies, dtype=float)
    total = energies.sum()
    if not total > 0:
        return float("nan")
    if areas is None:
        e = np.sort(energies)[::-1]
        n = max(1, int(round(fraction * len(e))))
        return float(e[:n].sum() / total)
    order = np.argsort(energies / areas)[::-1]
    cum = np.cumsum(areas[order])
    n = int(np.searchsorted(cum, fraction * cum[-1] * (1 - 1e-12))) + 1  # reach it
    return float(energies[order[:n]].sum() / total)


def closure_nodes(atoms: Atoms) -> np.ndarray:
    """Indices of the nodes of a graded sheet's closure (non-equilateral) triangles;
    none on a hexagonal sheet."""
    if atoms.info.get("ase_sheet", {}).get("lattice") == "hexagonal":
        return np.zeros(0, dtype=np.int64)
    topo = Topology.from_atoms(atoms)
    return np.unique(topo.triangles[closure_triangles(topo)])


def node_areas(atoms: Atoms) -> np.ndarray | None:
    """(N,) each node's share of the flat area in units of a lattice node's,
    sqrt3/2 a^2 (:func:`~ase_sheet.mesh.refinement.area_weights`) on a graded sheet; None on
    a hexagonal one (every interior node the same: measured per node, as the paper)."""
    desc = atoms.info.get("ase_sheet", {})
    if desc.get("lattice") == "hexagonal":
        return None
    flat = atoms.copy()
    flat.positions = rest_positions(desc)
    return area_weights(flat)


def fit_circle_tangent(x: np.ndarray, y: np.ndarray) -> float:
    """Least-squares R of x^2 + y^2 = 2 R y (a circle tangent to the x axis at the
    origin): R = sum (x^2 + y^2) y / (2 sum y^2) (paper Fig. 6)."""
    x, y = np.asarray(x, float), np.asarray(y, float)
    return float(np.sum((x * x + y * y) * y) / (2.0 * np.sum(y * y)))


#: Default crescent-line point choices: rows (in lattice rows of sqrt(3)/2 a) on each
#: side of the symmetry line.
ROW_CHOICES = {"rows 1-3": (1, 2, 3), "rows 2-4": (2, 3, 4), "rows 1,3,5": (1, 3, 5)}


@dataclass
class CrescentRadius:
    """R_c (lattice units) for one choice of crescent-line points, with the points
    (tip frame: x along the crescent's tangent, y along the line of symmetry)."""

    choice: str
    radius: float
    points: list
    origin: list  # sheet (x, y) of the crescent line on the symmetry line
    direction: int  # +1 if the line bends towards +x from its origin, else -1
    # every chosen point on the same side of the tip (x - x_origin of one sign), as a
    # circle tangent at the tip must be; False when a row's maximum sits on another
    # part of the stretching plateau (the fit takes |x - x_origin| and would not see it)
    one_sided: bool = True

    def todict(self) -> dict:
        return asdict(self)


def crescent_line(
    atoms: Atoms, stretching: np.ndarray, tip_x: float, window: float = 8.0, rows: int = 8,
    row_spacing: float | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Ridge of the stretching map near the tip: for each lattice row j = 0..rows on
    the y >= 0 side (rows of ``row_spacing``, default :func:`flat_lattice`'s), the xy
    position of the energy maximum within ``window`` of the tip (parabolic refinement
    between nodes).  Returns (x (rows+1,), y (rows+1,))."""
    flat, a = flat_lattice(atoms)
    a = a if row_spacing is None else float(row_spacing)
    rowy = np.round(flat[:, 1] / (a * math.sqrt(3) / 2)).astype(int)
    if row_spacing is not None:  # nodes between the chosen rows belong to none
        rowy[np.abs(flat[:, 1] - rowy * a * math.sqrt(3) / 2) > 1e-6 * a] = -1
    # a graded sheet: a node of a closure triangle shares its springs unlike its area
    # (a uniform strain gives it another energy per area), so the ridge is not sought
    # there
    rowy[closure_nodes(atoms)] = -1
    pos = atoms.positions
    xs, ys = [], []
    for j in range(rows + 1):
        idx = np.flatnonzero((rowy == j) & (np.abs(pos[:, 0] - tip_x) < window))
        if len(idx) < 3:
            raise ValueError(f"row {j}: too few nodes near the tip for the crescent line")
        idx = idx[np.argsort(pos[idx, 0])]
        e = stretching[idx]
        k = int(np.argmax(e))
        x = pos[idx[k], 0]
        if 0 < k < len(idx) - 1:
            y0, y1, y2 = np.log(e[k - 1 : k + 2])
            den = y0 - 2 * y1 + y2
            if den < 0:
                t = 0.5 * (y0 - y2) / den
                x = x + t * 0.5 * (pos[idx[k + 1], 0] - pos[idx[k - 1], 0])
        xs.append(x)
        ys.append(np.interp(x, pos[idx, 0], pos[idx, 1]))
    return np.array(xs), np.array(ys)


def crescent_radius(
    atoms: Atoms, stretching: np.ndarray, tip_x: float, choices: dict | None = None,
    row_spacing: float | None = None,
) -> list[CrescentRadius]:
    """R_c for several choices of the six points (three rows on each side, mirrored).

    The crescent line is not a circle, so R_c depends on the points; the choices are
    explicit so that users see the spread.  Near the tip the stretching maximum of a
    row can be a plateau a few a wide, so a row's maximum may jump across it: each
    result says whether its points lie on one side of the tip (``one_sided``).
    """
    choices = ROW_CHOICES if choices is None else choices
    need = max(max(c) for c in choices.values())
    lx, ly = crescent_line(atoms, stretching, tip_x, rows=need, row_spacing=row_spacing)
    out = []
    for name, rows in choices.items():
        rows = list(rows)
        # tip frame: X along the crescent tangent (sheet y), Y along the line (|dx|)
        X = np.concatenate([ly[rows], -ly[rows]])
        Y = np.concatenate([np.abs(lx[rows] - lx[0])] * 2)
        r = fit_circle_tangent(X, Y)
        dx = lx[rows] - lx[0]
        sign = 1 if np.mean(dx) >= 0 else -1
        one_sided = bool(np.all(sign * dx > 0))
        pts = [[float(a), float(b)] for a, b in zip(X, Y, strict=True)]
        out.append(
            CrescentRadius(name, r, pts, [float(lx[0]), float(ly[0])], sign, one_sided)
        )
    return out


@dataclass
class CrescentCheck:
    """Did a relaxed scene form a crescent?  (see :func:`check_crescent`)"""

    found: bool
    asymmetry: float
    forces_ok: bool
    force_z: list
    message: str

    def todict(self) -> dict:
        return asdict(self)


def x_mirror_nodes(atoms: Atoms) -> np.ndarray:
    """(N,) the node at (-x, y) of each node's flat position: the x -> -x image the
    crescent's forcing symmetry (x, y, z) -> (-x, y, -z) pairs; -1 where a graded
    sheet has no node there (a region refined on one side only)."""
    desc = atoms.info.get("ase_sheet", {})
    flat = rest_positions(desc)
    if desc.get("lattice") == "hexagonal":
        # node (i, j) at x = a (i + j/2), y = a j sqrt(3)/2 has its image at (-i - j, j)
        a = float(desc["spacing"])
        j = np.rint(flat[:, 1] / (a * math.sqrt(3) / 2)).astype(np.int64)
        i = np.rint(flat[:, 0] / a - j / 2).astype(np.int64)
        side = int(desc["side"])
        code = (i + side) * (2 * side + 1) + (j + side)
        order = np.argsort(code)
        return order[np.searchsorted(code[order], (-i - j + side) * (2 * side + 1) + (j + side))]
    # any flat sheet: match positions on a grid far finer than the spacing
    q = np.rint(flat[:, :2] * 1e6).astype(np.int64)
    off = np.abs(q).max() + 1
    code = (q[:, 0] + off) * (2 * off + 1) + (q[:, 1] + off)
    want = (-q[:, 0] + off) * (2 * off + 1) + (q[:, 1] + off)
    order = np.argsort(code)
    at = order[np.minimum(np.searchsorted(code[order], want), len(code) - 1)]
    return np.where(code[at] == want, at, -1)


def check_crescent(atoms: Atoms, tol: float = 1e-3) -> CrescentCheck:
    """Classify a (relaxed) crescent scene.

    ``asymmetry`` = max |z(x, y) + z(-x, y)| / max |z| over nodes paired through the
    flat lattice.  The forcing is invariant under (x, y, z) -> (-x, y, -z); a state
    with that symmetry (asymmetry < ``tol``) has no crescent, which is what the
    paper's dents-only start relaxes to.  ``forces_ok``: every potential pushes in
    its intended direction (signs ``PUSH``) with a non-zero force; otherwise the sheet
    has flipped or escaped the potentials.
    """
    image = x_mirror_nodes(atoms)
    z = atoms.positions[:, 2]
    scale = float(np.abs(z).max()) or 1.0
    paired = image >= 0
    asym = float(np.abs(z[paired] + z[image[paired]]).max() / scale)
    fz = atoms.calc.get_term_forces(atoms)[:, 2]
    forces_ok = bool(np.all(np.sign(fz) == np.array(PUSH)) and np.abs(fz).min() > 1e-14)
    found = asym >= tol and forces_ok
    if not forces_ok:
        wrong = [i + 1 for i, (f, s) in enumerate(zip(fz, PUSH, strict=True)) if np.sign(f) != s]
        msg = (
            f"forces {wrong} do not push in their intended direction: the sheet flipped or escaped"
        )
    elif asym < tol:
        msg = (
            f"no crescent: the state has the forcing's (x, y, z) -> (-x, y, -z) symmetry "
            f"(asymmetry {asym:.1e}); start from a symmetry-breaking state (start='cone')"
        )
    else:
        msg = "crescent found"
    return CrescentCheck(found, asym, forces_ok, [float(f) for f in fz], msg)
